"""The tree speaks only of the project: no build host's paths, run labels, issue numbers or dated narration.

History lives in git and CHANGELOG.md; results and their dates in docs/benchmarks.md and the result folders
it links. Every text file git knows (tracked, or new and not ignored) is scanned, so a clean clone is checked
exactly as CI sees it.
"""

import re
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

# Absolute paths of one machine: a home, a work or temp folder. A URL's path ("example.org/home/") is
# preceded by a word character and does not match.
ABSOLUTE_PATH = re.compile(r"(?<![\w./~-])/(?:work|root|home|tmp|Users|mnt)/\S")
# Labels of one lab run: "session 12", "outputs/s5" or "outputs/i8", "run_s19_x.sh", a "snap19" folder.
RUN_LABEL = re.compile(r"\b[Ss]ession \d+|\boutputs/[a-z]{1,2}\d+\b|\brun_[a-z]\d+|\bsnap\d+\b")
# Our own tracker's numbers: "issue 9", "issue #12", "issues 8 and 9".
ISSUE_NUMBER = re.compile(r"\b[Ii]ssues? #?\d+")
# A README section cited by title breaks on the next edit of the README: cite the docs page instead.
README_SECTION = re.compile(r'README,? "')
# A calendar date narrates when; only the files below keep dates (a result's date is part of the result).
DATE = re.compile(r"\b20\d\d-[01]\d-[0-3]\d\b")
DATED_FILES = ("CHANGELOG.md", "CITATION.cff", "docs/benchmarks.md", "docs/results/")

PATTERNS = {
    "absolute path": ABSOLUTE_PATH, "run label": RUN_LABEL, "issue number": ISSUE_NUMBER,
    "README section": README_SECTION,
}


def repo_text_files() -> list[Path]:
    out = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
        cwd=REPO, check=True, capture_output=True,
    ).stdout.decode()
    files = []
    for name in filter(None, out.split("\0")):
        path = REPO / name
        if path.is_file() and b"\0" not in path.read_bytes()[:8192]:
            files.append(path)
    return files


def findings(rel: str, text: str) -> list[str]:
    """Every offending line of one file, as 'path:line: kind: excerpt'."""
    patterns = dict(PATTERNS)
    if not rel.startswith(DATED_FILES):
        patterns["date"] = DATE
    found = []
    for lineno, line in enumerate(text.splitlines(), 1):
        for kind, pattern in patterns.items():
            m = pattern.search(line)
            if m:
                found.append(f"{rel}:{lineno}: {kind}: {line.strip()[:120]}")
    return found


def test_tree_has_no_host_paths_run_labels_issue_numbers_or_dates():
    this = Path(__file__).resolve()
    found = []
    for path in repo_text_files():
        if path == this:
            continue
        found += findings(path.relative_to(REPO).as_posix(), path.read_text(errors="replace"))
    assert not found, "the tree must not name a host path, run, issue or date:\n" + "\n".join(found)


@pytest.mark.parametrize(
    "line, kind",
    [
        ("see " + "/wo" + "rk/main/outputs/x", "absolute path"),
        ("cd " + "/ro" + "ot/.cache/foo", "absolute path"),
        ("--out " + "/t" + "mp/run", "absolute path"),
        ("measured in " + "Sess" + "ion 19", "run label"),
        ("--dataset-root outputs/" + "i8/data", "run label"),
        ("bash " + "run_" + "s19_after.sh", "run label"),
        ("SNAP=" + "snap" + "19", "run label"),
        ("asked by " + "iss" + "ue 9", "issue number"),
        ("fixes " + "Iss" + "ue #12", "issue number"),
        ("preset " + "since " + "2026" + "-12-22", "date"),
        ('see ' + 'READ' + 'ME "Normalization"', "README section"),
    ],
)
def test_each_pattern_is_caught(line, kind):
    assert [f for f in findings("lerobot_baat/x.py", line) if f": {kind}: " in f], line


@pytest.mark.parametrize(
    "line",
    [
        "https://github.com/huggingface/lerobot/tree/main/src",
        "output_dir = tmp_path / 'run'",
        "outputs/quickstart_cpu/data",
        "the session's seeds",
        "lerobot_baat/tokenizer/fsq.py: levels (8,5,5,5)",
    ],
)
def test_plain_project_text_passes(line):
    assert findings("lerobot_baat/x.py", line) == []


def test_dates_allowed_only_where_results_keep_them():
    line = "| MT50 | BAAT | 64.4 | " + "2026" + "-12-22 |"
    assert findings("docs/benchmarks.md", line) == []
    assert findings("docs/results/main/summary.md", line) == []
    assert findings("docs/policy.md", line)
