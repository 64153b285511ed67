"""Per-task success tables from `lerobot-eval` results on `metaworld_state` or `aloha_state` (markdown, JSON, PNG).

    python -m lerobot_baat.benchmark.report --eval_dir=OUT/eval --tasks=mt50 --out_dir=OUT --title="BAAT cpu"
    python -m lerobot_baat.benchmark.report --embodiment=aloha --eval_dir=OUT/eval --tasks=transfer_cube --out_dir=OUT

`lerobot-eval` writes `eval_info.json` with `per_task` entries keyed by (suite, task index); the index is
the position of the task in the embodiment's `resolve_tasks(--env.task)`, which maps it back to the task
name (MetaWorld: a group such as mt50 is one suite; ALOHA: the one task is its own suite, index 0).
"""

from __future__ import annotations

import argparse
import json
import logging
from collections.abc import Hashable, Mapping, Sequence
from pathlib import Path

import numpy as np

from lerobot_baat.benchmark.embodiments import Embodiment, get_embodiment

logger = logging.getLogger(__name__)


def find_eval_info(eval_dir: str | Path) -> Path:
    path = Path(eval_dir)
    if path.is_file():
        return path
    found = sorted(path.rglob("eval_info.json"))
    if not found:
        raise FileNotFoundError(f"No eval_info.json under {path}")
    return found[-1]


def load_eval_info(eval_dir: str | Path, tasks: str, embodiment: str | Embodiment = "metaworld") -> dict[str, dict]:
    """task name -> {"success_rate": float in [0, 1], "n_episodes": int, "successes": [bool per episode]};
    ``tasks`` is the evaluated ``--env.task`` of ``embodiment`` (a name of
    lerobot_baat.benchmark.embodiments.EMBODIMENTS, or one of them)."""
    if isinstance(embodiment, str):
        embodiment = get_embodiment(embodiment)
    info = json.loads(find_eval_info(eval_dir).read_text())
    names = {suite: task_names for suite, task_names in embodiment.resolve_tasks(tasks, "task")}
    out: dict[str, dict] = {}
    for entry in info.get("per_task", []):
        suite, tid = entry["task_group"], int(entry["task_id"])
        name = names[suite][tid] if suite in names and tid < len(names[suite]) else f"{suite}/{tid}"
        successes = [float(s) for s in entry["metrics"].get("successes", [])]
        out[name] = {"success_rate": float(np.mean(successes)) if successes else float("nan"), "n_episodes": len(successes),
                     "successes": [bool(s) for s in successes]}
    if not out:
        raise ValueError(f"{find_eval_info(eval_dir)} has no per-task results (was it written by lerobot-eval?)")
    return out


def mean_success(per_task: dict[str, dict]) -> float:
    return float(np.mean([v["success_rate"] for v in per_task.values()]))


def paired_difference(a: Mapping[Hashable, Sequence[bool]], b: Mapping[Hashable, Sequence[bool]]) -> dict:
    """Success rate of ``a`` minus ``b`` over the same evaluation episodes, with its paired standard error and
    McNemar's z. ``a`` and ``b`` map the same keys (a task, or (training seed, task)) to per-episode successes
    in episode order: lerobot-eval starts episode i of a task from the same seed for every policy, so pairing
    removes each episode's own difficulty from the noise, which the two rows' binomial errors count twice.

    Per episode d = a - b in {-1, 0, 1}: difference = mean(d) = (a_only - b_only) / n, se = std(d) / sqrt(n),
    McNemar z = (a_only - b_only) / sqrt(a_only + b_only) (0 where no episode differs)."""
    if set(a) != set(b):
        raise ValueError(f"paired episodes: expected the same keys on both sides, got {sorted(map(str, set(a) ^ set(b)))} "
                         "on one side only")
    a_only = b_only = n = 0
    for key, sa in a.items():
        sb = b[key]
        if len(sa) != len(sb):
            raise ValueError(f"paired episodes of {key}: expected as many episodes on both sides, got {len(sa)} and {len(sb)}")
        n += len(sa)
        a_only += sum(bool(x) and not bool(y) for x, y in zip(sa, sb))
        b_only += sum(bool(y) and not bool(x) for x, y in zip(sa, sb))
    return paired_from_counts(a_only, b_only, n)


def paired_from_counts(a_only: int, b_only: int, n: int) -> dict:
    """paired_difference's statistics from its counts: n paired episodes, a_only (b_only) of them solved by a (b) alone."""
    if n == 0:
        raise ValueError("paired episodes: expected at least one episode, got none")
    diff = (a_only - b_only) / n
    se = max((a_only + b_only) / n - diff**2, 0.0) ** 0.5 / n**0.5
    z = (a_only - b_only) / (a_only + b_only) ** 0.5 if a_only + b_only else 0.0
    return {"episodes": n, "a_only": a_only, "b_only": b_only, "difference": diff, "se": se, "mcnemar_z": z}


def combine_seeds(per_seed: Mapping[Hashable, Mapping]) -> dict:
    """One pair's per-training-seed paired_difference results, combined two ways.

    "pooled": every seed's episodes counted against their twins (paired_from_counts of the summed counts); its SE
    counts episodes only. "across_seeds": the seeds as the unit, {"seeds", "mean" (of the per-seed differences),
    "se" (their sample standard deviation / sqrt(seeds), None for one seed), "positive" (seeds with a > b), "p"
    (seeds_t_test_p: two-sided, None for one seed)}: the spread of training seeds, which the pooled SE does not see."""
    if not per_seed:
        raise ValueError("combine_seeds: expected at least one seed, got none")
    d = np.array([float(v["difference"]) for v in per_seed.values()])
    se = float(d.std(ddof=1) / len(d) ** 0.5) if len(d) > 1 else None
    counts = [sum(int(v[f]) for v in per_seed.values()) for f in ("a_only", "b_only", "episodes")]
    return {"pooled": paired_from_counts(*counts),
            "across_seeds": {"seeds": len(d), "mean": float(d.mean()), "se": se, "positive": int((d > 0).sum()),
                             "p": seeds_t_test_p(d)}}


def seeds_t_test_p(differences: np.ndarray) -> float | None:
    """Two-sided p-value of scipy's one-sample t-test that the per-seed differences average 0 (None for one seed;
    where every seed gave the same difference, which scipy answers with nan: 0, or 1 when that difference is 0)."""
    from scipy.stats import ttest_1samp

    if len(differences) < 2:
        return None
    if np.all(differences == differences[0]):
        return 1.0 if differences[0] == 0.0 else 0.0
    return float(ttest_1samp(differences, 0.0).pvalue)


def across_seeds_text(c: Mapping) -> str:
    """combine_seeds' "across_seeds" as the tables print it: mean ± SE in points, the seeds above 0 and the t-test's
    p, two decimals or one significant digit below 0.01 ("-" for one seed)."""
    if c["se"] is None:
        return "-"
    p = f"{c['p']:.2f}" if c["p"] >= 0.01 else f"{c['p']:.1g}"
    return f"{100 * c['mean']:+.1f} ± {100 * c['se']:.1f} ({c['positive']} of {c['seeds']} > 0, p {p})"


def side_by_side(evals: Mapping[str, Mapping[int, Path]], pairs: Sequence[tuple[str, str]], tasks: str,
                 embodiment: str | Embodiment = "metaworld") -> tuple[dict[str, dict], list[dict]]:
    """Rows evaluated on the same lerobot-eval episodes, one run per training seed, and their paired differences.

    evals: row -> training seed -> its lerobot-eval output folder (a folder without eval_info.json is skipped,
    a row with none is left out); pairs: (a, b) rows to difference, skipped unless both ran, over the seeds both
    ran. Returns (rows, pairs):
    rows[name] = {"seeds", "per_seed": {seed: mean task success}, "mean_success": successes / episodes pooled
    over the seeds, "binomial_se", "episodes", "per_task": {seed: load_eval_info(...)}};
    each pair = {"a", "b", "seeds", "per_seed": {seed: paired_difference over tasks}, "pooled" and "across_seeds"
    (combine_seeds of per_seed), "task_seeds_better", "task_seeds_worse" (a's task success rate above / below b's)}."""
    from lerobot_baat.benchmark.closed_loop import binomial_se

    results = {}
    for name, per_seed_dirs in evals.items():
        found = {s: load_eval_info(d, tasks, embodiment) for s, d in per_seed_dirs.items()
                 if any(Path(d).rglob("eval_info.json"))}
        if found:
            results[name] = found
    rows = {}
    for name, per_seed in results.items():
        n = sum(v["n_episodes"] for r in per_seed.values() for v in r.values())
        k = sum(sum(v["successes"]) for r in per_seed.values() for v in r.values())
        rows[name] = {"seeds": list(per_seed), "per_seed": {s: mean_success(r) for s, r in per_seed.items()},
                      "mean_success": k / n, "binomial_se": binomial_se(k, n), "episodes": n, "per_task": per_seed}
    out_pairs = []
    for a, b in pairs:
        if a not in results or b not in results:
            continue
        ra, rb = results[a], results[b]
        common = [s for s in ra if s in rb]
        if not common:
            continue
        episodes = lambda r, s: {(s, t): v["successes"] for t, v in r[s].items()}  # noqa: E731
        per_seed = {s: paired_difference(episodes(ra, s), episodes(rb, s)) for s in common}
        out_pairs.append({
            "a": a, "b": b, "seeds": common, **combine_seeds(per_seed), "per_seed": per_seed,
            "task_seeds_better": sum(ra[s][t]["success_rate"] > rb[s][t]["success_rate"] for s in common for t in ra[s]),
            "task_seeds_worse": sum(ra[s][t]["success_rate"] < rb[s][t]["success_rate"] for s in common for t in ra[s]),
        })
    return rows, out_pairs


def row_lines(rows: Mapping[str, dict], what: Mapping[str, str], metric: str = "MT50 %") -> list[str]:
    """The markdown table of side_by_side's rows: name, what[name], the success pooled over seeds ± its binomial SE
    (episodes), each seed's success and the seeds' sample SD in points ("-" for one seed)."""
    lines = [f"| row | what | {metric} ± binomial SE (episodes) | per seed | SD |", "|---|---|---:|---|---:|"]
    for name, r in rows.items():
        v = list(r["per_seed"].values())
        sd = f"{100 * float(np.std(v, ddof=1)):.1f}" if len(v) > 1 else "-"
        per = ", ".join(f"{s}: {100 * x:.1f}" for s, x in r["per_seed"].items())
        lines.append(f"| {name} | {what[name]} | {100 * r['mean_success']:.1f} ± {100 * r['binomial_se']:.1f} "
                     f"({r['episodes']}) | {per} | {sd} |")
    return lines


def paired_lines(pairs: list[dict]) -> list[str]:
    """The markdown table of side_by_side's pairs (a - b in points ± paired SE, per seed, McNemar z, and the
    mean over training seeds ± its seed-level SE where a pair has two seeds or more)."""
    lines = ["Paired on the same evaluation episodes (a - b, points ± paired SE; McNemar z; task-seeds better / worse; "
             "across seeds: the mean of the per-seed differences ± their SE, seeds with a > b, the t-test's two-sided p "
             "that they average 0):", "",
             "| a - b | pooled | per seed | a only / b only | z | task-seeds + / - | across seeds |",
             "|---|---:|---|---|---:|---|---|"]
    for p in pairs:
        q = p["pooled"]
        per = ", ".join(f"{s}: {100 * v['difference']:+.1f} ± {100 * v['se']:.1f}" for s, v in p["per_seed"].items())
        lines.append(f"| {p['a']} - {p['b']} | **{100 * q['difference']:+.1f} ± {100 * q['se']:.1f}** | {per} "
                     f"| {q['a_only']} / {q['b_only']} | {q['mcnemar_z']:+.2f} | {p['task_seeds_better']} / {p['task_seeds_worse']} "
                     f"| {across_seeds_text(p['across_seeds'])} |")
    return lines


def write_report(results: dict[str, dict[str, dict]], out_dir: str | Path, title: str, notes: list[str] | None = None) -> dict[str, Path]:
    """results: method -> task -> {"success_rate", "n_episodes"}. Writes results.md/.json/.png into out_dir."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    methods = list(results)
    tasks = sorted({t for r in results.values() for t in r})
    lines = [f"## {title}", ""]
    lines += [f"- {n}" for n in (notes or [])]
    lines += ["", "| task | " + " | ".join(methods) + " |", "|---|" + "---:|" * len(methods)]
    for t in tasks:
        cells = [f"{100 * results[m][t]['success_rate']:.0f}" if t in results[m] else "-" for m in methods]
        lines.append(f"| {t} | " + " | ".join(cells) + " |")
    lines.append("| **mean** | " + " | ".join(f"**{100 * mean_success(results[m]):.1f}**" for m in methods) + " |")
    md = out / "results.md"
    md.write_text("\n".join(lines) + "\n")
    js = out / "results.json"
    js.write_text(json.dumps({"title": title, "notes": notes or [], "results": results,
                              "mean_success": {m: mean_success(results[m]) for m in methods}}, indent=2))
    png = out / "results.png"
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(max(6, 0.28 * len(tasks) * max(1, len(methods))), 4))
    width = 0.8 / len(methods)
    x = np.arange(len(tasks))
    for i, m in enumerate(methods):
        ax.bar(x + i * width, [100 * results[m].get(t, {"success_rate": 0})["success_rate"] for t in tasks], width, label=m)
    ax.set_xticks(x + 0.4 - width / 2, tasks, rotation=90, fontsize=7)
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(0, 100)
    ax.set_title(title)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png, dpi=120)
    plt.close(fig)
    return {"markdown": md, "json": js, "png": png}


def plot_mean_success(rows: dict[str, dict], labels: list[str], path: str | Path, title: str) -> Path:
    """One bar per row: its mean success with the binomial SE as error bar, and a dot per training seed.

    rows: name -> {"mean_success", "binomial_se", "per_seed": {seed: success}} (fractions); labels: one tick
    label per row, in the same order."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(rows)
    fig, ax = plt.subplots(figsize=(max(7, 1.2 * len(names)), 3.6))
    ax.bar(range(len(names)), [100 * rows[m]["mean_success"] for m in names],
           yerr=[100 * rows[m]["binomial_se"] for m in names], color="tab:blue", alpha=0.8, capsize=4)
    for i, m in enumerate(names):
        seeds = list(rows[m]["per_seed"].values())
        ax.scatter([i] * len(seeds), [100 * v for v in seeds], color="black", s=12, zorder=3)
    ax.set_xticks(range(len(names)), labels, fontsize=8)
    ax.set_ylabel("MT50 success (%)")
    ax.set_ylim(0, 100)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)


def main() -> None:
    logging.basicConfig(level=logging.INFO, force=True)
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--eval_dir", required=True, help="lerobot-eval output dir (or its eval_info.json)")
    p.add_argument("--tasks", required=True, help="the --env.task that was evaluated (e.g. mt50, transfer_cube)")
    p.add_argument("--embodiment", default="metaworld", help="metaworld (metaworld_state) or aloha (aloha_state)")
    p.add_argument("--out_dir", required=True)
    p.add_argument("--title", default=None, help="default: BAAT on MetaWorld / BAAT on ALOHA")
    p.add_argument("--method", default="baat")
    p.add_argument("--note", action="append", default=[], help="a line of run information (repeatable)")
    args = p.parse_args()
    embodiment = get_embodiment(args.embodiment, "--embodiment")
    title = args.title or f"BAAT on {embodiment.label}"
    paths = write_report({args.method: load_eval_info(args.eval_dir, args.tasks, embodiment)}, args.out_dir, title, args.note)
    logger.info("Wrote %s", ", ".join(str(v) for v in paths.values()))


if __name__ == "__main__":
    main()
