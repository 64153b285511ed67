#!/usr/bin/env python
"""Closed-loop boundary jumps of a trained BAAT policy, with the decoder's history on vs off.

    python scripts/benchmark_boundary_jumps.py --policy-path RUN/checkpoints/last/pretrained_model \\
        --dataset-root outputs/quickstart_cpu/data --repo-id local/metaworld_cpu \\
        --tasks reach-v3,drawer-open-v3,door-open-v3,button-press-v3 --episodes 2 --out outputs/jumps_mw

The dataset's recorder picks the env (``metaworld_state`` or ``aloha_state``, as in the comparison
harness); evaluation seeds ``--seed ..`` must be ones the demonstrations did not use. Each task runs
``--episodes`` episodes per history variant (``lerobot_baat.benchmark.closed_loop``: ``executed`` = history on, what
``select_action`` does; ``none`` = history off), replanning every ``--replan`` steps (default: the
policy's ``n_action_steps``). At every replanning but an episode's first chunk it records the jump
``|a_first(new chunk) - a_last(previous executed)|`` (Euclidean norm over the action dims), in raw units
and in the tokenizer's normalized units (its per-dim ``(a - loc) / scale``); next to it, the executed
step-to-step changes inside chunks, and the demonstrations' step-to-step changes ``|a_{t+1} - a_t|`` of
the same tasks, from the dataset. Reports p50 / p95 / p99 in ``jumps.md`` and ``jumps.json``.

Real-time chunking: ``--delay D`` (1 <= D <= H - replan) simulates an inference delay of D control steps
as LeRobot's RTC engine lives it (``closed_loop.run_episode_delayed``): while a chunk is computed the robot
executes D more actions of the previous chunk, and the new chunk takes over from its row D. The variants
are then ``--delay-variants`` (``off``: decoded as if there were no delay, history = the last executed
action; ``rtc``: LeRobot's call ``predict_action_chunk(obs, inference_delay=D, prev_chunk_left_over=P)``;
``rtc_executed``: the same with the last executed action as history), and the jump is
|a_first(new executed) - a_last(previous executed)| at every switch of chunk. ``--rtc-schedule``,
``--execution-horizon`` (LeRobot's ``RTCConfig``), ``--rtc-history`` and ``--decoder-steps`` set the
policy's RTC settings and decoder steps for the run.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np
import torch

from lerobot_baat.benchmark.closed_loop import (
    DELAY_VARIANTS,
    binomial_se,
    load_policy,
    parse_variants,
    run_episode,
    run_episode_delayed,
)
from lerobot_baat.policy.configuration_baat import RTC_HISTORY_MODES

logger = logging.getLogger("benchmark_boundary_jumps")
QUANTILES = (50, 95, 99)


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy-path", required=True, type=Path)
    p.add_argument("--dataset-root", required=True, type=Path)
    p.add_argument("--repo-id", required=True)
    p.add_argument("--tasks", default=None, help="comma list (default: the embodiment's default tasks)")
    p.add_argument("--episodes", type=int, default=2, help="episodes per task and variant")
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--episode-length", type=int, default=None, help="default: the env's")
    p.add_argument("--variants", default="executed,none")
    p.add_argument("--replan", type=int, default=None, help="steps executed per chunk (default n_action_steps)")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--delay", type=int, default=0, help="simulated inference delay in steps (0 = none)")
    p.add_argument("--delay-variants", default="off,rtc", help=f"with --delay: a comma list of {list(DELAY_VARIANTS)}")
    p.add_argument("--execution-horizon", type=int, default=10, help="LeRobot's RTCConfig.execution_horizon")
    p.add_argument("--rtc-schedule", default="LINEAR", help="LeRobot's RTCConfig.prefix_attention_schedule")
    p.add_argument("--rtc-history", default=None, choices=RTC_HISTORY_MODES,
                   help="the policy's rtc_history (default: the checkpoint's)")
    p.add_argument("--decoder-steps", type=int, default=None, help="decoder sampler steps (default: the checkpoint's)")
    args = p.parse_args(argv)
    try:
        if args.delay:
            args.variants = parse_variants(args.delay_variants, DELAY_VARIANTS, "--delay-variants")
        else:
            args.variants = parse_variants(args.variants)
    except ValueError as err:
        p.error(str(err))
    if args.episodes < 1 or (args.episode_length is not None and args.episode_length < 1):
        p.error("--episodes and --episode-length must be >= 1")
    if args.delay < 0 or args.execution_horizon < 1:
        p.error("--delay must be >= 0 and --execution-horizon >= 1")
    if args.rtc_schedule not in ("ZEROS", "ONES", "LINEAR", "EXP"):
        p.error(f"--rtc-schedule: expected ZEROS, ONES, LINEAR or EXP, got {args.rtc_schedule!r}")
    return args


def quantiles(values) -> dict:
    v = np.asarray(values, dtype=np.float64)
    out = {"n": int(v.size)}
    out.update({f"p{q}": (float(np.percentile(v, q)) if v.size else None) for q in QUANTILES})
    return out


def bootstrap_ci(episodes: list[list[float]], q: float, n_boot: int = 2000, seed: int = 0) -> list[float] | None:
    """90% interval of the q-th percentile of the pooled jumps, resampling whole episodes with replacement
    (jumps inside one episode are not independent)."""
    episodes = [np.asarray(e, dtype=np.float64) for e in episodes if len(e)]
    if not episodes:
        return None
    rng = np.random.default_rng(seed)
    stats = [np.percentile(np.concatenate([episodes[i] for i in rng.integers(0, len(episodes), len(episodes))]), q)
             for _ in range(n_boot)]
    return [float(np.percentile(stats, 5)), float(np.percentile(stats, 95))]


def paired_ratio_ci(a: list[list[float]], b: list[list[float]], q: float, n_boot: int = 2000,
                    seed: int = 0) -> list[float] | None:
    """90% interval of percentile_q(b) / percentile_q(a), resampling the same episodes for both (a[i] and
    b[i] are the jumps of one task and seed under two variants)."""
    if len(a) != len(b) or not a:
        return None
    rng = np.random.default_rng(seed)
    ratios = []
    for _ in range(n_boot):
        idx = rng.integers(0, len(a), len(a))
        va = np.concatenate([np.asarray(a[i], dtype=np.float64) for i in idx])
        vb = np.concatenate([np.asarray(b[i], dtype=np.float64) for i in idx])
        if va.size and vb.size and np.percentile(va, q) > 0:
            ratios.append(np.percentile(vb, q) / np.percentile(va, q))
    return [float(np.percentile(ratios, 5)), float(np.percentile(ratios, 95))] if ratios else None


def demo_step_changes(repo_id: str, root: Path, task_descriptions: set[str], loc: np.ndarray, scale: np.ndarray) -> dict:
    """|a_{t+1} - a_t| within each demonstration of the given tasks: {"raw": [...], "norm": [...], "episodes"}."""
    from lerobot.datasets import LeRobotDatasetMetadata

    from lerobot_baat.tokenizer.chunks import load_episode_actions

    meta = LeRobotDatasetMetadata(repo_id, root=root)
    task_ids = {int(meta.tasks.loc[d, "task_index"]) for d in task_descriptions if d in meta.tasks.index}
    if not task_ids:
        raise ValueError(f"{root}: none of the tasks {sorted(task_descriptions)} is in the dataset")
    data = load_episode_actions(repo_id, root=str(root))
    raw, norm, episodes = [], [], 0
    for _, s, e in data.episode_bounds():
        if int(data.task_index[s]) not in task_ids or e - s < 2:
            continue
        a = data.actions[s:e]
        raw.append(np.linalg.norm(np.diff(a, axis=0), axis=1))
        norm.append(np.linalg.norm(np.diff((a - loc) / scale, axis=0), axis=1))
        episodes += 1
    return {"raw": np.concatenate(raw), "norm": np.concatenate(norm), "episodes": episodes}


def rollout_jumps(env, policy, pre, seeds: list[int], variant: str, replan: int) -> dict:
    """Boundary jumps and within-chunk steps (raw and normalized) over the episodes, and success."""
    tok = policy.tokenizer
    jumps_raw, jumps_norm, successes = [], [], 0

    def on_chunk(chunk, last):
        if last is not None:  # an episode's first chunk has no previous action
            new = chunk[:, 0].to(last)
            jumps_raw.append(float(torch.linalg.vector_norm(new - last)))
            jumps_norm.append(float(torch.linalg.vector_norm(tok.normalize(new) - tok.normalize(last))))

    inside_raw, inside_norm = [], []
    scale = tok.action_scale.cpu().numpy()
    episode_jumps = []
    for seed in seeds:
        before = len(jumps_raw)
        r = run_episode(env, policy, pre, seed, variant, replan, on_chunk=on_chunk)
        episode_jumps.append(jumps_raw[before:])
        successes += r["success"]
        steps = np.diff(r["executed"], axis=0)  # step t -> t+1; those with t+1 = k * replan are boundaries
        inside = (np.arange(1, len(r["executed"])) % replan) != 0
        inside_raw.append(np.linalg.norm(steps[inside], axis=1))
        inside_norm.append(np.linalg.norm(steps[inside] / scale, axis=1))
    return {"jumps_raw": jumps_raw, "jumps_norm": jumps_norm, "inside_raw": np.concatenate(inside_raw).tolist(),
            "inside_norm": np.concatenate(inside_norm).tolist(), "successes": int(successes), "episodes": len(seeds),
            "episode_jumps_raw": episode_jumps}


def rollout_jumps_delayed(env, policy, pre, seeds: list[int], variant: str, replan: int, delay: int,
                          execution_horizon: int = 10) -> dict:
    """`rollout_jumps` under a simulated inference delay (`run_episode_delayed`): the jump at each switch
    of chunk is |first new executed - last previous executed|."""
    tok = policy.tokenizer
    jumps_raw, jumps_norm, successes = [], [], 0

    def on_junction(new, last):
        new = new.to(last)
        jumps_raw.append(float(torch.linalg.vector_norm(new - last)))
        jumps_norm.append(float(torch.linalg.vector_norm(tok.normalize(new) - tok.normalize(last))))

    inside_raw, inside_norm = [], []
    scale = tok.action_scale.cpu().numpy()
    episode_jumps = []
    for seed in seeds:
        before = len(jumps_raw)
        r = run_episode_delayed(env, policy, pre, seed, variant, replan, delay, execution_horizon, on_junction)
        episode_jumps.append(jumps_raw[before:])
        successes += r["success"]
        steps = np.diff(r["executed"], axis=0)  # step i-1 -> i is row i-1
        inside = np.ones(len(steps), dtype=bool)
        inside[[b - 1 for b in r["boundaries"]]] = False
        inside_raw.append(np.linalg.norm(steps[inside], axis=1))
        inside_norm.append(np.linalg.norm(steps[inside] / scale, axis=1))
    return {"jumps_raw": jumps_raw, "jumps_norm": jumps_norm, "inside_raw": np.concatenate(inside_raw).tolist(),
            "inside_norm": np.concatenate(inside_norm).tolist(), "successes": int(successes), "episodes": len(seeds),
            "episode_jumps_raw": episode_jumps}


def configure_rtc(policy, args) -> dict:
    """Put the run's RTC settings on the policy (as lerobot-rollout does) -> what was set, for the report."""
    from lerobot.configs import RTCAttentionSchedule
    from lerobot.policies.rtc.configuration_rtc import RTCConfig

    policy.config.rtc_config = RTCConfig(execution_horizon=args.execution_horizon,
                                         prefix_attention_schedule=RTCAttentionSchedule(args.rtc_schedule))
    if args.rtc_history is not None:
        policy.config.rtc_history = args.rtc_history
    if args.decoder_steps is not None:
        policy.config.decoder_inference_steps = args.decoder_steps
    return {"delay": args.delay, "execution_horizon": args.execution_horizon, "schedule": args.rtc_schedule,
            "rtc_history": policy.config.rtc_history, "decoder_steps": policy.config.decoder_inference_steps}


def fmt(q: dict) -> str:
    return " | ".join("-" if q[f"p{p}"] is None else f"{q[f'p{p}']:.3g}" for p in QUANTILES)


def main(argv=None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    args = parse_args(argv)
    torch.set_num_threads(1)
    from lerobot_baat.benchmark.embodiments import recorded_embodiment

    emb = recorded_embodiment(args.dataset_root, "--dataset-root")
    tasks = emb.task_list(args.tasks or emb.default_tasks, "--tasks")
    demo_seeds = {s for seeds in emb.load_recorded_seeds(args.dataset_root, include_dropped=True).values() for s in seeds}
    seeds = list(range(args.seed, args.seed + args.episodes))
    clash = sorted(demo_seeds.intersection(seeds))
    if clash:
        print(f"--seed: evaluation seeds {clash[:5]} were used by the demonstrations; pick others", file=sys.stderr)
        return 2
    policy, pre = load_policy(args.policy_path)
    replan = args.replan or policy.config.n_action_steps
    rtc = configure_rtc(policy, args)
    if args.delay and not 1 <= args.delay <= policy.config.chunk_size - replan:
        print(f"--delay must be in [1, H - replan = {policy.config.chunk_size - replan}]", file=sys.stderr)
        return 2
    episode_length = args.episode_length or emb.episode_length
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    pooled = {v: {"jumps_raw": [], "jumps_norm": [], "inside_raw": [], "inside_norm": [], "successes": 0,
                  "episodes": 0, "episode_jumps_raw": []} for v in args.variants}
    descriptions = set()
    for task in tasks:
        env = emb.env_class()(task=task, render_mode=None, episode_length=episode_length)
        descriptions.add(env.task_description)
        for variant in args.variants:
            t = time.perf_counter()
            if args.delay:
                res = rollout_jumps_delayed(env, policy, pre, seeds, variant, replan, args.delay,
                                            args.execution_horizon)
            else:
                res = rollout_jumps(env, policy, pre, seeds, variant, replan)
            for k, v in res.items():
                pooled[variant][k] += v
            logger.info("%s %s: %d/%d, %d replannings (%.0fs)", task, variant, res["successes"], res["episodes"],
                        len(res["jumps_raw"]), time.perf_counter() - t)
        env.close()
    tok = policy.tokenizer
    demos = demo_step_changes(args.repo_id, args.dataset_root, descriptions, tok.action_loc.cpu().numpy(),
                              tok.action_scale.cpu().numpy())
    report = {
        "date": time.strftime("%Y-%m-%d"), "policy_path": str(args.policy_path), "embodiment": emb.name,
        "tasks": tasks, "seeds": [seeds[0], seeds[-1]], "episode_length": episode_length, "replan": replan,
        "rtc": rtc,
        "norm": "Euclidean norm over the action dims; normalized = the tokenizer's (a - loc) / scale",
        "variants": {v: {"successes": r["successes"], "episodes": r["episodes"],
                         "success_se": binomial_se(r["successes"], r["episodes"]),
                         **{k: quantiles(r[k]) for k in ("jumps_raw", "jumps_norm", "inside_raw", "inside_norm")},
                         "jumps_raw_ci90": {f"p{q}": bootstrap_ci(r["episode_jumps_raw"], q) for q in (50, 95)}}
                     for v, r in pooled.items()},
        "demos": {"episodes": demos["episodes"], "steps_raw": quantiles(demos["raw"]), "steps_norm": quantiles(demos["norm"])},
    }
    ref = args.variants[0]
    for v in args.variants[1:]:
        report["variants"][v][f"jump_ratio_to_{ref}_ci90"] = {
            f"p{q}": paired_ratio_ci(pooled[ref]["episode_jumps_raw"], pooled[v]["episode_jumps_raw"], q)
            for q in (50, 95)}
    report["episode_jumps_raw"] = {v: r["episode_jumps_raw"] for v, r in pooled.items()}
    report["wall_s"] = round(time.perf_counter() - t0, 1)
    (args.out / "jumps.json").write_text(json.dumps(report, indent=1))
    name = {"executed": "history on (executed)", "none": "history off", "state_first": "state first",
            "state_all": "state as history", "off": f"delay {args.delay}, RTC off (history executed)",
            "rtc": f"delay {args.delay}, RTC on (LeRobot's call, history {rtc['rtc_history']})",
            "rtc_executed": f"delay {args.delay}, RTC on, history executed"}
    lines = [f"# Closed-loop boundary jumps ({report['date']})", "", f"policy: `{args.policy_path}`", "",
             f"{emb.title}: {', '.join(tasks)}; seeds {seeds[0]}-{seeds[-1]} per task and variant, "
             f"{episode_length}-step limit, replan every {replan} steps; {report['norm']}."
             + (f" Simulated inference delay {args.delay} steps; RTC schedule {rtc['schedule']}, execution "
                f"horizon {rtc['execution_horizon']}, decoder steps {rtc['decoder_steps'] or 'default'}."
                if args.delay else ""), "",
             "| what | n | raw p50 | raw p95 | raw p99 | norm p50 | norm p95 | norm p99 | success |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for v, r in report["variants"].items():
        sr = f"{r['successes']}/{r['episodes']}"
        lines.append(f"| jump at replanning, {name[v]} | {r['jumps_raw']['n']} | {fmt(r['jumps_raw'])} | "
                     f"{fmt(r['jumps_norm'])} | {sr} |")
        lines.append(f"| step inside chunks, {name[v]} | {r['inside_raw']['n']} | {fmt(r['inside_raw'])} | "
                     f"{fmt(r['inside_norm'])} | |")
    d = report["demos"]
    lines.append(f"| demonstrations' step, {d['episodes']} episodes of these tasks | {d['steps_raw']['n']} | "
                 f"{fmt(d['steps_raw'])} | {fmt(d['steps_norm'])} | |")
    lines += ["", ("Noise: 90% bootstrap intervals of the raw jump over episodes (whole episodes resampled), and "
                   "the success rate's binomial standard error:"), ""]
    for v, r in report["variants"].items():
        ci = r["jumps_raw_ci90"]
        iv = " / ".join("-" if ci[q] is None else f"[{ci[q][0]:.3g}, {ci[q][1]:.3g}]" for q in ("p50", "p95"))
        ratio = r.get(f"jump_ratio_to_{ref}_ci90")
        paired = "" if ratio is None else "; jump / " + name[ref] + " (paired): p50 / p95 " + " / ".join(
            "-" if ratio[q] is None else f"[{ratio[q][0]:.2f}, {ratio[q][1]:.2f}]" for q in ("p50", "p95"))
        lines.append(f"- {name[v]}: p50 / p95 {iv}; success {r['successes']}/{r['episodes']} "
                     f"+- {100 * r['success_se']:.0f} points{paired}")
    lines += ["", f"wall time {report['wall_s']:.0f} s"]
    (args.out / "jumps.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
