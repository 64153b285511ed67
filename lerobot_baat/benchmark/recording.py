"""What both demonstration recorders share (``lerobot-baat-record-metaworld``, ``lerobot-baat-record-aloha``).

A recorder resets its env with seeds ``seed, seed+1, ...`` per task, runs its scripted expert and keeps the
episodes it accepts until it has ``episodes_per_task`` of them, or gives up after ``max_attempts_per_task``
attempts; the rest are dropped and their seeds kept too. The kept episodes are written with
``LeRobotDataset.create(..., use_videos=False)`` (camera frames as lossless PNG images, which read back
exactly) into a temporary folder next to ``root``, then
``meta/baat_record_seeds.json`` (the kept and dropped seeds per task, one record per episode, the recorder's
settings), and the folder is renamed to ``root``: an existing ``root`` is refused and nothing is left behind on
any error, SIGTERM included. The seeds let evaluation avoid them (``load_recorded_seeds``).

`Recorder` is that loop; each embodiment's subclass gives its config (a `RecordConfig`), its dataset features,
its settings in the seeds file and its episodes (`Recorder.episodes`: env and expert).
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
from collections.abc import Callable, Iterator, Mapping
from contextlib import AbstractContextManager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import draccus
from tqdm import tqdm
from tqdm.contrib.logging import logging_redirect_tqdm

from lerobot_baat.benchmark.embodiments import SEEDS_FILE

logger = logging.getLogger(__name__)

SEEDS_FORMAT_VERSION = 1
# Attempt k of a task resets with seed + k; lerobot-eval seeds its episodes from --seed (1000 in this project),
# far below it.
DEFAULT_BASE_SEED = 100_000


@dataclass
class RecordConfig:
    """The fields every recorder takes. A subclass gives `tasks` its default, declares `episode_length` (the step
    limit per episode, its env's default) first among its own fields, and lists its tasks (`resolve_tasks`)."""

    # Which tasks to record (each recorder lists its names).
    tasks: str
    # Successful episodes to keep per task.
    episodes_per_task: int = 50
    # Output folder (must not exist). Default: $HF_LEROBOT_HOME/<repo_id>.
    root: Path | None = None
    # Dataset id written in the metadata. Default: local/<embodiment>_<tasks> (e.g. local/metaworld_mt50).
    repo_id: str | None = None
    # Base reset seed: attempt k of every task resets with seed + k (keep it away from eval seeds).
    seed: int = DEFAULT_BASE_SEED
    # Attempts per task before giving up on reaching episodes_per_task. Default: 2 * episodes_per_task + 10.
    max_attempts_per_task: int | None = None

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
        self.task_names = self.resolve_tasks()
        if self.repo_id is None:
            self.repo_id = self.default_repo_id()
        if self.root is None:
            from lerobot.utils.constants import HF_LEROBOT_HOME

            self.root = HF_LEROBOT_HOME / self.repo_id
        self.root = Path(self.root).expanduser()

    def resolve_tasks(self) -> list[str]:
        """The task names `tasks` lists; a ValueError naming the field when it is not valid."""
        raise NotImplementedError

    def default_repo_id(self) -> str:
        raise NotImplementedError


def dataset_features(state_names: list[str], env_state_names: list[str], action_names: list[str]) -> dict[str, dict]:
    """The recorded frame's features: the robot state, the env state and the executed action (float32)."""
    return {
        key: {"dtype": "float32", "shape": (len(names),), "names": names}
        for key, names in (("observation.state", state_names), ("observation.environment_state", env_state_names),
                           ("action", action_names))
    }


@dataclass
class Attempt:
    """One attempted episode: ``episode`` has ``agent_pos``, ``environment_state`` and ``actions`` per step
    (observations seen before the action) and ``length``; ``kept`` whether the recorder accepts it; ``record``
    the recorder's own entries of its episode record in the seeds file."""

    episode: Any
    kept: bool
    record: dict = field(default_factory=dict)


@dataclass
class TaskRecordStats:
    kept: int = 0
    dropped: int = 0
    kept_seeds: list[int] = field(default_factory=list)
    dropped_seeds: list[int] = field(default_factory=list)
    frames: int = 0


@dataclass
class RecordSummary:
    root: Path
    repo_id: str
    num_episodes: int
    num_frames: int
    per_task: dict[str, TaskRecordStats]
    seconds: float


def _exit_on_sigterm(signum, frame):
    raise SystemExit(128 + signum)


class Recorder:
    """One recording (see the module docstring); a subclass sets the class attributes and the three methods."""

    config_class: ClassVar[type[RecordConfig]]
    # The console script, written as the seeds file's "recorder" (None: none written, as in the first MetaWorld
    # datasets; embodiments.embodiment_of_seeds reads a missing name as MetaWorld's).
    recorder: ClassVar[str | None]
    fps: ClassVar[int]
    robot_type: ClassVar[str]
    task_descriptions: ClassVar[Mapping[str, str]]  # task -> the frames' language description
    progress_label: ClassVar[str]

    def __init__(self, cfg: RecordConfig):
        self.cfg = cfg

    def features(self) -> dict[str, dict]:
        raise NotImplementedError

    def settings(self) -> dict:
        """The recorder's own settings in the seeds file (after episode_length)."""
        raise NotImplementedError

    def episodes(self, task: str) -> AbstractContextManager[Callable[[int], Attempt]]:
        """The task's episode runner (seed -> Attempt), with the envs it needs open while it is in use."""
        raise NotImplementedError

    def frames(self, episode) -> Iterator[dict]:
        """The dataset frames of a kept episode, step by step, without the task (the features of `features`)."""
        for t in range(episode.length):
            yield {"observation.state": episode.agent_pos[t],
                   "observation.environment_state": episode.environment_state[t], "action": episode.actions[t]}

    def record(self) -> RecordSummary:
        """Record ``cfg.tasks`` into a new LeRobotDataset at ``cfg.root``."""
        from lerobot.datasets import LeRobotDataset

        cfg = self.cfg
        root: Path = cfg.root
        if root.exists():
            raise FileExistsError(f"root: expected a path that does not exist yet, got existing {str(root)!r}")
        root.parent.mkdir(parents=True, exist_ok=True)
        tmp_root = root.parent / f".{root.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}"
        per_task = {task: TaskRecordStats() for task in cfg.task_names}
        episodes_meta: list[dict] = []
        start = time.perf_counter()
        logger.info("Recording %d task(s) x %d episode(s) into %s (%s)", len(cfg.task_names), cfg.episodes_per_task,
                    root, self.settings())
        # SIGTERM (kill, a scheduler's timeout) becomes SystemExit, so the cleanup below also runs then.
        previous_handler = None
        if threading.current_thread() is threading.main_thread():
            previous_handler = signal.signal(signal.SIGTERM, _exit_on_sigterm)
        try:
            dataset = LeRobotDataset.create(repo_id=cfg.repo_id, fps=self.fps, features=self.features(),
                                            root=tmp_root, robot_type=self.robot_type, use_videos=False)
            progress = tqdm(total=len(cfg.task_names) * cfg.episodes_per_task, desc=self.progress_label, unit="ep")
            with logging_redirect_tqdm():
                for task in cfg.task_names:
                    self._record_task(task, dataset, per_task[task], episodes_meta, progress)
            progress.close()
            if not episodes_meta:
                raise RuntimeError(f"tasks: no successful episode for {cfg.task_names}; nothing to write")
            dataset.finalize()
            (tmp_root / SEEDS_FILE).write_text(json.dumps(self.seeds_doc(per_task, episodes_meta), indent=1))
            if root.exists():
                raise FileExistsError(f"root: {str(root)!r} appeared while recording; not overwriting it")
            os.rename(tmp_root, root)
        except BaseException:
            shutil.rmtree(tmp_root, ignore_errors=True)
            raise
        finally:
            if previous_handler is not None:
                signal.signal(signal.SIGTERM, previous_handler)
        summary = RecordSummary(root=root, repo_id=cfg.repo_id, num_episodes=len(episodes_meta),
                                num_frames=sum(s.frames for s in per_task.values()), per_task=per_task,
                                seconds=time.perf_counter() - start)
        logger.info("Wrote %d episodes (%d frames) to %s in %.1f s; dropped per task: %s", summary.num_episodes,
                    summary.num_frames, root, summary.seconds, {task: s.dropped for task, s in per_task.items()})
        return summary

    def _record_task(self, task: str, dataset, stats: TaskRecordStats, episodes_meta: list[dict],
                     progress: tqdm) -> None:
        """Attempt seeds ``cfg.seed + k`` for ``task`` until enough are kept; add the kept episodes."""
        cfg = self.cfg
        description = self.task_descriptions[task]
        with self.episodes(task) as run:
            for attempt in range(cfg.max_attempts_per_task):
                if stats.kept >= cfg.episodes_per_task:
                    break
                seed = cfg.seed + attempt
                result = run(seed)
                if not result.kept:
                    stats.dropped += 1
                    stats.dropped_seeds.append(seed)
                    progress.set_postfix(task=task, dropped=stats.dropped)
                    continue
                episode = result.episode
                for frame in self.frames(episode):
                    dataset.add_frame({**frame, "task": description})
                dataset.save_episode()
                episodes_meta.append({"episode_index": len(episodes_meta), "task": task, "seed": seed,
                                      "length": episode.length, **result.record})
                stats.kept += 1
                stats.kept_seeds.append(seed)
                stats.frames += episode.length
                progress.update(1)
                progress.set_postfix(task=task, dropped=stats.dropped)
        if stats.kept < cfg.episodes_per_task:
            logger.warning("%s: only %d/%d successful episodes after %d attempts", task, stats.kept,
                           cfg.episodes_per_task, cfg.max_attempts_per_task)
        logger.info("%s: kept %d, dropped %d %s", task, stats.kept, stats.dropped, stats.dropped_seeds)

    def seeds_doc(self, per_task: dict[str, TaskRecordStats], episodes_meta: list[dict]) -> dict:
        """``meta/baat_record_seeds.json``: the format, the recorder and its settings, the kept and dropped
        seeds per task and one record per episode (in episode order)."""
        cfg = self.cfg
        doc: dict = {"format_version": SEEDS_FORMAT_VERSION}
        if self.recorder is not None:
            doc["recorder"] = self.recorder
        return {
            **doc, "repo_id": cfg.repo_id, "tasks": cfg.tasks, "base_seed": cfg.seed,
            "episodes_per_task": cfg.episodes_per_task, "max_attempts_per_task": cfg.max_attempts_per_task,
            "episode_length": cfg.episode_length, **self.settings(),
            "seeds": {task: s.kept_seeds for task, s in per_task.items()},
            "dropped_seeds": {task: s.dropped_seeds for task, s in per_task.items()},
            "episodes": episodes_meta,
        }


def read_seeds(root: str | Path, recorder: str) -> dict:
    """The seeds file of a dataset that ``recorder`` wrote at ``root``."""
    path = Path(root) / SEEDS_FILE
    if not path.is_file():
        raise FileNotFoundError(f"root: expected a dataset written by {recorder} with {path}")
    return json.loads(path.read_text())


def recorded_seeds(doc: dict, include_dropped: bool = False) -> dict[str, list[int]]:
    """``{task: [seed, ...]}`` of a seeds file's episodes (episode order); with ``include_dropped``, the seeds of
    the dropped attempts appended."""
    seeds = {task: list(map(int, s)) for task, s in doc["seeds"].items()}
    if include_dropped:
        for task, dropped in doc.get("dropped_seeds", {}).items():
            seeds.setdefault(task, []).extend(map(int, dropped))
    return seeds


def parse_config(config_class: type[RecordConfig], argv: list[str] | None = None) -> RecordConfig:
    """CLI flags (``sys.argv[1:]`` when ``argv`` is None) as a validated config."""
    try:
        return draccus.parse(config_class=config_class, args=argv)
    except draccus.utils.ParsingError as err:
        if isinstance(err.__cause__, ValueError):  # our __post_init__ message, not draccus' wrapper
            raise err.__cause__ from None
        raise


def run_cli(recorder_class: type[Recorder], argv: list[str] | None = None) -> None:
    """A recorder's console script: LeRobot's console logging (INFO), as its own scripts do, then the recording."""
    from lerobot.utils.utils import init_logging

    init_logging()
    recorder_class(parse_config(recorder_class.config_class, argv)).record()
