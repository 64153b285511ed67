"""Session 18's table (2026-12-22): the fidelity tokenizer (smooth_l1_beta 1.0) under BAAT replanning every step,
the preset's checkpoints decoding expected coordinates every step, and a preset tokenizer trained twice the steps, against the preset's greedy BAAT every step
and ACT's two best schedules, on the training seeds of sessions 16-17
(run_s18_beta1.sh, run_s18_expected.sh, run_s18_tok12k.sh; this host's recording outputs/s16/data, so every row of a seed ran the same lerobot-eval episodes).
Usage:  python summarize.py S16_OUTPUTS [--seeds 1003,1004,1005,1006] [--out DIR]      (outputs/s16)
Writes summary.md / summary.json / summary.png / summary_mse.png in --out (default: here); seeds whose runs are missing are left out."""

import argparse
import json
import statistics
from pathlib import Path

from lerobot_baat.benchmark.report import paired_lines, plot_mean_success, side_by_side

here = Path(__file__).resolve().parent
cli = argparse.ArgumentParser(description=__doc__.splitlines()[0])
cli.add_argument("s16", type=Path, help="session 16's outputs folder (outputs/s16): seed<S>/ and <row>/seed<S>/eval")
cli.add_argument("--seeds", default="1003,1004,1005,1006", help="training seeds")
cli.add_argument("--corr-seeds", default="1003,1004,1005,1006,1007,1008",
                 help="seeds for the held-out MSE vs MT50 success correlation (every tokenizer kind that has them)")
cli.add_argument("--out", type=Path, default=here, help="where summary.md / .json / .png go")
args = cli.parse_args()
SEEDS = tuple(int(s) for s in args.seeds.split(","))

# row -> (what it is, its eval folder under s16, its tokenizer folder under seed<S>)
ROWS = {
    "baat_beta1@1": ("BAAT on the smooth_l1_beta 1.0 tokenizer, replanning every step", "baat_beta1_exec1", "tok_beta1"),
    "baat@1": ("BAAT on the preset tokenizer (beta 0.1), replanning every step", "baat_exec1", "tok"),
    "baat_expected@1": ("the same checkpoint, expected-coordinate decoding (run_s18_expected.sh)", "baat_expected_exec1", None),
    "baat_tok12k@1": ("BAAT on a preset tokenizer trained 12000 steps (not 6000), every step (run_s18_tok12k.sh)",
                      "baat_tok12k_exec1", "tok_12k"),
    "act_te@1": ("ACT (width 128), temporal ensembling (coeff 0.01), every step", "act_te", None),
    "act@8": ("ACT (width 128), 8 of 20 executed", "act_exec8", None),
}
PAIRS = [("baat_beta1@1", "baat@1"), ("baat_beta1@1", "act_te@1"), ("baat_beta1@1", "act@8"),
         ("baat_expected@1", "baat@1"), ("baat_expected@1", "act_te@1"), ("baat_expected@1", "act@8"),
         ("baat_tok12k@1", "baat@1"), ("baat_tok12k@1", "act_te@1"), ("baat_tok12k@1", "act@8"),
         ("baat@1", "act_te@1"), ("baat@1", "act@8")]
rows, pairs = side_by_side({name: {s: args.s16 / f"{folder}/seed{s}/eval" for s in SEEDS}
                            for name, (_, folder, _) in ROWS.items()}, PAIRS, "mt50")
for r in rows.values():
    r.pop("per_task")


def tokenizer_metrics(tok: str, seeds: tuple[int, ...]) -> dict:
    """Held-out reconstruction MSE and boundary-jump p95 of each seed's tokenizer (its metrics.json), seeds that have one."""
    out = {}
    for s in seeds:
        f = args.s16 / f"seed{s}/{tok}/tokenizer/metrics.json"
        if f.exists():
            m = json.loads(f.read_text())
            out[s] = {"mse": m["recon_mse_normalized"], "jump_p95": m["boundary"]["boundary_jump_p95"],
                      "jump_gt_p95": m["boundary"]["boundary_jump_gt_p95"]}
    return out


toks = {name: tokenizer_metrics(tok, SEEDS) for name, (_, _, tok) in ROWS.items() if tok}
lines = ["# Session 18 (2026-12-22): BAAT every step on the fidelity tokenizer (smooth_l1_beta 1.0), on a 12000-step "
         "tokenizer and with expected decoding", "",
         "MT50 x 10 episodes per training seed (lerobot-eval seeds 1000-1009), 3000 policy steps at batch 64 (BAAT lr",
         "1e-2, ACT width 128 lr 3e-4); tokenizers: configs/tokenizer_cpu.yaml (6000 steps; tok_12k: 12000), the training",
         "seed; `@N`: N actions executed per prediction.", "",
         "| row | what | MT50 % ± binomial SE (episodes) | per seed | SD |", "|---|---|---:|---|---:|"]
for name, r in rows.items():
    v = list(r["per_seed"].values())
    sd = f"{100 * statistics.stdev(v):.1f}" if len(v) > 1 else "-"
    lines.append(f"| {name} | {ROWS[name][0]} | {100 * r['mean_success']:.1f} ± {100 * r['binomial_se']:.1f} ({r['episodes']}) "
                 f"| {', '.join(f'{s}: {100 * x:.1f}' for s, x in r['per_seed'].items())} | {sd} |")
lines += ["", "Tokenizers (held-out episodes of the tokenizer CLI's split):", "",
          "| tokenizer of | held-out MSE per seed | mean | jump p95 per seed (ground truth) |", "|---|---|---:|---|"]
for name, per_seed in toks.items():
    if per_seed:
        lines.append(f"| {name} | {', '.join(f'{s}: {m['mse']:.4f}' for s, m in per_seed.items())} "
                     f"| {statistics.mean(m['mse'] for m in per_seed.values()):.4f} "
                     f"| {', '.join(f'{m['jump_p95']:.2f} ({m['jump_gt_p95']:.2f})' for m in per_seed.values())} |")
lines += [""] + paired_lines(pairs)


def mse_against_success(corr_seeds: tuple[int, ...]) -> dict:
    """Per tokenizer kind with 3 or more of corr_seeds (others are left out): (seed, held-out MSE, every-step MT50
    success) where both exist, and the Pearson / Spearman correlation across them (scipy)."""
    from scipy.stats import pearsonr, spearmanr

    kinds = {name: tok for name, (_, _, tok) in ROWS.items() if tok}
    success, _ = side_by_side({name: {s: args.s16 / f"{ROWS[name][1]}/seed{s}/eval" for s in corr_seeds} for name in kinds},
                              [], "mt50")
    out = {}
    for name, tok in kinds.items():
        mse = tokenizer_metrics(tok, corr_seeds)
        per_seed = success.get(name, {}).get("per_seed", {})
        points = [(s, mse[s]["mse"], per_seed[s]) for s in corr_seeds if s in per_seed and s in mse]
        if len(points) >= 3:
            x, y = [p[1] for p in points], [p[2] for p in points]
            p_r, s_r = pearsonr(x, y), spearmanr(x, y)
            out[name] = {"points": points, "pearson_r": float(p_r.statistic), "pearson_p": float(p_r.pvalue),
                         "spearman_r": float(s_r.statistic), "spearman_p": float(s_r.pvalue)}
    return out


corr = mse_against_success(tuple(int(s) for s in args.corr_seeds.split(",")))
if corr:
    lines += ["", "Held-out MSE of each seed's tokenizer against its BAAT's every-step MT50 success (seed: MSE -> %):", "",
              "| tokenizer of | seeds | Pearson r (p) | Spearman rho (p) |", "|---|---|---:|---:|"]
    for name, c in corr.items():
        lines.append(f"| {name} | {', '.join(f'{s}: {m:.4f} -> {100 * y:.1f}' for s, m, y in c['points'])} "
                     f"| {c['pearson_r']:+.2f} ({c['pearson_p']:.2g}) | {c['spearman_r']:+.2f} ({c['spearman_p']:.2g}) |")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, c in corr.items():
        ax.scatter([m for _, m, _ in c["points"]], [100 * y for _, _, y in c["points"]], label=f"{name} (r {c['pearson_r']:+.2f})")
        for s, m, y in c["points"]:
            ax.annotate(str(s), (m, 100 * y), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.set_xlabel("tokenizer held-out MSE (normalized)")
    ax.set_ylabel("BAAT every-step MT50 success (%)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(args.out / "summary_mse.png", dpi=120)
(args.out / "summary.md").write_text("\n".join(lines) + "\n")
(args.out / "summary.json").write_text(json.dumps({"rows": rows, "pairs": pairs, "tokenizers": toks, "mse_against_success": corr}, indent=2, default=str) + "\n")
if rows:
    plot_mean_success(rows, list(rows), args.out / "summary.png",
                      f"MT50 success, training seeds {', '.join(map(str, SEEDS))}")
print("\n".join(lines))
