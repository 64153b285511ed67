"""The comparison's report: comparison.json / .md / .png and the per-task tables."""


from __future__ import annotations

import logging
import os
import platform
from pathlib import Path

from lerobot_baat.benchmark.closed_loop import binomial_se
from lerobot_baat.benchmark.compare.commands import Pipeline, warmup
from lerobot_baat.benchmark.compare.settings import DEFAULT_WARMUP, METHODS, Settings, is_fitted, recipe

logger = logging.getLogger("compare_metaworld")

def cpu_model() -> str:
    """The CPU's model name (Linux: /proc/cpuinfo), else platform's processor: two runs of the same venv on
    different hosts can differ in their last bits and in speed, so the report names the host's CPU."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:  # pragma: no cover - not Linux
        pass
    return platform.processor() or platform.machine()


def machine_info() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    import torch

    def installed(name: str) -> str:
        try:
            return version(name)
        except PackageNotFoundError:  # pragma: no cover - metadata missing
            return "?"

    return {
        "platform": platform.platform(), "processor": platform.processor() or platform.machine(),
        "cpu_model": cpu_model(), "cpus": os.cpu_count(), "torch": torch.__version__,
        "lerobot": installed("lerobot"), "numpy": installed("numpy"), "mujoco": installed("mujoco"),
        "python": platform.python_version(),
    }


def machine_line(m: dict) -> str:
    """The machine as the reports print it (older outputs lack the CPU model and numpy / mujoco versions)."""
    return (f"{m['processor']} ({m.get('cpu_model', '?')}), {m['cpus']} CPUs, torch {m['torch']}, lerobot "
            f"{m['lerobot']}, numpy {m.get('numpy', '?')}, mujoco {m.get('mujoco', '?')}")


def summarize(s: Settings, pipelines: list[Pipeline]) -> dict:
    methods = {}
    for method in s.methods:
        runs = [p for p in pipelines if p.method == method]
        ok = [p for p in runs if p.error is None]
        lr_key = recipe(method)
        entry = {
            "lr": s.lrs[lr_key], "steps": s.steps, "batch_size": s.batch_size,
            "warmup_steps": warmup(lr_key, s.steps) if lr_key in DEFAULT_WARMUP else None,
            "per_seed": {str(p.seed): p.result for p in ok},
            "failed": {str(p.seed): p.error for p in runs if p.error is not None},
        }
        m = METHODS[method]
        if m.align_weight is not None:
            entry["align_weight"] = m.align_weight
        if m.pipeline == "baat" and is_fitted(m.tokenizer_type):
            entry["tokenizer_type"] = m.tokenizer_type
        if m.pipeline == "schedule":
            entry["evaluates"] = {"checkpoint_of": m.base, "policy_flags": m.policy}
        if ok:
            means = [p.result["mean_success"] for p in ok]
            entry["mean_success"] = sum(means) / len(means)
            entry["std_success"] = (sum((m - entry["mean_success"]) ** 2 for m in means) / len(means)) ** 0.5
            entry["episodes"] = sum(v["n_episodes"] for p in ok for v in p.result["per_task"].values())
            entry["binomial_se"] = binomial_se(round(entry["mean_success"] * entry["episodes"]), entry["episodes"])
            for key in ("train_wall_s", "tokenizer_wall_s", "policy_train_wall_s", "eval_wall_s", "tokenizer_cpu_s",
                        "policy_train_cpu_s", "eval_cpu_s", "update_s_per_step", "data_s_per_step",
                        "eval_s_per_episode", "last_logged_loss", "chunk_latency_ms", "step_latency_ms",
                        *TOKENIZER_COLUMNS):
                vals = [p.result[key] for p in ok if p.result.get(key) is not None]
                entry[key] = sum(vals) / len(vals) if vals else None
            entry["num_total_params"] = ok[0].result.get("num_total_params")
            entry["num_learnable_params"] = ok[0].result.get("num_learnable_params")
            tasks = ok[0].result["per_task"]
            entry["per_task_mean"] = {t: sum(p.result["per_task"][t]["success_rate"] for p in ok) / len(ok) for t in tasks}
        methods[method] = entry
    add_paired(methods)
    return methods


# Each method's paired difference is taken against each of these that ran (itself excepted): BAAT as its preset
# evaluates it, and BAAT at the two schedules compared (the paper's 16 of 20 and every step, its best measured,
# docs/benchmarks.md), whichever of them is not the preset's own (that schedule row is left out, the preset's
# baat row is it); and the one-step MLP floor, the policy every chunked row has to beat on MetaWorld-state.
PAIRED_REFERENCES = ("baat", "baat_exec16", "baat_exec1", "mlp_bc")


def episode_successes(entry: dict, seed: str) -> dict[str, list[bool]]:
    """task -> per-episode successes of a summarized method at one training seed."""
    return {t: v["successes"] for t, v in entry["per_seed"][seed]["per_task"].items()}


def add_paired(methods: dict) -> None:
    """entry["paired_vs_<ref>"] for each PAIRED_REFERENCES ref: the method minus ref over the same training seeds and
    evaluation episodes, pooled over the seeds (lerobot_baat.benchmark.report.paired_difference per seed, combined
    by combine_seeds: its fields at the top, plus "seeds" and "across_seeds"), for every method that shares a seed
    with ref."""
    from lerobot_baat.benchmark.report import combine_seeds, paired_difference

    for ref_name in PAIRED_REFERENCES:
        ref = methods.get(ref_name, {})
        for method, e in methods.items():
            if method == ref_name or "mean_success" not in e or "mean_success" not in ref:
                continue
            seeds = [s for s in e["per_seed"] if s in ref["per_seed"]]
            if not seeds or any("successes" not in v for m in (e, ref) for s in seeds
                                for v in m["per_seed"][s]["per_task"].values()):
                continue  # results from before per-episode successes were kept
            combined = combine_seeds({s: paired_difference(episode_successes(e, s), episode_successes(ref, s)) for s in seeds})
            e[f"paired_vs_{ref_name}"] = {"seeds": seeds, **combined["pooled"], "across_seeds": combined["across_seeds"]}


# The tokenizer table's numeric columns (per-seed result keys, mean over the seeds that have them).
TOKENIZER_COLUMNS = ("tokenizer_recon_mse", "tokenizer_mae_raw", "replay_success_rate", "replay_success_rate_tail",
                     "tokenizer_tokens_per_chunk", "tokenizer_labels_per_chunk", "tokenizer_malformed_rate")


def resumed_note(meta: dict) -> str:
    """What a --resume invocation's wall time covers: the stages it ran, not the ones it reused."""
    reused, total = meta.get("reused_stages", 0), meta.get("num_stages", 0)
    return f" for this invocation (--resume: {reused} of {total} stages reused from earlier ones)" if reused else ""


def fmt_s(x: float | None) -> str:
    if x is None:
        return "-"
    return f"{x:.0f} s" if x < 120 else f"{x / 60:.1f} min"


def fmt_num(entry: dict, key: str, digits: int) -> str:
    return "-" if entry.get(key) is None else f"{entry[key]:.{digits}f}"


def fmt_params(n: int | None) -> str:
    return "-" if n is None else (f"{n / 1e6:.2f}M" if n >= 1e5 else f"{n / 1e3:.0f}k")


def write_markdown(s: Settings, doc: dict, path: Path) -> None:
    meta, methods = doc["settings"], doc["methods"]
    eps = meta["dataset"]["episodes_per_task"]
    n_eps = sum(eps.values())
    lines = [
        f"# {s.embodiment.title} comparison (`{s.preset}` preset)", "",
        (
            f"- dataset: `{s.repo_id}` ({s.dataset_root}): {n_eps} demonstrations, "
            f"{min(eps.values()) if eps else 0}-{max(eps.values()) if eps else 0} per task, "
            f"recorded with seeds {meta['dataset']['recorded_seed_range']}"
        ),
        (
            f"- evaluation: `{s.tasks}` ({len(s.task_names)} tasks) x {s.eval_episodes} episodes per task with "
            f"lerobot-eval, seeds {s.eval_seeds[0]}..{s.eval_seeds[0] + s.eval_episodes - 1} (disjoint from the "
            f"demonstrations), episode length {s.episode_length or s.embodiment.episode_length}"
        ),
        (
            f"- training: {s.steps} policy steps at batch {s.batch_size} for every method (BAAT's tokenizer steps "
            f"come on top, in its train time), training seeds {', '.join(map(str, s.seeds))}, num_workers "
            f"{s.num_workers}, {s.jobs} pipeline(s) at a time, 1 torch thread per process"
        ),
        (
            f"- machine: {machine_line(meta['machine'])}; load average at start "
            f"{meta['load_start']}, end {meta['load_end']}"
        ),
        f"- started {meta['started']}, total wall time {fmt_s(meta['total_wall_s'])}{resumed_note(meta)}",
    ]
    if meta["reused_tokenizers"]:
        lines.append(f"- reused tokenizers (not trained here, their cost not counted): {meta['reused_tokenizers']}")
    for method in (m for m in s.methods if METHODS[m].pipeline == "baat" and is_fitted(METHODS[m].tokenizer_type)):
        line = (f"- {method} tokenizer: kind `{METHODS[method].tokenizer_type}`, fitted by lerobot-baat-train-tokenizer "
                "with its defaults (no BAAT preset, no tokenizer steps)")
        rows = [r for r in methods.get(method, {}).get("per_seed", {}).values() if r.get("tokenizer_tokens_p99") is not None]
        if rows:
            line += "; held-out " + ", ".join(
                f"{r['tokenizer_tokens_per_chunk']:.1f} tokens per chunk (p99 {r['tokenizer_tokens_p99']:g}), "
                f"{100 * r['tokenizer_malformed_rate']:.2f} percent malformed decodes" for r in rows)
        lines.append(line)
    for kind, config_path in meta.get("type_tokenizer_configs", {}).items():
        lines.append(f"- {kind} tokenizer: {config_path}" + (f", {s.tokenizer_steps} steps" if s.tokenizer_steps else "")
                     + (f", lr {s.lr_tokenizer:g}" if s.lr_tokenizer else ""))
    if meta["tokenizer_config"]:
        lines.append(f"- BAAT tokenizer: {meta['tokenizer_config']}"
                     + (f", {s.tokenizer_steps} steps" if s.tokenizer_steps else "")
                     + (f", lr {s.lr_tokenizer:g}" if s.lr_tokenizer else ""))
    lines += [
        "",
        ("| method | mean success (%) ± binomial SE | per seed (%) | params | train wall | eval wall | steps | batch "
         "| lr |"),
        "|---|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for method, e in methods.items():
        if "mean_success" not in e:
            lines.append(f"| {method} | failed | - | - | - | - | {e['steps']} | {e['batch_size']} | {e['lr']:g} |")
            continue
        per_seed = ", ".join(f"{100 * r['mean_success']:.1f}" for r in e["per_seed"].values())
        mean = f"{100 * e['mean_success']:.1f} ± {100 * e['binomial_se']:.1f} ({e['episodes']} episodes)"
        train = fmt_s(e["train_wall_s"])
        if e.get("tokenizer_wall_s"):
            train += f" (tokenizer {fmt_s(e['tokenizer_wall_s'])})"
        if "evaluates" in e:  # a schedule row: its base's checkpoint, no training of its own
            flags = " ".join(f"--policy.{k}={v}" for k, v in e["evaluates"]["policy_flags"].items())
            train = f"- ({e['evaluates']['checkpoint_of']}'s checkpoint, {flags})"
        lines.append(
            f"| {method} | {mean} | {per_seed} | {fmt_params(e['num_total_params'])} | {train} | {fmt_s(e['eval_wall_s'])} "
            f"| {e['steps']} | {e['batch_size']} | {e['lr']:g} |"
        )
    lines += paired_table(methods)
    failed = {m: e["failed"] for m, e in methods.items() if e["failed"]}
    if failed:
        lines += ["", "Failed runs (see logs/): " + "; ".join(f"{m} seeds {list(f)}" for m, f in failed.items())]
    lines += tokenizer_table(methods)
    lines += ["", (
        "Costs. Wall times grow with other load on the machine; CPU times (user + system of each command, "
        "1 torch thread) are what an idle core needs. Per step: lerobot-train's own log (model update / data "
        "loading, wall). Per episode: lerobot-eval's rollout time (wall). Latency (lerobot_baat.benchmark.latency, "
        "batch 1, 1 thread, the trained checkpoint with its processors on the dataset's observations, wall, so "
        "it grows with load too): a fresh chunk (the first step after a reset, median) and the mean per control "
        "step (replanning every n_action_steps)."
    ), "",
              ("| method | tokenizer CPU | train CPU | CPU s/step | update s/step | data s/step | eval CPU | eval s/episode "
               "| chunk latency (ms) | per step (ms) |"),
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for method, e in methods.items():
        if "mean_success" in e:
            lines.append(
                f"| {method} | {fmt_s(e.get('tokenizer_cpu_s') or None)} | {fmt_s(e.get('policy_train_cpu_s'))} "
                f"| {'-' if e.get('policy_train_cpu_s') is None else format(e['policy_train_cpu_s'] / e['steps'], '.3f')} "
                f"| {fmt_num(e, 'update_s_per_step', 3)} "
                f"| {fmt_num(e, 'data_s_per_step', 3)} | {fmt_s(e.get('eval_cpu_s'))} "
                f"| {fmt_num(e, 'eval_s_per_episode', 2)} | {fmt_num(e, 'chunk_latency_ms', 1)} "
                f"| {fmt_num(e, 'step_latency_ms', 2)} |"
            )
    lines += ["", "Per-task success rates: results.md / results.png. Commands: commands.txt.", ""]
    path.write_text("\n".join(lines))


def paired_table(methods: dict) -> list[str]:
    """Each method against each reference on the same evaluation episodes (add_paired), one table per reference."""
    from lerobot_baat.benchmark.report import across_seeds_text

    lines = []
    for ref in PAIRED_REFERENCES:
        key = f"paired_vs_{ref}"
        rows = [(m, e[key]) for m, e in methods.items() if key in e]
        if not rows:
            continue
        lines += ["", (
            f"Paired with {ref} (the same training seeds and evaluation episodes: lerobot-eval starts episode i of a "
            f"task from the same seed for every method, so each episode's own difficulty cancels): the difference in "
            f"points ± its paired standard error, the episodes only this method / only {ref} solved, McNemar's z "
            "(|z| > 2: unlikely by the evaluation episodes' chance). That counts the evaluation's noise only; across "
            "seeds: the mean of the per-seed differences ± their standard error, the spread between training seeds "
            "(two seeds or more), and the t-test's two-sided p that they average 0."
        ), "", f"| method | - {ref} (points) ± paired SE | only method / only {ref} | McNemar z | seeds | across seeds |",
            "|---|---:|---:|---:|---|---|"]
        for m, p in rows:
            lines.append(f"| {m} | {100 * p['difference']:+.1f} ± {100 * p['se']:.1f} ({p['episodes']} episodes) "
                         f"| {p['a_only']} / {p['b_only']} | {p['mcnemar_z']:+.2f} | {', '.join(p['seeds'])} "
                         f"| {across_seeds_text(p['across_seeds'])} |")
    return lines


def tokenizer_table(methods: dict) -> list[str]:
    """The methods with a tokenizer (BAAT's AR policy on each kind): what their tokens cost and keep."""
    rows = [(m, e) for m, e in methods.items() if "mean_success" in e and e.get("tokenizer_tokens_per_chunk")]
    if not rows:
        return []
    lines = ["", (
        "Tokenizers (mean over the training seeds). Recon MSE: held-out, in each kind's own normalized units "
        "(z-scores for baat, [-1, 1] ranges for bin / fast / oat), so compare kinds on the raw-unit MAE per action "
        "element (held-out windows). Replay SR: recorded demos whose tokenizer round trip (executed history) "
        "succeeds when replayed from their seeds, strict / within 8 more steps. Tokens per chunk: the AR policy's "
        "sequential steps (FAST: mean BPE tokens); labels per chunk: with the factors predicted in parallel. "
        "Malformed: FAST sequences that do not decode to a chunk (fixed-length kinds cannot be malformed)."
    ), "",
        ("| method | kind | recon MSE | MAE (raw) | replay SR (%) strict / +8 | tokens per chunk | labels per chunk "
         "| malformed (%) |"),
        "|---|---|---:|---:|---:|---:|---:|---:|"]
    for method, e in rows:
        kinds = {r.get("tokenizer_type", "baat") for r in e["per_seed"].values()}
        replay = "-" if e.get("replay_success_rate") is None else (
            f"{100 * e['replay_success_rate']:.1f} / "
            + ("-" if e.get("replay_success_rate_tail") is None else f"{100 * e['replay_success_rate_tail']:.1f}"))
        mse = e.get("tokenizer_recon_mse")  # 3 significant digits: a bin code's is ~1e-5
        malformed = "-" if e.get("tokenizer_malformed_rate") is None else f"{100 * e['tokenizer_malformed_rate']:.2f}"
        lines.append(
            f"| {method} | {', '.join(sorted(kinds))} | {'-' if mse is None else f'{mse:.3g}'} "
            f"| {fmt_num(e, 'tokenizer_mae_raw', 4)} | {replay} | {fmt_num(e, 'tokenizer_tokens_per_chunk', 1)} "
            f"| {fmt_num(e, 'tokenizer_labels_per_chunk', 1)} | {malformed} |")
    return lines


def write_plot(doc: dict, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = [m for m, e in doc["methods"].items() if "mean_success" in e]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    x = range(len(methods))
    means = [100 * doc["methods"][m]["mean_success"] for m in methods]
    ax1.bar(x, means, color="tab:blue", alpha=0.8)
    for i, m in enumerate(methods):
        seeds = [100 * r["mean_success"] for r in doc["methods"][m]["per_seed"].values()]
        ax1.scatter([i] * len(seeds), seeds, color="black", s=12, zorder=3)
        ax1.text(i, means[i] + 1, f"{means[i]:.1f}", ha="center", fontsize=8)
    ax1.set_xticks(list(x), methods, rotation=20)
    ax1.set_ylabel("mean success over tasks (%)")
    ax1.set_ylim(0, 100)
    ax1.set_title("success (dots: training seeds)")
    tok = [(doc["methods"][m].get("tokenizer_wall_s") or 0) / 60 for m in methods]
    pol = [(doc["methods"][m].get("policy_train_wall_s") or 0) / 60 for m in methods]
    ev = [(doc["methods"][m].get("eval_wall_s") or 0) / 60 for m in methods]
    ax2.bar(x, tok, label="tokenizer", color="tab:purple")
    ax2.bar(x, pol, bottom=tok, label="policy training", color="tab:orange")
    ax2.bar(x, ev, bottom=[a + b for a, b in zip(tok, pol, strict=True)], label="evaluation", color="tab:green")
    ax2.set_xticks(list(x), methods, rotation=20)
    ax2.set_ylabel("wall time per seed (min)")
    ax2.set_title("cost")
    ax2.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
