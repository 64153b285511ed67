"""The baat_fast row (BAAT's AR policy on FAST tokens) next to the BAAT and ACT rows of the same data, training
seeds and evaluation seeds (16 of 20 executed). Its evaluation ran as two lerobot-eval processes over the two
halves of MT50 (run_fast.sh SEED). Usage:
python fast_summary.py OUTPUTS_S5_DIR"""

import json
import math
import sys
from pathlib import Path

from lerobot_baat.benchmark.envs.metaworld_state import task_list
from lerobot_baat.benchmark.report import load_eval_info, mean_success

root = Path(sys.argv[1])
tasks = task_list("mt50")


def fast_row(seed):
    run = root / "fast" / "runs" / "baat_fast" / f"seed{seed}"
    halves = [run / "eval_half1", run / "eval_half2"]
    if not all(any(h.rglob("eval_info.json")) for h in halves if h.exists()) or not all(h.exists() for h in halves):
        return None, None
    res = {**load_eval_info(halves[0], ",".join(tasks[:25])), **load_eval_info(halves[1], ",".join(tasks[25:]))}
    return res, json.loads((run / "tokenizer" / "tokenizer" / "metrics.json").read_text()).get("fast", {})


fast = {s: fast_row(s) for s in (1000, 1001)}  # seed -> (per-task results, tokenizer metrics), read once
seeds = [s for s, (res, _) in fast.items() if res is not None]
rows = {"baat_fast": [fast[s][0] for s in seeds]}
for m in ("baat", "act"):
    rows[m] = [load_eval_info(root / "compare" / "runs" / m / f"seed{s}" / "eval", "mt50") for s in seeds]
n_ep = 500 * len(seeds)
lines = [f"| method (seeds {', '.join(map(str, seeds))}; 16 of 20 executed) | MT50 success % (± binomial SE, {n_ep} episodes; per seed) "
         "| baat_fast better / worse / tied on tasks (seed means) |", "|---|---|---|"]
mean_task = {m: {t: sum(r[t]["success_rate"] for r in rs) / len(rs) for t in tasks} for m, rs in rows.items()}
for name, rs in rows.items():
    per_seed = [mean_success(r) for r in rs]
    p = sum(per_seed) / len(per_seed)
    f, o = mean_task["baat_fast"], mean_task[name]
    cmp = "" if name == "baat_fast" else f"{sum(f[t] > o[t] for t in tasks)} / {sum(f[t] < o[t] for t in tasks)} / {sum(f[t] == o[t] for t in tasks)}"
    lines.append(f"| {name} | {100 * p:.1f} ± {100 * math.sqrt(p * (1 - p) / n_ep):.1f} ({', '.join(f'{100 * v:.1f}' for v in per_seed)}) | {cmp} |")
out = Path(__file__).resolve().parent
tok = "\n".join(f"- FAST tokenizer seed {s} (held-out): {json.dumps(fast[s][1])}" for s in seeds)
(out / "fast_summary.md").write_text("\n".join(lines) + "\n\n" + tok + "\n")
print("\n".join(lines))
