"""Learning-rate sweep for the MetaWorld-state comparison: the same harness as ``compare_metaworld.py``
(same commands, dataset, batch and evaluation), one pipeline per method and learning rate, on tuning seeds
that neither the demonstrations nor the final comparison use.

    python scripts/sweep_lr_metaworld.py --dataset-root DIR --repo-id ID --tasks mt50 --out OUT \
        --steps 1000 --eval-episodes 2 --eval-seed 2000 --jobs 2 --baat-tokenizer TOK \
        --grid act=1e-4,3e-4,1e-3 --grid diffusion=1e-4,3e-4,1e-3 --grid mlp_bc=3e-4,1e-3,3e-3 \
        --grid baat=3e-4,1e-3,3e-3

Every ``compare_metaworld.py`` flag is accepted and means the same; ``--grid METHOD=LR,LR,...`` (repeat it
per method; methods: act, diffusion, mlp_bc, baat) lists the peak learning rates to try. BAAT's sweep tunes
the policy stage only, on one trained tokenizer (``--baat-tokenizer``, required when ``baat`` is swept),
so every point pays the same labelling cost and none pays for a tokenizer.

Outputs in ``--out`` (which must not exist): ``sweep.md`` (mean success and last logged loss for every
method and learning rate, the best learning rate per method marked), ``sweep.json``, ``commands.txt``,
``logs/`` and ``runs/<method>_lr<LR>/``. The best learning rate is the highest mean success, ties broken by
the lower last logged training loss; pass it to ``compare_metaworld.py --lr-<method>``.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import sys
import time
from pathlib import Path

from lerobot_baat.benchmark import compare  # the harness this sweep shares

logger = logging.getLogger("sweep_lr_metaworld")
SWEPT = compare.LR_METHODS  # baat, act, diffusion, mlp_bc


def parse_grid(items: list[str]) -> dict[str, list[float]]:
    """``["act=1e-4,3e-4", ...]`` -> ``{"act": [1e-4, 3e-4], ...}`` with the field named in every error."""
    grid: dict[str, list[float]] = {}
    for item in items:
        method, sep, values = item.partition("=")
        method = method.strip()
        if not sep or method not in SWEPT:
            raise ValueError(f"--grid: expected METHOD=LR,LR,... with METHOD among {list(SWEPT)}, got {item!r}")
        if method in grid:
            raise ValueError(f"--grid: {method} given twice ({item!r})")
        try:
            lrs = [float(v) for v in values.split(",") if v.strip()]
        except ValueError:
            raise ValueError(f"--grid: expected comma-separated learning rates for {method}, got {values!r}") from None
        if not lrs or any(not lr > 0 for lr in lrs) or len(set(lrs)) != len(lrs):
            raise ValueError(f"--grid: expected distinct learning rates > 0 for {method}, got {values!r}")
        grid[method] = lrs
    if not grid:
        raise ValueError("--grid: expected at least one METHOD=LR,LR,... entry, got none")
    return grid


def build_parser():
    p = compare.build_parser()
    p.description = __doc__.splitlines()[0]
    p.add_argument("--grid", action="append", default=[], help="METHOD=LR,LR,... (repeat per method)")
    # A sweep picks learning rates by policy success; replaying every point's tokenizer would add its cost to
    # each point for a number no choice depends on.
    p.set_defaults(replay_episodes_per_task=0)
    return p


def point_settings(s: compare.Settings, method: str, lr: float) -> compare.Settings:
    """The comparison's settings for one sweep point: one method, one learning rate, its own folder."""
    return dataclasses.replace(s, methods=[method], lrs={**s.lrs, method: lr}, out=s.out / "runs" / f"{method}_lr{lr:g}")


def build_points(s: compare.Settings, grid: dict[str, list[float]]) -> list[tuple[compare.Settings, compare.Pipeline]]:
    points = []
    for method in sorted(grid, key=compare.RUN_ORDER.index):
        for lr in grid[method]:
            ps = point_settings(s, method, lr)
            for p in compare.build_pipelines(ps):
                p.label = f"{method} lr {lr:g} seed {p.seed}"
                for stage in p.stages:  # one log folder for the whole sweep
                    stage.log = s.out / "logs" / f"{method}_lr{lr:g}_s{p.seed}_{stage.name}.log"
                points.append((ps, p))
    return points


def best_lr(rows: list[dict]) -> float | None:
    ok = [r for r in rows if r.get("mean_success") is not None]
    if not ok:
        return None
    loss = [float("inf") if r.get("last_logged_loss") is None else r["last_logged_loss"] for r in ok]
    return min(zip(ok, loss, strict=True), key=lambda rl: (-rl[0]["mean_success"], rl[1]))[0]["lr"]


def summarize(points: list[tuple[compare.Settings, compare.Pipeline]]) -> dict[str, dict]:
    """Per method: one row per learning rate (the comparison's summary of that point's seeds), the best one."""
    methods: dict[str, dict] = {}
    for ps in {id(ps): ps for ps, _ in points}.values():  # one Settings object per sweep point
        method = ps.methods[0]
        entry = compare.summarize(ps, [p for q, p in points if q is ps])[method]
        methods.setdefault(method, {"rows": []})["rows"].append(entry)
    for entry in methods.values():
        entry["best_lr"] = best_lr(entry["rows"])
    return methods


def write_markdown(s: compare.Settings, doc: dict, path: Path) -> None:
    meta = doc["settings"]
    lines = [
        f"# Learning-rate sweep, {s.embodiment.title}", "",
        f"- dataset: `{s.repo_id}` ({s.dataset_root})",
        (f"- tuning evaluation: `{s.tasks}` ({len(s.task_names)} tasks) x {s.eval_episodes} episodes per task, "
         f"lerobot-eval seeds {s.eval_seeds[0]}..{s.eval_seeds[0] + s.eval_episodes - 1}, episode length "
         f"{s.episode_length or s.embodiment.episode_length}"),
        (f"- training: {s.steps} steps at batch {s.batch_size}, training seeds {', '.join(map(str, s.seeds))}, "
         f"warm-up min(default, steps/10), {s.jobs} pipeline(s) at a time, 1 torch thread per process"),
        f"- BAAT: policy stage only, on the tokenizer {meta['reused_tokenizers'].get('baat', '-')}",
        (f"- machine: {compare.machine_line(meta['machine'])}; started {meta['started']}, total wall time {compare.fmt_s(meta['total_wall_s'])}"),
        "", "| method | lr | mean success (%) | last logged loss | train wall | eval wall | best |",
        "|---|---:|---:|---:|---:|---:|:-:|",
    ]
    for method, entry in doc["methods"].items():
        for row in sorted(entry["rows"], key=lambda r: r["lr"]):
            success = "failed" if row.get("mean_success") is None else f"{100 * row['mean_success']:.1f}"
            loss = "-" if row.get("last_logged_loss") is None else f"{row['last_logged_loss']:.4g}"
            mark = "**best**" if row["lr"] == entry["best_lr"] else ""
            lines.append(f"| {method} | {row['lr']:g} | {success} | {loss} | {compare.fmt_s(row.get('train_wall_s'))} "
                         f"| {compare.fmt_s(row.get('eval_wall_s'))} | {mark} |")
    lines += ["", "Best = highest mean success, ties broken by the lower last logged training loss.", ""]
    path.write_text("\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    args = build_parser().parse_args(argv)
    grid = parse_grid(args.grid)
    args.methods = ",".join(grid)
    s = compare.resolve_settings(args)
    if "baat" in grid and "baat" not in s.tokenizers:
        raise ValueError("--baat-tokenizer: required when --grid has baat (the sweep tunes BAAT's policy stage on one "
                         "trained tokenizer), got none")
    dataset = compare.check_eval_seeds(s)
    points = build_points(s, grid)
    env, commands = compare.start_output(s.out, s.resume)
    logger.info("%d sweep point(s): %s; %d steps at batch %d -> %s", len(points), grid, s.steps, s.batch_size, s.out)
    started = time.strftime("%Y-%m-%dT%H:%M:%S")
    t0 = time.perf_counter()
    compare.run_pipelines(points, s.jobs, env, commands, "lr sweep", dry_run=s.dry_run)
    if s.dry_run:
        return 0
    doc = {
        "settings": {
            "repo_id": s.repo_id, "dataset_root": str(s.dataset_root), "tasks": s.tasks, "seeds": s.seeds,
            "steps": s.steps, "batch_size": s.batch_size, "eval_episodes": s.eval_episodes, "eval_seeds": s.eval_seeds,
            "episode_length": s.episode_length, "grid": grid, "jobs": s.jobs, "dataset": dataset,
            "reused_tokenizers": {m: str(t) for m, t in s.tokenizers.items()}, "machine": compare.machine_info(),
            "started": started, "total_wall_s": time.perf_counter() - t0,
        },
        "methods": summarize(points),
    }
    (s.out / "sweep.json").write_text(json.dumps(doc, indent=2))
    write_markdown(s, doc, s.out / "sweep.md")
    logger.info("Sweep table:\n%s", (s.out / "sweep.md").read_text())
    return 1 if any(p.error for _, p in points) else 0


if __name__ == "__main__":
    sys.exit(main())
