"""Running the pipelines: `--jobs` at a time, one log per command, commands.txt, CPU and wall times."""


from __future__ import annotations

import concurrent.futures as cf
import datetime as dt
import json
import logging
import os
import re
import shlex
import shutil
import subprocess
import threading
import time
from pathlib import Path

from tqdm import tqdm
from tqdm.contrib.logging import logging_redirect_tqdm

from lerobot_baat.benchmark.compare.commands import Pipeline, Stage, tokenizer_dir
from lerobot_baat.benchmark.compare.settings import AR_METHODS, LOG_NOISE, METHODS, REPO_ROOT, SUBPROCESS_ENV, Settings

logger = logging.getLogger("compare_metaworld")

class CommandLog:
    """commands.txt: every command, in launch order, with its working environment."""

    def __init__(self, path: Path, env: dict[str, str], append: bool = False):
        self.path = path
        self.lock = threading.Lock()
        header = " ".join(f"{k}={shlex.quote(v)}" for k, v in env.items())
        text = f"# environment of every command: {header}\n# cwd: {REPO_ROOT}\n"
        if append and path.exists():
            with path.open("a") as f:
                f.write(f"# --resume at {dt.datetime.now().isoformat(timespec='seconds')}\n{text}")
        else:
            path.write_text(text)

    def add(self, cmd: list[str], note: str) -> None:
        with self.lock, self.path.open("a") as f:
            f.write(f"# {note}\n{shlex.join(cmd)}\n")


def log_tail(path: Path, n: int = 40) -> str:
    lines = [ln for ln in path.read_text(errors="replace").splitlines() if not any(x in ln for x in LOG_NOISE)]
    return "\n".join(lines[-n:])


def run_stage(stage: Stage, env: dict[str, str], commands: CommandLog, tag: str) -> tuple[float, float]:
    """Run one command; (wall seconds, CPU seconds of the process).

    The CPU time (user + system, from ``wait4``) does not grow when other work shares the machine, so it
    is what budgets an idle machine; the wall time is what this run took."""
    commands.add(stage.cmd, f"{tag} {stage.name} (log: {stage.log.name})")
    start = time.perf_counter()
    with stage.log.open("w") as f:
        proc = subprocess.Popen(stage.cmd, cwd=REPO_ROOT, env=env, stdout=f, stderr=subprocess.STDOUT)
        _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise RuntimeError(f"{tag} {stage.name} failed (exit {proc.returncode}); log {stage.log}:\n{log_tail(stage.log)}")
    return wall, usage.ru_utime + usage.ru_stime


def stamp_path(run_dir: Path, stage: Stage) -> Path:
    """Where a finished stage records its command and times: ``run_dir/stages/<stage>.json``."""
    return run_dir / "stages" / f"{stage.name}.json"


def write_stamp(run_dir: Path, stage: Stage, wall: float, cpu: float) -> None:
    path = stamp_path(run_dir, stage)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"cmd": stage.cmd, "wall_s": wall, "cpu_s": cpu,
                               "finished": dt.datetime.now().isoformat(timespec="seconds")}, indent=2))
    tmp.replace(path)


def finished_stage(run_dir: Path, stage: Stage, tag: str) -> dict | None:
    """The stamp of a stage that finished in ``run_dir`` with this very command; None if it did not finish.
    A stage that finished with another command is an error: its outputs answer a different question."""
    path = stamp_path(run_dir, stage)
    if not path.is_file():
        return None
    done = json.loads(path.read_text())
    if done["cmd"] != stage.cmd:
        raise ValueError(
            f"--resume: {tag} {stage.name} finished in {run_dir} with another command ({path}); expected "
            f"{shlex.join(stage.cmd)!r}, got {shlex.join(done['cmd'])!r}; use a new --out"
        )
    return done


def clear_outputs(run_dir: Path, stage: Stage, tag: str) -> None:
    """Remove a stage's stamp and outputs before it runs again (a cut-off run's partial files, or outputs
    made from an earlier stage that has just been repeated)."""
    stamp_path(run_dir, stage).unlink(missing_ok=True)
    for path in stage.outputs:
        if not path.resolve().is_relative_to(run_dir.resolve()):
            raise ValueError(f"{tag} {stage.name}: expected outputs inside {run_dir}, got {path}")
        if path.exists():
            logger.warning("[%s] %s: removing the earlier %s", tag, stage.name, path)
            if path.is_dir():
                shutil.rmtree(path)
            else:
                path.unlink()


def run_stages(p: Pipeline, env: dict[str, str], commands: CommandLog, resume: bool, walls: dict[str, float],
               cpus: dict[str, float], bar: tqdm | None = None, inputs_changed: bool = False) -> None:
    """Run a pipeline's stages in order, filling ``walls`` / ``cpus`` (seconds per stage, as they finish).
    Each finished stage leaves a stamp; with ``resume``, the leading stages whose stamp has the same command
    are reused (their recorded times), and from the first stage that runs, every later one runs too (its
    inputs may have changed). ``inputs_changed``: what the first stage reads was just made anew (an
    evaluation row's checkpoint, retrained by its base), so every stage runs."""
    repeat = not resume or inputs_changed
    for stage in p.stages:
        done = None if repeat else finished_stage(p.run_dir, stage, p.label)
        if done is not None:
            walls[stage.name], cpus[stage.name] = done["wall_s"], done["cpu_s"]
            p.reused.append(stage.name)
            commands.add(stage.cmd, f"{p.label} {stage.name} (reused: finished {done['finished']})")
            logger.info("[%s] %s: reused (finished %s)", p.label, stage.name, done["finished"])
        else:
            if resume:
                clear_outputs(p.run_dir, stage, p.label)
            repeat = True
            logger.info("[%s] %s ...", p.label, stage.name)
            walls[stage.name], cpus[stage.name] = run_stage(stage, env, commands, p.label)
            write_stamp(p.run_dir, stage, walls[stage.name], cpus[stage.name])
            logger.info("[%s] %s done in %.0f s (%.0f s CPU)", p.label, stage.name, walls[stage.name], cpus[stage.name])
        if bar is not None:
            bar.update(1)


def parse_train_log(path: Path) -> dict:
    """Parameters and the per-step timings lerobot-train logs (update and data loading, seconds)."""
    text = path.read_text(errors="replace")
    out: dict = {}
    for key in ("num_learnable_params", "num_total_params"):
        m = re.search(rf"{key}=(\d+)", text)
        if m:
            out[key] = int(m.group(1))
    steps = [(float(u), float(d)) for u, d in re.findall(r"updt_s:([\d.]+) data_s:([\d.]+)", text)]
    if len(steps) > 1:
        steps = steps[1:]  # the first window includes the warm-up of the data pipeline
    if steps:
        out["update_s_per_step"] = sum(u for u, _ in steps) / len(steps)
        out["data_s_per_step"] = sum(d for _, d in steps) / len(steps)
    losses = re.findall(r" loss:([\d.eE+-]+)", text)
    if losses:
        out["last_logged_loss"] = float(losses[-1])
    return out


# A pipeline's result fields from its replay stage (replay_sr.json's replay_success_rate, n_episodes,
# ground_truth_replay_success_rate, replay_success_rate_tail).
REPLAY_FIELDS = ("replay_success_rate", "replay_episodes", "replay_ground_truth_success_rate", "replay_success_rate_tail")


def run_pipeline(p: Pipeline, s: Settings, env: dict[str, str], commands: CommandLog, bar: tqdm,
                 inputs_changed: bool = False) -> Pipeline:
    from lerobot_baat.benchmark.report import find_eval_info, load_eval_info

    tag = p.label
    walls: dict[str, float] = {}
    cpus: dict[str, float] = {}
    try:
        p.run_dir.mkdir(parents=True, exist_ok=True)
        run_stages(p, env, commands, s.resume, walls, cpus, bar, inputs_changed)
        per_task = load_eval_info(p.run_dir / "eval", s.tasks, s.embodiment)
        info = json.loads(find_eval_info(p.run_dir / "eval").read_text())["overall"]
        rates = [v["success_rate"] for v in per_task.values()]
        trained = "train" in walls  # a schedule row trains nothing: its training costs are its base's row's
        p.result = {
            "mean_success": sum(rates) / len(rates),
            "per_task": per_task,
            "tokenizer_wall_s": walls.get("tokenizer", 0.0) if trained else None,
            "policy_train_wall_s": walls.get("train"),
            "train_wall_s": walls.get("tokenizer", 0.0) + walls["train"] if trained else None,
            "eval_wall_s": walls["eval"],
            "tokenizer_cpu_s": cpus.get("tokenizer", 0.0) if trained else None,
            "policy_train_cpu_s": cpus.get("train"),
            "eval_cpu_s": cpus["eval"],
            "eval_rollout_s": info.get("eval_s"),
            "eval_episodes_total": info.get("n_episodes"),
            "eval_s_per_episode": info.get("eval_ep_s"),
            **(parse_train_log(next(st.log for st in p.stages if st.name == "train")) if trained else {}),
        }
        if p.method in AR_METHODS:
            tok_dir = tokenizer_dir(s, p.method, p.run_dir)
            p.result.update(tokenizer_result_fields(json.loads((tok_dir / "metrics.json").read_text()),
                                                    json.loads((tok_dir / "config.json").read_text())["config"]))
            p.result["tokenizer_path"] = str(tok_dir)
        if any(st.name == "replay" for st in p.stages):  # replay_stage's output
            replay = json.loads((p.run_dir / "replay_sr.json").read_text())
            p.result.update(zip(REPLAY_FIELDS, (replay["replay_success_rate"], replay["n_episodes"],
                                                replay["ground_truth_replay_success_rate"],
                                                replay.get("replay_success_rate_tail")), strict=True))
        if any(st.name == "latency" for st in p.stages):  # latency_stage's output
            latency = json.loads((p.run_dir / "latency.json").read_text())
            p.result["chunk_latency_ms"] = latency["chunk_ms"]
            p.result["step_latency_ms"] = latency["step_ms"]
            p.result["latency_load_avg"] = latency["load_avg"]
        logger.info("[%s] mean success %.1f%%", tag, 100 * p.result["mean_success"])
    except Exception as err:  # noqa: BLE001  (keep the other pipelines going; reported in the table)
        p.error = str(err)
        logger.error("[%s] %s", tag, err)
        bar.update(len(p.stages) - len(walls))
    return p


def tokenizer_result_fields(metrics: dict, config: dict) -> dict:
    """The tokenizer's numbers a result row keeps, from its metrics.json and config.json ("config"): its
    held-out MSE (in its kind's normalized units) and mean absolute error per action element (raw units, so
    comparable across kinds), its tokens per chunk (AR steps: the slots, or for FAST the mean BPE tokens,
    with their p99 and the share of malformed decodes, metrics.json "fast") and labels per chunk (steps x
    factors predicted in parallel)."""
    from lerobot_baat.tokenizer.config import TokenizerConfig

    tcfg = TokenizerConfig.from_dict(config)
    out = {"tokenizer_type": tcfg.type, "tokenizer_recon_mse": metrics.get("recon_mse_normalized")}
    boundary = metrics.get("boundary") or {}
    if boundary.get("mae_per_dim"):
        out["tokenizer_mae_raw"] = sum(boundary["mae_per_dim"]) / len(boundary["mae_per_dim"])
    out["tokenizer_tokens_per_chunk"] = float(tcfg.num_slots)
    out["tokenizer_labels_per_chunk"] = float(tcfg.num_slots * tcfg.num_factors)
    # Offline boundary jumps (eq. 7, raw units, held-out episodes, ground-truth history) and the arm MAE.
    for key in ("boundary_jump_p50", "boundary_jump_p95", "boundary_jump_p99", "boundary_jump_gt_p95",
                "mae_residual_dims", "num_boundaries"):
        if boundary.get(key) is not None:
            out[f"tokenizer_{key}"] = boundary[key]
    fast = metrics.get("fast")
    if fast:  # variable length: one factor per token, up to num_slots tokens
        out["tokenizer_tokens_per_chunk"] = out["tokenizer_labels_per_chunk"] = fast["tokens_per_chunk"]["mean"]
        out["tokenizer_tokens_p99"] = fast["tokens_per_chunk"]["p99"]
        out["tokenizer_malformed_rate"] = fast["malformed_rate"]
    return out


def start_output(out: Path, resume: bool = False) -> tuple[dict[str, str], CommandLog]:
    """Create ``out`` and ``out/logs`` (with ``resume``, they may exist: commands.txt is appended to); the
    subprocesses' environment and the commands.txt log."""
    out.mkdir(parents=True, exist_ok=resume)
    (out / "logs").mkdir(exist_ok=resume)
    env = {**os.environ, **SUBPROCESS_ENV}
    env.setdefault("MUJOCO_GL", "egl")
    return env, CommandLog(out / "commands.txt", {**SUBPROCESS_ENV, "MUJOCO_GL": env["MUJOCO_GL"]}, append=resume)


def groups(runs: list[tuple[Settings, Pipeline]]) -> list[list[tuple[Settings, Pipeline]]]:
    """The runs as jobs: each pipeline that trains on its own, followed by the pipelines that need it
    (``Pipeline.base``, same settings and seed: a schedule row evaluates its checkpoint, a policy-side row trains
    on its tokenizer), and by those that need them in turn: none starts before what it needs has finished."""
    out, index = [], {}
    for sp in runs:
        s, p = sp
        if p.base is None:
            index[(id(s), p.method, p.seed)] = len(out)
            out.append([sp])
    waiting = [sp for sp in runs if sp[1].base is not None]
    while waiting:
        ready = [(s, p) for s, p in waiting if (id(s), p.base, p.seed) in index]
        if not ready:
            s, p = waiting[0]
            raise ValueError(f"{p.label}: needs {p.base}'s run of seed {p.seed}, which is not run here")
        for s, p in ready:
            job = index[(id(s), p.base, p.seed)]
            out[job].append((s, p))
            index[(id(s), p.method, p.seed)] = job
        waiting = [sp for sp in waiting if sp not in ready]
    return out


def run_group(group: list[tuple[Settings, Pipeline]], env: dict[str, str], commands: CommandLog, bar: tqdm) -> None:
    """A pipeline, then those that need it or each other (``groups``): each marked failed if what it needs failed,
    and run anew under --resume when what it needs trained anew."""
    (s, head), *followers = group
    run_pipeline(head, s, env, commands, bar)
    done = {head.method: head}
    for fs, f in followers:
        base = done[f.base]
        done[f.method] = f
        schedule = METHODS[f.method].pipeline == "schedule"
        if base.error is not None:
            f.error = f"needs the {'checkpoint' if schedule else 'tokenizer'} of {base.label}, which failed"
            logger.error("[%s] %s", f.label, f.error)
            bar.update(len(f.stages))
            continue
        run_pipeline(f, fs, env, commands, bar, inputs_changed="train" not in base.reused)
        if schedule:  # the base's checkpoint: its parameters
            f.result.update({k: base.result[k] for k in ("num_total_params", "num_learnable_params") if k in base.result})


def run_pipelines(runs: list[tuple[Settings, Pipeline]], jobs: int, env: dict[str, str], commands: CommandLog,
                  desc: str, dry_run: bool = False) -> None:
    """Run every (settings, pipeline) pair, ``jobs`` at a time (an evaluation row in its base's job, after it:
    ``groups``), with one progress bar over their commands; with ``dry_run``, only write the commands to
    commands.txt (in the order they would run within each job)."""
    jobs_ = groups(runs)
    if dry_run:
        for group in jobs_:
            for _, p in group:
                for st in p.stages:
                    commands.add(st.cmd, f"{p.label} {st.name} (dry run)")
        logger.info("Dry run: commands in %s", commands.path)
        return
    bar = tqdm(total=sum(len(p.stages) for _, p in runs), desc=desc, unit="cmd", dynamic_ncols=True)
    with logging_redirect_tqdm(), cf.ThreadPoolExecutor(max_workers=jobs) as pool:
        list(pool.map(lambda g: run_group(g, env, commands, bar), jobs_))
    bar.close()


def exit_status(pipelines: list[Pipeline]) -> int:
    """The command's exit status: 1, naming them, when a run failed (its error is in the report), else 0."""
    failed = [p for p in pipelines if p.error]
    if failed:
        logger.error("%d run(s) failed: %s", len(failed), [f"{p.method}/seed{p.seed}" for p in failed])
        return 1
    return 0
