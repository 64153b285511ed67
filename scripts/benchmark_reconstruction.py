"""Tokenizer fidelity on one dataset: reference codes and BAAT variants in one table (docs/harness.md).

Every row is measured on the same data: held-out episodes (the split `lerobot-baat-train-tokenizer` makes with
the preset's `eval_fraction` and `seed`) for the chunk MSE, the boundary jumps and the held-out replay success
rate, plus up to `--replay-train-per-task` training demonstrations per task for the training-demo replay rate.

Reference rows: ground-truth replay, per-dim 256-bin uniform quantization (over the training range), PCA-k
linear codes fitted on training chunks (k = 16, 32, 64; real-valued, unquantized), and the Gaussian
rate-distortion bound at L x log2(prod levels) bits per chunk (reverse water-filling on the training chunks'
covariance). BAAT rows: each variant is trained with the real CLI (`lerobot-baat-train-tokenizer`, the preset
file plus the variant's overrides, same seed and steps) and evaluated at each of its inference step counts.

    python scripts/benchmark_reconstruction.py --dataset-root outputs/quickstart_cpu/data \
        --repo-id local/metaworld_cpu --out outputs/reconstruction --steps 1500 --jobs 2 \
        [--variants default,paper_cpu,attention,flow,transformer,residual_on,no_history_dropout,uniform_levels,align0,no_history]

Writes `reconstruction.md`, `reconstruction.json`, `commands.txt` and one training log per variant; a
variant whose `tok_<name>/tokenizer` already exists in --out is reused (its train time then comes from its
saved `train_seconds.txt`).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import shlex
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[1]
logger = logging.getLogger("benchmark_reconstruction")


@dataclass(frozen=True)
class Variant:
    """A tokenizer trained with the preset plus `overrides`, decoded with each of `steps` inference steps."""

    overrides: tuple[str, ...]
    steps: tuple[int, ...] = (1,)
    note: str = ""


# The preset (configs/tokenizer_cpu.yaml) is the default; each other row changes one thing from it.
VARIANTS: dict[str, Variant] = {
    "default": Variant((), (1, 10), "the preset: MLP backbone, diffusion, code-only share, history dropout, residual off"),
    "paper_cpu": Variant(
        ("--tokenizer.backbone=attention", "--tokenizer.dim_model=128", "--tokenizer.residual_dims=null",
         "--tokenizer.code_only_fraction=0", "--tokenizer.history_dropout=0", "--tokenizer.num_inference_steps=10",
         "--lr=0.001", "--min_lr_ratio=0.1"),
        (1, 10), "the earlier preset: 2+2 transformer layers at width 128, residual on, uniform levels",
    ),
    "attention": Variant(("--tokenizer.backbone=attention", "--tokenizer.dim_model=128"), (1,),
                         "2+2 transformer layers at width 128, the rest as the preset"),
    "flow": Variant(("--tokenizer.decoder=flow",), (1, 10), "flow-matching decoder"),
    "transformer": Variant(("--tokenizer.decoder=transformer",), (1,), "single-pass decoder"),
    "residual_on": Variant(("--tokenizer.residual_dims=null",), (1,), "residual anchor r + a_{t-1} on arm dims"),
    "no_history_dropout": Variant(("--tokenizer.history_dropout=0",), (1,), "history dropout off"),
    "uniform_levels": Variant(("--tokenizer.code_only_fraction=0",), (1, 10), "uniform noise levels only"),
    "align0": Variant(("--tokenizer.align_weight=0",), (1,), "lambda_align = 0"),
    "no_history": Variant(("--tokenizer.use_history=false",), (1,), "decoder without history (Table VIII)"),
}


# ---------------------------------------------------------------------------------------------------
# Reference codes (functions of normalized chunks (N, H, D) -> (N, H, D)).


def fit_pca(train: np.ndarray, k: int):
    """PCA-k on flattened training chunks -> a reconstruction function."""
    x = train.reshape(len(train), -1)
    mean = x.mean(axis=0)
    _, _, vt = np.linalg.svd(x - mean, full_matrices=False)
    basis = vt[:k]  # (k, H*D)

    def code(chunks: np.ndarray) -> np.ndarray:
        flat = chunks.reshape(len(chunks), -1) - mean
        return ((flat @ basis.T) @ basis + mean).reshape(chunks.shape)

    return code


def fit_uniform_bins(train_actions: np.ndarray, bins: int = 256):
    """Per-dim uniform quantization into `bins` bins over the training range; decode to bin centres."""
    lo, hi = train_actions.min(axis=0), train_actions.max(axis=0)
    width = np.maximum(hi - lo, 1e-8) / bins

    def code(chunks: np.ndarray) -> np.ndarray:
        idx = np.clip(np.floor((chunks - lo) / width), 0, bins - 1)
        return lo + (idx + 0.5) * width

    return code


def gaussian_rd_mse(train: np.ndarray, bits: float) -> float:
    """Per-element MSE of the Gaussian rate-distortion bound at `bits` per chunk (reverse water-filling)."""
    x = train.reshape(len(train), -1)
    eig = np.clip(np.linalg.eigvalsh(np.cov(x, rowvar=False)), 1e-12, None)

    def rate(theta: float) -> float:
        return float(np.sum(0.5 * np.log2(np.maximum(eig / theta, 1.0))))

    lo, hi = 1e-12, float(eig.max())
    for _ in range(200):  # bisection in log space: rate is decreasing in theta
        mid = math.sqrt(lo * hi)
        lo, hi = (mid, hi) if rate(mid) > bits else (lo, mid)
    return float(np.minimum(eig, hi).sum() / x.shape[1])


# ---------------------------------------------------------------------------------------------------


def tokenizer_split(preset: Path, args) -> tuple:
    """The data and the train / held-out episodes exactly as the tokenizer CLI splits them."""
    import yaml

    from lerobot_baat.tokenizer.chunks import load_episode_actions, split_episodes

    cfg = yaml.safe_load(preset.read_text())
    data = load_episode_actions(args.repo_id, str(args.dataset_root))
    episodes = sorted(set(data.episode_index.tolist()))
    train_eps, eval_eps = split_episodes(episodes, cfg.get("eval_fraction", 0.1), args.seed)
    return data, train_eps, eval_eps


def chunk_array(data, episodes, horizon: int, max_chunks: int) -> np.ndarray:
    from lerobot_baat.tokenizer.chunks import ChunkSampler

    sampler = ChunkSampler(data, horizon, episodes=episodes)
    n = min(len(sampler), max_chunks)
    ids = torch.linspace(0, len(sampler) - 1, n).round().long()
    return sampler.windows(ids)["actions"].numpy()


def window_reconstruction(code, normalize, horizon: int, n_exec: int):
    """Replay reconstruction of a whole episode with a history-free chunk code (the reference rows)."""

    def reconstruct(actions: np.ndarray):
        t_len = len(actions)
        out = []
        for start in range(0, t_len, n_exec):
            rows = np.minimum(np.arange(start, start + horizon), t_len - 1)
            chunk = normalize(actions[rows][None])
            out.append(code(chunk)[0][: min(n_exec, t_len - start)])
        recon_norm = np.concatenate(out)
        mse = float(np.mean((recon_norm - normalize(actions)) ** 2))
        return recon_norm, mse

    return reconstruct


def reference_rows(args, preset: Path, tokenizer_dir: Path | None) -> list[dict]:
    """Ground truth, 256 bins, PCA-k and the rate-distortion bound, with replay rates for the codes."""
    from lerobot_baat.tokenizer.baat_tokenizer import normalization_from_actions
    from lerobot_baat.tokenizer.config import BAATTokenizerConfig

    data, train_eps, eval_eps = tokenizer_split(preset, args)
    base = BAATTokenizerConfig()
    h = base.horizon
    train_rows = np.isin(data.episode_index, train_eps)
    loc, scale = (t.numpy() for t in normalization_from_actions(data.actions[train_rows], "MEAN_STD", 1e-3))

    def normalize(a):
        return (a - loc) / scale

    def unnormalize(a):
        return a * scale + loc

    train = normalize(chunk_array(data, train_eps, h, 20000))
    held = normalize(chunk_array(data, eval_eps, h, args.max_chunks))
    bits = base.num_slots * math.log2(math.prod(base.fsq_levels))
    codes = {"per-dim 256-bin uniform": fit_uniform_bins(normalize(data.actions[train_rows]))}
    for k in (16, 32, 64):
        codes[f"PCA-{k} (real-valued)"] = fit_pca(train, k)
    rows = [{"row": "ground truth", "mse": 0.0, **_replay_columns(args, eval_eps, None, normalize, unnormalize)}]
    for name, code in codes.items():
        mse = float(np.mean((code(held) - held) ** 2))
        rows.append({"row": name, "mse": mse, **_replay_columns(args, eval_eps, code, normalize, unnormalize)})
    rows.append({"row": f"Gaussian R-D bound at {bits:.0f} bits", "mse": gaussian_rd_mse(train, bits)})
    return rows


def _replay_columns(args, eval_eps, code, normalize, unnormalize) -> dict:
    """Replay SR of a reference code (None = the demonstration itself) on held-out and training demos."""

    def reconstruct(actions):
        if code is None:
            return actions, 0.0
        recon_norm, mse = window_reconstruction(code, normalize, 20, args.n_action_steps)(actions)
        return unnormalize(recon_norm).astype(np.float32), mse

    return replay_columns(args, eval_eps, reconstruct=reconstruct)


def replay_columns(args, eval_eps, tokenizer=None, reconstruct=None) -> dict:
    """Replay SR, its episode count and replay MSE on the held-out demos and on up to
    `--replay-train-per-task` training demos per task, as `replay_<split>[_n|_mse]` columns."""
    from lerobot_baat.benchmark.replay_sr import replay_success_rate

    out = {}
    for split, eps, per_task in (("held_out", eval_eps, None), ("train", None, args.replay_train_per_task)):
        if per_task == 0:
            continue
        r = replay_success_rate(
            tokenizer, args.repo_id, str(args.dataset_root), args.n_action_steps, per_task, eps, reconstruct
        )
        out[f"replay_{split}"], out[f"replay_{split}_n"] = r["replay_success_rate"], r["n_episodes"]
        out[f"replay_{split}_mse"] = r["recon_mse_normalized"]
    return out


# ---------------------------------------------------------------------------------------------------
# BAAT variants.


def train_command(args, preset: Path, name: str, variant: Variant) -> list[str]:
    exe = str(Path(sys.executable).with_name("lerobot-baat-train-tokenizer"))
    return [
        exe, f"--config_path={preset}", f"--dataset.repo_id={args.repo_id}", f"--dataset.root={args.dataset_root}",
        f"--output_dir={args.out / f'tok_{name}'}", f"--steps={args.steps}", f"--seed={args.seed}", "--save_freq=0",
        "--device=cpu", *variant.overrides,
    ]


def train_variant(args, preset: Path, name: str, variant: Variant) -> float:
    """Train (or reuse) one variant; returns its training wall time in seconds."""
    out = args.out / f"tok_{name}"
    timing = out / "train_seconds.txt"
    if (out / "tokenizer" / "config.json").is_file() and timing.is_file():
        logger.info("reusing %s", out)
        return float(timing.read_text())
    cmd = train_command(args, preset, name, variant)
    with open(args.out / "commands.txt", "a") as f:
        f.write(shlex.join(cmd) + "\n")
    env = {**os.environ, "OMP_NUM_THREADS": str(args.threads), "MKL_NUM_THREADS": str(args.threads)}
    t0 = time.time()
    with open(args.out / f"log_train_{name}.txt", "w") as log:
        subprocess.run(cmd, check=True, stdout=log, stderr=subprocess.STDOUT, env=env)
    seconds = time.time() - t0
    timing.write_text(f"{seconds:.1f}")
    logger.info("trained %s in %.0f s", name, seconds)
    return seconds


def evaluate_variant(args, preset: Path, name: str, steps: int, train_seconds: float) -> dict:
    """Held-out MSE, boundary jumps, MAE and replay rates of one trained variant at `steps` decoder steps."""
    torch.set_num_threads(args.threads)
    from lerobot_baat.tokenizer.baat_tokenizer import BAATTokenizer
    from lerobot_baat.tokenizer.metrics import evaluate_tokenizer

    tok = BAATTokenizer.from_pretrained(args.out / f"tok_{name}" / "tokenizer")
    if tok.config.decoder != "transformer":
        tok.decoder.num_inference_steps = steps
    data, _, eval_eps = tokenizer_split(preset, args)
    m = evaluate_tokenizer(tok, data, eval_eps, max_chunks=args.max_chunks)
    row = {
        "row": f"BAAT {name}" + ("" if tok.config.decoder == "transformer" else f", {steps} step(s)"),
        "variant": name, "decoder": tok.config.decoder, "inference_steps": steps, "note": VARIANTS[name].note,
        "mse": m["recon_mse_normalized"], "train_seconds": train_seconds, **m["boundary"],
    }
    return {**row, **replay_columns(args, eval_eps, tokenizer=tok)}


def _fmt(row: dict, key: str, pct: bool = False, digits: int = 4) -> str:
    v = row.get(key)
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if pct:
        n = row.get(f"{key}_n", 0)
        err = 100 * math.sqrt(max(v * (1 - v), 1e-12) / max(n, 1))
        return f"{100 * v:.0f} ± {err:.0f} (n={n})"
    return f"{v:.{digits}f}"


def write_table(rows: list[dict], args) -> str:
    cols = ["row", "MSE (norm.)", "replay held-out %", "replay train %", "jump p50 / p95 / p99",
            "GT jump p50 / p95 / p99", "MAE arm / other", "train (s)"]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        jumps = "-" if "boundary_jump_p50" not in r else " / ".join(
            f"{r[f'boundary_jump_p{q}']:.3f}" for q in (50, 95, 99))
        gt = "-" if "boundary_jump_gt_p50" not in r else " / ".join(
            f"{r[f'boundary_jump_gt_p{q}']:.3f}" for q in (50, 95, 99))
        mae = "-" if "mae_residual_dims" not in r else f"{r['mae_residual_dims']:.4f} / {r['mae_other_dims']:.4f}"
        lines.append("| " + " | ".join([
            r["row"], _fmt(r, "mse"), _fmt(r, "replay_held_out", True), _fmt(r, "replay_train", True), jumps, gt,
            mae, "-" if "train_seconds" not in r else f"{r['train_seconds']:.0f}",
        ]) + " |")
    return "\n".join(lines)


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s", force=True)
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--dataset-root", type=Path, required=True)
    p.add_argument("--repo-id", required=True)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--preset", type=Path, default=REPO / "configs" / "tokenizer_cpu.yaml")
    p.add_argument("--variants", default=",".join(VARIANTS), help=f"comma list of {list(VARIANTS)}")
    p.add_argument("--steps", type=int, default=1500, help="tokenizer training steps of every variant")
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--jobs", type=int, default=2, help="trainings / evaluations at a time")
    p.add_argument("--threads", type=int, default=1, help="torch threads per job")
    p.add_argument("--n-action-steps", type=int, default=16, help="executed steps per replayed window")
    p.add_argument("--replay-train-per-task", type=int, default=1, help="training demos replayed per task (0: none)")
    p.add_argument("--max-chunks", type=int, default=2048, help="held-out chunks for the MSE")
    p.add_argument("--no-reference", action="store_true", help="skip the reference rows")
    args = p.parse_args()
    names = [n for n in args.variants.split(",") if n]
    unknown = [n for n in names if n not in VARIANTS]
    if unknown:
        p.error(f"--variants: unknown {unknown}; expected names from {list(VARIANTS)}")
    if not (args.dataset_root / "meta" / "baat_record_seeds.json").is_file():
        p.error(f"--dataset-root: {args.dataset_root} is not a recording of lerobot-baat-record-metaworld")
    args.out.mkdir(parents=True, exist_ok=True)
    preset = args.preset.resolve()

    with ThreadPoolExecutor(max_workers=args.jobs) as pool:  # each training is its own process
        seconds = dict(zip(names, pool.map(lambda n: train_variant(args, preset, n, VARIANTS[n]), names), strict=True))
    jobs = [(n, s) for n in names for s in VARIANTS[n].steps]
    with ProcessPoolExecutor(max_workers=args.jobs, mp_context=get_context("spawn")) as pool:
        futures = [pool.submit(evaluate_variant, args, preset, n, s, seconds[n]) for n, s in jobs]
        baat_rows = [f.result() for f in futures]
    rows = ([] if args.no_reference else reference_rows(args, preset, None)) + baat_rows
    (args.out / "reconstruction.json").write_text(json.dumps(rows, indent=2))
    header = (
        f"Dataset `{args.repo_id}` ({args.dataset_root}); held-out split of `{preset.name}` (seed {args.seed}); "
        f"{args.steps} tokenizer steps per variant; replay executes {args.n_action_steps} of 20 steps per window; "
        f"± is the binomial standard error.\n\n"
    )
    table = header + write_table(rows, args) + "\n"
    (args.out / "reconstruction.md").write_text(table)
    print(table)


if __name__ == "__main__":
    main()
