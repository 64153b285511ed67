"""Session 15's table (2026-12-22): session 14's checkpoints replanning every step (run_s15_exec1.sh; BAAT with
temporal ensembling: run_s15_te.sh; ACT at 4 and 8 executed, BAAT at 4: run_s15_sched.sh) beside their
16-of-20 evaluations of session 14 (same host, venv, checkpoints and evaluation episodes, so every pair is paired
episode by episode).
Usage:  python summarize.py S14_OUTPUTS S15_OUTPUTS        (outputs/s14 outputs/s15)
Writes summary.md / summary.json / summary.png here; rows whose runs are missing are left out."""

import json
import sys
from pathlib import Path

from lerobot_baat.benchmark.report import paired_lines, plot_mean_success, side_by_side

s14, s15 = Path(sys.argv[1]), Path(sys.argv[2])
here = Path(__file__).resolve().parent
SEEDS = (1000, 1001, 1002)  # 1002: run_s15_seed1002.sh (its 16-of-20 evaluations are in s15)


def at16(method: str, s: int) -> Path:
    return s15 / f"{method}_exec16/seed{s}/eval" if s == 1002 else s14 / f"actloss_s{s}/runs/{method}/seed{s}/eval"


# row -> (what it is, seed -> its lerobot-eval output folder)
ROWS = {
    "baat@16": ("BAAT, greedy labels, 16 of 20 executed (1000-1001: session 14)", lambda s: at16("baat", s)),
    "baat_expected@16": ("the same, decoding=expected (session 14)", lambda s: s14 / f"expected_s{s}/eval"),
    "act@16": ("LeRobot ACT (width 128), 16 of 20 (1000-1001: session 14)", lambda s: at16("act", s)),
    "baat@1": ("BAAT, greedy labels, replanning every step", lambda s: s15 / f"baat_exec1/seed{s}/eval"),
    "baat_expected@1": ("BAAT, decoding=expected, replanning every step", lambda s: s15 / f"baat_expected_exec1/seed{s}/eval"),
    "act@1": ("ACT, replanning every step", lambda s: s15 / f"act_exec1/seed{s}/eval"),
    "act_te@1": ("ACT, temporal ensembling (coeff 0.01), every step", lambda s: s15 / f"act_te/seed{s}/eval"),
    "baat_te@1": ("BAAT, greedy, temporal ensembling (coeff 0.01), every step", lambda s: s15 / f"baat_te/seed{s}/eval"),
    "baat@4": ("BAAT, greedy labels, 4 of 20 executed", lambda s: s15 / f"baat_exec4/seed{s}/eval"),
    "act@4": ("ACT, 4 of 20 executed", lambda s: s15 / f"act_exec4/seed{s}/eval"),
    "act@8": ("ACT, 8 of 20 executed", lambda s: s15 / f"act_exec8/seed{s}/eval"),
}
PAIRS = [("baat@1", "act@1"), ("baat_expected@1", "act@1"), ("baat@1", "act_te@1"), ("baat_expected@1", "act_te@1"),
         ("baat@1", "act@4"), ("baat@1", "act@8"), ("baat_expected@1", "act@4"), ("baat@4", "act@4"),
         ("baat_te@1", "act_te@1"), ("baat_te@1", "act@1"),
         ("act_te@1", "act@1"), ("act@4", "act@16"), ("act@8", "act@16"), ("baat_te@1", "baat@1"), ("baat@1", "baat@4"),
         ("baat_expected@1", "baat@1"),
         ("baat@1", "baat@16"), ("baat_expected@1", "baat_expected@16"), ("act@1", "act@16"), ("baat@16", "act@16")]

# Per task, the tasks where a differs most from b, both ways (success % averaged over the seeds both ran).
TASK_PAIRS = [("baat@1", "act_te@1"), ("baat@1", "baat@16")]
rows, pairs = side_by_side({name: {s: ev(s) for s in SEEDS} for name, (_, ev) in ROWS.items()}, PAIRS, "mt50")
per_task = {name: r.pop("per_task") for name, r in rows.items()}
rows = {name: {"what": ROWS[name][0], **r} for name, r in rows.items()}


def task_lines(a: str, b: str, n: int = 6) -> list[str]:
    seeds = [s for s in per_task[a] if s in per_task[b]]
    mean = {m: {t: 100 * sum(per_task[m][s][t]["success_rate"] for s in seeds) / len(seeds) for t in per_task[a][seeds[0]]}
            for m in (a, b)}
    order = sorted(mean[a], key=lambda t: mean[a][t] - mean[b][t])
    fmt = lambda ts: ", ".join(f"{t} {mean[a][t]:.0f} / {mean[b][t]:.0f}" for t in ts)  # noqa: E731
    return [f"- {a} / {b} % (seeds {', '.join(map(str, seeds))}): a ahead most: {fmt(order[::-1][:n])}; "
            f"a behind most: {fmt(order[:n])}"]


lines = ["# Session 15 (2026-12-22): replanning every step vs 16 of 20, BAAT and ACT on session 14's checkpoints", "",
         "MT50 x 10 episodes per training seed (lerobot-eval seeds 1000-1009), 3000 policy steps at batch 64 (BAAT lr",
         "1e-2, ACT 3e-4), training seeds 1000 / 1001 (/ 1002 where run); `@N`: N actions executed per prediction. Each row",
         "pools the seeds it ran; each pair, the seeds both ran.", "",
         "| row | what | MT50 % ± binomial SE (episodes) | per seed |", "|---|---|---:|---|"]
for name, r in rows.items():
    lines.append(f"| {name} | {r['what']} | {100 * r['mean_success']:.1f} ± {100 * r['binomial_se']:.1f} ({r['episodes']}) "
                 f"| {', '.join(f'{100 * v:.1f}' for v in r['per_seed'].values())} |")
lines += [""] + paired_lines(pairs)
lines += ["", "Per task:", ""] + [ln for a, b in TASK_PAIRS if a in per_task and b in per_task for ln in task_lines(a, b)]
(here / "summary.md").write_text("\n".join(lines) + "\n")
(here / "summary.json").write_text(json.dumps({"rows": rows, "pairs": pairs}, indent=2, default=str) + "\n")
if rows:
    plot_mean_success(rows, list(rows), here / "summary.png", "MT50 success by schedule (training seeds 1000, 1001, 1002 where run)")
print("\n".join(lines))
