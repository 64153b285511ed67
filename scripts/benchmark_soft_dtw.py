#!/usr/bin/env python
"""Benchmark lerobot_baat.tokenizer.soft_dtw.pairwise_soft_dtw against two baselines.

Baselines:
- tslearn's ``soft_dtw`` (numba, float64), called pair by pair on a random subset of pairs and
  extrapolated to the B(B+1)/2 unordered pairs (labelled as extrapolated);
- a plain vectorised anti-diagonal torch recursion written below: the full (N, H+1, H+1) R table for
  all N = B*B ordered pairs, per anti-diagonal an advanced-index gather of the three predecessors,
  ``torch.stack`` and a ``torch.logsumexp`` soft-min, inf boundaries. When a full run would exceed
  --plain-budget-s it is timed on a subset of the pairs and extrapolated linearly (labelled).

Also times ``select_pairs(k=64)`` end to end, and checks that the three agree on a subset of pairs.
Writes one markdown table to stdout and to --out. Timings are wall clock, median of --repeats runs.

    python scripts/benchmark_soft_dtw.py [--threads 1] [--skip-tslearn] [--out outputs/benchmark_soft_dtw.md]
"""

from __future__ import annotations

import argparse
import logging
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

try:
    from lerobot_baat.tokenizer.soft_dtw import pairwise_soft_dtw, select_pairs
except ImportError:  # run from a checkout without `pip install -e .`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from lerobot_baat.tokenizer.soft_dtw import pairwise_soft_dtw, select_pairs

logger = logging.getLogger("benchmark_soft_dtw")

TARGET_SPEEDUP = 20.0  # the target: >= 20x the plain recursion at B=256 on CPU


# --------------------------------------------------------------------------------------------------
# The plain baseline
# --------------------------------------------------------------------------------------------------
@torch.no_grad()
def plain_soft_dtw(x: torch.Tensor, rows: torch.Tensor, cols: torch.Tensor, gamma: float) -> torch.Tensor:
    """Straightforward vectorised Soft-DTW for the ordered pairs (rows[n], cols[n]); returns (N,)."""
    horizon = x.shape[1]
    cost = torch.cdist(x[rows], x[cols]) ** 2  # (N, H, H)
    r = torch.full((rows.numel(), horizon + 1, horizon + 1), float("inf"), dtype=x.dtype, device=x.device)
    r[:, 0, 0] = 0.0
    for k in range(2, 2 * horizon + 1):
        ii = torch.arange(max(1, k - horizon), min(horizon, k - 1) + 1, device=x.device)  # cells (i, k - i)
        jj = k - ii
        prev = torch.stack([r[:, ii - 1, jj - 1], r[:, ii - 1, jj], r[:, ii, jj - 1]], dim=1)  # (N, 3, n)
        r[:, ii, jj] = cost[:, ii - 1, jj - 1] - gamma * torch.logsumexp(-prev / gamma, dim=1)
    return r[:, horizon, horizon]


def all_ordered_pairs(batch: int, device: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
    idx = torch.arange(batch, device=device)
    return idx.repeat_interleave(batch), idx.repeat(batch)  # (B*B,), (B*B,)


# --------------------------------------------------------------------------------------------------
# Timing helpers
# --------------------------------------------------------------------------------------------------
def timed(fn, device: torch.device, repeats: int, warmup: int = 1) -> float:
    """Median wall-clock seconds of fn() over `repeats` runs after `warmup` runs."""

    def sync():
        if device.type == "cuda":
            torch.cuda.synchronize(device)

    for _ in range(warmup):
        fn()
    sync()
    times = []
    for _ in range(repeats):
        sync()
        start = time.perf_counter()
        fn()
        sync()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def time_plain(x, gamma, device, repeats, budget_s, probe_pairs) -> tuple[float, str]:
    """Time the plain recursion over all B*B ordered pairs, or extrapolate from a subset."""
    batch = x.shape[0]
    rows, cols = all_ordered_pairs(batch, device)
    total = rows.numel()
    probe = min(total, probe_pairs)
    t_probe = timed(lambda: plain_soft_dtw(x, rows[:probe], cols[:probe], gamma), device, 1)
    estimate = t_probe * total / probe
    logger.info("plain B=%d: probe %d pairs %.3f s -> estimate %.2f s for %d pairs", batch, probe, t_probe,
                estimate, total)  # fmt: skip
    if estimate <= budget_s:
        reps = repeats if estimate * repeats <= budget_s else 1
        return timed(lambda: plain_soft_dtw(x, rows, cols, gamma), device, reps, warmup=0), ""
    n = max(probe, int(total * budget_s / estimate))
    perm = torch.randperm(total, device=device)[:n]
    t_sub = timed(lambda: plain_soft_dtw(x, rows[perm], cols[perm], gamma), device, 1, warmup=0)
    return t_sub * total / n, f"extrapolated from {n} of {total} pairs"


def time_tslearn(soft_dtw_fn, x_np, gamma, n_pairs, seed) -> tuple[float, str]:
    """Seconds for all B(B+1)/2 pairs, extrapolated from n_pairs random pairs i <= j."""
    batch = x_np.shape[0]
    total = batch * (batch + 1) // 2
    rows, cols = np.triu_indices(batch)
    rng = np.random.default_rng(seed)
    pick = rng.choice(total, size=min(n_pairs, total), replace=False)
    soft_dtw_fn(x_np[0], x_np[1], gamma=gamma)  # numba compilation
    start = time.perf_counter()
    for p in pick:
        soft_dtw_fn(x_np[rows[p]], x_np[cols[p]], gamma=gamma)
    elapsed = time.perf_counter() - start
    if len(pick) == total:
        return elapsed, ""
    return elapsed * total / len(pick), f"extrapolated from {len(pick)} of {total} pairs"


def agreement(x, ours, gamma, device, tslearn_fn, n_check, seed) -> tuple[float, float | None, float]:
    """Max abs differences of ours vs plain and vs tslearn on n_check random pairs (diagonal included)."""
    batch = x.shape[0]
    g = torch.Generator().manual_seed(seed)
    rows = torch.randint(0, batch, (n_check,), generator=g)
    cols = torch.randint(0, batch, (n_check,), generator=g)
    rows[: min(8, n_check)] = cols[: min(8, n_check)]  # some (i, i) pairs
    ours_sub = ours.cpu()[rows, cols].double()
    plain_sub = plain_soft_dtw(x, rows.to(device), cols.to(device), gamma).cpu().double()
    diff_plain = float((ours_sub - plain_sub).abs().max())
    diff_tslearn = None
    if tslearn_fn is not None:
        x_np = x.cpu().double().numpy()
        pairs = zip(rows.tolist(), cols.tolist())
        ref = torch.tensor([tslearn_fn(x_np[i], x_np[j], gamma=gamma) for i, j in pairs])
        diff_tslearn = float((ours_sub - ref.double()).abs().max())
    return diff_plain, diff_tslearn, float(ours_sub.abs().max())


# --------------------------------------------------------------------------------------------------
# Main
# --------------------------------------------------------------------------------------------------
def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--batch-sizes", type=int, nargs="+", default=[64, 256, 512])
    parser.add_argument("--horizon", type=int, default=20)
    parser.add_argument("--dim", type=int, default=4)
    parser.add_argument("--gamma", type=float, default=0.1)
    parser.add_argument("--devices", nargs="+", default=None, help="default: cpu, and cuda when available")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=None, help="torch intra-op threads (default: torch's)")
    parser.add_argument("--tslearn-pairs", type=int, default=2000, help="pairs timed for tslearn")
    parser.add_argument("--skip-tslearn", action="store_true")
    parser.add_argument("--plain-budget-s", type=float, default=60.0,
                        help="above this estimated time the plain baseline is timed on a subset")  # fmt: skip
    parser.add_argument("--plain-probe-pairs", type=int, default=4096)
    parser.add_argument("--check-pairs", type=int, default=200, help="pairs for the agreement check")
    parser.add_argument("--select-k", type=int, default=64)
    parser.add_argument("--select-batch", type=int, default=256)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("outputs/benchmark_soft_dtw.md"))
    return parser.parse_args(argv)


def fmt_ms(seconds: float | None, note: str = "") -> str:
    if seconds is None:
        return "n/a"
    text = f"{seconds * 1e3:,.1f}"
    return f"{text} ({note})" if note else text


def main(argv=None) -> int:
    args = parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s", stream=sys.stderr)
    if args.threads is not None:
        torch.set_num_threads(args.threads)
    devices = args.devices or (["cpu"] + (["cuda"] if torch.cuda.is_available() else []))

    tslearn_fn, import_error = None, None
    try:
        import tslearn
        from tslearn.metrics import soft_dtw as tslearn_fn
    except ImportError as err:
        import_error = err
    if import_error is not None and not args.skip_tslearn:
        raise SystemExit(
            f"tslearn is not importable ({import_error}); install it with `pip install 'tslearn>=0.6'` "
            f"(the `bench` extra of pyproject.toml) or pass --skip-tslearn"
        )
    if import_error is not None:
        tslearn_note = f"tslearn not importable ({import_error}): column skipped (--skip-tslearn)"
    elif args.skip_tslearn:
        tslearn_fn, tslearn_note = None, "tslearn skipped (--skip-tslearn)"
    else:
        tslearn_note = f"tslearn {tslearn.__version__} `soft_dtw`, float64, pair by pair, CPU"

    load_start = os.getloadavg()
    rows_out = []
    for device_name in devices:
        device = torch.device(device_name)
        for batch in args.batch_sizes:
            torch.manual_seed(args.seed)
            x = torch.randn(batch, args.horizon, args.dim, device=device)  # (B, H, D) float32
            n_pairs = batch * (batch + 1) // 2
            logger.info("%s B=%d: pairwise_soft_dtw", device_name, batch)
            ours = pairwise_soft_dtw(x, args.gamma)
            t_ours = timed(lambda: pairwise_soft_dtw(x, args.gamma), device, args.repeats)
            logger.info("%s B=%d: ours %.4f s; plain baseline", device_name, batch, t_ours)
            t_plain, plain_note = time_plain(
                x, args.gamma, device, args.repeats, args.plain_budget_s, args.plain_probe_pairs
            )
            t_ts, ts_note = None, ""
            if tslearn_fn is not None and device.type == "cpu":
                logger.info("%s B=%d: tslearn (%d pairs)", device_name, batch, args.tslearn_pairs)
                t_ts, ts_note = time_tslearn(tslearn_fn, x.cpu().double().numpy(), args.gamma,
                                             args.tslearn_pairs, args.seed)  # fmt: skip
            diff_plain, diff_ts, scale = agreement(
                x, ours, args.gamma, device, tslearn_fn, args.check_pairs, args.seed
            )
            rows_out.append(dict(device=device_name, batch=batch, pairs=n_pairs, ours=t_ours, plain=t_plain,
                                 plain_note=plain_note, tslearn=t_ts, ts_note=ts_note, diff_plain=diff_plain,
                                 diff_ts=diff_ts, scale=scale))  # fmt: skip

    select_rows = []
    for device_name in devices:
        device = torch.device(device_name)
        torch.manual_seed(args.seed)
        x = torch.randn(args.select_batch, args.horizon, args.dim, device=device)
        groups = torch.arange(args.select_batch, device=device) // 4  # 4 chunks per "episode"
        t_sel = timed(lambda: select_pairs(x, args.select_k, args.gamma), device, args.repeats)
        t_sel_g = timed(
            lambda: select_pairs(x, args.select_k, args.gamma, groups=groups), device, args.repeats
        )
        select_rows.append((device_name, t_sel, t_sel_g))
    load_end = os.getloadavg()

    table = render(args, rows_out, select_rows, tslearn_note, tslearn_fn is not None, load_start, load_end)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(table)
    sys.stdout.write(table)
    logger.info("wrote %s", args.out)
    return 0


def render(args, rows, select_rows, tslearn_note, tslearn_available, load_start, load_end) -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    lines = [
        f"### Soft-DTW all-pairs benchmark (H={args.horizon}, D={args.dim}, gamma={args.gamma}, float32)",
        "",
        f"- machine: {cpu}, {os.cpu_count()} logical CPUs; torch {torch.__version__}, "
        f"{torch.get_num_threads()} intra-op thread(s); load average {load_start[0]:.1f} at start, "
        f"{load_end[0]:.1f} at end (a shared machine: other jobs were running)",
        f"- times: wall clock, median of {args.repeats} runs (ms); `ours` = `pairwise_soft_dtw`, "
        "all B(B+1)/2 unordered pairs, diagonal included",
        "- `plain` = vectorised anti-diagonal torch recursion, full (B*B, H+1, H+1) table, all B*B ordered "
        "pairs, stack + logsumexp soft-min",
        f"- `tslearn` = {tslearn_note}; B(B+1)/2 pairs",
        f"- max abs diff: on {args.check_pairs} random pairs (8 of them (i, i)); `max abs value` is the "
        "largest |Soft-DTW| among them, for scale",
        "",
        "| device | B | pairs | ours (ms) | plain (ms) | speed-up vs plain | tslearn (ms) "
        "| speed-up vs tslearn | max abs diff vs plain | max abs diff vs tslearn | max abs value |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        ts_speed = f"{r['tslearn'] / r['ours']:,.0f}x" if r["tslearn"] is not None else "n/a"
        if r["tslearn"] is not None:
            ts_time = fmt_ms(r["tslearn"], r["ts_note"])
        else:
            ts_time = "n/a (CPU only)" if r["device"] != "cpu" and tslearn_available else "n/a"
        diff_ts = f"{r['diff_ts']:.1e}" if r["diff_ts"] is not None else "n/a"
        lines.append(
            f"| {r['device']} | {r['batch']} | {r['pairs']:,} | {fmt_ms(r['ours'])} | "
            f"{fmt_ms(r['plain'], r['plain_note'])} | {r['plain'] / r['ours']:,.1f}x | {ts_time} | "
            f"{ts_speed} | "
            f"{r['diff_plain']:.1e} | {diff_ts} | {r['scale']:.1f} |"
        )
    lines += [
        "",
        f"| device | `select_pairs(k={args.select_k})` end to end, B={args.select_batch} (ms) "
        "| with `groups` (ms) |",
        "|---|---:|---:|",
    ]
    for device_name, t_sel, t_sel_g in select_rows:
        lines.append(f"| {device_name} | {fmt_ms(t_sel)} | {fmt_ms(t_sel_g)} |")
    target = [r for r in rows if r["device"] == "cpu" and r["batch"] == 256]
    if target:
        speed = target[0]["plain"] / target[0]["ours"]
        verdict = "met" if speed >= TARGET_SPEEDUP else "MISSED"
        lines += ["", f"Target (>= {TARGET_SPEEDUP:.0f}x vs plain at B=256 on CPU): {verdict}, {speed:.1f}x."]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
