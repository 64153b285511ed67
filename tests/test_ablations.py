"""The ablation tables in one command (lerobot_baat.benchmark.ablations, scripts/ablations_metaworld.py): the
rows and their tokenizer flags in a dry run, shared rows trained once, --tables checked, and the table writer
on a fake result (a real smoke run of Table VIII on two tasks takes a few minutes: docs/harness.md)."""

import importlib
import json
import shlex

import pytest
from baat_testing import record_reach_demos

EXPECTED_ROWS = {
    "V": ["baat_noalign", "baat_align0p03", "baat", "baat_align0p3"],
    "VI": ["baat_noalign", "baat_pair_l2", "baat", "baat_pair_cross_task"],
    "VII": ["baat_dec_transformer", "baat", "baat_dec_flow"],
    "VIII": ["baat_nohistory", "baat"],
}
# Each row's tokenizer flags that the default row (baat: --tokenizer.align_weight=0.1) does not have.
EXPECTED_FLAGS = {
    "baat": set(), "baat_noalign": {"--tokenizer.align_weight=0.0"},
    "baat_align0p03": {"--tokenizer.align_weight=0.03"}, "baat_align0p3": {"--tokenizer.align_weight=0.3"},
    "baat_pair_l2": {"--tokenizer.pairing=l2"}, "baat_pair_cross_task": {"--tokenizer.pair_exclusion=task"},
"baat_dec_flow": {"--tokenizer.decoder=flow"},
    "baat_dec_transformer": {"--tokenizer.decoder=transformer"}, "baat_nohistory": {"--tokenizer.use_history=false"},
}


@pytest.fixture(scope="module")
def abl():
    return importlib.import_module("lerobot_baat.benchmark.ablations")


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    return record_reach_demos(tmp_path_factory.mktemp("abl") / "demos", "local/abl")


def args_for(demos, out, *extra):
    return ["--dataset-root", str(demos), "--repo-id", "local/abl", "--tasks", "reach-v3", "--out", str(out),
            "--preset", "smoke", *extra]


def dry_run_commands(out) -> list[tuple[str, list[str]]]:
    """(note, argv) of every command in commands.txt."""
    lines = (out / "commands.txt").read_text().splitlines()[2:]
    return [(note.lstrip("# "), shlex.split(cmd)) for note, cmd in zip(lines[::2], lines[1::2], strict=True)]


def generic(cmd: list[str], method: str) -> list[str]:
    """A command with its row's own folder and log names made row-independent."""
    return [a.replace(f"/runs/{method}/", "/runs/ROW/").replace(f"{method}_s", "ROW_s") for a in cmd]


def test_dry_run_lists_every_row_once_with_only_its_flag_changed(abl, demos, tmp_path, capsys):
    out = tmp_path / "dry"
    assert abl.main(args_for(demos, out, "--dry-run", "--tokenizer-steps", "11")) == 0
    printed = capsys.readouterr().out
    cmds = dry_run_commands(out)
    assert printed.count("lerobot-baat-train-tokenizer") == len([c for _, c in cmds if "train-tokenizer" in c[0]])
    tokenizers = {note.split(" seed ")[0]: c for note, c in cmds if c[0].endswith("lerobot-baat-train-tokenizer")}
    all_rows = {m for rows in EXPECTED_ROWS.values() for m in rows}
    # Every row of the four tables, each trained once (baat is in all four, baat_noalign in V and VI).
    assert len([c for _, c in cmds if c[0].endswith("lerobot-baat-train-tokenizer")]) == len(all_rows) == 9
    assert set(tokenizers) == all_rows
    for stage in ("lerobot-train", "lerobot-eval"):
        assert len([c for _, c in cmds if c[0].endswith(stage)]) == 9
    replays = [c for _, c in cmds if "lerobot_baat.benchmark.replay_sr" in c]
    assert len(replays) == 9 and all("--tail_steps=8" in c for c in replays)  # strict and within 8 more steps
    ref = generic(tokenizers["baat"], "baat")
    assert "--tokenizer.align_weight=0.1" in ref and "--steps=11" in ref
    for method, cmd in tokenizers.items():
        row = generic(cmd, method)
        assert set(row) - set(ref) == EXPECTED_FLAGS[method], method
        # ... and nothing else differs: the same flags in the same order, the changed one in place.
        assert len(row) == len(ref) + (len(EXPECTED_FLAGS[method]) - any("align_weight" in f for f in EXPECTED_FLAGS[method]))
    # The policy and evaluation commands of every row are the default row's, on its own tokenizer.
    trains = {note.split(" seed ")[0]: c for note, c in cmds if c[0].endswith("lerobot-train")}
    evals = {note.split(" seed ")[0]: c for note, c in cmds if c[0].endswith("lerobot-eval")}
    for method in all_rows:
        assert generic(trains[method], method) == generic(trains["baat"], "baat")
        assert generic(evals[method], method) == generic(evals["baat"], "baat")


def test_tables_select_rows_and_shared_rows_are_not_duplicated(abl, demos, tmp_path):
    assert abl.table_methods(["V", "VI"]) == ["baat_noalign", "baat_align0p03", "baat", "baat_align0p3",
                                              "baat_pair_l2", "baat_pair_cross_task"]
    for key, rows in EXPECTED_ROWS.items():
        assert [r.method for r in abl.TABLES[key].rows] == rows
    assert abl.parse_tables("history,V") == ["V", "VIII"]
    out = tmp_path / "viii"
    assert abl.main(args_for(demos, out, "--dry-run", "--tables", "VIII,viii", "--seeds", "1,2",
                             "--replay-episodes-per-task", "0")) == 0
    notes = [note for note, c in dry_run_commands(out) if c[0].endswith("lerobot-baat-train-tokenizer")]
    assert sorted(notes) == sorted(f"{m} seed {s} tokenizer (dry run)" for m in EXPECTED_ROWS["VIII"] for s in (1, 2))
    assert not any("replay_sr" in c for _, c in dry_run_commands(out))


def test_bad_tables_and_methods_are_refused_naming_the_field(abl, demos, tmp_path):
    for bad in ("IX", "V,decoders", ""):
        with pytest.raises(ValueError, match="--tables"):
            abl.main(args_for(demos, tmp_path / "a", "--tables", bad, "--dry-run"))
    with pytest.raises(ValueError, match="--methods"):
        abl.main(args_for(demos, tmp_path / "b", "--methods", "baat", "--dry-run"))
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()


def fake_entry(success, replay, mse, p50, p95, p99, mae, seeds=(1000,)):
    run = {"mean_success": success, "replay_success_rate": replay, "tokenizer_recon_mse": mse,
           "tokenizer_boundary_jump_p50": p50, "tokenizer_boundary_jump_p95": p95, "tokenizer_boundary_jump_p99": p99,
           "tokenizer_mae_residual_dims": mae}
    return {"per_seed": {str(s): run for s in seeds}, "failed": {}, "mean_success": success}


def test_table_writer_on_a_fake_result(abl, tmp_path):
    methods = {
        "baat": fake_entry(0.5, 0.6, 0.02, 0.1, 0.4, 0.6, 0.04),
        "baat_noalign": fake_entry(0.4, 0.7, 0.01, 0.1, 0.3, 0.5, 0.03),  # paper: policy down, replay up, MSE down
        "baat_align0p3": fake_entry(0.6, 0.5, 0.03, 0.1, 0.4, 0.6, 0.04),  # paper: policy down (here up)
        "baat_nohistory": fake_entry(0.45, 0.6, 0.03, 0.2, 0.8, 1.2, 0.08),  # paper: every quantile up
    }
    doc = {
        "settings": {"embodiment": "metaworld", "preset": "cpu", "repo_id": "local/x", "dataset_root": "/d",
                     "tasks": "mt50", "task_names": ["a"] * 50, "seeds": [1000], "steps": 3000, "batch_size": 64,
                     "tokenizer_steps": None, "tokenizer_config": "configs/tokenizer_cpu.yaml", "eval_episodes": 10,
                     "eval_seeds": list(range(1000, 1010)), "replay_episodes_per_task": 3, "total_wall_s": 100.0},
        "methods": methods,
        "tables": abl.build_tables(["V", "VIII"], methods),
    }
    abl.write_outputs(doc, tmp_path)
    md = (tmp_path / "ablations.md").read_text()
    assert (tmp_path / "ablations.png").stat().st_size > 1000
    assert json.loads((tmp_path / "ablations.json").read_text())["tables"]["V"]["rows"][0]["method"] == "baat_noalign"
    assert "## Table V: Alignment weight lambda_align (one seed" in md and "## Table VIII" in md
    rows = {ln.split(" | ")[0].lstrip("| "): ln for ln in md.splitlines() if ln.startswith("| ")}
    # lambda 0: ours 40.0 vs paper 70.2, replay 70.0 vs 80.5, MSE 0.01 vs 0.000467; all three as in the paper.
    assert "| 40.0 | 70.2 | 70.0 | 80.5 | 0.01 | 0.000467 | yes/yes/yes |" in rows["0"]
    assert "| 60.0 | 57.9 | 50.0 | 65.5 | 0.03 | 0.000919 | no/yes/yes |" in rows["0.3"]
    assert "| - | - | - | - | - | - | -/-/- |" in rows["0.03"]  # not run here, no paper number
    assert "default" in rows["0.1 (default)"]
    assert "`--tokenizer.use_history=false`" in rows["without history"]
    assert "| 0.2 | 2.5 | 0.8 | 6.36 | 1.2 | 8.77 | 0.08 | 0.494 | yes/yes/yes/yes |" in rows["without history"]
    tab = doc["tables"]["V"]["rows"][1]
    assert tab["method"] == "baat_align0p03" and tab["seeds"] == 0 and tab["direction"]["policy_sr"] is None


def test_direction_is_the_sign_of_the_difference_to_the_default_row(abl):
    assert abl.direction(0.4, 0.5, 70.2, 79.0) == "same"
    assert abl.direction(0.6, 0.5, 70.2, 79.0) == "opposite"
    assert abl.direction(0.5, 0.5, 70.2, 79.0) == "tie"
    assert abl.direction(None, 0.5, 70.2, 79.0) is None and abl.direction(0.4, 0.5, None, 79.0) is None
