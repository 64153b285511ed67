"""Tokenizer costs: training step per preset, the share of Soft-DTW pair selection in it, the step when the
selection runs one batch ahead on a worker thread (lerobot-baat-train-tokenizer's default, --prefetch_pairs),
and the speed-up of offline labels (table lookup) over running the encoder on every policy batch.

    python scripts/benchmark_tokenizer.py [--threads 2] [--repeats 5] [--skip-paper]

Random data of MetaWorld's shape (H=20, D=4); writes a markdown table to stdout and --out.
"""

from __future__ import annotations

import argparse
import logging
import os
import platform
import statistics
import time
from pathlib import Path

import torch

from lerobot_baat.policy.token_cache import OfflineTokenCache
from lerobot_baat.tokenizer.alignment import select_alignment_pairs
from lerobot_baat.tokenizer.baat_tokenizer import BAATTokenizer
from lerobot_baat.tokenizer.config import BAATTokenizerConfig, tokenizer_config_from_yaml
from lerobot_baat.tokenizer.train import PrefetchedBatches

logger = logging.getLogger("benchmark_tokenizer")


def median_ms(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1000)
    return statistics.median(times)


class RandomChunks:
    """Stands in for the training ChunkSampler: random chunks of the config's shape, each its own episode."""

    def __init__(self, cfg: BAATTokenizerConfig):
        self.cfg = cfg

    def sample(self, batch_size: int, generator: torch.Generator) -> dict[str, torch.Tensor]:
        c = self.cfg
        return {
            "actions": torch.randn(batch_size, c.horizon, c.action_dim, generator=generator),
            "history": torch.randn(batch_size, c.action_dim, generator=generator),
            "history_mask": torch.ones(batch_size, dtype=torch.bool),
            "episode_index": torch.arange(batch_size),
        }


def step_costs(name: str, cfg: BAATTokenizerConfig, batch: int, repeats: int, steps_ahead: int = 10) -> dict:
    tok = BAATTokenizer(cfg)
    opt = torch.optim.AdamW(tok.parameters(), lr=1e-4)
    w = RandomChunks(cfg).sample(batch, torch.Generator().manual_seed(0))

    def step(window, pairs=None):
        loss, _ = tok.compute_loss(window["actions"], window["history"], window["history_mask"],
                                   groups=window["episode_index"], pairs=pairs)
        opt.zero_grad()
        loss.backward()
        opt.step()

    def steps_with_pairs_ahead():
        for _ in range(steps_ahead):
            step(*batches.next())

    step_ms = median_ms(lambda: step(w), repeats)
    select_ms = median_ms(lambda: select_alignment_pairs(tok.normalize(w["actions"]), None, w["episode_index"], cfg), repeats)
    # built after the inline timings, so that its worker (which starts selecting at once) overlaps none of them
    batches = PrefetchedBatches(RandomChunks(cfg), batch, torch.Generator().manual_seed(0), torch.device("cpu"), tok,
                                "episode", enabled=True)
    try:
        ahead_ms = median_ms(steps_with_pairs_ahead, repeats) / steps_ahead
    finally:
        batches.close()
    return {"config": name, "batch": batch, "step_ms": step_ms, "select_ms": select_ms, "share": select_ms / step_ms,
            "ahead_ms": ahead_ms}


def offline_speedup(cfg: BAATTokenizerConfig, batch: int, repeats: int, n_frames: int = 20000) -> dict:
    tok = BAATTokenizer(cfg).eval()
    chunks = torch.randn(batch, cfg.horizon, cfg.action_dim)
    labels = torch.randint(0, 5, (n_frames, cfg.num_slots, cfg.num_factors), dtype=torch.uint8)
    cache = OfflineTokenCache(labels, torch.arange(n_frames), key="bench")
    index = torch.randint(0, n_frames, (batch,))
    enc = median_ms(lambda: tok.encode(chunks), repeats)
    look = median_ms(lambda: cache.lookup(index), repeats)
    return {"batch": batch, "encode_ms": enc, "lookup_ms": look, "speedup": enc / look}


def main() -> None:
    logging.basicConfig(level=logging.INFO, force=True)
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--threads", type=int, default=None)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--skip-paper", action="store_true", help="skip the paper-size step (~20 s each on 2 cores)")
    p.add_argument("--out", type=Path, default=Path("outputs/benchmark_tokenizer.md"))
    args = p.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    base = dict(action_dim=4, matching_increments=False)
    cpu = tokenizer_config_from_yaml(Path(__file__).resolve().parents[1] / "configs" / "tokenizer_cpu.yaml", **base)
    rows = [step_costs("cpu preset (configs/tokenizer_cpu.yaml)", cpu, b, args.repeats) for b in (128, 256)]
    if not args.skip_paper:
        rows.append(step_costs("paper (4+4 x 512)", BAATTokenizerConfig(dropout=0.0, **base), 256, max(1, args.repeats // 2)))
    off = [offline_speedup(cpu, b, args.repeats) for b in (64, 256)]
    lines = [
        "### Tokenizer training step and pair selection (H=20, D=4, each config's K pairs, AdamW)",
        "",
        f"- {platform.machine()}, {os.cpu_count()} CPUs, torch {torch.__version__}, {torch.get_num_threads()} threads per "
        f"thread of work; median of {args.repeats}; 'selection ahead': the mean step over 10 steps while a worker thread "
        "selects the next batch's pairs",
        "",
        "| config | batch | train step (ms) | pair selection (ms) | selection share | step, selection ahead (ms) |",
        "|---|---:|---:|---:|---:|---:|",
        *[f"| {r['config']} | {r['batch']} | {r['step_ms']:.0f} | {r['select_ms']:.0f} | {100 * r['share']:.1f}% | "
          f"{r['ahead_ms']:.0f} |" for r in rows],
        "",
        "### Offline labels vs encoding every policy batch (cpu preset tokenizer)",
        "",
        "| batch | encoder (ms) | table lookup (ms) | speed-up |",
        "|---:|---:|---:|---:|",
        *[f"| {r['batch']} | {r['encode_ms']:.1f} | {r['lookup_ms']:.3f} | {r['speedup']:.0f}x |" for r in off],
    ]
    table = "\n".join(lines) + "\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(table)
    print(table)


if __name__ == "__main__":
    main()
