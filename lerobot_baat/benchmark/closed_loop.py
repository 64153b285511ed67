"""Closed-loop rollouts of a trained BAAT policy on our state envs, with a choice of decoder history.

Shared by ``scripts/diagnose_closed_loop.py`` (success per history variant on ALOHA) and
``scripts/benchmark_boundary_jumps.py`` (the jump between consecutive chunks at every replanning, on
MetaWorld and ALOHA). One env, one episode at a time; a chunk is predicted every ``replan`` steps from
the observation, run through the policy's own pre-processor as ``lerobot-eval`` does, and decoded with
the history the variant names:

* ``executed``: the last executed action, none for an episode's first chunk (what ``select_action`` does);
* ``state_first``: the first chunk gets the robot's state (``observation.state``, raw) as history, later
  chunks the last executed action (ALOHA: the state is the joint positions, the action's units);
* ``none``: no history for any chunk;
* ``state_all``: the robot's state as history for every chunk.

Both ``MetaworldStateEnv`` and ``AlohaStateEnv`` return ``{"agent_pos", "environment_state"}``, which
LeRobot's ``preprocess_observation`` maps to ``observation.state`` / ``observation.environment_state``.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

VARIANTS = ("executed", "state_first", "none", "state_all")
# With a simulated inference delay (`run_episode_delayed`): the chunk decoded as if there were no delay,
# with the last executed action as history ("off"); LeRobot's RTC call, which gives no history
# ("rtc": the policy's `rtc_history` of the leftover); the RTC call plus the last executed action ("rtc_executed").
DELAY_VARIANTS = ("off", "rtc", "rtc_executed")


def parse_variants(text: str, allowed: tuple[str, ...] = VARIANTS, flag: str = "--variants") -> list[str]:
    """A comma list of variants (``--variants``) -> names; ValueError naming the flag if invalid."""
    variants = [v.strip() for v in str(text).split(",") if v.strip()]
    bad = [v for v in variants if v not in allowed]
    if bad or not variants:
        raise ValueError(f"{flag}: expected a comma list of {list(allowed)}, got {bad or variants}")
    return variants


def load_policy(path: str | Path):
    """(BAATPolicy in eval mode, its pre-processor) from a ``pretrained_model`` folder."""
    from lerobot.policies.factory import make_pre_post_processors

    import lerobot_baat  # noqa: F401  (registers baat)
    from lerobot_baat.policy.modeling_baat import BAATPolicy

    policy = BAATPolicy.from_pretrained(str(path))
    policy.eval()
    pre, _ = make_pre_post_processors(policy.config, pretrained_path=str(path))
    return policy, pre


def binomial_se(k: int, n: int) -> float:
    p = k / n
    return math.sqrt(p * (1 - p) / n)


def history_for(variant: str, state: torch.Tensor, last: torch.Tensor | None, first: bool) -> torch.Tensor | None:
    """The decoder history (1, A) or None for the chunk about to be decoded."""
    if variant == "executed":
        return last
    if variant == "state_first":
        return state if first else last
    if variant == "state_all":
        return state
    if variant == "none":
        return None
    raise ValueError(f"history variant: expected one of {list(VARIANTS)}, got {variant!r}")


ChunkHook = Callable[[torch.Tensor, "torch.Tensor | None"], None]


@torch.no_grad()
def run_episode(env, policy, pre, seed: int, variant: str, replan: int, on_chunk: ChunkHook | None = None) -> dict:
    """One episode; ``on_chunk(chunk (1, H, A), last executed action (1, A) or None)`` at every new chunk.

    Returns ``{"seed", "success", "max_reward", "steps", "executed"}`` (``executed``: (T, A) numpy)."""
    from lerobot.envs.utils import preprocess_observation

    obs, _ = env.reset(seed=seed)
    queue: list[torch.Tensor] = []
    last: torch.Tensor | None = None
    first = True
    executed: list[np.ndarray] = []
    info, steps = {"is_success": False, "max_reward": 0}, 0
    while True:
        if not queue:
            state = torch.from_numpy(obs["agent_pos"]).unsqueeze(0)  # raw robot state (1, S)
            batch = preprocess_observation({k: v[None] for k, v in obs.items()})
            batch["task"] = [env.task_description]
            batch = pre(batch)
            chunk = policy.predict_action_chunk(batch, history=history_for(variant, state, last, first))  # (1, H, A)
            if on_chunk is not None:
                on_chunk(chunk, last)
            queue = list(chunk[0, :replan])
            first = False
        action = queue.pop(0)
        last = action.unsqueeze(0)
        executed.append(action.cpu().numpy())
        obs, _, terminated, truncated, info = env.step(action.cpu().numpy())
        steps += 1
        if terminated or truncated:
            break
    return {"seed": seed, "success": bool(info["is_success"]), "max_reward": int(info.get("max_reward", 0)),
            "steps": steps, "executed": np.stack(executed)}


def pad_leftover(leftover: torch.Tensor, steps: int) -> torch.Tensor:
    """(n, A) -> (steps, A): truncated or right-padded with zero rows, as LeRobot's RTC engine pads
    ``prev_chunk_left_over`` to its execution horizon (``_normalize_prev_actions_length`` in
    lerobot/rollout/inference/rtc.py)."""
    if leftover.shape[0] >= steps:
        return leftover[:steps]
    return torch.cat([leftover, leftover.new_zeros(steps - leftover.shape[0], leftover.shape[1])])


JunctionHook = Callable[[torch.Tensor, torch.Tensor], None]


@torch.no_grad()
def run_episode_delayed(env, policy, pre, seed: int, variant: str, replan: int, delay: int,
                        execution_horizon: int = 10, on_junction: JunctionHook | None = None) -> dict:
    """One episode with a simulated inference delay of ``delay`` control steps, replanning every ``replan``.

    LeRobot's RTC engine, made deterministic: the observation of step t is taken when the steps to execute
    run out; while its chunk C is computed, the robot executes the first ``delay`` actions of the previous
    chunk's leftover P (its rows after the ``replan`` steps executed), then C from row ``delay`` (LeRobot's
    queue drops the first d rows of a new chunk) up to row ``replan``, when the next observation is taken.
    So every chunk still covers ``replan`` steps, and P has H - replan rows (>= ``delay``). An episode's
    first chunk has no leftover and no delay (LeRobot's first call: d = 0, P = None; the robot waits).
    ``variant`` (``DELAY_VARIANTS``) says how the later chunks are computed: "off" =
    ``predict_action_chunk(obs, history=a_{t-1})``; "rtc" = LeRobot's RTC call
    ``predict_action_chunk(obs, inference_delay=delay, prev_chunk_left_over=P)`` with P padded or
    truncated to ``execution_horizon`` rows as LeRobot pads it; "rtc_executed" = the same plus
    ``history=a_{t-1}``. a_{t-1} is the action executed just before the observation.
    ``on_junction(first new executed (1, A), last previous executed (1, A))`` at every switch of chunk, when
    the new chunk's first action is executed (not for a chunk the episode ends before).

    Returns ``{"seed", "success", "max_reward", "steps", "executed", "boundaries"}``; ``boundaries`` are
    the executed indices i whose step i-1 -> i crosses from one chunk to the next."""
    from lerobot.envs.utils import preprocess_observation

    if variant not in DELAY_VARIANTS:
        raise ValueError(f"delay variant: expected one of {list(DELAY_VARIANTS)}, got {variant!r}")
    horizon = policy.config.chunk_size
    if not 1 <= delay <= horizon - replan:
        raise ValueError(f"delay must be in [1, H - replan = {horizon - replan}], got delay={delay}")
    obs, _ = env.reset(seed=seed)
    queue: list[torch.Tensor] = []
    leftover: torch.Tensor | None = None  # (1, H - replan, A)
    last: torch.Tensor | None = None
    executed: list[np.ndarray] = []
    boundaries: list[int] = []
    pending = None  # (step, first new action, last previous action) of the next switch of chunk
    info, steps = {"is_success": False, "max_reward": 0}, 0
    while True:
        if not queue:
            batch = preprocess_observation({k: v[None] for k, v in obs.items()})
            batch["task"] = [env.task_description]
            batch = pre(batch)
            if leftover is None:  # the episode's first chunk
                chunk = policy.predict_action_chunk(batch)  # (1, H, A)
                queue = list(chunk[0, :replan])
            else:
                kwargs = {}
                if variant != "off":
                    kwargs = {"inference_delay": delay,
                              "prev_chunk_left_over": pad_leftover(leftover[0], execution_horizon)}
                if variant != "rtc":
                    kwargs["history"] = last
                chunk = policy.predict_action_chunk(batch, **kwargs)  # (1, H, A)
                pending = (steps + delay, chunk[:, delay], leftover[:, delay - 1])
                queue = list(leftover[0, :delay]) + list(chunk[0, delay:replan])
            leftover = chunk[:, replan:]
        if pending is not None and steps == pending[0]:  # the new chunk's first action runs now
            boundaries.append(steps)
            if on_junction is not None:
                on_junction(pending[1], pending[2])
            pending = None
        action = queue.pop(0)
        last = action.unsqueeze(0)
        executed.append(action.cpu().numpy())
        obs, _, terminated, truncated, info = env.step(action.cpu().numpy())
        steps += 1
        if terminated or truncated:
            break
    return {"seed": seed, "success": bool(info["is_success"]), "max_reward": int(info.get("max_reward", 0)),
            "steps": steps, "executed": np.stack(executed), "boundaries": boundaries}
