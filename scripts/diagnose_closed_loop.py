#!/usr/bin/env python
"""Offline chunk error vs closed-loop success of a trained BAAT policy on ``aloha_state``.

    python scripts/diagnose_closed_loop.py --policy-path RUN/checkpoints/last/pretrained_model \\
        --dataset-root outputs/aloha/data --repo-id local/aloha_transfer_cube \\
        --episodes 20 --seed 1000 --variants executed,state_first,none --out outputs/aloha/diagnose

Offline (training frames of the dataset, ``--offline-frames`` of them spread evenly): for each frame the
policy predicts labels greedily from the observation and decodes them with the frame's true history
(the action executed before it, absent at an episode's first frame, as in training); the tokenizer's own
reconstruction (encode the true chunk, decode with the same history) is the floor. Reported: chunk MSE
in raw and in the tokenizer's normalized units (median and mean over frames) and the share of labels the
greedy decoding gets right (per FSQ factor).

Closed loop (``AlohaStateEnv``, one env, seeds ``--seed + i``; the script refuses seeds the dataset's
demonstrations used): a chunk is predicted every ``--replan`` steps (default: the policy's
``n_action_steps``) with the history given by the variant:

* ``executed``: the last executed action, none for an episode's first chunk (what ``select_action`` does);
* ``state_first``: the first chunk gets the robot's joint state (``observation.state``, raw) as history,
  later chunks the last executed action;
* ``none``: no history for any chunk;
* ``state_all``: the joint state as history for every chunk.

``--replan 4`` / ``--replan 20`` reproduce the replanning rows of the closed-loop findings and
``--decoding sample --temperature 0.5`` the sampled-token row (greedy by default, as trained).

Writes ``diagnose.json`` and ``diagnose.md`` (success k/N with the binomial standard error) to ``--out``.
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

from lerobot_baat.benchmark.closed_loop import binomial_se, load_policy, parse_variants, run_episode

logger = logging.getLogger("diagnose_closed_loop")


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy-path", required=True, type=Path)
    p.add_argument("--dataset-root", required=True, type=Path)
    p.add_argument("--repo-id", required=True)
    p.add_argument("--task", default="transfer_cube")
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--episode-length", type=int, default=400)
    p.add_argument("--variants", default="executed,state_first,none")
    p.add_argument("--replan", type=int, default=None, help="steps executed per chunk (default n_action_steps)")
    p.add_argument("--decoding", choices=("greedy", "sample"), default=None,
                   help="override the policy's token decoding (default: as trained)")
    p.add_argument("--temperature", type=float, default=None, help="softmax temperature with --decoding sample")
    p.add_argument("--offline-frames", type=int, default=256)
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    try:
        args.variants = parse_variants(args.variants)
    except ValueError as err:
        p.error(str(err))
    if args.episodes < 1 or args.offline_frames < 0 or args.episode_length < 1:
        p.error("--episodes and --episode-length must be >= 1, --offline-frames >= 0")
    return args


# ------------------------------------------------------------------------------------------- offline
@torch.no_grad()
def offline_error(policy, pre, dataset_root: Path, repo_id: str, n_frames: int) -> dict:
    from lerobot.datasets import LeRobotDataset

    tok = policy.tokenizer
    h = tok.config.horizon
    probe = LeRobotDataset(repo_id, root=dataset_root)
    fps = probe.fps
    ds = LeRobotDataset(repo_id, root=dataset_root, delta_timestamps={"action": [i / fps for i in range(-1, h)]})
    idx = np.linspace(0, len(ds) - 1, num=min(n_frames, len(ds))).round().astype(int)
    rows = {"policy_raw": [], "policy_norm": [], "tokenizer_raw": [], "tokenizer_norm": [], "label_acc": []}
    for start in range(0, len(idx), 32):
        items = [ds[int(i)] for i in idx[start : start + 32]]
        batch = {k: torch.stack([it[k] for it in items]) for k in items[0] if isinstance(items[0][k], torch.Tensor)}
        batch["task"] = [it["task"] for it in items]
        window, pad = batch["action"], batch["action_is_pad"]  # (B, 1 + H, A), (B, 1 + H)
        history, hist_mask, chunk, valid = window[:, 0], ~pad[:, 0], window[:, 1:], ~pad[:, 1:]
        obs = pre({k: v for k, v in batch.items() if k.startswith("observation") or k == "task"})
        labels = policy.predict_labels(obs)  # (B, L, M)
        true_labels = tok.encode(chunk)
        rows["label_acc"].append((labels == true_labels).float().mean(dim=1).cpu().numpy())  # (B, M)
        for name, lab in (("policy", labels), ("tokenizer", true_labels)):
            dec = tok.decode(lab, history, hist_mask)  # (B, H, A)
            v = valid.unsqueeze(-1).float()
            err_raw = ((dec - chunk) ** 2 * v).sum((1, 2)) / (v.sum((1, 2)) * chunk.shape[-1])
            err_norm = ((tok.normalize(dec) - tok.normalize(chunk)) ** 2 * v).sum((1, 2)) / (
                v.sum((1, 2)) * chunk.shape[-1]
            )
            rows[f"{name}_raw"].append(err_raw.cpu().numpy())
            rows[f"{name}_norm"].append(err_norm.cpu().numpy())
    out = {"frames": int(len(idx))}
    for k in ("policy_raw", "policy_norm", "tokenizer_raw", "tokenizer_norm"):
        v = np.concatenate(rows[k])
        out[f"{k}_mse_median"], out[f"{k}_mse_mean"] = float(np.median(v)), float(np.mean(v))
    out["label_accuracy_per_factor"] = np.concatenate(rows["label_acc"]).mean(0).round(4).tolist()
    return out


# ------------------------------------------------------------------------------------------- closed loop
def closed_loop(policy, pre, task: str, seeds: list[int], variant: str, replan: int, episode_length: int) -> dict:
    from lerobot_baat.benchmark.envs.aloha_state import AlohaStateEnv

    env = AlohaStateEnv(task=task, render_mode=None, episode_length=episode_length)
    results = []
    for seed in seeds:
        r = run_episode(env, policy, pre, seed, variant, replan)
        results.append({k: r[k] for k in ("seed", "success", "max_reward", "steps")})
    k = sum(r["success"] for r in results)
    return {"variant": variant, "replan": replan, "successes": k, "episodes": len(results),
            "binomial_se": binomial_se(k, len(results)), "per_episode": results}


def main(argv=None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(message)s")
    args = parse_args(argv)
    torch.set_num_threads(1)
    from lerobot_baat.benchmark.record_aloha import load_recorded_seeds

    demo_seeds = {s for seeds in load_recorded_seeds(args.dataset_root, include_dropped=True).values() for s in seeds}
    seeds = list(range(args.seed, args.seed + args.episodes))
    clash = sorted(demo_seeds.intersection(seeds))
    if clash:
        print(f"--seed: evaluation seeds {clash[:5]}... were used by the demonstrations; pick others", file=sys.stderr)
        return 2
    policy, pre = load_policy(args.policy_path)
    if args.decoding is not None:
        policy.config.decoding = args.decoding
    if args.temperature is not None:
        policy.config.temperature = args.temperature
    replan = args.replan or policy.config.n_action_steps
    args.out.mkdir(parents=True, exist_ok=True)
    report = {"date": time.strftime("%Y-%m-%d"), "policy_path": str(args.policy_path), "task": args.task,
              "decoding": policy.config.decoding, "temperature": getattr(policy.config, "temperature", None),
              "seeds": [seeds[0], seeds[-1]], "episode_length": args.episode_length, "closed_loop": []}
    t0 = time.perf_counter()
    if args.offline_frames:
        report["offline"] = offline_error(policy, pre, args.dataset_root, args.repo_id, args.offline_frames)
        logger.info("offline: %s", report["offline"])
    for variant in args.variants:
        t = time.perf_counter()
        res = closed_loop(policy, pre, args.task, seeds, variant, replan, args.episode_length)
        res["wall_s"] = round(time.perf_counter() - t, 1)
        report["closed_loop"].append(res)
        logger.info("%s: %d/%d (%.0fs)", variant, res["successes"], res["episodes"], res["wall_s"])
    report["wall_s"] = round(time.perf_counter() - t0, 1)
    (args.out / "diagnose.json").write_text(json.dumps(report, indent=1))
    lines = [f"# Closed-loop diagnosis ({report['date']})", "", f"policy: `{args.policy_path}`", "",
             f"closed loop: {args.task}, seeds {seeds[0]}-{seeds[-1]}, {args.episode_length}-step limit, "
             f"replan every {replan} steps", ""]
    if "offline" in report:
        o = report["offline"]
        lines += ["| offline, training frames | median MSE (raw) | mean MSE (raw) | median MSE (norm) | mean MSE (norm) |",
                  "|---|---:|---:|---:|---:|"]
        for k, name in (("policy", "policy (greedy labels)"), ("tokenizer", "tokenizer reconstruction")):
            lines.append(f"| {name} | {o[k + '_raw_mse_median']:.2e} | {o[k + '_raw_mse_mean']:.2e} | "
                         f"{o[k + '_norm_mse_median']:.2e} | {o[k + '_norm_mse_mean']:.2e} |")
        lines += ["", f"greedy label accuracy per FSQ factor ({o['frames']} frames): {o['label_accuracy_per_factor']}", ""]
    lines += ["| history variant | success | binomial s.e. | mean max reward |", "|---|---:|---:|---:|"]
    for r in report["closed_loop"]:
        mr = np.mean([e["max_reward"] for e in r["per_episode"]])
        lines.append(f"| {r['variant']} | {r['successes']}/{r['episodes']} | {100 * r['binomial_se']:.0f} pts | {mr:.2f} |")
    (args.out / "diagnose.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
