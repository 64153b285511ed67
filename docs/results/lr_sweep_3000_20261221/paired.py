"""The 3000-step learning-rate re-check (2026-12-21), points paired episode by episode (the same tuning seeds
2000-2002 of every MT50 task): BAAT's lrs against each other and against ACT at 3e-4.
Usage:  python paired.py OUTPUTS_DIR   (the folder run5.sh / run6.sh wrote into: outputs/s10)"""

import sys
from pathlib import Path

from lerobot_baat.benchmark.report import load_eval_info, paired_difference

root = Path(sys.argv[1])
RUNS = {"baat 1e-3": "sweep/runs/baat_lr0.001/runs/baat", "baat 3e-3": "sweep/runs/baat_lr0.003/runs/baat",
        "baat 1e-2": "sweep/runs/baat_lr0.01/runs/baat", "act 1e-4": "sweep/runs/act_lr0.0001/runs/act",
        "act 3e-4": "sweep_act3e-4/runs/act_lr0.0003/runs/act"}
eps = {k: {t: v["successes"] for t, v in load_eval_info(root / d / "seed1000" / "eval", "mt50").items()} for k, d in RUNS.items()}
lines = ["| a | b | a - b (points) ± paired SE | only a / only b | McNemar z |", "|---|---|---:|---:|---:|"]
for a, b in [("baat 1e-3", "baat 1e-2"), ("baat 3e-3", "baat 1e-2"), ("baat 1e-3", "baat 3e-3"),
             ("act 3e-4", "act 1e-4"), ("baat 1e-3", "act 3e-4"), ("baat 1e-2", "act 3e-4")]:
    p = paired_difference(eps[a], eps[b])
    lines.append(f"| {a} | {b} | {100 * p['difference']:+.1f} ± {100 * p['se']:.1f} | {p['a_only']} / {p['b_only']} "
                 f"| {p['mcnemar_z']:+.2f} |")
(Path(__file__).resolve().parent / "paired.md").write_text("\n".join(lines) + "\n")
print("\n".join(lines))
