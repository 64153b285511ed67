"""Session 19's table (2026-12-23): BAAT every step on the preset tokenizer (6000 steps) against the same tokenizer
trained 12000 steps, training seeds 1005 and 1006 on this session's host and recording (run_s19_tok12k.sh), combined
with session 18's seeds 1003 and 1004 (another host and recording; each seed's pair ran the same lerobot-eval episodes).
Usage:  python summarize.py S19_OUTPUTS [--seeds 1005,1006] [--out DIR]      (outputs/s19)
Writes summary.md / summary.json / summary.png in --out (default: here); seeds whose runs are missing are left out."""

import argparse
import json
import statistics
from pathlib import Path

from lerobot_baat.benchmark.report import (
    combine_seeds,
    paired_lines,
    plot_mean_success,
    row_lines,
    side_by_side,
)

here = Path(__file__).resolve().parent
cli = argparse.ArgumentParser(description=__doc__.splitlines()[0])
cli.add_argument("s19", type=Path, help="this session's outputs folder (outputs/s19): seed<S>/<row>/ and <row>_exec1/seed<S>/eval")
cli.add_argument("--seeds", default="1005,1006", help="training seeds")
cli.add_argument("--out", type=Path, default=here, help="where summary.md / .json / .png go")
args = cli.parse_args()
SEEDS = tuple(int(s) for s in args.seeds.split(","))
WHAT = {"tok12k@1": "BAAT on the preset tokenizer trained 12000 steps, every step",
        "tok6k@1": "BAAT on the preset tokenizer (6000 steps), every step"}
rows, pairs = side_by_side({row: {s: args.s19 / f"{row[:-2]}_exec1/seed{s}/eval" for s in SEEDS} for row in WHAT},
                           [("tok12k@1", "tok6k@1")], "mt50")
for r in rows.values():
    r.pop("per_task")
toks = {}
for row in WHAT:
    for s in SEEDS:
        f = args.s19 / f"seed{s}/{row[:-2]}/tok/tokenizer/metrics.json"
        if f.exists():
            toks.setdefault(row, {})[s] = json.loads(f.read_text())["recon_mse_normalized"]

# Session 18's pair (seeds 1003, 1004: baat_tok12k@1 - baat@1, its own host's episodes) beside this one's.
s18 = json.loads((here.parent / "closed_loop_cpu_20261222e" / "summary.json").read_text())
s18_pair = next(p for p in s18["pairs"] if (p["a"], p["b"]) == ("baat_tok12k@1", "baat@1"))
both = dict(s18_pair["per_seed"])
if pairs:
    both.update({str(s): v for s, v in pairs[0]["per_seed"].items()})
combined = {"a": "tok12k@1", "b": "tok6k@1", "seeds": list(both), **combine_seeds(both), "per_seed": both,
            "task_seeds_better": s18_pair["task_seeds_better"] + (pairs[0]["task_seeds_better"] if pairs else 0),
            "task_seeds_worse": s18_pair["task_seeds_worse"] + (pairs[0]["task_seeds_worse"] if pairs else 0)}
s18_mse = {row: {s: m for s, m in s18["tokenizers"][old].items() if s in map(str, s18_pair["seeds"])}
           for row, old in (("tok12k@1", "baat_tok12k@1"), ("tok6k@1", "baat@1"))}

lines = ["# Session 19 (2026-12-23): the preset tokenizer at 12000 steps against 6000, BAAT replanning every step", "",
         "MT50 x 10 episodes per training seed (lerobot-eval seeds 1000-1009), BAAT lr 1e-2, 3000 policy steps at batch 64;",
         "tokenizers configs/tokenizer_cpu.yaml at --steps 6000 / 12000, the training seed; a fresh recording on this host.", "",
         *row_lines(rows, WHAT), "",
         "| tokenizer | held-out MSE, this session's seeds | session 18's seeds 1003, 1004 |", "|---|---|---|"]
for row in WHAT:
    lines.append(f"| {row[:-2]} | {', '.join(f'{s}: {m:.4f}' for s, m in toks.get(row, {}).items())} "
                 f"| {', '.join(f'{s}: {m['mse']:.4f}' for s, m in s18_mse[row].items())} |")
replay = {row: {s: json.loads(f.read_text()) for s in SEEDS if (f := args.s19 / f"seed{s}/{row[:-2]}/replay_sr.json").exists()}
          for row in WHAT}
if any(replay.values()):
    lines += ["", "Replay (run_s19_after.sh: 150 training demos, 3 per task, executed history, 16 of 20; strict / within 8 more "
              "steps; the demos' own MSE):", "", "| tokenizer | per seed: strict % / + 8 steps % (MSE) |", "|---|---|"]
    lines += [f"| {row[:-2]} | " + ", ".join(f"{s}: {100 * r['replay_success_rate']:.1f} / {100 * r['replay_success_rate_tail']:.1f} "
                                          f"({r['recon_mse_normalized']:.4f})" for s, r in per.items()) + " |"
              for row, per in replay.items() if per]
lines += ["", "This session's seeds:", ""] + paired_lines(pairs)
lines += ["", "With session 18's seeds 1003 and 1004 (baat_tok12k@1 - baat@1 there; each seed paired on its own host's "
          "episodes, so only the per-seed differences and their spread combine):", ""] + paired_lines([combined])
if toks:
    all_mse = {row: list(toks.get(row, {}).values()) + [m["mse"] for m in s18_mse[row].values()] for row in WHAT}
    lines += ["", "Held-out MSE over all seeds: " + "; ".join(
        f"{row[:-2]} mean {statistics.mean(v):.4f} (max {max(v):.4f})" for row, v in all_mse.items() if v)]
(args.out / "summary.md").write_text("\n".join(lines) + "\n")
(args.out / "summary.json").write_text(json.dumps({"rows": rows, "pairs": pairs, "combined_with_session_18": combined,
                                                   "tokenizers": toks, "replay": replay}, indent=2, default=str) + "\n")
if rows:
    plot_mean_success(rows, list(rows), args.out / "summary.png", f"MT50 success, training seeds {', '.join(map(str, SEEDS))}")
print("\n".join(lines))
