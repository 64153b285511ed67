"""Session 9's side-by-side closed-loop run (2026-12-21): baat, act and two BAAT variants, trained and evaluated
today by one harness invocation per training seed (run3.sh), on MT50 x 10 smooth-noise demos recorded with the
recorder's seeds, AR recipe at lr 1e-2, ACT at 3e-4, 3000 steps at batch 64, training seeds 1000 / 1001,
lerobot-eval seeds 1000-1009, 16 of 20 executed. The 2026-12-18 baat and act rows (another venv and host, the same
torch build 2.11.0+cu130) are shown beside them.
Session 10 (same day, same venv) adds baat_hlgauss to those outputs (../lr_sweep_3000_20261221/run5.sh, --resume) and BAAT's policy at lr
1e-3 (the 3000-step re-check's pick; run7.sh into its own outputs).
Session 11 (same venv and data) adds baat_deep (baat's policy with 4 AR layers, seeds 1000 / 1001, run_s11_deep.sh)
and OAT's second training seed (baat_oat, seed 1001 only, run_s11_oat.sh), each into its own outputs.
Session 12 (same venv and data) adds baat_ema (baat's policy acting with a weight average, seeds 1000 / 1001,
run_s12_ema.sh) and the seed-1001 runs of the seven ablation rows that had one seed (run_s12_abl.sh, run_s12_abl2.sh).
Session 13 (same venv and data) adds baat and act at twice the step budget (6000 steps, seed 1000, one invocation,
run_s13.sh) and the last ablation row's seed 1001 (cross-task pairs, same script).
Usage:  python summarize.py OUTPUTS_DIR [SESSION10_DIR [SESSION11_DIR [SESSION12_DIR [SESSION13_DIR]]]]
        (outputs/s9 [outputs/s10 [outputs/s11 [outputs/s12 [outputs/s13]]]])
Writes summary.md / summary.json / summary.png here; rows whose runs are missing are left out."""

import json
import math
import sys
from pathlib import Path

from lerobot_baat.benchmark.closed_loop import binomial_se
from lerobot_baat.benchmark.envs.metaworld_state import task_list
from lerobot_baat.benchmark.report import load_eval_info, mean_success, paired_difference, plot_mean_success

root = Path(sys.argv[1])
root10 = Path(sys.argv[2]) if len(sys.argv) > 2 else root.parent / "s10"
root11 = Path(sys.argv[3]) if len(sys.argv) > 3 else root.parent / "s11"
root12 = Path(sys.argv[4]) if len(sys.argv) > 4 else root.parent / "s12"
root13 = Path(sys.argv[5]) if len(sys.argv) > 5 else root.parent / "s13"
here = Path(__file__).resolve().parent
tasks = task_list("mt50")
SEEDS = (1000, 1001)
BASE = json.loads((here.parent / "comparison_cpu_20261218" / "results.json").read_text())["results"]


def ablation_run(method: str, seed: int) -> Path:
    """Session 12's or 13's run folder of an ablation row (a path that does not exist when no output ran it)."""
    found = sorted(p for r in (root12, root13) for p in r.glob(f"abl*_s{seed}/runs/{method}/seed{seed}"))
    return found[0] if found else root12 / f"abl_s{seed}/runs/{method}/seed{seed}"


# row -> (what it is, seed -> its run folder or its per-task results, seed -> its tokenizer folder or None)
ROWS = {
    "baat": ("BAAT (today)", lambda s: root / f"side_s{s}/runs/baat/seed{s}", lambda s: root / f"tok/seed{s}/tokenizer"),
    "act": ("LeRobot ACT (today)", lambda s: root / f"side_s{s}/runs/act/seed{s}", None),
    "baat_nested": ("BAAT tokenizer + nested dropout (uniform)", lambda s: root / f"side_s{s}/runs/baat_nested/seed{s}",
                    lambda s: root / f"tok_nd/seed{s}/tokenizer"),
    "baat_hlgauss": ("BAAT policy on HL-Gauss targets (std 0.75)", lambda s: root / f"side_s{s}/runs/baat_hlgauss/seed{s}",
                     lambda s: root / f"tok/seed{s}/tokenizer"),
    "baat_lr1e-3": ("BAAT at lr 1e-3 (the 3000-step re-check's pick; session 10)",
                    lambda s: root10 / f"baat_lr0.001_s{s}/runs/baat/seed{s}", lambda s: root / f"tok/seed{s}/tokenizer"),
    "baat_deep": ("BAAT policy with 4 AR layers (the cpu preset has 2; session 11)",
                  lambda s: root11 / f"deep_s{s}/runs/baat_deep/seed{s}", lambda s: root / f"tok/seed{s}/tokenizer"),
    "baat_oat": ("BAAT's AR policy on OAT tokens (seed 1001 only; session 11)",
                 lambda s: root11 / f"oat_s{s}/runs/baat_oat/seed{s}", lambda s: root11 / f"tok_oat/seed{s}/tokenizer"),
    "baat_ema": ("BAAT policy acting with a weight average (ema_decay 0.998; session 12)",
                 lambda s: root12 / f"ema_s{s}/runs/baat_ema/seed{s}", lambda s: root / f"tok/seed{s}/tokenizer"),
    "baat_6000": ("BAAT at twice the step budget (6000 steps; session 13)",
                  lambda s: root13 / f"steps6000_s{s}/runs/baat/seed{s}", lambda s: root / f"tok/seed{s}/tokenizer"),
    "act_6000": ("LeRobot ACT at twice the step budget (6000 steps; session 13)", lambda s: root13 / f"steps6000_s{s}/runs/act/seed{s}", None),
    # the ablation rows' seed-1001 runs of sessions 12 and 13, each with its own tokenizer, in whichever harness
    # output (run_s12_abl.sh -> abl_s1001, run_s12_abl2.sh -> abl2_s1001, run_s13.sh -> abl3_s1001) ran it
    **{m: (f"{what} (seed 1001 only; session {13 if root13 in ablation_run(m, 1001).parents else 12})",
           lambda s, m=m: ablation_run(m, s),
           lambda s, m=m: ablation_run(m, s) / "tokenizer/tokenizer")
       for m, what in (("baat_noalign", "Table V: lambda 0 (no alignment)"), ("baat_align0p03", "Table V: lambda 0.03"),
                       ("baat_align0p3", "Table V: lambda 0.3"), ("baat_pair_l2", "Table VI: pointwise L2 pairs"),
                       ("baat_pair_cross_task", "Table VI: Soft-DTW, cross-task pairs only"),
                       ("baat_pair_divergence", "Table VI: Soft-DTW divergence cost"),
                       ("baat_dec_flow", "Table VII: flow-matching decoder"))},
    "baat_20261218": ("BAAT, 2026-12-18 run (other venv)", lambda s: BASE[f"baat x16 s{s}"], None),
    "act_20261218": ("LeRobot ACT, 2026-12-18 run (other venv)", lambda s: BASE[f"act x16 s{s}"], None),
}



def per_task(src):
    if isinstance(src, dict):
        return src
    ev = src / "eval"
    return load_eval_info(ev, "mt50") if ev.exists() and any(ev.rglob("eval_info.json")) else None


def pooled(res: list[dict]) -> tuple[float, float, int]:
    n = sum(v["n_episodes"] for r in res for v in r.values())
    p = sum(mean_success(r) for r in res) / len(res)
    return p, binomial_se(round(p * n), n), n


RES: dict[str, dict[int, dict]] = {}  # row -> seed -> per-task results
rows = {}
for name, (what, source, tokenizer) in ROWS.items():
    RES[name] = {s: r for s in SEEDS if (r := per_task(source(s))) is not None}
    if not RES[name]:
        continue
    p, se, n = pooled(list(RES[name].values()))
    row = rows[name] = {"what": what, "seeds": list(RES[name]), "per_seed": {s: mean_success(r) for s, r in RES[name].items()},
                        "mean_success": p, "binomial_se": se, "episodes": n}
    files = {"tokenizer_recon_mse": ({s: tokenizer(s) / "metrics.json" for s in RES[name]} if tokenizer else {}, "recon_mse_normalized"),
             "replay_sr": ({s: source(s) / "replay_sr.json" for s in RES[name] if isinstance(source(s), Path)},
                           "replay_success_rate")}
    for key, (paths, field) in files.items():
        found = {s: json.loads(f.read_text())[field] for s, f in paths.items() if f.exists()}
        if found:
            row[key] = found


def task_means(name: str, seeds: list[int]) -> dict[str, float]:
    return {t: sum(RES[name][s][t]["success_rate"] for s in seeds) / len(seeds) for t in tasks}


def versus(name: str, ref: str) -> str:
    """Difference to a reference row on the same training seeds (± SE of the difference), and per-task counts."""
    common = [s for s in RES[name] if s in RES[ref]]
    if name == ref or not common:
        return ""
    (pr, ser, _), (pb, seb, _) = (pooled([RES[k][s] for s in common]) for k in (name, ref))
    rt, bt = task_means(name, common), task_means(ref, common)
    better, worse = sum(rt[t] > bt[t] for t in tasks), sum(rt[t] < bt[t] for t in tasks)
    rows[name][f"vs_{ref}"] = {"difference": pr - pb, "se": math.hypot(ser, seb), "better": better, "worse": worse}
    text = f"{100 * (pr - pb):+.1f} ± {100 * math.hypot(ser, seb):.1f} ({better} / {worse} / {len(tasks) - better - worse})"
    if all("successes" in v for k in (name, ref) for s in common for v in RES[k][s].values()):
        # the same evaluation episodes (seeds 1000-1009 of every task): paired SE and McNemar z
        pair = paired_difference(*({(s, t): RES[k][s][t]["successes"] for s in common for t in tasks} for k in (name, ref)))
        rows[name][f"paired_vs_{ref}"] = pair
        text += f"; paired ± {100 * pair['se']:.1f}, {pair['a_only']} / {pair['b_only']} episodes, z {pair['mcnemar_z']:+.2f}"
    return text


lines = ["vs baat / vs act: the difference ± the SE of two independent binomials (tasks better / worse / tied); paired: "
         "on the same evaluation episodes (lerobot-eval seeds 1000-1009 of every task), its SE, the episodes only this "
         "row / only the reference solved, McNemar's z.", "",
         ("| row | what | MT50 success % ± binomial SE (episodes) | per seed | vs baat (tasks better / worse / tied) "
          "| vs act (tasks better / worse / tied) |"), "|---|---|---|---|---|---|"]
for name, r in rows.items():
    lines.append(f"| {name} | {r['what']} | {100 * r['mean_success']:.1f} ± {100 * r['binomial_se']:.1f} ({r['episodes']}) "
                 f"| {', '.join(f'{100 * v:.1f}' for v in r['per_seed'].values())} "
                 f"| {versus(name, 'baat')} | {versus(name, 'act')} |")
if "baat_6000" in rows and "act_6000" in rows:  # the equal larger budget, side by side in one invocation
    lines.append(f"\nbaat_6000 vs act_6000 (same seeds, steps, data, evaluation episodes): {versus('baat_6000', 'act_6000')}")
for name, r in rows.items():
    if r.get("tokenizer_recon_mse") or r.get("replay_sr"):
        lines.append(f"\n{name}: tokenizer held-out MSE per seed {r.get('tokenizer_recon_mse')}, replay SR per seed {r.get('replay_sr')}")
(here / "summary.md").write_text("\n".join(lines) + "\n")
(here / "summary.json").write_text(json.dumps(rows, indent=1))
print("\n".join(lines))

plot_mean_success(rows, list(rows), here / "summary.png",
                  "MT50, 3000 steps unless named, 2 seeds where run (bars: binomial SE; dots: seeds)")
