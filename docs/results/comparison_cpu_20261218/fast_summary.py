"""The baat_fast row (BAAT's AR policy on FAST tokens, seed 1000) next to the BAAT and ACT rows of the same data,
training seed and evaluation seeds. Its evaluation ran as two lerobot-eval processes over the two halves of MT50
(run_fast.sh). Usage: python fast_summary.py OUTPUTS_S5_DIR"""

import json
import math
import sys
from pathlib import Path

from lerobot_baat.benchmark.envs.metaworld_state import task_list
from lerobot_baat.benchmark.report import load_eval_info, mean_success

root = Path(sys.argv[1])
tasks = task_list("mt50")
run = root / "fast" / "runs" / "baat_fast" / "seed1000"
fast = {**load_eval_info(run / "eval_half1", ",".join(tasks[:25])), **load_eval_info(run / "eval_half2", ",".join(tasks[25:]))}
rows = {"baat_fast": fast,
        "baat": load_eval_info(root / "compare" / "runs" / "baat" / "seed1000" / "eval", "mt50"),
        "act": load_eval_info(root / "compare" / "runs" / "act" / "seed1000" / "eval", "mt50")}
metrics = json.loads((run / "tokenizer" / "tokenizer" / "metrics.json").read_text())
lines = ["| method (seed 1000, 16 of 20 executed) | MT50 success % (± binomial SE, 500 episodes) | baat_fast better / worse / tied on tasks |",
         "|---|---|---|"]
for name, res in rows.items():
    p = mean_success(res)
    n = sum(v["n_episodes"] for v in res.values())
    cmp = "" if name == "baat_fast" else " / ".join(str(sum(op(fast[t]["success_rate"], res[t]["success_rate"]) for t in tasks))
                                                 for op in (lambda a, b: a > b, lambda a, b: a < b, lambda a, b: a == b))
    lines.append(f"| {name} | {100 * p:.1f} ± {100 * math.sqrt(p * (1 - p) / n):.1f} | {cmp} |")
out = Path(__file__).resolve().parent
(out / "fast_summary.md").write_text("\n".join(lines) + "\n\nFAST tokenizer (held-out): " + json.dumps(metrics.get("fast", {})) + "\n")
print("\n".join(lines))
