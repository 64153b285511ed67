import json, glob, sys, math
def eps(d):
    j = json.load(open(glob.glob(d + "/**/eval_info.json", recursive=True)[0]))
    return {(e["task_id"], i): bool(s) for e in j["per_task"] for i, s in enumerate(e["metrics"]["successes"])}
tot_b = tot_c = 0
for seed in (1000, 1001):
    a = eps(f"outputs/s5/compare/runs/baat/seed{seed}/eval"); b = eps(f"outputs/s7/expected/seed{seed}/eval")
    lose = sum(a[k] and not b[k] for k in a); gain = sum(b[k] and not a[k] for k in a)
    print(seed, "episodes", len(a), "greedy-only", lose, "expected-only", gain)
    tot_b += lose; tot_c += gain
n = tot_b + tot_c
z = (tot_c - tot_b) / math.sqrt(n) if n else 0
print(f"both seeds: greedy-only {tot_b}, expected-only {tot_c}, McNemar z = {z:.2f}")
