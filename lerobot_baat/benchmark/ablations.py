"""The paper's ablation tables on MetaWorld in one command, through the comparison harness.

    python scripts/ablations_metaworld.py --dataset-root DIR --repo-id ID --out OUT \
        [--tables V,VI,VII,VIII] [--preset smoke|cpu] [--seeds 1000] [--jobs 2] [--tasks mt50] [--dry-run]

Each row is BAAT's recipe (the tokenizer preset, lerobot-baat-train-tokenizer, then BAAT's AR policy with
lerobot-train and lerobot-eval) with one tokenizer field changed from the default row ``baat``, declared in
``compare.settings.METHODS`` (the harness's methods: each ablation row's ``Method.tokenizer`` overrides).
Tables (numbered as the harness names them; by LaTeX order in baat-paper.tex the same tables are VI, VII,
VIII and V):

* ``V`` (``tab:alignment``): lambda_align 0 (``baat_noalign``), 0.03, 0.1 (``baat``), 0.3
  (``--tokenizer.align_weight``);
* ``VI`` (``tab:pairs``): pairs none (the lambda 0 row), pointwise L2 (``--tokenizer.pairing=l2``), Soft-DTW
  (``baat``), and our row: cross-task pairs only (``--tokenizer.pair_exclusion=task``);
* ``VII`` (``tab:decoders``): decoder transformer / diffusion (``baat``) / flow (``--tokenizer.decoder``);
* ``VIII`` (``tab:history-continuity``): decoder history on (``baat``) / off (``--tokenizer.use_history=false``):
  the tokenizer's *offline* boundary-jump quantiles p50/p95/p99 (eq. 7, raw units, held-out episodes, windows
  every 16 steps decoded with the ground-truth previous action, as the paper's diagnostic) and the arm MAE,
  from each tokenizer's metrics.json, next to policy SR.

A row shared by several tables (``baat`` in all four, ``baat_noalign`` in V and VI) is trained once. Every
row: the same dataset, tokenizer preset, tokenizer and policy steps, batch, learning rates, training seeds
(``--seeds``) and lerobot-eval seeds; per row the table reports policy success over the evaluated tasks, the
tokenizer's held-out reconstruction MSE (normalized units), its replay success rate (``replay_sr``: up to
``--replay-episodes-per-task`` recorded demos per task, executed history; 0 skips it) and its offline
boundary jumps. Next to each measured column is the paper's number (LIBERO-All for V-VII, a real bimanual
robot for VIII: other data, so only the directions compare) and, where both exist, whether the row moves
the same way from the default row as in the paper (sign of the difference).

Outputs in ``--out``: ``ablations.md``, ``ablations.json`` (settings, every row's harness summary, the
tables), ``ablations.png``, the harness's ``commands.txt``, ``logs/`` and ``runs/<method>/seed<S>/``.
"""

from __future__ import annotations

import datetime as dt
import json
import logging
import math
import os
import shlex
import sys
import textwrap
import time
from dataclasses import dataclass, field
from pathlib import Path

from lerobot_baat.benchmark import compare
from lerobot_baat.benchmark.compare.report import resumed_note
from lerobot_baat.benchmark.compare.settings import METHODS, tokenizer_overrides

logger = logging.getLogger("ablations_metaworld")
DEFAULT_ROW = "baat"


@dataclass(frozen=True)
class Row:
    method: str  # the harness method that trains it
    label: str
    paper: dict = field(default_factory=dict)  # the paper's numbers for this row (metric -> value)


@dataclass(frozen=True)
class Table:
    key: str  # V, VI, VII, VIII
    name: str
    title: str
    paper_label: str  # its \label in baat-paper.tex
    paper_setting: str
    rows: tuple[Row, ...]
    kind: str = "sr"  # "sr": policy / replay SR and MSE columns; "history": boundary-jump columns first
    note: str = ""


def _sr(mse: float, replay: float, policy: float) -> dict:
    return {"recon_mse": mse, "replay_sr": replay, "policy_sr": policy}


PAPER_NOALIGN = _sr(4.672e-4, 80.5, 70.2)
PAPER_BAAT = _sr(5.773e-4, 71.5, 79.0)
TABLES: dict[str, Table] = {
    "V": Table("V", "alignment", "Alignment weight lambda_align", "tab:alignment", "LIBERO-All", (
        Row("baat_noalign", "0", PAPER_NOALIGN),
        Row("baat_align0p03", "0.03"),
        Row("baat", "0.1 (default)", PAPER_BAAT),
        Row("baat_align0p3", "0.3", _sr(9.186e-4, 65.5, 57.9)),
    ), note="The paper's grid is 0, 0.05, 0.1, 0.3, 0.5 (0.05: MSE 5.101e-4, replay 76.3, policy 73.0; 0.5: "
            "1.157e-2, 0.0, 0.0); this grid has 0.03 instead of 0.05, so that row has no paper number."),
    "VI": Table("VI", "pairing", "Pair construction", "tab:pairs", "LIBERO-All", (
        Row("baat_noalign", "none (the lambda 0 row)", PAPER_NOALIGN),
        Row("baat_pair_l2", "pointwise L2", _sr(1.051e-3, 64.6, 73.0)),
        Row("baat", "Soft-DTW (default)", PAPER_BAAT),
        Row("baat_pair_cross_task", "Soft-DTW, cross-task pairs only (ours)"),
    ), note="'none' is the lambda 0 tokenizer (no alignment term), shared with Table V; the last row is "
            "ours (pair_exclusion=task: pairs only across tasks, instead of across episodes)."),
    "VII": Table("VII", "decoder", "Decoder", "tab:decoders", "LIBERO-All", (
        Row("baat_dec_transformer", "transformer (single pass)", _sr(2.413e-4, 80.6, 69.4)),
        Row("baat", "diffusion (default)", PAPER_BAAT),
        Row("baat_dec_flow", "flow matching", _sr(2.444e-4, 82.4, 74.7)),
    ), note="Decoding uses the preset's num_inference_steps for diffusion and flow (cpu / smoke preset: 1)."),
    "VIII": Table("VIII", "history", "Decoder history", "tab:history-continuity", "real bimanual robot, offline", (
        Row("baat_nohistory", "without history", {"p50": 2.505, "p95": 6.359, "p99": 8.767, "mae": 0.4941}),
        Row("baat", "with history (default)", {"p50": 1.367, "p95": 3.203, "p99": 4.496, "mae": 0.2774}),
    ), kind="history", note="Boundary jumps are the tokenizer's offline diagnostic (metrics.json: held-out "
                            "episodes, windows every 16 steps decoded with the ground-truth previous action; raw "
                            "action units; MAE over the arm dims), as in the paper, not closed-loop jumps "
                            "(scripts/benchmark_boundary_jumps.py measures those on a trained policy)."),
}
TABLE_ALIASES = {t.name: k for k, t in TABLES.items()}
# Measured keys (per seed result of the harness) -> the paper's metric names.
SR_METRICS = (("policy_sr", "mean_success", 100.0), ("replay_sr", "replay_success_rate", 100.0),
              ("recon_mse", "tokenizer_recon_mse", 1.0))
HISTORY_METRICS = (("p50", "tokenizer_boundary_jump_p50", 1.0), ("p95", "tokenizer_boundary_jump_p95", 1.0),
                   ("p99", "tokenizer_boundary_jump_p99", 1.0), ("mae", "tokenizer_mae_residual_dims", 1.0))


def parse_tables(text: str) -> list[str]:
    """``"V,VI"`` (or the names ``alignment,pairing,decoder,history``) -> table keys in paper order; a
    ValueError naming ``--tables`` otherwise."""
    keys = []
    for item in (x.strip() for x in str(text).split(",")):
        if not item:
            continue
        key = TABLE_ALIASES.get(item.lower(), item.upper())
        if key not in TABLES:
            raise ValueError(f"--tables: expected a comma list among {list(TABLES)} (or {list(TABLE_ALIASES)}), "
                             f"got {item!r} in {text!r}")
        if key not in keys:
            keys.append(key)
    if not keys:
        raise ValueError(f"--tables: expected at least one of {list(TABLES)}, got {text!r}")
    return sorted(keys, key=list(TABLES).index)


def table_methods(keys: list[str]) -> list[str]:
    """Every harness method the tables need, each once (a row shared by tables is trained once)."""
    methods: list[str] = []
    for key in keys:
        for row in TABLES[key].rows:
            if row.method not in methods:
                methods.append(row.method)
    return methods


def build_parser():
    p = compare.build_parser()
    p.description = __doc__.splitlines()[0]
    p.add_argument("--tables", default=",".join(TABLES), help=f"comma list among {list(TABLES)} (default: all)")
    return p


# ------------------------------------------------------------------------------------------------ tables
def _mean(values: list[float]) -> float | None:
    values = [v for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return sum(values) / len(values) if values else None


def measured(entry: dict, metrics) -> dict:
    """A row's measured numbers: the mean over its training seeds of each harness result key."""
    runs = list((entry or {}).get("per_seed", {}).values())
    return {name: (None if (m := _mean([r.get(key) for r in runs])) is None else m * scale)
            for name, key, scale in metrics}


def direction(ours: float | None, ours_ref: float | None, paper: float | None, paper_ref: float | None) -> str | None:
    """Whether a row moves from the default row the same way as in the paper: "same", "opposite", "tie"
    (either difference is 0) or None (a number is missing)."""
    if None in (ours, ours_ref, paper, paper_ref):
        return None
    a, b = ours - ours_ref, paper - paper_ref
    if a == 0 or b == 0:
        return "tie"
    return "same" if (a > 0) == (b > 0) else "opposite"


def changed_flags(method: str) -> list[str]:
    """The row's tokenizer flags that the default row's command does not have (none for the default row)."""
    ref = set(tokenizer_overrides(DEFAULT_ROW))
    return [f for f in tokenizer_overrides(method) if f not in ref]


def build_tables(keys: list[str], methods: dict) -> dict:
    """Per table: its rows with measured and paper numbers and the direction check against the default row."""
    out = {}
    for key in keys:
        t = TABLES[key]
        metrics = HISTORY_METRICS if t.kind == "history" else SR_METRICS
        extra = SR_METRICS[:2] if t.kind == "history" else HISTORY_METRICS
        ref = next(r for r in t.rows if r.method == DEFAULT_ROW)
        ref_ours = measured(methods.get(DEFAULT_ROW), metrics)
        rows = []
        for r in t.rows:
            ours = measured(methods.get(r.method), metrics)
            row = {
                "method": r.method, "label": r.label, "tokenizer_flags": changed_flags(r.method),
                "ours": ours, "paper": {name: r.paper.get(name) for name, _, _ in metrics},
                "extra": measured(methods.get(r.method), extra),
                "seeds": len((methods.get(r.method) or {}).get("per_seed", {})),
                "failed": (methods.get(r.method) or {}).get("failed", {}),
            }
            if r.method != DEFAULT_ROW:
                row["direction"] = {name: direction(ours[name], ref_ours[name], r.paper.get(name), ref.paper.get(name))
                                    for name, _, _ in metrics}
            rows.append(row)
        out[key] = {"title": t.title, "name": t.name, "paper_label": t.paper_label, "paper_setting": t.paper_setting,
                    "kind": t.kind, "note": t.note, "rows": rows}
    return out


def _fmt(value: float | None, name: str) -> str:
    if value is None:
        return "-"
    if name == "recon_mse":
        return f"{value:.3g}"
    return f"{value:.1f}" if name.endswith("_sr") else f"{value:.3g}"


COLUMN_TITLES = {"policy_sr": "policy SR (%)", "replay_sr": "replay SR (%)", "recon_mse": "recon MSE",
                 "p50": "jump p50", "p95": "jump p95", "p99": "jump p99", "mae": "arm MAE"}


def render_markdown(doc: dict) -> str:
    meta = doc["settings"]
    seeds = meta["seeds"]
    seed_note = "one seed" if len(seeds) == 1 else f"{len(seeds)} seeds (mean)"
    lines = [
        f"# BAAT ablations, {meta.get('embodiment', 'metaworld')} `{meta['tasks']}` (`{meta['preset']}` preset, {seed_note})", "",
        (f"- dataset: `{meta['repo_id']}` ({meta['dataset_root']}); evaluation: {len(meta['task_names'])} task(s) x "
         f"{meta['eval_episodes']} episodes, lerobot-eval seeds {meta['eval_seeds'][0]}..{meta['eval_seeds'][-1]}"),
        (f"- every row: {meta['steps']} policy steps at batch {meta['batch_size']}, tokenizer preset "
         f"{meta.get('tokenizer_config')}" + (f" at {meta['tokenizer_steps']} steps" if meta.get("tokenizer_steps") else "")
         + f", training seed(s) {', '.join(map(str, seeds))} ({seed_note}), replay SR on up to "
         f"{meta['replay_episodes_per_task']} demos per task"),
        f"- started {meta.get('started', '-')}, total wall time {compare.fmt_s(meta.get('total_wall_s'))}{resumed_note(meta)}",
        ("- 'paper': the paper's number for the row (other data: LIBERO-All for V-VII, a real robot for VIII), so "
         "only directions compare; 'same dir.': whether the row moves from the default row the same way as in the "
         "paper (sign of the difference), '-' where either number is missing."), "",
    ]
    for key, t in doc["tables"].items():
        names = [n for n, _, _ in (HISTORY_METRICS if t["kind"] == "history" else SR_METRICS)]
        extra = [n for n, _, _ in (SR_METRICS[:2] if t["kind"] == "history" else HISTORY_METRICS[:3])]
        lines += [f"## Table {key}: {t['title']} ({seed_note}; paper: `{t['paper_label']}`, {t['paper_setting']})", ""]
        head = ["row", "tokenizer flags"]
        for n in names:
            head += [COLUMN_TITLES[n], "paper"]
        head += ["same dir. (" + "/".join(names) + ")"] + [COLUMN_TITLES[n] for n in extra]
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * 2 + "---:|" * (2 * len(names)) + ":-:|" + "---:|" * len(extra)]
        for r in t["rows"]:
            flags = " ".join(f"`{f}`" for f in r["tokenizer_flags"]) or "(the preset)"
            cells = [r["label"] + (" **failed**" if r["failed"] else ""), flags]
            for n in names:
                cells += [_fmt(r["ours"].get(n), n), _fmt(r["paper"].get(n), n)]
            d = r.get("direction")
            cells.append("default" if d is None else "/".join({"same": "yes", "opposite": "no", "tie": "tie"}.get(d[n], "-")
                                                              for n in names))
            cells += [_fmt(r["extra"].get(n), n) for n in extra]
            lines.append("| " + " | ".join(cells) + " |")
        if t["note"]:
            lines += ["", t["note"]]
        lines.append("")
    lines += ["Commands: commands.txt; per-row harness summaries: ablations.json (`methods`).", ""]
    return "\n".join(lines)


def write_plot(doc: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tables = doc["tables"]
    fig, axes = plt.subplots(1, len(tables), figsize=(4.2 * len(tables), 4), squeeze=False)
    for ax, (key, t) in zip(axes[0], tables.items(), strict=True):
        rows = t["rows"]
        x = list(range(len(rows)))
        if t["kind"] == "history":  # unitless: each row's p95 and MAE over the default row's
            ref = next(r for r in rows if r["method"] == DEFAULT_ROW)
            series = []
            for name in ("p95", "mae"):
                for src, hatch in (("ours", None), ("paper", "//")):
                    base = ref[src].get(name)
                    series.append((f"{name} {src}", [None if base in (None, 0) or r[src].get(name) is None
                                                     else r[src][name] / base for r in rows], hatch))
            ax.set_ylabel("ratio to the with-history row")
        else:
            series = [("policy SR ours", [r["ours"].get("policy_sr") for r in rows], None),
                      ("policy SR paper", [r["paper"].get("policy_sr") for r in rows], "//"),
                      ("replay SR ours", [r["ours"].get("replay_sr") for r in rows], None)]
            ax.set_ylabel("success (%)")
            ax.set_ylim(0, 100)
        width = 0.8 / len(series)
        for i, (label, values, hatch) in enumerate(series):
            ax.bar([xi - 0.4 + width * (i + 0.5) for xi in x], [0 if v is None else v for v in values], width,
                   label=label, hatch=hatch, alpha=0.85)
        ax.set_xticks(x, [textwrap.fill(r["label"], 14) for r in rows], fontsize=7)
        ax.set_title(f"Table {key}: {t['title']}", fontsize=9)
        ax.legend(fontsize=6)
    seeds = doc["settings"]["seeds"]
    fig.suptitle(f"BAAT ablations on {doc['settings']['tasks']} ({doc['settings']['preset']} preset, "
                 f"{'one seed' if len(seeds) == 1 else f'{len(seeds)} seeds'})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_outputs(doc: dict, out: Path) -> None:
    """ablations.json / .md / .png from a result document (settings, methods, tables)."""
    (out / "ablations.json").write_text(json.dumps(doc, indent=2))
    (out / "ablations.md").write_text(render_markdown(doc))
    write_plot(doc, out / "ablations.png")


# -------------------------------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    args = build_parser().parse_args(argv)
    keys = parse_tables(args.tables)
    if args.methods is not None:
        raise ValueError("--methods: not used by the ablations (their rows come from --tables), got "
                         f"{args.methods!r}")
    methods = table_methods(keys)
    bad = [m for m in methods if METHODS[m].align_weight is None]
    assert not bad, bad  # every row is trained from the BAAT tokenizer preset
    args.methods = ",".join(methods)
    s = compare.resolve_settings(args)
    dataset = compare.check_eval_seeds(s)
    env, commands = compare.start_output(s.out, s.resume)
    pipelines = compare.build_pipelines(s)  # each row's replay stage (--replay-episodes-per-task) included
    logger.info("Tables %s: %d row(s) %s x seeds %s -> %s", ",".join(keys), len(methods), methods, s.seeds, s.out)
    if s.dry_run:
        for p in pipelines:
            for st in p.stages:
                print(f"# {p.label} {st.name}\n{shlex.join(st.cmd)}")
    started = dt.datetime.now().isoformat(timespec="seconds")
    load_start = [round(x, 2) for x in os.getloadavg()]
    t0 = time.perf_counter()
    compare.run_pipelines([(s, p) for p in pipelines], s.jobs, env, commands, "ablations", dry_run=s.dry_run)
    if s.dry_run:
        return 0
    summary = compare.summarize(s, pipelines)
    doc = {
        "settings": {
            "embodiment": s.embodiment.name, "preset": s.preset, "repo_id": s.repo_id,
            "dataset_root": str(s.dataset_root), "tasks": s.tasks, "task_names": s.task_names, "seeds": s.seeds,
            "steps": s.steps, "batch_size": s.batch_size, "tokenizer_steps": s.tokenizer_steps,
            "tokenizer_config": str(s.tokenizer_config), "eval_episodes": s.eval_episodes,
            "eval_seeds": s.eval_seeds, "episode_length": s.episode_length, "lrs": s.lrs, "jobs": s.jobs,
            "replay_episodes_per_task": args.replay_episodes_per_task, "tables": keys, "dataset": dataset,
            "machine": compare.machine_info(), "started": started, "load_start": load_start,
            "total_wall_s": time.perf_counter() - t0,
            "reused_stages": sum(len(p.reused) for p in pipelines), "num_stages": sum(len(p.stages) for p in pipelines),
        },
        "methods": summary,
        "tables": build_tables(keys, summary),
    }
    write_outputs(doc, s.out)
    print((s.out / "ablations.md").read_text())
    return compare.exit_status(pipelines)


if __name__ == "__main__":
    sys.exit(main())
