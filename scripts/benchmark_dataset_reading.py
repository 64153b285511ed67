"""LeRobot 0.6.1's windowed read against the plugin's one-column read: milliseconds per training sample.

    python scripts/benchmark_dataset_reading.py --dataset-root DATA --repo-id ID --out outputs/reading.json

Opens a local LeRobotDataset with BAAT's window (the action before the chunk and the chunk's `--horizon` actions,
`observation.state` and every camera at the current step only), then reads `--samples` evenly spaced samples
(`dataset[i]`, one process) with LeRobot's own `_query_hf_dataset` and with the plugin's
(`lerobot_baat.dataset_reading.query_columns`), in alternating rounds so that load on the machine falls on both.
Checks that both reads return the same tensors, prints the median per-sample time of each and writes JSON.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import statistics
import time
from pathlib import Path

import torch


def _read_all(dataset, indices) -> tuple[float, list[dict]]:
    start = time.perf_counter()
    items = [dataset[i] for i in indices]
    return (time.perf_counter() - start) / len(indices) * 1e3, items


def main(argv: list[str] | None = None) -> dict:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dataset-root", required=True, type=Path, help="a local LeRobotDataset")
    p.add_argument("--repo-id", required=True, help="its repo id")
    p.add_argument("--horizon", type=int, default=20, help="actions in the chunk (BAAT's H)")
    p.add_argument("--samples", type=int, default=200, help="samples read per round")
    p.add_argument("--rounds", type=int, default=5, help="rounds, each read both ways")
    p.add_argument("--out", type=Path, help="JSON file to write")
    args = p.parse_args(argv)
    for name in ("horizon", "samples", "rounds"):
        if getattr(args, name) < 1:
            p.error(f"--{name}: expected an integer >= 1, got {getattr(args, name)}")

    from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata

    from lerobot_baat.dataset_reading import lerobots_own_read  # importing the plugin installs the one-column read

    meta = LeRobotDatasetMetadata(args.repo_id, root=args.dataset_root)
    window = {"action": [i / meta.fps for i in range(-1, args.horizon)]}
    dataset = LeRobotDataset(args.repo_id, root=args.dataset_root, delta_timestamps=window)
    n = min(args.samples, len(dataset))
    indices = [round(k * (len(dataset) - 1) / max(n - 1, 1)) for k in range(n)]
    times: dict[str, list[float]] = {"lerobot": [], "plugin": []}
    for r in range(args.rounds):
        items = {}
        for name in (list(times) if r % 2 == 0 else list(times)[::-1]):
            with lerobots_own_read() if name == "lerobot" else contextlib.nullcontext():
                ms, items[name] = _read_all(dataset, indices)
            times[name].append(ms)
        if r == 0:
            for ours, theirs in zip(items["plugin"], items["lerobot"], strict=True):
                for key, value in theirs.items():
                    if isinstance(value, torch.Tensor) and not torch.equal(ours[key], value):
                        raise RuntimeError(f"the two reads differ on {key!r}")
    result = {
        "dataset": str(args.dataset_root), "frames": len(dataset), "cameras": list(meta.camera_keys),
        "window": len(window["action"]), "samples": n, "rounds": args.rounds,
        "ms_per_sample": {name: statistics.median(t) for name, t in times.items()},
        "rounds_ms": times,
    }
    ms = result["ms_per_sample"]
    print(f"{args.dataset_root}: {len(dataset)} frames, cameras {result['cameras']}, a {result['window']}-action "
          f"window; ms per sample, median of {args.rounds} rounds of {n}:")
    print(f"  LeRobot 0.6.1's read  {ms['lerobot']:8.2f}")
    print(f"  the plugin's read     {ms['plugin']:8.2f}   ({ms['lerobot'] / ms['plugin']:.1f}x)")
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    main()
