"""The front door: the README is a short user's page whose links resolve and whose numbers come from
docs/benchmarks.md; docs/ holds the job pages and the result folders that page links, nothing else."""

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
README = REPO / "README.md"
BENCHMARKS = REPO / "docs" / "benchmarks.md"
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")
# The pages the README's entry-point table and the brief promise: one per job.
JOB_PAGES = {"installation", "tokenizer", "policy", "environments", "deployment", "harness", "design", "benchmarks",
             "diagnostics"}


def section(text: str, heading: str) -> str:
    start = text.index(f"## {heading}")
    end = text.find("\n## ", start + 1)
    return text[start:] if end < 0 else text[start:end]


def test_readme_is_under_1500_words():
    words = len(README.read_text().split())
    assert words < 1500, f"README.md has {words} words; reference material belongs in docs/"


def test_setup_holds_exactly_two_commands_and_ci_runs_the_test_one():
    block = section(README.read_text(), "Set-up on a fresh machine").split("```")[1]
    commands = [line.split("#")[0].strip() for line in block.splitlines()[1:] if line.strip()]
    assert commands == ["bash scripts/main.sh", "bash scripts/test.sh"], commands
    assert "bash scripts/test.sh" in (REPO / ".ci" / "run").read_text()


def test_own_dataset_training_is_on_the_first_screen():
    # a newcomer finds how to train on their own LeRobotDataset without scrolling far
    lines = README.read_text().splitlines()
    heading = next(i for i, line in enumerate(lines) if line.startswith("## Train on your own"))
    assert heading < 80, f"'Train on your own LeRobotDataset' starts at line {heading + 1}"


def test_every_relative_link_in_readme_and_docs_resolves():
    broken = []
    for page in [README, *sorted((REPO / "docs").glob("*.md"))]:
        for target in LINK.findall(page.read_text()):
            if "://" in target:
                continue
            if not (page.parent / target).resolve().exists():
                broken.append(f"{page.relative_to(REPO)} -> {target}")
    assert not broken, "broken links:\n" + "\n".join(broken)


def test_results_at_a_glance_come_from_the_benchmarks_page():
    glance = section(README.read_text(), "Results at a glance")
    numbers = re.findall(r"\|\s*\**(\d+(?:\.\d+)?)%\**\s*\|", glance)
    assert 1 <= len(numbers) <= 8, numbers
    bench = BENCHMARKS.read_text()
    missing = [n for n in numbers if not re.search(rf"(?<![\d.]){re.escape(n)}(?![\d])", bench)]
    assert not missing, f"README numbers not on docs/benchmarks.md: {missing}"


def test_docs_holds_only_job_pages_and_the_result_folders_benchmarks_links():
    docs = REPO / "docs"
    pages = {p.stem for p in docs.glob("*.md")}
    assert pages == JOB_PAGES, f"docs/ pages {sorted(pages)} != {sorted(JOB_PAGES)}"
    others = {p.name for p in docs.iterdir() if p.name != "results" and p.suffix != ".md"}
    assert not others, f"unexpected entries in docs/: {sorted(others)}"
    linked = {Path(t).parts[1] for t in LINK.findall(BENCHMARKS.read_text()) if t.startswith("results/")}
    folders = {p.name for p in (docs / "results").iterdir()} if (docs / "results").exists() else set()
    assert folders == linked, (
        f"docs/results/ folders not linked from benchmarks.md: {sorted(folders - linked)}; "
        f"linked but missing: {sorted(linked - folders)}"
    )
    for folder in folders:
        assert (docs / "results" / folder / "reproduce.sh").is_file(), f"docs/results/{folder}/reproduce.sh"


def test_every_reproduce_script_runs_from_the_checkout_with_relative_paths():
    for script in sorted((REPO / "docs" / "results").glob("*/reproduce.sh")):
        text = script.read_text()
        assert 'cd "$(dirname "$0")/../../.."' in text, f"{script.relative_to(REPO)} must cd to the checkout"
        absolute = [line for line in text.splitlines() if re.search(r"(?<![\w.$})~-])/[a-z]", line.split("#")[0])]
        assert not absolute, f"{script.relative_to(REPO)} has absolute paths: {absolute}"
