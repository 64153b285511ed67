"""scripts/compare_metaworld.py: input checks and the commands it would run (the full comparison is a
documented command, see the README; its smoke preset takes ~5 minutes)."""

import importlib.util
import shlex
import sys
from pathlib import Path

import pytest

from lerobot_baat.record_metaworld import parse_args, record_metaworld

SCRIPT = Path(__file__).resolve().parent.parent / "scripts" / "compare_metaworld.py"


@pytest.fixture(scope="module")
def compare():
    spec = importlib.util.spec_from_file_location("compare_metaworld", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses resolve annotations through sys.modules
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    root = tmp_path_factory.mktemp("compare") / "demos"
    record_metaworld(parse_args(["--tasks=reach-v3", "--episodes_per_task=1", f"--root={root}", "--seed=2000",
                                 "--repo_id=local/cmp"]))
    return root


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
    assert len(trains) == len(evals) == 10 and len(tokenizers) == 4  # 5 methods x 2 seeds; 2 BAAT variants
    for c in trains:
        assert {"--steps=7", "--batch_size=5", "--policy.device=cpu", "--policy.push_to_hub=false"} <= set(c)
    for c in evals:
        assert {"--seed=500", "--eval.n_episodes=3", "--env.type=metaworld_state", "--env.task=reach-v3"} <= set(c)
    assert sorted(c for t in tokenizers for c in t if c.startswith("--tokenizer.align_weight")) == [
        "--tokenizer.align_weight=0.0", "--tokenizer.align_weight=0.0",
        "--tokenizer.align_weight=0.1", "--tokenizer.align_weight=0.1",
    ]
    act = next(c for c in trains if "--policy.type=act" in c)
    assert "--policy.optimizer_lr=0.002" in act and any('"ENV": "MEAN_STD"' in a for a in act)
    assert "--policy.pretrained_backbone_weights=null" in act
    mlp = next(c for c in trains if "--policy.type=mlp_bc" in c)
    assert "--policy.optimizer_lr=0.001" in mlp
