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

Pixels (``--obs_type=pixels_agent_pos``): the frames hold exactly what LeRobot's own ``metaworld`` env
(``lerobot-eval --env.type=metaworld``, ``obs_type=pixels_agent_pos``) gives a policy, so a policy trained on
them is evaluated by unmodified ``lerobot-eval``: ``observation.image`` (the corner2 camera, LeRobot's
viewpoint, flipped upright as LeRobot flips it; stored as lossless PNG), ``observation.state`` (4: hand xyz +
gripper opening, LeRobot's ``agent_pos``), ``action`` (4) and LeRobot's task descriptions
(``lerobot.envs.metaworld.TASK_DESCRIPTIONS``, which is what ``lerobot-eval`` passes as the task); no
``observation.environment_state``, which LeRobot's env does not have. The env renders 480x480 frames (LeRobot's
env cannot render another size); ``--image_size=S`` stores them resized to S x S with the policy's own resize
(``lerobot_baat.policy.image_transforms.resize_frame``), which ``--policy.image_size=S`` applies to the 480x480
frames at evaluation. Rendering costs ~0.2 s a step on a 2-core CPU (``scripts/benchmark_rendering.py``).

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

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from lerobot.utils.constants import ACTION, OBS_IMAGE, OBS_STATE

from lerobot_baat.benchmark.embodiments import METAWORLD
from lerobot_baat.benchmark.envs.metaworld_state import (
    ACTION_NAMES,
    AGENT_POS_NAMES,
    ENV_STATE_NAMES,
    METAWORLD_FPS,
    METAWORLD_MAX_PATH_LENGTH,
    TASK_DESCRIPTIONS,
    MetaworldStateEnv,
    _import_metaworld,
    task_list,
)
from lerobot_baat.benchmark.metaworld_experts import ExpertEpisode, make_expert_policy, run_expert_episode
from lerobot_baat.policy.image_transforms import resize_frame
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

_TASK_INDEX = {name: i for i, name in enumerate(sorted(TASK_DESCRIPTIONS))}  # perturbation RNG stream id
NOISE_KINDS = ("smooth", "iid")
OBS_TYPES = ("state", "pixels_agent_pos")
ENV_FRAME_SIZE = 480  # LeRobot's metaworld env renders 480x480 (MetaWorld's default; not configurable there)
MIN_IMAGE_SIZE = 16


@dataclass
class PerturbationConfig:
    """Human-like perturbation knobs (see the module docstring)."""

    # Per-episode speed factor range on the xyz command: its lower end.
    speed_min: float = 0.7
    # Upper end of the speed factor range.
    speed_max: float = 1.3
    # Per-step probability of starting a pause.
    pause_prob: float = 0.01
    # Most pauses per episode.
    max_pauses: int = 2
    # Shortest pause, in steps.
    pause_min_steps: int = 3
    # Longest pause, in steps (inclusive).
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
class RecordMetaworldConfig(RecordConfig):
    # Task names, comma list, mt10 / mt25 / mt50, or LeRobot's difficulty groups (easy, medium, ...).
    tasks: str = "mt50"
    # Step limit per episode (MetaWorld's max_path_length is 500).
    episode_length: int = METAWORLD_MAX_PATH_LENGTH
    # Human-like perturbation of the expert (speed, pauses, noise); false records the plain expert.
    perturb: bool = True
    perturbation: PerturbationConfig = field(default_factory=PerturbationConfig)
    # "state": our metaworld_state features (observation.state, observation.environment_state); "pixels_agent_pos":
    # LeRobot's metaworld env features (observation.image, observation.state), for lerobot-eval --env.type=metaworld.
    obs_type: str = "state"
    # Side of the stored frames in px (obs_type=pixels_agent_pos): 480 = the env's frames as they are; smaller
    # = resized with the policy's resize (use the same --policy.image_size).
    image_size: int = ENV_FRAME_SIZE

    def __post_init__(self):
        if self.obs_type not in OBS_TYPES:
            raise ValueError(f"obs_type: expected one of {list(OBS_TYPES)}, got {self.obs_type!r}")
        if (isinstance(self.image_size, bool) or not isinstance(self.image_size, int)
                or not MIN_IMAGE_SIZE <= self.image_size <= ENV_FRAME_SIZE):
            raise ValueError(f"image_size: expected an integer in [{MIN_IMAGE_SIZE}, {ENV_FRAME_SIZE}] (px), "
                             f"got {self.image_size!r}")
        super().__post_init__()

    @property
    def pixels(self) -> bool:
        return self.obs_type == "pixels_agent_pos"

    def resolve_tasks(self) -> list[str]:
        return task_list(self.tasks, field_name="tasks")

    def default_repo_id(self) -> str:
        suffix = f"_pixels{self.image_size}" if self.pixels else ""
        return "local/metaworld_" + "_".join(t.strip().lower() for t in self.tasks.split(",") if t.strip()) + suffix


@dataclass
class PixelEpisode(ExpertEpisode):
    """An expert episode with its camera frames: ``images[t]`` (S, S, 3) uint8 is seen with ``agent_pos[t]``."""

    images: np.ndarray | None = None


class FrameRecordingEnv(MetaworldStateEnv):
    """``MetaworldStateEnv`` rendering LeRobot's pixel observation (480x480 corner2, flipped upright) at every
    reset and step and keeping each frame, resized to ``image_size`` (``resize_frame``), in ``frames``."""

    def __init__(self, task: str, image_size: int, episode_length: int = METAWORLD_MAX_PATH_LENGTH):
        super().__init__(task=task, obs_type="pixels_state", render_mode="rgb_array", camera_name="corner2",
                         episode_length=episode_length, observation_width=ENV_FRAME_SIZE,
                         observation_height=ENV_FRAME_SIZE)
        self.image_size = image_size
        self.frames: list[np.ndarray] = []

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self.frames = []
        return super().reset(seed=seed, options=options)

    def _format_obs(self, raw_obs: np.ndarray) -> dict[str, np.ndarray]:
        obs = super()._format_obs(raw_obs)
        self.frames.append(resize_frame(obs["pixels"], self.image_size))
        return obs


class MetaworldRecorder(Recorder):
    """MetaWorld's scripted expert in ``MetaworldStateEnv``, perturbed (``cfg.perturb``); an episode is kept when
    it succeeds."""

    config_class = RecordMetaworldConfig
    recorder = None
    fps = METAWORLD_FPS
    robot_type = "sawyer"
    task_descriptions = TASK_DESCRIPTIONS
    progress_label = "MetaWorld demos"

    def __init__(self, cfg: RecordMetaworldConfig):
        super().__init__(cfg)
        if cfg.pixels:  # what lerobot-eval --env.type=metaworld passes as the task
            _import_metaworld()
            from lerobot.envs.metaworld import TASK_DESCRIPTIONS as LEROBOT_TASK_DESCRIPTIONS

            self.task_descriptions = LEROBOT_TASK_DESCRIPTIONS

    def features(self) -> dict[str, dict]:
        if not self.cfg.pixels:
            return dataset_features(AGENT_POS_NAMES, ENV_STATE_NAMES, ACTION_NAMES)
        size = self.cfg.image_size
        return {
            OBS_IMAGE: {"dtype": "image", "shape": (size, size, 3), "names": ["height", "width", "channels"]},
            OBS_STATE: {"dtype": "float32", "shape": (len(AGENT_POS_NAMES),), "names": AGENT_POS_NAMES},
            ACTION: {"dtype": "float32", "shape": (len(ACTION_NAMES),), "names": ACTION_NAMES},
        }

    def frames(self, episode) -> Iterator[dict]:
        if not self.cfg.pixels:
            yield from super().frames(episode)
            return
        for t in range(episode.length):
            yield {OBS_IMAGE: episode.images[t], OBS_STATE: episode.agent_pos[t], ACTION: episode.actions[t]}

    def settings(self) -> dict:
        cfg = self.cfg
        pixels = {"obs_type": cfg.obs_type, "image_size": cfg.image_size} if cfg.pixels else {}
        return {"perturb": cfg.perturb, "perturbation": asdict(cfg.perturbation) if cfg.perturb else None, **pixels}

    @contextmanager
    def episodes(self, task: str) -> Iterator[Callable[[int], Attempt]]:
        cfg = self.cfg
        if cfg.pixels:
            env = FrameRecordingEnv(task, cfg.image_size, episode_length=cfg.episode_length)
        else:
            env = MetaworldStateEnv(task=task, render_mode=None, episode_length=cfg.episode_length)
        policy = make_expert_policy(task)
        perturbation = cfg.perturbation if cfg.perturb else None

        def run(seed: int) -> Attempt:
            episode, params = run_demo_episode(env, seed, perturbation, policy=policy)
            if cfg.pixels:
                episode = PixelEpisode(**vars(episode), images=np.stack(env.frames[: episode.length]))
            return Attempt(episode, episode.success, {"perturbation": params})

        try:
            yield run
        finally:
            env.close()


def record_metaworld(cfg: RecordMetaworldConfig) -> RecordSummary:
    """Record ``cfg.tasks`` into a new LeRobotDataset at ``cfg.root`` (see the module docstring)."""
    return MetaworldRecorder(cfg).record()


def load_recorded_seeds(root: str | Path, include_dropped: bool = False) -> dict[str, list[int]]:
    """``{task: [seed, ...]}`` of the episodes recorded in the dataset at ``root`` (episode order).

    With ``include_dropped``, the seeds of failed (not recorded) attempts are appended too.
    """
    return recorded_seeds(read_seeds(root, METAWORLD.recorder), include_dropped)


def load_recorded_episodes(root: str | Path) -> list[dict]:
    """Per-episode records (episode_index, task, seed, length, perturbation) of a recorded dataset."""
    return read_seeds(root, METAWORLD.recorder)["episodes"]


def parse_args(argv: list[str] | None = None) -> RecordMetaworldConfig:
    """Parse CLI flags (``sys.argv[1:]`` when ``argv`` is None) into a validated config."""
    return parse_config(RecordMetaworldConfig, argv)


def main(argv: list[str] | None = None) -> None:
    """Console script ``lerobot-baat-record-metaworld``."""
    run_cli(MetaworldRecorder, argv)


if __name__ == "__main__":
    main()
