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

import json
import logging
import os
import shutil
import signal
import threading
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

import draccus

from lerobot_baat.benchmark.aloha_experts import run_scripted_episode
from lerobot_baat.benchmark.envs.aloha_state import (
    ACTION_DIM,
    ACTION_NAMES,
    AGENT_POS_DIM,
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

logger = logging.getLogger(__name__)

SEEDS_FILE = "meta/baat_record_seeds.json"
SEEDS_FORMAT_VERSION = 1
DEFAULT_BASE_SEED = 100_000

# ---------------------------------------------------------------------------------------------
# Recorder
# ---------------------------------------------------------------------------------------------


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
class RecordAlohaConfig:
    # transfer_cube, insertion (one dataset holds tasks of one environment_state size).
    tasks: str = "transfer_cube"
    # Successful episodes to keep per task.
    episodes_per_task: int = 50
    # Output folder (must not exist). Default: $HF_LEROBOT_HOME/<repo_id>.
    root: Path | None = None
    # Dataset id written in the metadata. Default: local/aloha_<tasks>.
    repo_id: str | None = None
    # Base reset seed: attempt k of every task resets with seed + k (keep it away from eval seeds).
    seed: int = DEFAULT_BASE_SEED
    # Attempts per task before giving up. Default: 2 * episodes_per_task + 10.
    max_attempts_per_task: int | None = None
    # Step limit per episode (LeRobot's aloha env: 400).
    episode_length: int = ALOHA_EPISODE_LENGTH
    # false (default): record the whole scripted episode (episode_length steps), past the first max-reward
    # step, so the demos show the complete handover; true: end each demo at its first success (as eval does).
    stop_on_success: bool = False

    def __post_init__(self):
        for name in ("episodes_per_task", "episode_length"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name}: expected an integer >= 1, got {value!r}")
        if self.max_attempts_per_task is None:
            self.max_attempts_per_task = 2 * self.episodes_per_task + 10
        elif (
            isinstance(self.max_attempts_per_task, bool)
            or not isinstance(self.max_attempts_per_task, int)
            or self.max_attempts_per_task < self.episodes_per_task
        ):
            raise ValueError(
                "max_attempts_per_task: expected an integer >= episodes_per_task "
                f"({self.episodes_per_task}), got {self.max_attempts_per_task!r}"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed: expected an integer >= 0, got {self.seed!r}")
        self.task_names = _task_list(self.tasks)
        if self.repo_id is None:
            self.repo_id = "local/aloha_" + "_".join(self.task_names)
        if self.root is None:
            from lerobot.utils.constants import HF_LEROBOT_HOME

            self.root = HF_LEROBOT_HOME / self.repo_id
        self.root = Path(self.root).expanduser()


def dataset_features(task: str) -> dict[str, dict]:
    return {
        "observation.state": {"dtype": "float32", "shape": (AGENT_POS_DIM,), "names": AGENT_POS_NAMES},
        "observation.environment_state": {
            "dtype": "float32",
            "shape": (ENV_STATE_DIMS[task],),
            "names": env_state_names(task),
        },
        "action": {"dtype": "float32", "shape": (ACTION_DIM,), "names": ACTION_NAMES},
    }


@dataclass
class RecordSummary:
    root: Path
    repo_id: str
    num_episodes: int
    num_frames: int
    kept_seeds: dict[str, list[int]]
    dropped_seeds: dict[str, list[int]]
    seconds: float


def _exit_on_sigterm(signum, frame):
    raise SystemExit(128 + signum)


def record_aloha(cfg: RecordAlohaConfig) -> RecordSummary:
    """Record ``cfg.tasks`` into a new LeRobotDataset at ``cfg.root`` (see the module docstring)."""
    from lerobot.datasets import LeRobotDataset

    root: Path = cfg.root
    if root.exists():
        raise FileExistsError(f"root: expected a path that does not exist yet, got existing {str(root)!r}")
    root.parent.mkdir(parents=True, exist_ok=True)
    tmp_root = root.parent / f".{root.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    kept = {t: [] for t in cfg.task_names}
    dropped = {t: [] for t in cfg.task_names}
    episodes_meta: list[dict] = []
    frames = 0
    start = time.perf_counter()
    # SIGTERM (kill, a scheduler's timeout) becomes SystemExit, so the cleanup below also runs then.
    previous_handler = None
    if threading.current_thread() is threading.main_thread():
        previous_handler = signal.signal(signal.SIGTERM, _exit_on_sigterm)
    try:
        dataset = LeRobotDataset.create(
            repo_id=cfg.repo_id,
            fps=ALOHA_FPS,
            features=dataset_features(cfg.task_names[0]),
            root=tmp_root,
            robot_type="aloha",
            use_videos=False,
        )
        for task in cfg.task_names:
            env = AlohaStateEnv(task=task, render_mode=None, episode_length=cfg.episode_length)
            replay_env = AlohaStateEnv(task=task, render_mode=None, episode_length=cfg.episode_length)
            for attempt in range(cfg.max_attempts_per_task):
                if len(kept[task]) >= cfg.episodes_per_task:
                    break
                seed = cfg.seed + attempt
                episode = run_scripted_episode(env, seed, stop_on_success=cfg.stop_on_success)
                if not (episode.success and replay_success(task, seed, episode.actions, env=replay_env)):
                    dropped[task].append(seed)
                    logger.info("%s seed %d: dropped (max reward %d)", task, seed, episode.max_reward)
                    continue
                for t in range(episode.length):
                    dataset.add_frame(
                        {
                            "observation.state": episode.agent_pos[t],
                            "observation.environment_state": episode.environment_state[t],
                            "action": episode.actions[t],
                            "task": TASK_DESCRIPTIONS[task],
                        }
                    )
                dataset.save_episode()
                episodes_meta.append(
                    {"episode_index": len(episodes_meta), "task": task, "seed": seed, "length": episode.length}
                )
                kept[task].append(seed)
                frames += episode.length
            if len(kept[task]) < cfg.episodes_per_task:
                logger.warning(
                    "%s: only %d/%d successful episodes after %d attempts",
                    task, len(kept[task]), cfg.episodes_per_task, cfg.max_attempts_per_task,
                )
            logger.info("%s: kept %d, dropped %d %s", task, len(kept[task]), len(dropped[task]), dropped[task])
        if not episodes_meta:
            raise RuntimeError(f"tasks: no successful episode for {cfg.task_names}; nothing to write")
        dataset.finalize()
        doc = {
            "format_version": SEEDS_FORMAT_VERSION,
            "recorder": "lerobot-baat-record-aloha",
            "repo_id": cfg.repo_id,
            "tasks": cfg.tasks,
            "base_seed": cfg.seed,
            "episodes_per_task": cfg.episodes_per_task,
            "max_attempts_per_task": cfg.max_attempts_per_task,
            "episode_length": cfg.episode_length,
            "stop_on_success": cfg.stop_on_success,
            "seeds": kept,
            "dropped_seeds": dropped,
            "episodes": episodes_meta,
        }
        (tmp_root / SEEDS_FILE).write_text(json.dumps(doc, indent=1))
        if root.exists():
            raise FileExistsError(f"root: {str(root)!r} appeared while recording; not overwriting it")
        os.rename(tmp_root, root)
    except BaseException:
        shutil.rmtree(tmp_root, ignore_errors=True)
        raise
    finally:
        if previous_handler is not None:
            signal.signal(signal.SIGTERM, previous_handler)
    summary = RecordSummary(root, cfg.repo_id, len(episodes_meta), frames, kept, dropped, time.perf_counter() - start)
    logger.info("Wrote %d episodes (%d frames) to %s in %.1f s", summary.num_episodes, frames, root, summary.seconds)
    return summary


def load_recorded_seeds(root: str | Path, include_dropped: bool = False) -> dict[str, list[int]]:
    """``{task: [seed, ...]}`` of the episodes recorded at ``root`` (with ``include_dropped``, failed ones too)."""
    path = Path(root) / SEEDS_FILE
    if not path.is_file():
        raise FileNotFoundError(f"root: expected a dataset written by lerobot-baat-record-aloha with {path}")
    doc = json.loads(path.read_text())
    seeds = {task: list(map(int, s)) for task, s in doc["seeds"].items()}
    if include_dropped:
        for task, extra in doc.get("dropped_seeds", {}).items():
            seeds.setdefault(task, []).extend(map(int, extra))
    return seeds


def parse_args(argv: list[str] | None = None) -> RecordAlohaConfig:
    """Parse CLI flags (``sys.argv[1:]`` when ``argv`` is None) into a validated config."""
    try:
        return draccus.parse(config_class=RecordAlohaConfig, args=argv)
    except draccus.utils.ParsingError as err:
        if isinstance(err.__cause__, ValueError):  # our __post_init__ message, not draccus' wrapper
            raise err.__cause__ from None
        raise


def main(argv: list[str] | None = None) -> None:
    """Console script ``lerobot-baat-record-aloha``."""
    from lerobot.utils.utils import init_logging

    init_logging()
    record_aloha(parse_args(argv))


if __name__ == "__main__":
    main()
