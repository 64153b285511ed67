"""scripts/sweep_lr_metaworld.py: grid parsing, its input checks and the commands it would run (the sweep
itself is a documented command, see the README)."""

import importlib.util
import shlex
import sys
from pathlib import Path

import pytest

from lerobot_baat.record_metaworld import parse_args, record_metaworld

SCRIPTS = Path(__file__).resolve().parent.parent / "scripts"


@pytest.fixture(scope="module")
def sweep():
    sys.path.insert(0, str(SCRIPTS))
    spec = importlib.util.spec_from_file_location("sweep_lr_metaworld", SCRIPTS / "sweep_lr_metaworld.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep") / "demos"
    record_metaworld(parse_args(["--tasks=reach-v3", "--episodes_per_task=1", f"--root={root}", "--seed=2000",
                                 "--repo_id=local/sw"]))
    return root


def args_for(demos, out, *extra):
    return ["--dataset-root", str(demos), "--repo-id", "local/sw", "--tasks", "reach-v3", "--out", str(out),
            "--preset", "smoke", *extra]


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
