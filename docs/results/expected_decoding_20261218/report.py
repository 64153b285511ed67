"""Per-task table of greedy vs expected decoding on the same two BAAT checkpoints (means over the seeds)."""
import sys

from lerobot_baat.benchmark.report import load_eval_info, write_report

runs = {"greedy": "outputs/s5/compare/runs/baat/seed{}/eval", "expected": "outputs/s7/expected/seed{}/eval"}
results = {}
for name, pattern in runs.items():
    per_seed = [load_eval_info(pattern.format(s), "mt50") for s in (1000, 1001)]
    results[name] = {t: {"success_rate": sum(p[t]["success_rate"] for p in per_seed) / 2,
                         "n_episodes": sum(p[t]["n_episodes"] for p in per_seed)} for t in per_seed[0]}
write_report(results, sys.argv[1], "BAAT on MT50, greedy vs expected decoding (same checkpoints, seeds 1000-1001)",
             ["lerobot-eval seeds 1000-1009, 10 episodes per task per checkpoint; run.sh has the commands"])
