#!/usr/bin/env python
"""The closed-loop ceiling of a BAAT checkpoint's tokens on MetaWorld-state, task by task.

    python scripts/ceiling_metaworld.py --policy-path RUN/checkpoints/last/pretrained_model \\
        --tasks mt50 --episodes 10 --seed 1000 --out outputs/ceiling \\
        --modes direct,expert,tokens,prefix,policy --prefix-k 0,1,2,4,8,16

At every replanning the scripted expert's next H actions are rolled out from the current simulator state
(the oracle chunk) and a mode turns them into the chunk executed (lerobot_baat.benchmark.ceiling): ``direct``
the expert as a controller (its own success), ``expert`` the oracle chunk itself (the same episodes action
for action: the check of the copy), ``tokens`` the oracle chunk through the checkpoint's tokenizer and
decoder with the executed history (a perfect token predictor), ``prefix_<k>`` the oracle's labels on the
first k slots and the policy's greedy AR after them, ``policy`` the checkpoint itself. Episode i of every
task starts from seed ``--seed + i``, as lerobot-eval's episode i, so the rows pair with the harness's
lerobot-eval rows of the same checkpoint episode by episode (``--eval-info`` adds that row and the check).

Resumable by task: each (mode, task) is written to ``OUT/episodes/<mode>/<task>.json`` when it finishes and
is not run again; ``OUT/run.json`` holds the settings, and a second run into the same ``--out`` with other
settings is refused. Separate processes may run separate ``--modes`` into one ``--out`` (one core each);
``--report-only`` rebuilds ``ceiling.md`` / ``ceiling.json`` from the files there.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from lerobot_baat.benchmark.ceiling import Mode, parse_modes, run_task
from lerobot_baat.benchmark.closed_loop import binomial_se
from lerobot_baat.benchmark.report import paired_difference

logger = logging.getLogger("ceiling_metaworld")
EPISODES_DIR = "episodes"
# (what it measures, row a, row b): paired differences a - b over the same episodes.
SPLITS = (("what the tokens lose", "direct", "tokens"), ("what the policy loses", "tokens", "policy"),
          ("copy check (0 when exact)", "direct", "expert"), ("lerobot-eval vs policy (0 when paired)", "lerobot_eval", "policy"))


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy-path", type=Path, default=None,
                   help="a lerobot-train checkpoint's pretrained_model dir (needed by tokens, prefix, policy)")
    p.add_argument("--tasks", default="mt50", help="MetaWorld task names, a comma list, mt10 / mt50 (default mt50)")
    p.add_argument("--episodes", type=int, default=10, help="episodes per task and mode (default 10)")
    p.add_argument("--seed", type=int, default=1000, help="episode i of a task starts from seed + i (lerobot-eval's --seed)")
    p.add_argument("--episode-length", type=int, default=500, help="steps before truncation (default 500, the harness's)")
    p.add_argument("--modes", default="direct,expert,tokens,prefix,policy",
                   help="comma list of direct, expert, tokens, prefix (one per --prefix-k), prefix_<k>, policy")
    p.add_argument("--prefix-k", default="0,1,2,4,8,16", help="the oracle's slots of the prefix modes (comma list)")
    p.add_argument("--replan", type=int, default=None,
                   help="actions executed per chunk (default: the checkpoint's n_action_steps, else 1)")
    p.add_argument("--horizon", type=int, default=20, help="chunk length of the expert mode without --policy-path")
    p.add_argument("--dataset-root", type=Path, default=None, help="the demonstrations: their seeds are refused")
    p.add_argument("--eval-info", type=Path, default=None,
                   help="a lerobot-eval output dir (or eval_info.json) of this checkpoint on these tasks: paired row")
    p.add_argument("--eval-tasks", default=None,
                   help="the --env.task that lerobot-eval output ran (e.g. mt50, whose per-task rows are numbered "
                        "within the suite; default: --tasks)")
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--report-only", action="store_true", help="rebuild the tables from --out's files, run nothing")
    args = p.parse_args(argv)
    try:
        args.modes = parse_modes(args.modes, args.prefix_k)
    except ValueError as err:
        p.error(str(err))
    for name in ("episodes", "episode_length", "horizon"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')}: expected an integer >= 1, got {getattr(args, name)}")
    if args.replan is not None and args.replan < 1:
        p.error(f"--replan: expected an integer >= 1, got {args.replan}")
    if args.policy_path is None and any(m.needs_policy for m in args.modes):
        p.error(f"--policy-path: modes {[m.name for m in args.modes if m.needs_policy]} need a checkpoint, got none")
    return args


def write_json(path: Path, doc: dict) -> None:
    """Atomically: a cut-off run leaves the previous file or none, never half of one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    with os.fdopen(fd, "w") as f:
        json.dump(doc, f, indent=1)
    os.replace(tmp, path)


def check_settings(out: Path, settings: dict) -> None:
    """``out/run.json`` holds the settings of the first run into ``out``; another run must match them."""
    path = out / "run.json"
    if path.is_file():
        saved = json.loads(path.read_text())
        diff = {k: (saved.get(k), v) for k, v in settings.items() if saved.get(k) != v}
        if diff:
            raise ValueError(f"--out {out} holds a run with other settings (field: saved, now): {diff}; use a new --out")
    else:
        write_json(path, settings)


def load_episodes(out: Path) -> dict[str, dict[str, dict]]:
    """mode name -> task -> the (mode, task) file's result."""
    runs: dict[str, dict[str, dict]] = {}
    for path in sorted((out / EPISODES_DIR).glob("*/*.json")):
        runs.setdefault(path.parent.name, {})[path.stem] = json.loads(path.read_text())
    return runs


def mode_order(names) -> list[str]:
    def key(name):
        kinds = ("direct", "expert", "tokens", "prefix", "policy", "lerobot_eval")
        kind = name.split("_")[0] if name.startswith("prefix_") else name
        return kinds.index(kind) if kind in kinds else len(kinds), int(name[7:]) if name.startswith("prefix_") else 0
    return sorted(names, key=key)


def pooled(per_task: dict[str, dict]) -> dict:
    s = [x for r in per_task.values() for x in r["success"]]
    steps = sum(sum(r["steps"]) for r in per_task.values() if "steps" in r)
    wall = sum(r.get("wall_s", 0.0) for r in per_task.values())
    return {"tasks": len(per_task), "episodes": len(s), "successes": int(sum(s)), "success": float(np.mean(s)),
            "se": binomial_se(int(sum(s)), len(s)), "ms_per_step": round(1e3 * wall / steps, 2) if steps else None,
            "wall_s": round(wall, 1)}


def report(out: Path, settings: dict, eval_info: dict | None = None) -> dict:
    """``ceiling.md`` / ``ceiling.json`` from every (mode, task) file in ``out``: per task and pooled over the
    tasks every row ran, with binomial SEs, the paired splits and the prefix modes' slot agreement."""
    runs = load_episodes(out)
    if eval_info:
        runs["lerobot_eval"] = {t: {"success": v["successes"]} for t, v in eval_info.items()}
    names = mode_order(runs)
    tasks = sorted(set.intersection(*(set(r) for r in runs.values()))) if runs else []
    doc = {"settings": settings, "tasks": tasks, "rows": {}, "splits": [], "per_task": {}}
    for name in names:
        doc["rows"][name] = pooled({t: runs[name][t] for t in tasks}) if tasks else None
        agreement = [runs[name][t]["slot_agreement"] for t in tasks if "slot_agreement" in runs[name][t]]
        if agreement and doc["rows"][name]:
            doc["rows"][name]["slot_agreement"] = np.mean(agreement, axis=0).round(3).tolist()
    for what, a, b in SPLITS:
        if a in runs and b in runs and tasks:
            d = paired_difference({t: runs[a][t]["success"] for t in tasks}, {t: runs[b][t]["success"] for t in tasks})
            doc["splits"].append({"what": what, "a": a, "b": b, **d})
    doc["per_task"] = {t: {n: runs[n][t]["success"] for n in names} for t in tasks}
    write_json(out / "ceiling.json", doc)
    (out / "ceiling.md").write_text("\n".join(markdown(doc, names)) + "\n")
    return doc


def markdown(doc: dict, names: list[str]) -> list[str]:
    s = doc["settings"]
    lines = [f"# Closed-loop ceiling of the tokens ({time.strftime('%Y-%m-%d')})", "",
             f"policy: `{s['policy_path']}`; {len(doc['tasks'])} tasks x {s['episodes']} episodes, seeds "
             f"{s['seed']}..{s['seed'] + s['episodes'] - 1} (lerobot-eval's episodes), {s['episode_length']}-step "
             f"limit, replan every {s['replan']} steps, chunks of H={s['horizon']}.", "",
             "| row | success | +- SE | episodes | ms per control step |", "|---|---:|---:|---:|---:|"]
    for n in names:
        r = doc["rows"][n]
        if r:
            ms = "-" if r["ms_per_step"] is None else f"{r['ms_per_step']:.1f}"
            lines.append(f"| {n} | {100 * r['success']:.1f}% | {100 * r['se']:.1f} | {r['episodes']} | {ms} |")
    if doc["splits"]:
        lines += ["", "Paired over the same episodes (a - b, paired SE; a only / b only):", "",
                  "| split | a - b | difference | paired SE | a only | b only |", "|---|---|---:|---:|---:|---:|"]
        for d in doc["splits"]:
            lines.append(f"| {d['what']} | {d['a']} - {d['b']} | {100 * d['difference']:+.1f} | {100 * d['se']:.1f} "
                         f"| {d['a_only']} | {d['b_only']} |")
    agree = [(n, doc["rows"][n]["slot_agreement"]) for n in names if doc["rows"][n] and "slot_agreement" in doc["rows"][n]]
    if agree:
        lines += ["", "Slot agreement of the prefix modes: the share of chunks whose slot l labels (all factors) are "
                  "the oracle's, slots 0..L-1 (the first k are forced):", ""]
        lines += [f"- {n}: " + " ".join(f"{a:.2f}" for a in v) for n, v in agree]
    lines += ["", "Per task (successes out of the episodes):", "", "| task | " + " | ".join(names) + " |",
              "|---|" + "---:|" * len(names)]
    for t, row in doc["per_task"].items():
        lines.append(f"| {t} | " + " | ".join(str(int(sum(row[n]))) for n in names) + " |")
    return lines


def same_rows(modes: list[Mode], policy) -> dict[str, Mode]:
    """mode name -> the mode whose episodes it reproduces exactly (tests/test_ceiling.py): prefix_L is tokens,
    prefix_0 of a greedy checkpoint is policy; the others -> themselves. Each is run once."""
    num_slots = policy.tokenizer.config.num_slots if policy is not None else None
    out = {}
    for m in modes:
        if m.kind == "prefix" and not 0 <= m.k <= num_slots:
            raise ValueError(f"--prefix-k: expected 0 <= k <= num_slots={num_slots} of the checkpoint, got {m.k}")
        same = m
        if m.kind == "prefix" and m.k == num_slots:
            same = Mode("tokens")
        elif m.kind == "prefix" and m.k == 0 and policy.config.decoding == "greedy":
            same = Mode("policy")
        out[m.name] = same
    return out


def run(args, tasks: list[str], settings: dict, policy, pre, post) -> None:
    from lerobot_baat.benchmark.envs.metaworld_state import MetaworldStateEnv
    from lerobot_baat.benchmark.metaworld_experts import make_expert_policy

    seeds = list(range(args.seed, args.seed + args.episodes))
    same = same_rows(args.modes, policy)

    def path(name: str, task: str) -> Path:
        return args.out / EPISODES_DIR / name / f"{task}.json"

    todo = [(t, m) for t in tasks for m in args.modes if not path(m.name, t).is_file()]
    logger.info("%d (task, mode) runs to do, %d already in %s", len(todo), len(tasks) * len(args.modes) - len(todo), args.out)
    env, bar = None, tqdm(todo, desc="ceiling", unit="task-mode")
    for task, mode in bar:
        if path(mode.name, task).is_file():  # written with its twin earlier in this loop
            continue
        run_mode = same[mode.name]
        if path(run_mode.name, task).is_file():  # its twin ran: the same episodes
            res = {k: v for k, v in json.loads(path(run_mode.name, task).read_text()).items() if k not in ("mode", "same_as")}
            write_json(path(mode.name, task), {**res, "mode": mode.name, "same_as": run_mode.name})
            continue
        if env is None or env.task != task:
            if env is not None:
                env.close()
            env = MetaworldStateEnv(task=task, render_mode=None, episode_length=args.episode_length)
            env.metaworld_env  # noqa: B018  (built here, so that no mode's time counts MuJoCo's model building)
            expert = make_expert_policy(task)
        bar.set_postfix_str(f"{task} {run_mode.name}")
        res = run_task(env, run_mode, seeds, settings["replan"], expert, policy, pre, post, horizon=settings["horizon"])
        doc = {"task": task, "seeds": seeds, **res}
        write_json(path(run_mode.name, task), {**doc, "mode": run_mode.name})
        if run_mode != mode:
            write_json(path(mode.name, task), {**doc, "mode": mode.name, "same_as": run_mode.name})
        logger.info("%s %s: %d/%d (%.1f ms per step)", task, run_mode.name, sum(res["success"]), len(seeds), res["ms_per_step"])
    if env is not None:
        env.close()


def main(argv=None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    args = parse_args(argv)
    torch.set_num_threads(1)
    from lerobot_baat.benchmark.envs.metaworld_state import task_list

    tasks = task_list(args.tasks, "--tasks")
    seeds = set(range(args.seed, args.seed + args.episodes))
    if args.dataset_root is not None:
        from lerobot_baat.benchmark.record_metaworld import load_recorded_seeds

        clash = sorted(seeds.intersection(s for v in load_recorded_seeds(args.dataset_root, include_dropped=True).values() for s in v))
        if clash:
            print(f"--seed: evaluation seeds {clash[:5]} were used by the demonstrations; pick others", file=sys.stderr)
            return 2
    policy = pre = post = None
    if args.policy_path is not None:
        policy, pre, post = load_checkpoint(args.policy_path)
    replan = args.replan or (policy.config.n_action_steps if policy is not None else 1)
    horizon = policy.config.tokenizer.horizon if policy is not None else args.horizon
    settings = {"policy_path": None if args.policy_path is None else str(args.policy_path), "seed": args.seed,
                "episodes": args.episodes, "episode_length": args.episode_length, "replan": replan, "horizon": horizon}
    try:
        check_settings(args.out, settings)
    except ValueError as err:
        print(err, file=sys.stderr)
        return 2
    if not args.report_only:
        try:
            run(args, tasks, settings, policy, pre, post)
        except ValueError as err:
            print(err, file=sys.stderr)
            return 2
    eval_info = None
    if args.eval_info is not None:
        from lerobot_baat.benchmark.report import load_eval_info

        evaluated = load_eval_info(args.eval_info, args.eval_tasks or args.tasks)
        eval_info = {t: v for t, v in evaluated.items() if t in tasks}
        if not eval_info:
            print(f"--eval-info: expected results of the tasks {tasks[:3]}..., got {sorted(evaluated)[:3]}... "
                  "(give the output's own --env.task with --eval-tasks)", file=sys.stderr)
            return 2
    doc = report(args.out, settings, eval_info)
    print((args.out / "ceiling.md").read_text())
    return 0 if doc["tasks"] else 1


def load_checkpoint(path: Path):
    """(BAATPolicy in eval mode, its pre-processor, its post-processor), as lerobot-eval builds them."""
    from lerobot.policies.factory import make_pre_post_processors

    import lerobot_baat  # noqa: F401  (registers baat)
    from lerobot_baat.policy.modeling_baat import BAATPolicy

    policy = BAATPolicy.from_pretrained(str(path))
    policy.eval()
    if policy.config.temporal_ensemble_coeff is not None:
        raise ValueError("--policy-path: the ceiling executes chunks; a checkpoint with temporal_ensemble_coeff "
                         f"={policy.config.temporal_ensemble_coeff} is not supported (expected None)")
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(path))
    return policy, pre, post


if __name__ == "__main__":
    sys.exit(main())
