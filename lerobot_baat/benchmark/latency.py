"""Inference latency of a trained LeRobot policy checkpoint, as a control loop pays it (the comparison harness's
``latency`` stage; any policy type lerobot-eval can load).

    python -m lerobot_baat.benchmark.latency --policy_path=RUN/checkpoints/last/pretrained_model \
        --dataset_root=DIR --repo_id=ID --out=latency.json [--steps 96] [--repeats 21] [--threads 1] \
        [--policy.n_action_steps=1 --policy.temporal_ensemble_coeff=0.01 ...]

``--policy.<field>=<value>`` changes a field of the saved config before the policy is built, as the same flag does
for lerobot-eval with ``--policy.path`` (the value as JSON: numbers, true / false, null; anything else a string), so
that a schedule evaluated without retraining is timed at that schedule.

Each timed step is what lerobot-eval does per step: the policy's saved preprocessor, ``select_action``, its
postprocessor, at batch 1, on real observations (consecutive frames of the dataset's first episode, so that
variable-length tokens such as FAST's are the data's own).

- ``chunk_ms``: the median over ``--repeats`` of one step right after ``reset()``, which always plans a fresh
  chunk (BAAT: AR decoding and the tokenizer's decoder; ACT / Diffusion: one chunk; a single-step policy: its
  one action);
- ``step_ms``: the mean over ``--steps`` consecutive steps from a ``reset()``, replanning every
  ``n_action_steps`` as in closed loop: the amortised cost per control step.

The numbers depend on the machine and on what else runs on it; ``load_avg`` (1/5/15 min at the start) is
recorded beside them. Random-weight, fixed-size rows for BAAT, ACT and Diffusion Policy side by side are
``scripts/benchmark_inference.py``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
import re
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import torch

logger = logging.getLogger(__name__)


def sync(device: str | torch.device) -> None:
    """Wait for queued CUDA work, so that a clock read after it measures it."""
    if str(device).startswith("cuda"):
        torch.cuda.synchronize()


def timed(fn: Callable[[], object], device: str | torch.device = "cpu",
          clock: Callable[[], float] = time.perf_counter) -> float:
    """Milliseconds of one call of ``fn`` (synchronized on CUDA)."""
    sync(device)
    t0 = clock()
    fn()
    sync(device)
    return (clock() - t0) * 1000


def interleaved(fns: dict[str, Callable[[], object]], repeats: int, device: str | torch.device = "cpu",
                clock: Callable[[], float] = time.perf_counter) -> dict:
    """Time the calls of ``fns`` in turn, ``repeats`` rounds of one call each after a warm-up round ->
    {name: median ms} and, for each name after the first, ``"<name>/<first>"``: the median over rounds of its
    time divided by the first's in the same round. A machine whose speed drifts (other jobs, other tenants of
    a host) slows both calls of a round alike, so the paired ratio is steadier than a ratio of medians taken
    at different times."""
    if repeats < 1:
        raise ValueError(f"repeats: expected an integer >= 1, got {repeats}")
    if len(fns) < 2:
        raise ValueError(f"fns: expected at least two calls to interleave, got {sorted(fns)}")
    for fn in fns.values():
        fn()
    rounds = [{name: timed(fn, device, clock) for name, fn in fns.items()} for _ in range(repeats)]
    first, *others = fns
    out = {name: statistics.median(r[name] for r in rounds) for name in fns}
    for name in others:
        out[f"{name}/{first}"] = statistics.median(r[name] / r[first] for r in rounds)
    return out


@torch.no_grad()
def measure(policy, preprocessor: Callable, postprocessor: Callable, frames: list[dict], repeats: int,
            clock: Callable[[], float] = time.perf_counter) -> dict:
    """``chunk_ms`` and ``step_ms`` (module docstring) of ``policy`` on ``frames`` (unbatched observations)."""
    if not frames:
        raise ValueError("frames: expected at least one observation, got none")
    if repeats < 1:
        raise ValueError(f"repeats: expected an integer >= 1, got {repeats}")
    device = getattr(policy.config, "device", "cpu")

    def act(frame: dict) -> None:
        postprocessor(policy.select_action(preprocessor(frame)))

    def fresh_chunk() -> None:
        policy.reset()
        act(frames[0])

    fresh_chunk()  # warm-up
    chunk = [timed(fresh_chunk, device, clock) for _ in range(repeats)]
    policy.reset()
    total = timed(lambda: [act(f) for f in frames], device, clock)
    return {"chunk_ms": statistics.median(chunk), "step_ms": total / len(frames), "steps": len(frames),
            "repeats": repeats, "n_action_steps": getattr(policy.config, "n_action_steps", None)}


def policy_overrides(flags: list[str]) -> dict[str, object]:
    """``--policy.<field>=<value>`` flags -> {field: value} (the value parsed as JSON where it is JSON)."""
    out = {}
    for flag in flags:
        m = re.fullmatch(r"--policy\.(\w+)=(.*)", flag)
        if m is None:
            raise ValueError(f"latency: expected --policy.<field>=<value> beside the named options, got {flag!r}")
        try:
            out[m.group(1)] = json.loads(m.group(2))
        except json.JSONDecodeError:
            out[m.group(1)] = m.group(2)
    return out


def load_policy(policy_path: Path, device: str, overrides: dict[str, object] | None = None):
    """A checkpoint with its saved processors, as lerobot-eval loads it (any registered policy type), with
    ``overrides`` applied to its config (its ``__post_init__`` checks run again on them)."""
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    # Importing the MLP floor imports lerobot_baat too: registers baat, and mlp_bc, which lerobot_baat does not.
    import lerobot_baat.baselines.mlp_bc  # noqa: F401

    if not (policy_path / "config.json").is_file():
        raise FileNotFoundError(f"--policy_path: expected a pretrained_model folder with config.json, got {str(policy_path)!r}")
    cfg = PreTrainedConfig.from_pretrained(policy_path)
    if overrides:
        unknown = sorted(set(overrides) - {f.name for f in dataclasses.fields(cfg)})
        if unknown:
            raise ValueError(f"--policy.<field>: expected fields of the {cfg.type} config, got {unknown}")
        cfg = dataclasses.replace(cfg, **overrides)
    cfg.device = device
    cfg.pretrained_path = policy_path
    policy = get_policy_class(cfg.type).from_pretrained(policy_path, config=cfg)
    policy.eval()
    pre, post = make_pre_post_processors(policy_cfg=cfg, pretrained_path=str(policy_path),
                                         preprocessor_overrides={"device_processor": {"device": device}})
    return policy, pre, post


def dataset_frames(repo_id: str, root: Path, keys: list[str], steps: int) -> list[dict]:
    """The first ``steps`` frames of the dataset's first episode (fewer if it is shorter): the policy's
    observation ``keys`` and the task string."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset(repo_id, root=root, episodes=[0], download_videos=False)
    missing = [k for k in keys if k not in ds.features]
    if missing:
        raise ValueError(f"--dataset_root: expected the policy's observation features {keys}, the dataset lacks {missing}")
    frames = []
    for i in range(min(steps, len(ds))):
        item = ds[i]
        frames.append({**{k: item[k] for k in keys}, "task": item["task"]})
    return frames


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--policy_path", required=True, type=Path, help="a checkpoint's pretrained_model folder")
    p.add_argument("--dataset_root", required=True, type=Path, help="the dataset the observations come from")
    p.add_argument("--repo_id", required=True, help="its repo id")
    p.add_argument("--out", required=True, type=Path, help="the JSON file to write")
    p.add_argument("--steps", type=int, default=96, help="consecutive steps timed for step_ms")
    p.add_argument("--repeats", type=int, default=21, help="fresh chunks timed for chunk_ms (median)")
    p.add_argument("--threads", type=int, default=1, help="torch intra-op threads")
    p.add_argument("--device", default="cpu", help="torch device")
    return p


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    args, rest = build_parser().parse_known_args(argv)
    overrides = policy_overrides(rest)
    for name in ("steps", "repeats", "threads"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name}: expected an integer >= 1, got {getattr(args, name)}")
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    torch.set_num_threads(args.threads)
    load_avg = [round(x, 2) for x in os.getloadavg()]
    policy, pre, post = load_policy(args.policy_path, args.device, overrides)
    keys = [k for k in policy.config.input_features if k.startswith("observation.")]
    frames = dataset_frames(args.repo_id, args.dataset_root, keys, args.steps)
    result = {"policy_type": policy.config.type, "policy_path": str(args.policy_path), "device": args.device,
              "policy_overrides": overrides, "threads": args.threads, "batch_size": 1, "load_avg": load_avg,
              **measure(policy, pre, post, frames, args.repeats)}
    tmp = args.out.with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=2))
    tmp.replace(args.out)
    print(f"{policy.config.type}: {result['chunk_ms']:.2f} ms per fresh chunk, {result['step_ms']:.3f} ms per step "
          f"(load {load_avg}) -> {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
