"""Tables V-VIII's rows at two training seeds (issue 9). Seed 1000 is the 2026-12-18 ablation run
(../ablations_cpu_20261218/ablations.json: session 5's recording, another venv); seed 1001 is session 7's run for
the transformer decoder and no-history rows (../ablations_cpu_20261218/seed1001/, same recording as seed 1000)
and sessions 12 / 13's for the seven others (outputs/s12/abl_s1001, abl2_s1001 and outputs/s13/abl3_s1001: session
9's recording of the same recipe, session 9's venv). Each row is compared with the preset (baat) at the same seed on the same data: at
seed 1000 and for session 7's rows unpaired (± the SE of two binomials), for sessions 12 / 13's rows paired on the
same evaluation episodes against session 9's baat at seed 1001 (outputs/s9/side_s1001; ± the paired SE).
The two within-seed differences are averaged (± half the root sum of their squared SEs).
Usage:  python two_seeds.py OUTPUTS_S12 [OUTPUTS_S13 ...] OUTPUTS_S9      Writes two_seeds.md / two_seeds.json / two_seeds.png here."""

import json
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from lerobot_baat.benchmark.closed_loop import binomial_se  # noqa: E402
from lerobot_baat.benchmark.envs.metaworld_state import task_list  # noqa: E402
from lerobot_baat.benchmark.report import load_eval_info, mean_success, paired_difference  # noqa: E402

*roots, root9 = (Path(a) for a in sys.argv[1:])  # the session-12/13 outputs holding abl*_s1001, then session 9's
here = Path(__file__).resolve().parent
old = here.parent / "ablations_cpu_20261218"
tasks = task_list("mt50")
SEED1000 = json.loads((old / "ablations.json").read_text())
S7_1001 = json.loads((old / "seed1001" / "comparison.json").read_text())["methods"]
PRESET_S5_1001 = json.loads((here.parent / "comparison_cpu_20261218" / "results.json").read_text())["results"]["baat x16 s1001"]
N = 500  # episodes per row and seed (MT50 x 10)


def unpaired(p: float, q: float) -> tuple[float, float]:
    return p - q, math.hypot(binomial_se(round(p * N), N), binomial_se(round(q * N), N))


baat1001 = load_eval_info(root9 / "side_s1001/runs/baat/seed1001/eval", "mt50")
preset1000 = SEED1000["methods"]["baat"]["mean_success"]
rows = []
for table, spec in SEED1000["tables"].items():
    for r in spec["rows"]:
        m = r["method"]
        if m == "baat":
            continue
        row = {"table": table, "method": m, "label": r["label"], "paper_policy_sr": r["paper"].get("policy_sr"),
               "s1000": SEED1000["methods"][m]["mean_success"]}
        row["d1000"], row["se1000"] = unpaired(row["s1000"], preset1000)
        # the seed-1001 run of the row: in whichever harness output (abl_s1001, abl2_s1001, abl3_s1001) ran it
        run = next((r for r in sorted(p for root in roots for p in root.glob(f"abl*_s1001/runs/{m}/seed1001"))
                    if any((r / "eval").rglob("eval_info.json"))), None)
        if run is not None:
            res = load_eval_info(run / "eval", "mt50")
            pair = paired_difference({t: res[t]["successes"] for t in tasks}, {t: baat1001[t]["successes"] for t in tasks})
            row.update(s1001=mean_success(res), d1001=pair["difference"], se1001=pair["se"], paired=True,
                       only=(pair["a_only"], pair["b_only"]), data1001="session 9's recording")
            metrics = json.loads((run / "tokenizer/tokenizer/metrics.json").read_text())
            row["recon_mse_1001"] = metrics.get("recon_mse_normalized")
            if (run / "replay_sr.json").exists():
                rep = json.loads((run / "replay_sr.json").read_text())
                row["replay_1001"] = (rep["replay_success_rate"], rep.get("replay_success_rate_tail"))
        elif m in S7_1001:
            s = S7_1001[m]["per_seed"]["1001"]["mean_success"]
            row.update(s1001=s, paired=False, data1001="session 5's recording")
            row["d1001"], row["se1001"] = unpaired(s, mean_success(PRESET_S5_1001))
        if "d1001" in row:
            row["mean_difference"] = (row["d1000"] + row["d1001"]) / 2
            row["mean_difference_se"] = math.hypot(row["se1000"], row["se1001"]) / 2
        if not any(x["method"] == m for x in rows):  # baat_noalign is in V and VI: once
            rows.append(row)


def pct(x, signed=False):
    return "-" if x is None else (f"{100 * x:+.1f}" if signed else f"{100 * x:.1f}")


lines = [f"Preset (baat, lambda 0.1, Soft-DTW, diffusion, history): {pct(preset1000)}% at seed 1000 (2026-12-18), "
         f"{pct(mean_success(baat1001))}% at seed 1001 on session 9's recording, {pct(mean_success(PRESET_S5_1001))}% at "
         "seed 1001 on session 5's. Differences in points, each to the preset at the same seed on the same data.", "",
         "| table | row | seed 1000 % | - preset | seed 1001 % | - preset (same data) | mean difference | paper | "
         "replay strict / +8 (1001) | held-out MSE (1001) |", "|---|---|---:|---:|---:|---:|---:|---:|---|---:|"]
for r in rows:
    d1001 = "-"
    if "d1001" in r:
        d1001 = f"{pct(r['d1001'], True)} ± {100 * r['se1001']:.1f}" + (
            f" paired ({r['only'][0]} / {r['only'][1]})" if r["paired"] else " (session 5's data)")
    mean = f"**{pct(r['mean_difference'], True)} ± {100 * r['mean_difference_se']:.1f}**" if "mean_difference" in r else "-"
    rep = r.get("replay_1001")
    lines.append(f"| {r['table']} | {r['label']} | {pct(r['s1000'])} | {pct(r['d1000'], True)} ± {100 * r['se1000']:.1f} "
                 f"| {pct(r.get('s1001'))} | {d1001} | {mean} | {r['paper_policy_sr'] if r['paper_policy_sr'] is not None else '-'} "
                 f"| {f'{pct(rep[0])} / {pct(rep[1])}' if rep else '-'} "
                 f"| {f'{r['recon_mse_1001']:.4f}' if r.get('recon_mse_1001') is not None else '-'} |")
(here / "two_seeds.md").write_text("\n".join(lines) + "\n")
(here / "two_seeds.json").write_text(json.dumps(rows, indent=1))
print("\n".join(lines))

done = [r for r in rows if "mean_difference" in r]
fig, ax = plt.subplots(figsize=(8, 0.45 * len(done) + 1.2))
ys = range(len(done))
ax.errorbar([100 * r["mean_difference"] for r in done], ys, xerr=[100 * r["mean_difference_se"] for r in done],
            fmt="o", color="k", capsize=3, label="mean of the two seeds' differences ± SE")
ax.scatter([100 * r["d1000"] for r in done], ys, marker="x", color="tab:blue", label="seed 1000")
ax.scatter([100 * r["d1001"] for r in done], ys, marker="+", color="tab:orange", s=60, label="seed 1001")
ax.axvline(0, color="grey", lw=0.8)
ax.set_yticks(list(ys), [f"{r['table']}: {r['label']}" for r in done])
ax.set_xlabel("MT50 success - the preset's at the same seed (points)")
ax.set_title("Ablation rows vs the preset, 2 training seeds")
ax.legend(fontsize=7, loc="best")
fig.tight_layout()
fig.savefig(here / "two_seeds.png", dpi=120)
