"""Replay success rate (paper Table IV): execute a tokenizer's reconstruction of each demonstration.

For every recorded episode (MetaWorld or ALOHA: the recorder named in the dataset's seeds file picks
the env), the demonstration's actions are cut into windows of H steps every `n_action_steps` steps (the
policy's execution schedule). Each window is encoded and decoded with a history given by `history`:

* ``executed`` (default, what a policy does at run time): the previously *reconstructed and executed*
  action, absent for the first window;
* ``true``: the demonstration's own action before the window (what training and the offline MSE use);
* ``none``: no history for any window.

The first `n_action_steps` decoded actions are executed from the episode's initial state (same seed).
The success rate of these replays sits next to the reconstruction MSE (normalized units). ``true`` vs
``executed`` shows how much of a replay's failure is decoding errors compounding through the history.

A recorded episode ends at its first success step T, so the strict replay (T steps) fails whenever the
reconstruction arrives even one step late. With ``tail_steps`` N > 0 each demonstration is also
replayed padded as LeRobot pads a chunk past an episode's end (its last action repeated N times, then
encoded and decoded like the rest), and ``replay_success_rate_tail`` counts success within T + N steps
(evaluation itself allows 500). The strict rate is unchanged by it (the windows inside T are the same).

    python -m lerobot_baat.benchmark.replay_sr --tokenizer=OUT/tokenizer/tokenizer --dataset_root=OUT/data \
        [--repo_id=local/metaworld_cpu] [--n_action_steps=16] [--max_episodes_per_task=5] \
        [--history=executed|true|none] [--tail_steps=8] [--out=replay.json]
"""

from __future__ import annotations

import argparse
import json
import logging
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from lerobot_baat.benchmark import embodiments
from lerobot_baat.tokenizer.base import ActionTokenizer
from lerobot_baat.tokenizer.chunks import load_episode_actions

logger = logging.getLogger(__name__)

HISTORIES = ("executed", "true", "none")


def check_history(history: str) -> None:
    if history not in HISTORIES:
        raise ValueError(f"history: expected one of {list(HISTORIES)}, got {history!r}")


def pad_tail(actions: np.ndarray, tail_steps: int) -> np.ndarray:
    """(T, D) -> (T + tail_steps, D): the last action repeated, as LeRobot pads past an episode's end."""
    return np.concatenate([actions, np.repeat(actions[-1:], tail_steps, axis=0)])


@torch.no_grad()
def reconstruct_episode(
    tokenizer: ActionTokenizer, actions: np.ndarray, n_action_steps: int, history: str = "executed"
) -> tuple[np.ndarray, float]:
    """(T, D) demo actions -> (T, D) executed reconstruction and its MSE in normalized units."""
    check_history(history)
    h = tokenizer.config.horizon
    t_len = len(actions)
    acts = torch.from_numpy(actions).float()
    out, previous = [], None
    for start in range(0, t_len, n_action_steps):
        rows = torch.clamp(torch.arange(start, start + h), max=t_len - 1)  # padded as LeRobot pads
        chunk = acts[rows][None]  # (1, H, D)
        given = {"executed": previous, "true": acts[start - 1 : start] if start else None, "none": None}[history]
        recon = tokenizer.decode(tokenizer.encode(chunk), given)[0]  # (H, D)
        executed = recon[: min(n_action_steps, t_len - start)]
        out.append(executed)
        previous = executed[-1:].clone()  # the action executed just before the next window
    recon = torch.cat(out)  # (T, D)
    mse = float((tokenizer.normalize(recon) - tokenizer.normalize(acts)).pow(2).mean())
    return recon.numpy(), mse


def replay_success_rate(
    tokenizer: ActionTokenizer | None,
    repo_id: str,
    root: str,
    n_action_steps: int = 16,
    max_episodes_per_task: int | None = None,
    episodes: list[int] | None = None,
    reconstruct=None,
    history: str = "executed",
    tail_steps: int = 0,
) -> dict:
    """Replay SR over the recorded episodes (all, or those in `episodes`, at most
    `max_episodes_per_task` per task), decoding with `history` (see the module docstring); with
    `tail_steps` > 0 also the rate within `tail_steps` more steps of the padded demonstration.
    `reconstruct(actions (T, D)) -> (recon (T, D), mse)` replaces the tokenizer's round trip (the
    reference codes of scripts/benchmark_reconstruction.py use it; the tokenizer may then be None)."""
    if tokenizer is None and reconstruct is None:
        raise ValueError("replay_success_rate needs a tokenizer or a reconstruct function, got neither")
    if tokenizer is not None and not 1 <= n_action_steps <= tokenizer.config.horizon:
        raise ValueError(f"n_action_steps must be in [1, {tokenizer.config.horizon}], got {n_action_steps}")
    check_history(history)
    if tail_steps < 0:
        raise ValueError(f"tail_steps: expected >= 0, got {tail_steps}")
    seeds = embodiments.read_seeds_file(root)
    embodiment = embodiments.embodiment_of_seeds(seeds, root)
    env_class, replay_success = embodiment.env_class(), embodiment.replay_success
    data = load_episode_actions(repo_id, root)
    bounds = {ep: (s, e) for ep, s, e in data.episode_bounds()}
    per_task: dict[str, list[float]] = defaultdict(list)
    mses, gt_ok, tail_ok = [], [], []
    envs: dict[str, object] = {}
    keep = None if episodes is None else set(episodes)
    if reconstruct is None:
        def reconstruct(actions):
            return reconstruct_episode(tokenizer, actions, n_action_steps, history)
    for rec in tqdm(seeds["episodes"], desc="replay"):
        task = rec["task"]
        if keep is not None and rec["episode_index"] not in keep:
            continue
        if max_episodes_per_task is not None and len(per_task[task]) >= max_episodes_per_task:
            continue
        s, e = bounds[rec["episode_index"]]
        if task not in envs:
            envs[task] = env_class(task, render_mode=None)
        env = envs[task]
        recon, mse = reconstruct(data.actions[s:e])
        per_task[task].append(float(replay_success(task, rec["seed"], recon, env=env)))
        gt_ok.append(float(replay_success(task, rec["seed"], data.actions[s:e], env=env)))
        mses.append(mse)
        if tail_steps:
            padded, _ = reconstruct(pad_tail(data.actions[s:e], tail_steps))
            tail_ok.append(float(replay_success(task, rec["seed"], padded, env=env)))
    for env in envs.values():
        env.close()
    result = {
        "replay_success_rate": float(np.mean([x for v in per_task.values() for x in v])),
        "ground_truth_replay_success_rate": float(np.mean(gt_ok)),
        "recon_mse_normalized": float(np.mean(mses)),
        "n_episodes": len(mses),
        "n_action_steps": n_action_steps,
        "history": history,
        "per_task": {t: float(np.mean(v)) for t, v in sorted(per_task.items())},
    }
    if tail_steps:
        result.update(tail_steps=tail_steps, replay_success_rate_tail=float(np.mean(tail_ok)))
    return result


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s", force=True)
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tokenizer", required=True, help="tokenizer directory or hub id")
    p.add_argument("--dataset_root", required=True, help="a dataset written by lerobot-baat-record-metaworld or -aloha")
    p.add_argument("--repo_id", default=None, help="its repo id (default: read from the recording metadata)")
    p.add_argument("--n_action_steps", type=int, default=16)
    p.add_argument("--max_episodes_per_task", type=int, default=None)
    p.add_argument("--history", choices=HISTORIES, default="executed", help="history each window is decoded with")
    p.add_argument("--tail_steps", type=int, default=0,
                   help="also count success within this many more steps of the padded demo (0 = strict only)")
    p.add_argument("--out", type=Path, default=None, help="write the result JSON here")
    args = p.parse_args()
    meta = embodiments.read_seeds_file(args.dataset_root)
    tokenizer = ActionTokenizer.from_pretrained(args.tokenizer)
    result = replay_success_rate(
        tokenizer, args.repo_id or meta["repo_id"], args.dataset_root, args.n_action_steps, args.max_episodes_per_task,
        history=args.history, tail_steps=args.tail_steps,
    )
    logger.info("Replay SR %.3f (ground truth %.3f), recon MSE %.5f over %d episodes",
                result["replay_success_rate"], result["ground_truth_replay_success_rate"],
                result["recon_mse_normalized"], result["n_episodes"])
    if args.tail_steps:
        logger.info("Replay SR within %d more steps: %.3f", args.tail_steps, result["replay_success_rate_tail"])
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
