"""Session 16's table (2026-12-22): BAAT replanning every step against ACT with temporal ensembling and ACT at 8 of
20 (and against itself at 16 of 20), on new training seeds (run_s16_seeds.sh and run_s16_watch.sh, this host's
recording of the same data recipe), then over every
training seed so far: session 15's seeds 1000-1002 enter through their per-seed paired counts in
../closed_loop_cpu_20261222b/summary.json (their episodes are on session 15's host), so the five-seed numbers
are combine_seeds of per-seed pairs, each seed paired episode by episode within itself.
Usage:  python summarize.py S16_OUTPUTS [--seeds 1003,1004,1005] [--out DIR] [--title TEXT]     (outputs/s16)
Writes summary.md / summary.json / summary.png in --out (default: here); seeds whose runs are missing are left out.
Session 17 (../closed_loop_cpu_20261222d/) ran three more seeds on this host's recording: --seeds 1003,...,1008."""

import argparse
import json
from pathlib import Path

from lerobot_baat.benchmark.closed_loop import binomial_se
from lerobot_baat.benchmark.report import combine_seeds, paired_lines, plot_mean_success, side_by_side

here = Path(__file__).resolve().parent
cli = argparse.ArgumentParser(description=__doc__.splitlines()[0])
cli.add_argument("s16", type=Path, help="session 16's outputs folder (outputs/s16): seed<S>/ and <row>/seed<S>/eval")
# 1005: run_s16_seed1005.sh, after the first run (its 1005 was cut by run_s16_watch.sh)
cli.add_argument("--seeds", default="1003,1004,1005", help="the training seeds run on this host's recording")
cli.add_argument("--out", type=Path, default=here, help="where summary.md / .json / .png go")
cli.add_argument("--title", default="Session 16 (2026-12-22): BAAT every step vs ACT's best schedules, more training seeds")
args = cli.parse_args()
s16, out = args.s16, args.out
SEEDS = tuple(int(s) for s in args.seeds.split(","))
EARLIER = json.loads((here.parent / "closed_loop_cpu_20261222b" / "summary.json").read_text())

# row -> (what it is, its folder under s16)
ROWS = {
    "baat@1": ("BAAT, greedy labels, replanning every step", "baat_exec1"),
    "act_te@1": ("ACT (width 128), temporal ensembling (coeff 0.01), every step", "act_te"),
    "act@8": ("ACT (width 128), 8 of 20 executed", "act_exec8"),
    "baat@16": ("BAAT, greedy labels, 16 of 20 (the paper's schedule)", "baat_exec16"),
}
PAIRS = [("baat@1", "act_te@1"), ("baat@1", "act@8"), ("act_te@1", "act@8"), ("baat@1", "baat@16")]
rows, pairs = side_by_side({name: {s: s16 / f"{folder}/seed{s}/eval" for s in SEEDS} for name, (_, folder) in ROWS.items()},
                           PAIRS, "mt50")
for r in rows.values():
    r.pop("per_task")


def all_seeds_row(name: str) -> dict:
    """A row over session 15's seeds and these (every seed ran 500 episodes: 50 tasks x 10)."""
    per_seed = {**{int(s): v for s, v in EARLIER["rows"][name]["per_seed"].items()}, **rows.get(name, {}).get("per_seed", {})}
    n = 500 * len(per_seed)
    k = round(sum(500 * v for v in per_seed.values()))
    return {"seeds": list(per_seed), "per_seed": per_seed, "mean_success": k / n, "binomial_se": binomial_se(k, n), "episodes": n}


def all_seeds_pair(a: str, b: str) -> dict | None:
    earlier = next((p for p in EARLIER["pairs"] if (p["a"], p["b"]) == (a, b)), None)
    here_ = next((p for p in pairs if (p["a"], p["b"]) == (a, b)), None)
    if earlier is None:
        return None
    per_seed = {**{int(s): v for s, v in earlier["per_seed"].items()}, **(here_["per_seed"] if here_ else {})}
    better = earlier["task_seeds_better"] + (here_["task_seeds_better"] if here_ else 0)
    worse = earlier["task_seeds_worse"] + (here_["task_seeds_worse"] if here_ else 0)
    return {"a": a, "b": b, "seeds": list(per_seed), **combine_seeds(per_seed), "per_seed": per_seed,
            "task_seeds_better": better, "task_seeds_worse": worse}


def against_better(pairs_: list[dict], a: str, b1: str, b2: str) -> dict:
    """a against whichever of b1, b2 did better at each seed (chosen after the fact, so it flatters b), from the pairs
    (a, b1) and (a, b2) in pairs_: per seed the pair with the smaller a - b; task-seed counts are not combined ("-")."""
    p1, p2 = (next(p for p in pairs_ if (p["a"], p["b"]) == (a, b)) for b in (b1, b2))
    per_seed = {s: min(p1["per_seed"][s], p2["per_seed"][s], key=lambda v: v["difference"])
                for s in p1["per_seed"] if s in p2["per_seed"]}
    return {"a": a, "b": f"better of {b1} / {b2} per seed", "seeds": list(per_seed), **combine_seeds(per_seed),
            "per_seed": per_seed, "task_seeds_better": "-", "task_seeds_worse": "-"}


all_rows = {name: all_seeds_row(name) for name in ROWS}
all_pairs = [p for p in (all_seeds_pair(a, b) for a, b in PAIRS) if p is not None]
all_pairs.append(against_better(all_pairs, "baat@1", "act_te@1", "act@8"))


def row_lines(rs: dict[str, dict]) -> list[str]:
    out = ["| row | what | MT50 % ± binomial SE (episodes) | per seed |", "|---|---|---:|---|"]
    for name, r in rs.items():
        out.append(f"| {name} | {ROWS[name][0]} | {100 * r['mean_success']:.1f} ± {100 * r['binomial_se']:.1f} ({r['episodes']}) "
                   f"| {', '.join(f'{s}: {100 * v:.1f}' for s, v in r['per_seed'].items())} |")
    return out


lines = [f"# {args.title}", "",
         "MT50 x 10 episodes per training seed (lerobot-eval seeds 1000-1009), 3000 policy steps at batch 64 (BAAT lr",
         "1e-2, ACT width 128 lr 3e-4); `@N`: N actions executed per prediction.", "",
         f"## New training seeds ({', '.join(map(str, SEEDS))} where run; this host's recording)", ""]
lines += row_lines(rows) + [""] + paired_lines(pairs)
lines += ["", "## Every training seed so far (1000-1002: session 15's host, its summary.json; the rest: here)", ""]
lines += row_lines(all_rows) + [""] + paired_lines(all_pairs)
(out / "summary.md").write_text("\n".join(lines) + "\n")
(out / "summary.json").write_text(json.dumps({"rows": rows, "pairs": pairs, "all_seeds": {"rows": all_rows, "pairs": all_pairs}},
                                              indent=2, default=str) + "\n")
plot_mean_success(all_rows, list(all_rows), out / "summary.png",
                  f"MT50 success, training seeds {', '.join(map(str, all_rows['baat@1']['seeds']))}")
print("\n".join(lines))
