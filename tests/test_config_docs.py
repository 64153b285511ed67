"""The docs pages' field tables match the config dataclasses (`scripts/config_docs.py`), and the check sees every
way they can drift apart: a field added to a class, a row deleted from a page, a row left for a field that no longer
exists, a stale default, a field without a comment, a missing or unknown block."""

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest
from baat_testing import load_script
from lerobot_baat.benchmark.sim_robot.config_baat_sim import BAATSimConfig

REPO = Path(__file__).resolve().parents[1]
config_docs = load_script("config_docs")
TABLES = {t.name: t for t in config_docs.TABLES}


@dataclasses.dataclass
class SimWithKnob(BAATSimConfig):
    # A knob the page does not list yet.
    knob: int = 3


@dataclasses.dataclass
class SimWithUndocumentedKnob(BAATSimConfig):
    knob: int = 3


def copy_page(tmp_path: Path, table, edit=lambda text: text) -> Path:
    """A checkout root under tmp_path holding `table`'s page, edited; returns the root."""
    dst = tmp_path / table.page
    dst.parent.mkdir(parents=True, exist_ok=True)
    dst.write_text(edit((REPO / table.page).read_text()))
    return tmp_path


def block_rows(text: str, name: str) -> list[str]:
    body = next(m["body"] for m in config_docs.BLOCK.finditer(text) if m["name"] == name)
    return [line for line in body.splitlines() if config_docs.ROW_KEY.match(line)]


def test_the_docs_tables_are_current():
    assert config_docs.check(REPO) == []


def test_check_command_passes_on_the_tree():
    proc = subprocess.run([sys.executable, str(REPO / "scripts" / "config_docs.py"), "--check"], cwd=REPO,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "field tables are current" in proc.stderr


def test_every_own_field_has_a_row_and_inherited_ones_a_line():
    table = TABLES["robot.baat_sim"]
    text = (REPO / table.page).read_text()
    keys = [config_docs.ROW_KEY.match(line)["key"] for line in block_rows(text, table.name)]
    own = [f.name for f in dataclasses.fields(BAATSimConfig) if f.name in BAATSimConfig.__dict__["__annotations__"]]
    body, rows, missing = config_docs.render(table)
    assert own and [r.key for r in rows] == keys == [f"--robot.{name}" for name in own] and missing == []
    for text in (body, text):
        assert "Inherited from LeRobot's [`RobotConfig`]" in text and "`--robot.calibration_dir`" in text


def test_a_field_added_to_a_class_is_missing_from_its_page_until_rewritten(tmp_path):
    table = dataclasses.replace(TABLES["robot.baat_sim"], target=SimWithKnob)
    root = copy_page(tmp_path, table)
    problems = config_docs.check(root, [table])
    assert problems == [f"{table.page} [fields:robot.baat_sim]: --robot.knob is missing"]
    assert config_docs.write(root, [table]) == []  # the writer adds its row
    assert any("`--robot.knob` | `3` | A knob the page does not list yet. |" in line
               for line in block_rows((root / table.page).read_text(), table.name))


def test_a_row_deleted_from_the_page_is_missing(tmp_path):
    table = TABLES["policy.baat"]
    text = (REPO / table.page).read_text()
    row = block_rows(text, table.name)[1]
    key = config_docs.ROW_KEY.match(row)["key"]
    root = copy_page(tmp_path, table, lambda t: t.replace(row + "\n", "", 1))
    assert config_docs.check(root, [table]) == [f"{table.page} [fields:policy.baat]: {key} is missing"]


def test_a_row_of_a_field_that_no_longer_exists_is_reported(tmp_path):
    table = TABLES["robot.baat_sim"]
    row = block_rows((REPO / table.page).read_text(), table.name)[0]
    extra = "| `--robot.gone` | `1` | A field removed from the class. |"
    root = copy_page(tmp_path, table, lambda t: t.replace(row, f"{extra}\n{row}", 1))
    assert config_docs.check(root, [table]) == [
        f"{table.page} [fields:robot.baat_sim]: --robot.gone is listed but no longer exists"]


def test_a_stale_default_is_reported(tmp_path):
    table = TABLES["robot.baat_sim"]
    row = block_rows((REPO / table.page).read_text(), table.name)[0]
    key, _, rest = row.split(" | ", 2)
    root = copy_page(tmp_path, table, lambda t: t.replace(row, f"{key} | `changed` | {rest}", 1))
    stale = config_docs.ROW_KEY.match(row)["key"]
    assert config_docs.check(root, [table]) == [
        f"{table.page} [fields:robot.baat_sim]: {stale} is stale (default or meaning changed)"]


def test_a_field_without_a_comment_is_an_error_naming_class_and_field(tmp_path):
    table = dataclasses.replace(TABLES["robot.baat_sim"], target=SimWithUndocumentedKnob)
    root = copy_page(tmp_path, table)
    assert f"{table.page} [fields:robot.baat_sim]: SimWithUndocumentedKnob.knob has no comment in the source" in (
        config_docs.check(root, [table]))
    with pytest.raises(config_docs.MissingComment, match="SimWithUndocumentedKnob.knob"):
        config_docs.write(root, [table])


def test_a_missing_block_and_an_unknown_block_are_reported(tmp_path):
    table = TABLES["robot.baat_sim"]
    root = copy_page(tmp_path, table, lambda t: t.replace("fields:robot.baat_sim", "fields:robot.gone_sim"))
    assert config_docs.check(root, [table]) == [
        f"{table.page} [fields:robot.gone_sim]: the block names no table of scripts/config_docs.py",
        f"{table.page} [fields:robot.baat_sim]: the block is missing (add its two marker lines)",
    ]
