"""Scripted ALOHA demonstrations (joint targets) recorded as a state-only LeRobotDataset (v3).

``lerobot-baat-record-aloha --tasks=transfer_cube --episodes_per_task=30 --root=data/aloha_transfer``

The scripted expert (``lerobot_baat.benchmark.aloha_experts``: IK-planned end-effector waypoints turned
into absolute joint targets) is executed in ``aloha_state`` (the env ``lerobot-eval`` uses) and the
episode is kept only if it reaches ``gym_aloha``'s max reward and a second, independent replay of the
recorded actions from the same seed succeeds too.

Frames: ``observation.state`` (14 joint positions, ``agent_pos``), ``observation.environment_state``
(object pose(s)), ``action`` (14 joint targets, exactly what was stepped), the task description;
50 fps. By default every demo runs the whole plan (``episode_length`` = 400 steps), past its first
max-reward step (where evaluation stops), so it shows the complete handover; ``--stop_on_success=true``
ends each demo there instead. Demos ended at first success (213 steps) trained an ACT that lifted the
cube but never reached the handover (0/20).

Seeds: attempt ``k`` resets with ``seed + k`` (default base 100000; ``lerobot-eval`` seeds its
episodes from ``--seed``, 1000 in this project, so the two never meet). ``meta/baat_record_seeds.json``
stores kept and dropped seeds per task; ``load_recorded_seeds(root)`` reads them. The dataset is
written to a temporary folder and renamed at the end: an existing ``--root`` is refused and nothing
is left behind on failure.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from lerobot_baat.benchmark.aloha_experts import run_scripted_episode
from lerobot_baat.benchmark.embodiments import ALOHA
from lerobot_baat.benchmark.envs.aloha_state import (
    ACTION_NAMES,
    AGENT_POS_NAMES,
    ALOHA_EPISODE_LENGTH,
    ALOHA_FPS,
    ENV_STATE_DIMS,
    TASK_DESCRIPTIONS,
    TASKS,
    AlohaStateEnv,
    env_state_names,
    normalize_task_name,
    replay_success,
)
from lerobot_baat.benchmark.recording import (
    Attempt,
    RecordConfig,
    Recorder,
    RecordSummary,
    dataset_features,
    parse_config,
    read_seeds,
    recorded_seeds,
    run_cli,
)

logger = logging.getLogger(__name__)


def _task_list(spec: str) -> list[str]:
    tokens = [t.strip() for t in str(spec).split(",") if t.strip()]
    if not tokens:
        raise ValueError(f"tasks: expected a comma list of {list(TASKS)}, got {spec!r}")
    try:
        tasks = list(dict.fromkeys(normalize_task_name(t) for t in tokens))
    except ValueError:
        raise ValueError(f"tasks: expected a comma list of {list(TASKS)}, got {spec!r}") from None
    if len({ENV_STATE_DIMS[t] for t in tasks}) > 1:
        raise ValueError(
            f"tasks: {tasks} have different environment_state sizes "
            f"({ {t: ENV_STATE_DIMS[t] for t in tasks} }); record them into separate datasets"
        )
    return tasks


@dataclass
class RecordAlohaConfig(RecordConfig):
    # transfer_cube, insertion (one dataset holds tasks of one environment_state size).
    tasks: str = "transfer_cube"
    # Step limit per episode (LeRobot's aloha env: 400).
    episode_length: int = ALOHA_EPISODE_LENGTH
    # false (default): record the whole scripted episode (episode_length steps), past the first max-reward
    # step, so the demos show the complete handover; true: end each demo at its first success (as eval does).
    stop_on_success: bool = False

    def resolve_tasks(self) -> list[str]:
        return _task_list(self.tasks)

    def default_repo_id(self) -> str:
        return "local/aloha_" + "_".join(self.task_names)


class AlohaRecorder(Recorder):
    """The IK-scripted expert in ``AlohaStateEnv``; an episode is kept when it reaches the max reward and a second
    replay of its actions from the same seed, in another env, succeeds too."""

    config_class = RecordAlohaConfig
    recorder = ALOHA.recorder
    fps = ALOHA_FPS
    robot_type = "aloha"
    task_descriptions = TASK_DESCRIPTIONS
    progress_label = "ALOHA demos"

    def features(self) -> dict[str, dict]:
        return dataset_features(AGENT_POS_NAMES, env_state_names(self.cfg.task_names[0]), ACTION_NAMES)

    def settings(self) -> dict:
        return {"stop_on_success": self.cfg.stop_on_success}

    @contextmanager
    def episodes(self, task: str) -> Iterator[Callable[[int], Attempt]]:
        env = AlohaStateEnv(task=task, render_mode=None, episode_length=self.cfg.episode_length)
        replay_env = AlohaStateEnv(task=task, render_mode=None, episode_length=self.cfg.episode_length)

        def run(seed: int) -> Attempt:
            episode = run_scripted_episode(env, seed, stop_on_success=self.cfg.stop_on_success)
            kept = bool(episode.success and replay_success(task, seed, episode.actions, env=replay_env))
            if not kept:
                logger.info("%s seed %d: dropped (max reward %d)", task, seed, episode.max_reward)
            return Attempt(episode, kept)

        try:
            yield run
        finally:
            env.close()
            replay_env.close()


def record_aloha(cfg: RecordAlohaConfig) -> RecordSummary:
    """Record ``cfg.tasks`` into a new LeRobotDataset at ``cfg.root`` (see the module docstring)."""
    return AlohaRecorder(cfg).record()


def load_recorded_seeds(root: str | Path, include_dropped: bool = False) -> dict[str, list[int]]:
    """``{task: [seed, ...]}`` of the episodes recorded at ``root`` (with ``include_dropped``, failed ones too)."""
    return recorded_seeds(read_seeds(root, ALOHA.recorder), include_dropped)


def parse_args(argv: list[str] | None = None) -> RecordAlohaConfig:
    """Parse CLI flags (``sys.argv[1:]`` when ``argv`` is None) into a validated config."""
    return parse_config(RecordAlohaConfig, argv)


def main(argv: list[str] | None = None) -> None:
    """Console script ``lerobot-baat-record-aloha``."""
    run_cli(AlohaRecorder, argv)


if __name__ == "__main__":
    main()
