"""scripts/compare_metaworld.py and scripts/sweep_lr_metaworld.py (one harness): input checks and the
commands they would run (the full runs are documented commands, see the README; the smoke preset takes
~5 minutes)."""

import shlex

import pytest

from baat_testing import load_script, record_reach_demos


@pytest.fixture(scope="module")
def compare():
    return load_script("compare_metaworld")


@pytest.fixture(scope="module")
def sweep():
    return load_script("sweep_lr_metaworld")


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    return record_reach_demos(tmp_path_factory.mktemp("compare") / "demos", "local/cmp")


def args_for(demos, out, *extra):
    return ["--dataset-root", str(demos), "--repo-id", "local/cmp", "--tasks", "reach-v3", "--out", str(out),
            "--preset", "smoke", *extra]


def test_refuses_eval_seeds_used_by_the_demonstrations(compare, demos, tmp_path):
    out = tmp_path / "out"
    with pytest.raises(ValueError, match="--eval-seed"):
        compare.main(args_for(demos, out, "--eval-seed", "1999", "--eval-episodes", "2"))  # 1999, 2000
    assert not out.exists()


def test_refuses_existing_output_and_bad_choices(compare, demos, tmp_path):
    with pytest.raises(FileExistsError, match="--out"):
        compare.main(args_for(demos, tmp_path))
    with pytest.raises(ValueError, match="--methods"):
        compare.main(args_for(demos, tmp_path / "a", "--methods", "baat,bet"))
    with pytest.raises(ValueError, match="--preset"):
        compare.main(args_for(demos, tmp_path / "b", "--preset", "huge"))


def test_dry_run_writes_the_same_harness_for_every_method(compare, demos, tmp_path):
    out = tmp_path / "dry"
    assert compare.main(args_for(demos, out, "--dry-run", "--steps", "7", "--batch-size", "5", "--seeds", "1,2",
                                 "--eval-episodes", "3", "--eval-seed", "500", "--lr-act", "0.002")) == 0
    lines = [ln for ln in (out / "commands.txt").read_text().splitlines() if ln and not ln.startswith("#")]
    cmds = [shlex.split(ln) for ln in lines]
    trains = [c for c in cmds if c[0].endswith("lerobot-train")]
    evals = [c for c in cmds if c[0].endswith("lerobot-eval")]
    tokenizers = [c for c in cmds if c[0].endswith("lerobot-baat-train-tokenizer")]
    assert len(trains) == len(evals) == 14 and len(tokenizers) == 6  # 7 methods x 2 seeds; 3 BAAT variants
    for c in trains:
        assert {"--steps=7", "--batch_size=5", "--policy.device=cpu", "--policy.push_to_hub=false"} <= set(c)
    for c in evals:
        assert {"--seed=500", "--eval.n_episodes=3", "--env.type=metaworld_state", "--env.task=reach-v3"} <= set(c)
    assert sorted(c for t in tokenizers for c in t if c.startswith("--tokenizer.align_weight")) == [
        "--tokenizer.align_weight=0.0", "--tokenizer.align_weight=0.0",
        "--tokenizer.align_weight=0.1", "--tokenizer.align_weight=0.1",
        "--tokenizer.align_weight=0.1", "--tokenizer.align_weight=0.1",
    ]
    # The replanning rows differ from their method only in executed steps (8 instead of 16).
    for method, base in (("baat_exec8", "baat"), ("act_exec8", "act")):
        row = next(c for c in trains if f"--job_name={method}_s1" in c)
        ref = next(c for c in trains if f"--job_name={base}_s1" in c)
        assert [a for a in row if "n_action_steps" in a] == ["--policy.n_action_steps=8"]
        changed = {a for a in set(row) ^ set(ref) if "n_action_steps" not in a and method not in a and base not in a}
        assert not changed, changed
    act = next(c for c in trains if "--policy.type=act" in c)
    assert "--policy.optimizer_lr=0.002" in act and any('"ENV": "MEAN_STD"' in a for a in act)
    assert "--policy.pretrained_backbone_weights=null" in act
    mlp = next(c for c in trains if "--policy.type=mlp_bc" in c)
    assert "--policy.optimizer_lr=0.01" in mlp


# ------------------------------------------------------------------ scripts/sweep_lr_metaworld.py
def test_grid_parsing_names_the_field(sweep):
    assert sweep.parse_grid(["act=1e-4,3e-4", "mlp_bc=0.001"]) == {"act": [1e-4, 3e-4], "mlp_bc": [1e-3]}
    for bad in (["bet=1e-3"], ["act"], ["act=x"], ["act=0"], ["act=1e-3,1e-3"], ["act=1e-3", "act=1e-4"], []):
        with pytest.raises(ValueError, match="--grid"):
            sweep.parse_grid(bad)


def test_best_lr_prefers_success_then_lower_loss(sweep):
    rows = [{"lr": 1e-4, "mean_success": 0.5, "last_logged_loss": 0.2},
            {"lr": 3e-4, "mean_success": 0.5, "last_logged_loss": 0.1},
            {"lr": 1e-3, "mean_success": 0.3, "last_logged_loss": 0.01},
            {"lr": 3e-3, "mean_success": None}]
    assert sweep.best_lr(rows) == 3e-4
    assert sweep.best_lr([{"lr": 1e-3, "mean_success": None}]) is None


def test_baat_sweep_needs_a_tokenizer_and_writes_nothing(sweep, demos, tmp_path):
    out = tmp_path / "out"
    with pytest.raises(ValueError, match="--baat-tokenizer"):
        sweep.main(args_for(demos, out, "--grid", "baat=1e-3,3e-3"))
    assert not out.exists()


def test_dry_run_runs_each_learning_rate_through_the_comparison_harness(sweep, demos, tmp_path):
    out = tmp_path / "dry"
    assert sweep.main(args_for(demos, out, "--dry-run", "--steps", "9", "--eval-seed", "700",
                               "--grid", "act=1e-4,1e-3", "--grid", "mlp_bc=3e-3")) == 0
    cmds = [shlex.split(ln) for ln in (out / "commands.txt").read_text().splitlines() if ln and not ln.startswith("#")]
    trains = [c for c in cmds if c[0].endswith("lerobot-train")]
    evals = [c for c in cmds if c[0].endswith("lerobot-eval")]
    assert len(trains) == len(evals) == 3
    lrs = sorted((next(a for a in c if a.startswith("--policy.type=")), next(a for a in c if "optimizer_lr" in a))
                 for c in trains)
    assert lrs == [("--policy.type=act", "--policy.optimizer_lr=0.0001"), ("--policy.type=act", "--policy.optimizer_lr=0.001"),
                   ("--policy.type=mlp_bc", "--policy.optimizer_lr=0.003")]
    out_dirs = {next(a for a in c if a.startswith("--output_dir=")) for c in trains}
    assert len(out_dirs) == 3  # every point in its own folder
    assert all("--steps=9" in c for c in trains) and all("--seed=700" in c for c in evals)
