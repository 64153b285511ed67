"""Summarize the 2026-12-18 side-by-side MetaWorld runs: BAAT vs ACT, training seeds 1000 and 1001, each checkpoint
evaluated on MT50 x 10 episodes (lerobot-eval seeds 1000-1009) executing 16 of 20 steps (the harness's own
evaluation), 8 and 4 of 20 (the same checkpoints, `--policy.n_action_steps=8` / `=4`: run_exec.sh 8 / 4). Writes summary.md/.json and
the per-task results.md/.json/.png.  Usage: python summarize.py OUTPUTS_S5_DIR [DEST] (DEST: this folder by default)"""

import json
import math
import sys
from pathlib import Path

import numpy as np

from lerobot_baat.benchmark.report import load_eval_info, mean_success, write_report

root = Path(sys.argv[1])
here = Path(sys.argv[2]) if len(sys.argv) > 2 else Path(__file__).resolve().parent
runs = {}
for method in ("baat", "act"):
    for seed in (1000, 1001):
        runs[(method, 16, seed)] = root / "compare" / "runs" / method / f"seed{seed}" / "eval"
        for ex in (8, 4):
            runs[(method, ex, seed)] = root / f"exec{ex}" / method / f"seed{seed}" / "eval"
results = {}
for (method, ex, seed), d in runs.items():
    if d.exists() and any(d.rglob("eval_info.json")):
        results[f"{method} x{ex} s{seed}"] = load_eval_info(d, "mt50")
rows, summary = [], {}
for ex in (16, 8, 4):
    per_method = {}
    for method in ("baat", "act"):
        keys = [k for k in results if k.startswith(f"{method} x{ex} ")]
        if not keys:
            continue
        seeds = [mean_success(results[k]) for k in keys]
        n = sum(v["n_episodes"] for k in keys for v in results[k].values())
        p = float(np.mean(seeds))
        per_method[method] = {"per_seed": dict(zip(keys, seeds)), "mean": p, "episodes": n,
                              "binomial_se": math.sqrt(p * (1 - p) / n)}
        tasks = sorted(results[keys[0]])
        per_method[method]["per_task"] = {t: float(np.mean([results[k][t]["success_rate"] for k in keys])) for t in tasks}
    if {"baat", "act"} <= per_method.keys():
        b, a = per_method["baat"], per_method["act"]
        diff = b["mean"] - a["mean"]
        se = math.sqrt(b["binomial_se"] ** 2 + a["binomial_se"] ** 2)
        better = sum(b["per_task"][t] > a["per_task"][t] for t in b["per_task"])
        worse = sum(b["per_task"][t] < a["per_task"][t] for t in b["per_task"])
        per_method["difference"] = {"baat_minus_act": diff, "se": se, "tasks_better": better, "tasks_worse": worse,
                                    "tasks_tied": len(b["per_task"]) - better - worse}
        rows.append(f"| {ex} of 20 | {100 * b['mean']:.1f} ± {100 * b['binomial_se']:.1f} "
                    f"({', '.join(f'{100 * v:.1f}' for v in b['per_seed'].values())}) | "
                    f"{100 * a['mean']:.1f} ± {100 * a['binomial_se']:.1f} "
                    f"({', '.join(f'{100 * v:.1f}' for v in a['per_seed'].values())}) | "
                    f"{100 * diff:+.1f} ± {100 * se:.1f} | {better} / {worse} / {len(b['per_task']) - better - worse} |")
    if per_method:
        summary[f"exec{ex}"] = per_method
lines = ["| executed / replan | BAAT % (± binomial SE; per seed) | ACT % (± SE; per seed) | BAAT - ACT | tasks BAAT better / worse / tied |",
         "|---|---|---|---:|---|", *rows]
(here / "summary.md").write_text("\n".join(lines) + "\n")
(here / "summary.json").write_text(json.dumps(summary, indent=2))
write_report(results, here, "MT50 success per task: BAAT vs ACT, 2 training seeds, 16, 8 or 4 executed steps",
             ["lerobot-eval seeds 1000-1009, 10 episodes per task per checkpoint"])
# summary.png: the seed means per task, one bar per method and schedule (results.png has every checkpoint).
import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

series = {f"{m} x{ex[4:]}": summary[ex][m]["per_task"] for ex in summary for m in ("baat", "act") if m in summary[ex]}
tasks = sorted(next(iter(series.values())))
fig, ax = plt.subplots(figsize=(22, 5))
width = 0.8 / len(series)
for i, (name, per_task) in enumerate(series.items()):
    ax.bar(np.arange(len(tasks)) + i * width, [100 * per_task[t] for t in tasks], width,
           label=f"{name}: {100 * np.mean(list(per_task.values())):.1f}%")
ax.set_xticks(np.arange(len(tasks)) + 0.4 - width / 2, [t.removesuffix("-v3") for t in tasks], rotation=90, fontsize=8)
ax.set_ylabel("success (%), mean of 2 seeds")
ax.set_ylim(0, 100)
ax.set_title("MT50: BAAT vs ACT, executing 16, 8 or 4 of 20 steps (2026-12-18)")
ax.legend(fontsize=8, ncol=4)
fig.tight_layout()
fig.savefig(here / "summary.png", dpi=90)
print("\n".join(lines))
