"""MetaWorld's scripted experts on ``MetaworldStateEnv``: ``run_expert_episode`` (one demonstration from a
seeded initial state) and ``replay_success`` (replay an action sequence from that state: the replay success
rate of a tokenizer is built on it)."""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from lerobot_baat.benchmark.envs.metaworld_state import (
    ACTION_DIM,
    MetaworldStateEnv,
    _import_metaworld,
    normalize_task_name,
)

# Scripted experts and replay
# ---------------------------------------------------------------------------------------------


def make_expert_policy(task: str):
    """MetaWorld's scripted expert (``metaworld.policies.Sawyer...V3Policy``) for ``task``."""
    task = normalize_task_name(task)
    _import_metaworld()
    from lerobot.envs.metaworld import TASK_POLICY_MAPPING  # task name -> policy class

    return TASK_POLICY_MAPPING[task]()


@dataclass
class ExpertEpisode:
    """One executed episode: ``agent_pos[t]``/``environment_state[t]`` are seen before ``actions[t]``."""

    task: str
    seed: int
    agent_pos: np.ndarray  # (T, 4) float32
    environment_state: np.ndarray  # (T, 39) float32
    actions: np.ndarray  # (T, 4) float32, exactly what was sent to env.step
    expert_actions: np.ndarray  # (T, 4) float32, the expert's (clipped) proposals before any transform
    success: bool

    @property
    def length(self) -> int:
        return int(self.actions.shape[0])


def run_expert_episode(
    env: MetaworldStateEnv,
    seed: int,
    action_transform: Callable[[np.ndarray, int], np.ndarray] | None = None,
    policy=None,
) -> ExpertEpisode:
    """Reset ``env`` with ``seed`` and run the task's scripted expert until success or truncation.

    The expert (a stateless function of MetaWorld's 39-D observation) proposes an action each step;
    ``action_transform(expert_action, step)``, if given, returns the action actually executed (the
    recorder's human-like perturbation). Actions are clipped to [-1, 1] and cast to float32 before
    stepping, so ``episode.actions`` replays exactly (see ``replay_success``).
    """
    policy = policy if policy is not None else make_expert_policy(env.task)
    obs, _ = env.reset(seed=int(seed))
    agent_pos, env_state, actions, expert_actions = [], [], [], []
    success = False
    with warnings.catch_warnings():
        # metaworld.policies.move warns whenever a gain saturates (every few steps).
        warnings.filterwarnings("ignore", message="Constant\\(s\\) may be too high")
        for step in range(env._max_episode_steps):
            expert_action = np.clip(policy.get_action(env.raw_observation), -1.0, 1.0).astype(np.float32)
            action = expert_action if action_transform is None else action_transform(expert_action, step)
            action = np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)
            agent_pos.append(obs["agent_pos"])
            env_state.append(obs["environment_state"])
            actions.append(action)
            expert_actions.append(expert_action)
            obs, _, terminated, truncated, info = env.step(action)
            success = bool(info["is_success"])
            if terminated or truncated:
                break
    return ExpertEpisode(
        task=env.task,
        seed=int(seed),
        agent_pos=np.stack(agent_pos),
        environment_state=np.stack(env_state),
        actions=np.stack(actions),
        expert_actions=np.stack(expert_actions),
        success=success,
    )


def replay_success(
    task_name: str,
    seed: int,
    actions: np.ndarray,
    env: MetaworldStateEnv | None = None,
) -> bool:
    """Execute ``actions`` (T, 4) from the initial state of ``reset(seed=seed)``; True on success.

    Success is MetaWorld's flag at any step (the replay stops there, as evaluation does). Actions are
    clipped to the action space [-1, 1]. If fewer than T steps fit in the episode, the rest are
    ignored. Pass ``env`` (a ``MetaworldStateEnv`` of the same task) to reuse one MuJoCo env across
    many replays; resets are deterministic, so the result is the same as with a fresh env.
    """
    actions = np.asarray(actions, dtype=np.float32)
    if actions.ndim != 2 or actions.shape[1] != ACTION_DIM or actions.shape[0] < 1:
        raise ValueError(f"actions: expected shape (T, {ACTION_DIM}) with T >= 1, got {actions.shape}")
    if not np.all(np.isfinite(actions)):
        raise ValueError("actions: expected finite values, got NaN or inf")
    task = normalize_task_name(task_name)
    own_env = env is None
    if own_env:
        env = MetaworldStateEnv(task=task, render_mode=None)
    elif env.task != task:
        raise ValueError(f"env: expected a MetaworldStateEnv for task {task!r}, got one for {env.task!r}")
    try:
        env.reset(seed=int(seed))
        for action in np.clip(actions, -1.0, 1.0):
            _, _, terminated, truncated, info = env.step(action)
            if info["is_success"]:
                return True
            if terminated or truncated:
                return False
        return False
    finally:
        if own_env:
            env.close()
