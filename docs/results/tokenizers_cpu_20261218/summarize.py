"""Issue 9's tokenizer comparison on one dataset: BAAT's AR policy on BAAT, Bin, FAST and OAT tokens, with ACT,
same data (session 5's MT50 x 10 smooth-noise demos), policy recipe, 3000 steps at batch 64, training seeds
and lerobot-eval seeds 1000-1009 (16 of 20 executed). The rows come from four invocations (listed in
commands.md); training and evaluation are deterministic here (ACT's and BAAT's runs reproduced exactly when
repeated), so they compare as one run would. Usage:
    python summarize.py OUTPUTS_DIR   (the folder holding s5/ and s8/)"""

import json
import math
import sys
from pathlib import Path

from lerobot_baat.benchmark.closed_loop import binomial_se
from lerobot_baat.benchmark.compare.running import tokenizer_result_fields
from lerobot_baat.benchmark.envs.metaworld_state import task_list
from lerobot_baat.benchmark.report import load_eval_info, mean_success, plot_mean_success

root = Path(sys.argv[1])
here = Path(__file__).resolve().parent
tasks = task_list("mt50")
SEEDS = (1000, 1001)


def evals(run: Path) -> dict | None:
    """Per-task results of a run: its harness eval folder, or the two halves run_fast.sh evaluates."""
    if (run / "eval").exists() and any((run / "eval").rglob("eval_info.json")):
        return load_eval_info(run / "eval", "mt50")
    halves = [run / "eval_half1", run / "eval_half2"]
    if all(h.exists() and any(h.rglob("eval_info.json")) for h in halves):
        return {**load_eval_info(halves[0], ",".join(tasks[:25])), **load_eval_info(halves[1], ",".join(tasks[25:]))}
    return None


# method -> (its runs folder, where each seed's replay_sr.json is)
METHODS = {
    "baat": (root / "s5/compare/runs/baat", lambda s: root / f"s8/replay_baat_s{s}.json"),
    "baat_bin": (root / "s8/bin/runs/baat_bin", lambda s: root / f"s8/bin/runs/baat_bin/seed{s}/replay_sr.json"),
    "baat_fast": (root / "s5/fast/runs/baat_fast", lambda s: root / f"s8/replay_fast_s{s}.json"),
    "baat_oat": (root / "s8/oat/runs/baat_oat", lambda s: root / f"s8/oat/runs/baat_oat/seed{s}/replay_sr.json"),
    "act": (root / "s5/compare/runs/act", None),
}


def mean(xs):
    xs = [x for x in xs if x is not None]
    return sum(xs) / len(xs) if xs else None


rows = {}
for method, (runs, replay_of) in METHODS.items():
    seeds = [s for s in SEEDS if evals(runs / f"seed{s}") is not None]
    if not seeds:
        continue
    res = {s: evals(runs / f"seed{s}") for s in seeds}
    per_seed = {s: mean_success(r) for s, r in res.items()}
    n = sum(v["n_episodes"] for r in res.values() for v in r.values())
    p = sum(per_seed.values()) / len(per_seed)
    row = {"seeds": seeds, "per_seed": per_seed, "mean_success": p, "episodes": n, "per_seed_task": res,
           "binomial_se": binomial_se(round(p * n), n),
           "per_task": {t: mean(r[t]["success_rate"] for r in res.values()) for t in tasks}}
    lat = [json.loads((runs / f"seed{s}" / "latency.json").read_text()) for s in seeds
           if (runs / f"seed{s}" / "latency.json").exists()]
    row["chunk_latency_ms"] = mean(x["chunk_ms"] for x in lat)
    row["step_latency_ms"] = mean(x["step_ms"] for x in lat)
    tok = {}
    for s in seeds:
        tdir = runs / f"seed{s}" / "tokenizer" / "tokenizer"
        if not (tdir / "metrics.json").exists():
            continue
        m, c = json.loads((tdir / "metrics.json").read_text()), json.loads((tdir / "config.json").read_text())["config"]
        r = tokenizer_result_fields(m, c)  # the harness's own reading of a tokenizer's files
        t = {"kind": r["tokenizer_kind"], "recon_mse": r["tokenizer_recon_mse"], "mae_raw": r.get("tokenizer_mae_raw"),
             "tokens_per_chunk": r["tokenizer_tokens_per_chunk"], "labels_per_chunk": r["tokenizer_labels_per_chunk"],
             "malformed_rate": r.get("tokenizer_malformed_rate"), "train_steps": m.get("train_steps")}
        rp = replay_of(s) if replay_of else None
        if rp is not None and rp.exists():
            r = json.loads(rp.read_text())
            t["replay_sr"], t["replay_sr_tail"], t["replay_episodes"] = (
                r["replay_success_rate"], r.get("replay_success_rate_tail"), r["n_episodes"])
        tok[s] = t
    if tok:
        row["tokenizer"] = {"kind": next(iter(tok.values()))["kind"], "per_seed": tok,
                            **{k: mean(t.get(k) for t in tok.values()) for k in
                               ("recon_mse", "mae_raw", "tokens_per_chunk", "labels_per_chunk", "malformed_rate",
                                "replay_sr", "replay_sr_tail")}}
    rows[method] = row


def f(x, fmt, scale=1.0):
    return "-" if x is None else format(scale * x, fmt)


def baat_on(seeds):
    """BAAT's mean success, its binomial SE and per-task means over the given training seeds only."""
    res = [rows["baat"]["per_seed_task"][s] for s in seeds]
    n = sum(v["n_episodes"] for r in res for v in r.values())
    p = sum(mean_success(r) for r in res) / len(res)
    return p, binomial_se(round(p * n), n), {t: mean(r[t]["success_rate"] for r in res) for t in tasks}


lines = [("| method | tokens | MT50 success % ± binomial SE (episodes) | per seed | vs baat on the same seeds: tasks "
          "better / worse / tied | - baat, same seeds (± SE) | fresh chunk / per step (ms) |"), "|---|---|---|---|---|---:|---:|"]
for method, r in rows.items():
    o = r["per_task"]
    b_p, b_se, base = baat_on(r["seeds"])  # on the same training seeds
    r["vs_baat_same_seeds"] = {"baat_mean_success": b_p, "difference": r["mean_success"] - b_p,
                               "se": math.hypot(r["binomial_se"], b_se)}
    vs = "" if method == "baat" else (f"{sum(o[t] > base[t] for t in tasks)} / {sum(o[t] < base[t] for t in tasks)} / "
                                      f"{sum(o[t] == base[t] for t in tasks)}")
    d = r["vs_baat_same_seeds"]
    diff = "" if method == "baat" else f"{100 * d['difference']:+.1f} (± {100 * d['se']:.1f})"
    kind = r.get("tokenizer", {}).get("kind", "- (ACT)")
    lines.append(f"| {method} | {kind} | {100 * r['mean_success']:.1f} ± {100 * r['binomial_se']:.1f} ({r['episodes']}) "
                 f"| {', '.join(f'{100 * v:.1f}' for v in r['per_seed'].values())} | {vs} | {diff} "
                 f"| {f(r['chunk_latency_ms'], '.1f')} / {f(r['step_latency_ms'], '.2f')} |")
lines += ["", ("| method | kind | recon MSE (own units) | MAE raw | replay SR % strict / +8 steps | tokens per chunk "
                "| labels per chunk | malformed % | tokenizer steps |"), "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
for method, r in rows.items():
    t = r.get("tokenizer")
    if not t:
        continue
    replay = f"{f(t['replay_sr'], '.1f', 100)} / {f(t['replay_sr_tail'], '.1f', 100)}"
    steps = {v["train_steps"] for v in t["per_seed"].values()}
    lines.append(f"| {method} | {t['kind']} | {f(t['recon_mse'], '.4g')} | {f(t['mae_raw'], '.4f')} | {replay} "
                 f"| {f(t['tokens_per_chunk'], '.1f')} | {f(t['labels_per_chunk'], '.1f')} "
                 f"| {f(t['malformed_rate'], '.2f', 100)} | {', '.join(map(str, sorted(steps)))} |")
(here / "summary.md").write_text("\n".join(lines) + "\n")
for r in rows.values():
    r.pop("per_seed_task")
(here / "summary.json").write_text(json.dumps(rows, indent=1))
print("\n".join(lines))

plot_mean_success(rows, [f"{m}\n({rows[m].get('tokenizer', {}).get('kind', 'ACT')})" for m in rows], here / "summary.png",
                  "Same AR policy on four tokenizers, and ACT (bars: binomial SE; dots: seeds)")
