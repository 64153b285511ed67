"""Record MetaWorld scripted-expert demonstrations as a state-only LeRobotDataset (v3).

``lerobot-baat-record-metaworld --tasks=mt50 --episodes_per_task=50 --root=data/metaworld_mt50``

For every task (``--tasks``: task names, a comma list, ``mt10``/``mt25``/``mt50`` or LeRobot's
difficulty groups), the recorder resets a ``metaworld_state`` env with seeds ``seed, seed+1, ...``
(each seed fixes the object/goal positions), runs MetaWorld's scripted expert and keeps the
successful episodes until it has ``episodes_per_task`` of them, or gives up after
``max_attempts_per_task`` attempts (default ``2 * episodes_per_task + 10``); failed attempts are
dropped and counted per task. Frames are written with
``LeRobotDataset.create(..., use_videos=False)``: ``observation.state`` (4: hand xyz + gripper
opening), ``observation.environment_state`` (39: MetaWorld's full observation), ``action`` (4, what
was executed) and the task's language description (``TASK_DESCRIPTIONS``), at the env's 80 fps.

Seeds. ``meta/baat_record_seeds.json`` stores the seeds of the kept episodes per task (in episode
order), the dropped seeds, the per-episode perturbation parameters and the recorder settings;
``load_recorded_seeds(root)`` returns ``{task: [seed, ...]}`` so that evaluation can avoid them
(``lerobot-eval`` seeds episode ``i`` with ``--seed + i``, default 1000; the recorder's default
base seed is 100000, far from it). An episode replays exactly from its seed and recorded actions
(``lerobot_baat.benchmark.metaworld_experts.replay_success``).

Human-like perturbation (on by default, ``--perturb=false`` records the plain expert). Each
episode draws its own parameters from an RNG seeded by (reset seed, task index), so a recording
is reproducible:

* Speed: a per-episode factor ``s ~ U(speed_min, speed_max)`` (default [0.7, 1.3]) scales the
  expert's xyz command, i.e. the hand's velocity (one action unit moves the mocap 1 cm per step).
  The experts are closed-loop (a proportional controller on the current observation), so a slow
  episode simply takes more steps to converge and a fast one fewer; no step of the stream is
  skipped or repeated blindly (that would replay commands computed for another state), which is
  what keeps the episodes succeeding. Commands already at the action bound (large moves) cannot go
  faster: there ``s > 1`` only shortens the unsaturated phases. Measured on 10 seeds with only this
  perturbation: s=0.7 makes episodes 30-70% longer; s=1.3 makes reach/push/pick-place/drawer-open
  8-17% shorter and leaves window-open and button-press-topdown (expert saturated ~all the time)
  unchanged. Slow execution costs some pushing force in contact-rich tasks (door-open: 14/20
  successes at s=0.7 against 19/20 plain); such episodes are dropped and retried with new seeds.
  The gripper command is never scaled.
* Pauses: at each step (after the first), with probability ``pause_prob`` (default 0.01) and at
  most ``max_pauses`` (2) times per episode, the operator stops for ``U{pause_min_steps,
  pause_max_steps}`` (3-10) steps: zero xyz motion, gripper command held at its last value (a
  grasped object stays grasped).
* Noise: Gaussian noise with per-step std ``noise_std`` (0.05 action units = 0.5 mm per step) on the
  xyz command of every non-pause step; the closed-loop expert corrects it. By default
  (``noise_kind=smooth``) it is temporally smooth, as a person's deviations are: a first-order
  low-pass filter (a stationary AR(1) process n_t = rho n_{t-1} + sqrt(1 - rho^2) e_t, e_t ~ N(0,
  noise_std^2), rho = exp(-1 / noise_time_constant)) with the same per-step std as the i.i.d. noise
  (``noise_kind=iid``, the recorder's earlier default, ~0.006 MSE of unpredictable jitter per chunk
  element in normalized units). A pause does not reset the filter.
Actions are clipped to [-1, 1]. Only successful episodes are kept, as without perturbation.

The dataset is written into a temporary folder next to ``root`` and renamed to ``root`` at the end;
an existing ``root`` is refused and nothing is left behind on any error.
"""

from __future__ import annotations

import json
import logging
import os
import shutil
import time
import uuid
from dataclasses import asdict, dataclass, field
from pathlib import Path

import draccus
import numpy as np
from tqdm import tqdm
from tqdm.contrib.logging import logging_redirect_tqdm

from lerobot_baat.benchmark.envs.metaworld_state import (
    ACTION_DIM,
    ACTION_NAMES,
    AGENT_POS_DIM,
    AGENT_POS_NAMES,
    ENV_STATE_DIM,
    ENV_STATE_NAMES,
    METAWORLD_FPS,
    METAWORLD_MAX_PATH_LENGTH,
    TASK_DESCRIPTIONS,
    MetaworldStateEnv,
    task_list,
)
from lerobot_baat.benchmark.metaworld_experts import ExpertEpisode, make_expert_policy, run_expert_episode

logger = logging.getLogger(__name__)

SEEDS_FILE = "meta/baat_record_seeds.json"
SEEDS_FORMAT_VERSION = 1
DEFAULT_BASE_SEED = 100_000
_TASK_INDEX = {name: i for i, name in enumerate(sorted(TASK_DESCRIPTIONS))}  # perturbation RNG stream id
NOISE_KINDS = ("smooth", "iid")


@dataclass
class PerturbationConfig:
    """Human-like perturbation knobs (see the module docstring)."""

    # Per-episode speed factor range on the xyz command.
    speed_min: float = 0.7
    speed_max: float = 1.3
    # Per-step probability of starting a pause, and the most pauses per episode.
    pause_prob: float = 0.01
    max_pauses: int = 2
    # Pause length range in steps (inclusive).
    pause_min_steps: int = 3
    pause_max_steps: int = 10
    # Per-step std of the Gaussian noise on the xyz command, in action units (1 = 1 cm per step).
    noise_std: float = 0.05
    # "smooth": low-pass-filtered (AR(1)) noise with that per-step std; "iid": independent per step.
    noise_kind: str = "smooth"
    # Time constant of the smooth noise's filter, in steps (rho = exp(-1 / it)); 10 steps = 0.125 s.
    noise_time_constant: float = 10.0

    def __post_init__(self):
        if not 0.0 < self.speed_min <= self.speed_max:
            raise ValueError(
                "perturbation.speed_min/speed_max: expected 0 < speed_min <= speed_max, "
                f"got speed_min={self.speed_min}, speed_max={self.speed_max}"
            )
        if not 0.0 <= self.pause_prob <= 1.0:
            raise ValueError(
                f"perturbation.pause_prob: expected a probability in [0, 1], got {self.pause_prob}"
            )
        if self.max_pauses < 0:
            raise ValueError(f"perturbation.max_pauses: expected an integer >= 0, got {self.max_pauses}")
        if not 1 <= self.pause_min_steps <= self.pause_max_steps:
            raise ValueError(
                "perturbation.pause_min_steps/pause_max_steps: expected "
                f"1 <= pause_min_steps <= pause_max_steps, got pause_min_steps={self.pause_min_steps}, "
                f"pause_max_steps={self.pause_max_steps}"
            )
        if not (np.isfinite(self.noise_std) and self.noise_std >= 0.0):
            raise ValueError(f"perturbation.noise_std: expected a finite value >= 0, got {self.noise_std}")
        if self.noise_kind not in NOISE_KINDS:
            raise ValueError(
                f"perturbation.noise_kind: expected one of {list(NOISE_KINDS)}, got {self.noise_kind!r}"
            )
        if not (np.isfinite(self.noise_time_constant) and self.noise_time_constant > 0.0):
            raise ValueError(
                f"perturbation.noise_time_constant: expected a finite value > 0 (steps), "
                f"got {self.noise_time_constant}"
            )

    @property
    def noise_rho(self) -> float:
        """Per-step correlation of consecutive noise samples (0 for i.i.d. noise)."""
        return 0.0 if self.noise_kind == "iid" else float(np.exp(-1.0 / self.noise_time_constant))


class HumanLikePerturbation:
    """Per-episode action transform ``(expert_action, step) -> executed action``.

    Draws the episode's speed factor at construction; pauses and noise are drawn step by step from
    the same RNG, so an episode is a deterministic function of (config, rng seed, observations).
    """

    def __init__(self, cfg: PerturbationConfig, rng: np.random.Generator):
        self.cfg = cfg
        self.rng = rng
        self.speed = float(rng.uniform(cfg.speed_min, cfg.speed_max))
        self.pauses: list[tuple[int, int]] = []  # (start step, length)
        self._pause_left = 0
        self._last_gripper = 0.0
        # Stationary start: the first sample already has the per-step std.
        self._noise = rng.normal(0.0, cfg.noise_std, size=3)

    def next_noise(self) -> np.ndarray:
        """One xyz noise sample (3,): AR(1) with stationary std noise_std (rho = 0 gives i.i.d.)."""
        rho = self.cfg.noise_rho
        innovation = self.rng.normal(0.0, self.cfg.noise_std, size=3)
        self._noise = rho * self._noise + np.sqrt(1.0 - rho**2) * innovation
        return self._noise

    def __call__(self, expert_action: np.ndarray, step: int) -> np.ndarray:
        cfg = self.cfg
        start_pause = self.rng.random() < cfg.pause_prob  # drawn every step: a stable RNG stream
        if self._pause_left > 0:
            self._pause_left -= 1
            return self._hold()
        if step > 0 and start_pause and len(self.pauses) < cfg.max_pauses:
            length = int(self.rng.integers(cfg.pause_min_steps, cfg.pause_max_steps + 1))
            self.pauses.append((int(step), length))
            self._pause_left = length - 1
            return self._hold()
        action = np.array(expert_action, dtype=np.float64)  # (4,)
        action[:3] = action[:3] * self.speed + self.next_noise()
        action = np.clip(action, -1.0, 1.0).astype(np.float32)
        self._last_gripper = float(action[3])
        return action

    def _hold(self) -> np.ndarray:
        return np.array([0.0, 0.0, 0.0, self._last_gripper], dtype=np.float32)

    def params(self) -> dict:
        return {
            "speed": self.speed,
            "pauses": [list(p) for p in self.pauses],
            "noise_std": self.cfg.noise_std,
            "noise_kind": self.cfg.noise_kind,
            "noise_time_constant": self.cfg.noise_time_constant,
        }


def episode_rng(task: str, seed: int) -> np.random.Generator:
    """The perturbation RNG of the episode of ``task`` reset with ``seed``."""
    return np.random.default_rng([int(seed), _TASK_INDEX[task], 0xBAA7])


def run_demo_episode(
    env: MetaworldStateEnv,
    seed: int,
    perturbation: PerturbationConfig | None,
    policy=None,
) -> tuple[ExpertEpisode, dict | None]:
    """One expert episode from ``seed``, perturbed if ``perturbation`` is given; (episode, params)."""
    if perturbation is None:
        return run_expert_episode(env, seed, policy=policy), None
    transform = HumanLikePerturbation(perturbation, episode_rng(env.task, seed))
    episode = run_expert_episode(env, seed, action_transform=transform, policy=policy)
    return episode, transform.params()


@dataclass
class RecordMetaworldConfig:
    # Task names, comma list, mt10 / mt25 / mt50, or LeRobot's difficulty groups (easy, medium, ...).
    tasks: str = "mt50"
    # Successful episodes to keep per task.
    episodes_per_task: int = 50
    # Output folder (must not exist). Default: $HF_LEROBOT_HOME/<repo_id>.
    root: Path | None = None
    # Dataset id written in the metadata. Default: local/metaworld_<tasks>.
    repo_id: str | None = None
    # Base reset seed: attempt k of every task resets with seed + k.
    seed: int = DEFAULT_BASE_SEED
    # Attempts per task before giving up on reaching episodes_per_task. Default: 2 * episodes_per_task + 10.
    max_attempts_per_task: int | None = None
    # Step limit per episode (MetaWorld's max_path_length is 500).
    episode_length: int = METAWORLD_MAX_PATH_LENGTH
    # Human-like perturbation of the expert (speed, pauses, noise); false records the plain expert.
    perturb: bool = True
    perturbation: PerturbationConfig = field(default_factory=PerturbationConfig)

    def __post_init__(self):
        for name in ("episodes_per_task", "episode_length"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name}: expected an integer >= 1, got {value!r}")
        if self.max_attempts_per_task is None:
            self.max_attempts_per_task = 2 * self.episodes_per_task + 10
        elif self.max_attempts_per_task < self.episodes_per_task:
            raise ValueError(
                "max_attempts_per_task: expected an integer >= episodes_per_task "
                f"({self.episodes_per_task}), got {self.max_attempts_per_task}"
            )
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed: expected an integer >= 0, got {self.seed!r}")
        self.task_names = task_list(self.tasks, field_name="tasks")
        if self.repo_id is None:
            slug = "_".join(t.strip().lower() for t in self.tasks.split(",") if t.strip())
            self.repo_id = f"local/metaworld_{slug}"
        if self.root is None:
            from lerobot.utils.constants import HF_LEROBOT_HOME

            self.root = HF_LEROBOT_HOME / self.repo_id
        self.root = Path(self.root).expanduser()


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


def dataset_features() -> dict[str, dict]:
    return {
        "observation.state": {"dtype": "float32", "shape": (AGENT_POS_DIM,), "names": AGENT_POS_NAMES},
        "observation.environment_state": {
            "dtype": "float32",
            "shape": (ENV_STATE_DIM,),
            "names": ENV_STATE_NAMES,
        },
        "action": {"dtype": "float32", "shape": (ACTION_DIM,), "names": ACTION_NAMES},
    }


def _record_task(
    cfg: RecordMetaworldConfig,
    task: str,
    dataset,
    stats: TaskRecordStats,
    episodes_meta: list[dict],
    perturbation: PerturbationConfig | None,
    progress: tqdm,
) -> None:
    """Attempt seeds ``cfg.seed + k`` for ``task`` until enough successes; add the kept episodes."""
    env = MetaworldStateEnv(task=task, render_mode=None, episode_length=cfg.episode_length)
    policy = make_expert_policy(task)
    description = TASK_DESCRIPTIONS[task]
    try:
        for attempt in range(cfg.max_attempts_per_task):
            if stats.kept >= cfg.episodes_per_task:
                break
            seed = cfg.seed + attempt
            episode, params = run_demo_episode(env, seed, perturbation, policy=policy)
            if not episode.success:
                stats.dropped += 1
                stats.dropped_seeds.append(seed)
                progress.set_postfix(task=task, dropped=stats.dropped)
                continue
            for t in range(episode.length):
                dataset.add_frame(
                    {
                        "observation.state": episode.agent_pos[t],
                        "observation.environment_state": episode.environment_state[t],
                        "action": episode.actions[t],
                        "task": description,
                    }
                )
            dataset.save_episode()
            episodes_meta.append(
                {
                    "episode_index": len(episodes_meta),
                    "task": task,
                    "seed": seed,
                    "length": episode.length,
                    "perturbation": params,
                }
            )
            stats.kept += 1
            stats.kept_seeds.append(seed)
            stats.frames += episode.length
            progress.update(1)
            progress.set_postfix(task=task, dropped=stats.dropped)
    finally:
        env.close()
    if stats.kept < cfg.episodes_per_task:
        logger.warning(
            "%s: only %d/%d successful episodes after %d attempts",
            task,
            stats.kept,
            cfg.episodes_per_task,
            cfg.max_attempts_per_task,
        )
    logger.info("%s: kept %d, dropped %d %s", task, stats.kept, stats.dropped, stats.dropped_seeds)


def record_metaworld(cfg: RecordMetaworldConfig) -> RecordSummary:
    """Record ``cfg.tasks`` into a new LeRobotDataset at ``cfg.root`` (see the module docstring)."""
    from lerobot.datasets import LeRobotDataset

    root: Path = cfg.root
    if root.exists():
        raise FileExistsError(f"root: expected a path that does not exist yet, got existing {str(root)!r}")
    root.parent.mkdir(parents=True, exist_ok=True)
    tmp_root = root.parent / f".{root.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    perturbation = cfg.perturbation if cfg.perturb else None
    per_task = {task: TaskRecordStats() for task in cfg.task_names}
    episodes_meta: list[dict] = []
    start = time.perf_counter()
    logger.info(
        "Recording %d task(s) x %d episode(s) into %s (perturb=%s)",
        len(cfg.task_names),
        cfg.episodes_per_task,
        root,
        cfg.perturb,
    )
    try:
        dataset = LeRobotDataset.create(
            repo_id=cfg.repo_id,
            fps=METAWORLD_FPS,
            features=dataset_features(),
            root=tmp_root,
            robot_type="sawyer",
            use_videos=False,
        )
        progress = tqdm(total=len(cfg.task_names) * cfg.episodes_per_task, desc="MetaWorld demos", unit="ep")
        with logging_redirect_tqdm():
            for task in cfg.task_names:
                _record_task(cfg, task, dataset, per_task[task], episodes_meta, perturbation, progress)
        progress.close()
        if not episodes_meta:
            raise RuntimeError(f"tasks: no successful episode for {cfg.task_names}; nothing to write")
        dataset.finalize()
        seeds_doc = {
            "format_version": SEEDS_FORMAT_VERSION,
            "repo_id": cfg.repo_id,
            "tasks": cfg.tasks,
            "base_seed": cfg.seed,
            "episodes_per_task": cfg.episodes_per_task,
            "max_attempts_per_task": cfg.max_attempts_per_task,
            "episode_length": cfg.episode_length,
            "perturb": cfg.perturb,
            "perturbation": asdict(cfg.perturbation) if cfg.perturb else None,
            "seeds": {task: s.kept_seeds for task, s in per_task.items()},
            "dropped_seeds": {task: s.dropped_seeds for task, s in per_task.items()},
            "episodes": episodes_meta,
        }
        (tmp_root / SEEDS_FILE).write_text(json.dumps(seeds_doc, indent=1))
        if root.exists():
            raise FileExistsError(f"root: {str(root)!r} appeared while recording; not overwriting it")
        os.rename(tmp_root, root)
    except BaseException:
        shutil.rmtree(tmp_root, ignore_errors=True)
        raise
    summary = RecordSummary(
        root=root,
        repo_id=cfg.repo_id,
        num_episodes=len(episodes_meta),
        num_frames=sum(s.frames for s in per_task.values()),
        per_task=per_task,
        seconds=time.perf_counter() - start,
    )
    logger.info(
        "Wrote %d episodes (%d frames) to %s in %.1f s; dropped per task: %s",
        summary.num_episodes,
        summary.num_frames,
        root,
        summary.seconds,
        {task: s.dropped for task, s in per_task.items()},
    )
    return summary


def load_recorded_seeds(root: str | Path, include_dropped: bool = False) -> dict[str, list[int]]:
    """``{task: [seed, ...]}`` of the episodes recorded in the dataset at ``root`` (episode order).

    With ``include_dropped``, the seeds of failed (not recorded) attempts are appended too.
    """
    path = Path(root) / SEEDS_FILE
    if not path.is_file():
        raise FileNotFoundError(
            f"root: expected a dataset written by lerobot-baat-record-metaworld with {path}"
        )
    doc = json.loads(path.read_text())
    seeds = {task: list(map(int, s)) for task, s in doc["seeds"].items()}
    if include_dropped:
        for task, dropped in doc.get("dropped_seeds", {}).items():
            seeds.setdefault(task, []).extend(map(int, dropped))
    return seeds


def load_recorded_episodes(root: str | Path) -> list[dict]:
    """Per-episode records (episode_index, task, seed, length, perturbation) of a recorded dataset."""
    path = Path(root) / SEEDS_FILE
    if not path.is_file():
        raise FileNotFoundError(
            f"root: expected a dataset written by lerobot-baat-record-metaworld with {path}"
        )
    return json.loads(path.read_text())["episodes"]


def parse_args(argv: list[str] | None = None) -> RecordMetaworldConfig:
    """Parse CLI flags (``sys.argv[1:]`` when ``argv`` is None) into a validated config."""
    try:
        return draccus.parse(config_class=RecordMetaworldConfig, args=argv)
    except draccus.utils.ParsingError as err:
        if isinstance(err.__cause__, ValueError):  # our __post_init__ message, not draccus' wrapper
            raise err.__cause__ from None
        raise


def main(argv: list[str] | None = None) -> None:
    """Console script ``lerobot-baat-record-metaworld``."""
    from lerobot.utils.utils import init_logging

    init_logging()  # LeRobot's console logging (INFO), as its own scripts do
    record_metaworld(parse_args(argv))


if __name__ == "__main__":
    main()
