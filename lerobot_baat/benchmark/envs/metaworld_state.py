"""State-only MetaWorld environments for LeRobot: ``--env.type=metaworld_state``.

LeRobot's own ``metaworld`` env type is pixel-based (its ``obs_type="state"`` raises
``NotImplementedError``) and renders a 480x480 image every step. This module provides the
state-only counterpart BAAT is trained and evaluated on:

* ``MetaworldStateEnv`` (a ``gym.Env``) wraps one MetaWorld 3.0.0 task (built through
  ``metaworld.MT1``) and returns ``{"agent_pos": (4,), "environment_state": (39,)}`` float32
  observations: ``agent_pos`` is hand xyz + gripper opening (``obs[:4]`` of MetaWorld's 39-D
  observation), ``environment_state`` is the full 39-D observation (hand, gripper, two object
  poses, the previous frame of those 18 values, and the goal position). Actions are
  ``Box(-1, 1, (4,))``: xyz mocap deltas (x 1 cm per step) and the gripper effort.
* ``reset(seed=s)`` is deterministic: the seed drives MetaWorld's own task-variation sampler
  (``seeded_rand_vec``), so the same seed gives the same object/goal positions and different
  seeds give different ones (continuous sampling, not only MT1's 50 pre-drawn variations).
  This mirrors what LeRobot's ``metaworld`` env does. ``reset()`` without a seed continues the
  env's RNG (Gymnasium convention; vector autoreset relies on it).
* Episodes terminate on success (as in LeRobot's ``metaworld`` env) and are truncated after
  ``episode_length`` steps (MetaWorld's ``max_path_length`` is 500). ``info["is_success"]``
  comes from MetaWorld's ``info["success"]``.
* ``MetaworldStateEnvConfig`` registers ``--env.type=metaworld_state``; its ``create_envs``
  returns ``{suite: {task_id: VectorEnv}}`` like LeRobot's ``metaworld`` type, so
  ``lerobot-eval --env.type=metaworld_state --env.task=mt10`` evaluates task by task.
  ``--env.task`` takes a task name (``push-v3``; a ``metaworld-`` prefix is accepted), a comma
  list, MetaWorld's benchmark lists ``mt10``/``mt25``/``mt50``, or LeRobot's difficulty groups
  ``easy``/``medium``/``hard``/``very_hard``.
* MetaWorld's scripted experts and action replay live in ``lerobot_baat.benchmark.metaworld_experts``.

MetaWorld and MuJoCo are imported lazily (MetaWorld is an optional extra of this package), so
importing this module only registers the env type. Rendering (``render()``, pixel observations)
needs an OpenGL backend chosen with ``MUJOCO_GL`` before MuJoCo is first used; on a headless
Linux machine use ``MUJOCO_GL=egl``.

MetaWorld 3.0.0 crashes on MuJoCo >= 4 (its weld rows have 11 values, MuJoCo 4's 12); importing this
module installs ``metaworld_compat``, which patches MetaWorld on its import, for LeRobot's own
``metaworld`` env type as well.
"""

from __future__ import annotations

import functools
import logging
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_IMAGE, OBS_STATE

from lerobot_baat.benchmark.envs.metaworld_compat import patch_metaworld

logger = logging.getLogger(__name__)

ENV_TYPE = "metaworld_state"
GYM_ID = "lerobot_baat/MetaworldState-v0"
METAWORLD_FPS = 80  # LeRobot's metaworld env reports 80 fps (MetaWorld: 5 substeps of 2.5 ms)
METAWORLD_MAX_PATH_LENGTH = 500  # MetaWorld's SawyerXYZEnv.max_path_length
ACTION_DIM = 4
AGENT_POS_DIM = 4
ENV_STATE_DIM = 39
OBS_TYPES = ("state", "pixels_state")
_GL_BACKENDS = ("egl", "glfw", "osmesa")  # what Gymnasium's MuJoCo renderer accepts in MUJOCO_GL
_MT1_SEED = 42  # only seeds MT1's pre-drawn variations, which are unused (we unfreeze sampling)

ACTION_NAMES = ["delta_x", "delta_y", "delta_z", "gripper_effort"]
AGENT_POS_NAMES = ["hand_x", "hand_y", "hand_z", "gripper_opening"]


def _frame_names(prefix: str) -> list[str]:
    names = [f"{prefix}hand_x", f"{prefix}hand_y", f"{prefix}hand_z", f"{prefix}gripper_opening"]
    for obj in ("obj1", "obj2"):
        names += [f"{prefix}{obj}_{c}" for c in ("x", "y", "z", "qw", "qx", "qy", "qz")]
    return names  # 18


ENV_STATE_NAMES = _frame_names("") + _frame_names("prev_") + ["goal_x", "goal_y", "goal_z"]
assert len(ENV_STATE_NAMES) == ENV_STATE_DIM

# Our own one-sentence instruction for each of MetaWorld 3.0's 50 tasks. Every sentence is distinct,
# so a dataset mixing tasks has one task index per task (LeRobot's metaworld_config.json gives
# push-v3 and push-back-v3 the same description).
TASK_DESCRIPTIONS: dict[str, str] = {
    "assembly-v3": "Pick up the nut and fit it over the peg.",
    "basketball-v3": "Grab the ball and drop it through the hoop.",
    "bin-picking-v3": "Pick the puck out of one bin and put it in the other bin.",
    "box-close-v3": "Pick up the lid and put it on the box.",
    "button-press-topdown-v3": "Press the button down from above.",
    "button-press-topdown-wall-v3": "Press the button down from above, reaching past the wall.",
    "button-press-v3": "Push the button in from the front.",
    "button-press-wall-v3": "Push the button in from the front, reaching past the wall.",
    "coffee-button-v3": "Press the button on the coffee machine.",
    "coffee-pull-v3": "Pull the mug out from under the coffee machine.",
    "coffee-push-v3": "Push the mug under the coffee machine.",
    "dial-turn-v3": "Turn the dial half a turn.",
    "disassemble-v3": "Lift the nut off the peg.",
    "door-close-v3": "Swing the door shut.",
    "door-lock-v3": "Turn the knob on the door to lock it.",
    "door-open-v3": "Pull the door open.",
    "door-unlock-v3": "Turn the knob on the door to unlock it.",
    "drawer-close-v3": "Push the drawer shut.",
    "drawer-open-v3": "Pull the drawer open.",
    "faucet-close-v3": "Turn the faucet handle to close the faucet.",
    "faucet-open-v3": "Turn the faucet handle to open the faucet.",
    "hammer-v3": "Pick up the hammer and drive the nail into the wall.",
    "hand-insert-v3": "Put the gripper into the hole in the table.",
    "handle-press-side-v3": "Press the handle down from the side.",
    "handle-press-v3": "Press the handle down.",
    "handle-pull-side-v3": "Pull the handle up from the side.",
    "handle-pull-v3": "Pull the handle up.",
    "lever-pull-v3": "Rotate the lever a quarter turn.",
    "peg-insert-side-v3": "Pick up the peg and insert it sideways into the hole.",
    "peg-unplug-side-v3": "Pull the peg sideways out of its socket.",
    "pick-out-of-hole-v3": "Lift the puck out of the hole.",
    "pick-place-v3": "Pick up the puck and place it at the goal.",
    "pick-place-wall-v3": "Pick up the puck, carry it over the wall and place it at the goal.",
    "plate-slide-back-side-v3": "Slide the plate sideways out of the cabinet.",
    "plate-slide-back-v3": "Slide the plate back out of the cabinet.",
    "plate-slide-side-v3": "Slide the plate sideways into the cabinet.",
    "plate-slide-v3": "Slide the plate into the cabinet.",
    "push-back-v3": "Push the puck back toward the robot onto the goal.",
    "push-v3": "Push the puck to the goal.",
    "push-wall-v3": "Push the puck around the wall to the goal.",
    "reach-v3": "Move the gripper to the goal position.",
    "reach-wall-v3": "Move the gripper past the wall to the goal position.",
    "shelf-place-v3": "Pick up the puck and place it on the shelf.",
    "soccer-v3": "Kick the ball into the goal.",
    "stick-pull-v3": "Grasp the stick and use it to pull the container to the goal.",
    "stick-push-v3": "Grasp the stick and use it to push the container to the goal.",
    "sweep-into-v3": "Sweep the puck into the hole.",
    "sweep-v3": "Sweep the puck off the edge of the table.",
    "window-close-v3": "Slide the window shut.",
    "window-open-v3": "Slide the window open.",
}


# ---------------------------------------------------------------------------------------------
# Lazy MetaWorld import (+ MuJoCo 4 compatibility) and task selection
# ---------------------------------------------------------------------------------------------


@functools.cache
def _import_metaworld():
    """Import ``metaworld`` (patched for MuJoCo >= 4 where needed) with actionable errors."""
    try:
        import mujoco  # noqa: F401  (its own errors first: a missing package or a broken GL backend)
    except ImportError as err:
        raise ImportError(
            "env.type=metaworld_state needs MuJoCo and MetaWorld: "
            "pip install 'lerobot_policy_baat[metaworld]'"
        ) from err
    except Exception as err:  # e.g. MUJOCO_GL=osmesa without a working OSMesa: PyOpenGL fails at import
        raise RuntimeError(
            f"Importing mujoco failed with MUJOCO_GL={os.environ.get('MUJOCO_GL')!r} ({err!r}). "
            "Use MUJOCO_GL=egl on a headless Linux machine (osmesa does not work with mujoco 4 here)."
        ) from err
    try:
        import metaworld
    except ImportError as err:
        raise ImportError(
            "env.type=metaworld_state needs MetaWorld 3.0.0: pip install 'lerobot_policy_baat[metaworld]'"
        ) from err
    from metaworld import sawyer_xyz_env

    patch_metaworld(sawyer_xyz_env)  # already done by the import hook, unless MetaWorld came first
    return metaworld


def normalize_task_name(name: str) -> str:
    """``"metaworld-push-v3"`` / ``" push-v3 "`` -> ``"push-v3"``; raises ValueError if unknown."""
    task = name.strip().removeprefix("metaworld-")
    if task not in TASK_DESCRIPTIONS:
        raise ValueError(
            f"task: expected a MetaWorld 3.0 task name, one of {sorted(TASK_DESCRIPTIONS)}, got {name!r}"
        )
    return task


@functools.cache
def task_groups() -> dict[str, tuple[str, ...]]:
    """Named task lists: MetaWorld's ``mt10``/``mt25``/``mt50`` and LeRobot's difficulty groups."""
    _import_metaworld()
    from lerobot.envs.metaworld import DIFFICULTY_TO_TASKS
    from metaworld import env_dict

    groups = {
        "mt10": tuple(env_dict.MT10_V3),
        "mt25": tuple(env_dict.MT25_V3),
        "mt50": tuple(env_dict.MT50_V3),
    }
    groups.update({name: tuple(tasks) for name, tasks in DIFFICULTY_TO_TASKS.items()})
    return groups


def resolve_tasks(spec: str, field_name: str = "task") -> list[tuple[str, list[str]]]:
    """Parse a task spec into ``[(suite_name, [task, ...]), ...]``.

    ``spec`` is a comma-separated list of tokens; each token is a group (``mt10``, ``mt25``,
    ``mt50`` — case-insensitive — or ``easy``/``medium``/``hard``/``very_hard``) or a task name.
    A single task is its own suite (as in LeRobot's ``metaworld`` env). Task ids inside a suite
    follow the group's order, e.g. ``mt10`` id 0 is ``reach-v3``.
    """
    tokens = [t.strip() for t in str(spec).split(",") if t.strip()]
    if not tokens:
        raise ValueError(f"{field_name}: expected a MetaWorld task name, comma list or group, got {spec!r}")
    groups = task_groups()
    out: list[tuple[str, list[str]]] = []
    for token in tokens:
        key = token.lower() if token.lower() in ("mt10", "mt25", "mt50") else token
        if key in groups:
            out.append((key, list(groups[key])))
            continue
        try:
            task = normalize_task_name(token)
        except ValueError:
            raise ValueError(
                f"{field_name}: unknown MetaWorld task or group {token!r} in {spec!r}; expected groups "
                f"{sorted(groups)} or task names {sorted(TASK_DESCRIPTIONS)}"
            ) from None
        out.append((task, [task]))
    return out


def task_list(spec: str, field_name: str = "task") -> list[str]:
    """Flat, de-duplicated (first occurrence kept) task names of ``spec``."""
    return list(dict.fromkeys(t for _, tasks in resolve_tasks(spec, field_name) for t in tasks))


# ---------------------------------------------------------------------------------------------
# The gym env
# ---------------------------------------------------------------------------------------------


def _validate_positive(name: str, value: Any) -> None:
    if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
        raise ValueError(f"{name}: expected a positive integer, got {value!r}")


def _validate_obs_options(obs_type: str, render_mode: str | None) -> None:
    if obs_type not in OBS_TYPES:
        raise ValueError(f"obs_type: expected one of {list(OBS_TYPES)}, got {obs_type!r}")
    if render_mode not in (None, "rgb_array"):
        raise ValueError(f"render_mode: expected 'rgb_array' or None, got {render_mode!r}")
    if obs_type == "pixels_state" and render_mode is None:
        raise ValueError("render_mode: obs_type='pixels_state' needs render_mode='rgb_array', got None")


class MetaworldStateEnv(gym.Env):
    """One MetaWorld 3.0.0 task with state observations (see the module docstring).

    Args:
        task: MetaWorld task name, e.g. ``"push-v3"``.
        obs_type: ``"state"`` (agent_pos + environment_state) or ``"pixels_state"`` (also
            ``"pixels"``, an (observation_height, observation_width, 3) uint8 image).
        render_mode: ``"rgb_array"`` (``render()`` returns an RGB array) or None (returns None).
        camera_name: MetaWorld camera used by ``render()`` and pixel observations
            (``corner``, ``corner2``, ``corner3``, ``topview``, ``behindGripper``, ``gripperPOV``).
        episode_length: steps before truncation (MetaWorld's own horizon is 500).
        fps: reported as ``metadata["render_fps"]`` (videos, datasets).
        observation_width, observation_height: pixel observation size (obs_type="pixels_state";
            then ``render()`` uses this size too).
        visualization_width, visualization_height: ``render()`` size when obs_type="state".
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": METAWORLD_FPS}

    def __init__(
        self,
        task: str,
        obs_type: str = "state",
        render_mode: str | None = "rgb_array",
        camera_name: str = "corner2",
        episode_length: int = METAWORLD_MAX_PATH_LENGTH,
        fps: int = METAWORLD_FPS,
        observation_width: int = 480,
        observation_height: int = 480,
        visualization_width: int = 640,
        visualization_height: int = 480,
    ):
        super().__init__()
        _validate_obs_options(obs_type, render_mode)
        for name, value in (
            ("episode_length", episode_length),
            ("fps", fps),
            ("observation_width", observation_width),
            ("observation_height", observation_height),
            ("visualization_width", visualization_width),
            ("visualization_height", visualization_height),
        ):
            _validate_positive(name, value)
        self.task = normalize_task_name(task)
        self.task_description = TASK_DESCRIPTIONS[self.task]
        self.obs_type = obs_type
        self.render_mode = render_mode
        self.camera_name = camera_name
        self._max_episode_steps = int(episode_length)
        self.metadata = {**type(self).metadata, "render_fps": int(fps)}
        if obs_type == "pixels_state":
            self._render_size = (int(observation_width), int(observation_height))
        else:
            self._render_size = (int(visualization_width), int(visualization_height))

        obs_spaces: dict[str, spaces.Space] = {
            "agent_pos": spaces.Box(-np.inf, np.inf, shape=(AGENT_POS_DIM,), dtype=np.float32),
            "environment_state": spaces.Box(-np.inf, np.inf, shape=(ENV_STATE_DIM,), dtype=np.float32),
        }
        if obs_type == "pixels_state":
            w, h = self._render_size
            obs_spaces["pixels"] = spaces.Box(0, 255, shape=(h, w, 3), dtype=np.uint8)
        self.observation_space = spaces.Dict(obs_spaces)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(ACTION_DIM,), dtype=np.float32)

        # The MuJoCo env is built on first use, i.e. inside vector-env worker processes.
        self._env = None
        self._renderer = None
        self._raw_obs: np.ndarray | None = None
        self._elapsed = 0

    # -- construction -------------------------------------------------------------------------
    def _ensure_env(self):
        if self._env is not None:
            return self._env
        metaworld = _import_metaworld()
        benchmark = metaworld.MT1(self.task, seed=_MT1_SEED)
        env = benchmark.train_classes[self.task]()
        env.set_task(benchmark.train_tasks[0])  # goal-observable task (partially_observable=False)
        # Sample a new variation at every reset from env.np_random, which reset(seed=...) reseeds.
        env._freeze_rand_vec = False
        env.seeded_rand_vec = True
        env.max_path_length = self._max_episode_steps
        if self.camera_name == "corner2":
            # Same corner2 viewpoint as LeRobot's metaworld env (and its pixel datasets).
            import mujoco

            cam_id = mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_CAMERA, "corner2")
            env.model.cam_pos[cam_id] = [0.75, 0.075, 0.7]
        self._env = env
        return env

    @property
    def metaworld_env(self):
        """The underlying MetaWorld ``SawyerXYZEnv`` (built on first access)."""
        return self._ensure_env()

    @property
    def raw_observation(self) -> np.ndarray:
        """The last 39-D float64 MetaWorld observation (what the scripted experts consume)."""
        if self._raw_obs is None:
            raise RuntimeError("MetaworldStateEnv: call reset() before reading raw_observation")
        return self._raw_obs

    # -- gym API ------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        env = self._ensure_env()
        if seed is not None:
            env.seed(int(seed))
        raw_obs, _ = env.reset()
        self._raw_obs = raw_obs
        self._elapsed = 0
        return self._format_obs(raw_obs), {"is_success": False, "task": self.task}

    def step(self, action):
        if self._raw_obs is None:
            raise RuntimeError("MetaworldStateEnv: call reset() before step()")
        action = np.asarray(action, dtype=np.float32)
        if action.shape != (ACTION_DIM,):
            raise ValueError(f"action: expected shape ({ACTION_DIM},), got {action.shape}")
        raw_obs, reward, _, _, mw_info = self._env.step(action)
        self._raw_obs = raw_obs
        self._elapsed += 1
        is_success = bool(mw_info.get("success", 0.0))
        terminated = is_success
        truncated = not terminated and self._elapsed >= self._max_episode_steps
        info = {**mw_info, "is_success": is_success, "task": self.task}
        if terminated or truncated:
            info["final_info"] = {"task": self.task, "is_success": is_success}
        return self._format_obs(raw_obs), float(reward), terminated, truncated, info

    def _format_obs(self, raw_obs: np.ndarray) -> dict[str, np.ndarray]:
        obs = {
            "agent_pos": raw_obs[:AGENT_POS_DIM].astype(np.float32),
            "environment_state": raw_obs.astype(np.float32),
        }
        if self.obs_type == "pixels_state":
            obs["pixels"] = self._render_rgb()
        return obs

    def render(self):
        if self.render_mode is None:
            return None
        self._ensure_env()
        return self._render_rgb()

    def _render_rgb(self) -> np.ndarray:
        env = self._env
        if self._renderer is None:
            import mujoco
            from gymnasium.envs.mujoco.mujoco_rendering import MujocoRenderer

            backend = os.environ.get("MUJOCO_GL")
            if backend is not None and backend not in _GL_BACKENDS:
                raise RuntimeError(self._render_error(f"MUJOCO_GL must be one of {list(_GL_BACKENDS)}"))

            if mujoco.mj_name2id(env.model, mujoco.mjtObj.mjOBJ_CAMERA, self.camera_name) < 0:
                cams = [
                    mujoco.mj_id2name(env.model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(env.model.ncam)
                ]
                raise ValueError(f"camera_name: expected one of {cams}, got {self.camera_name!r}")
            w, h = self._render_size
            env.model.vis.global_.offwidth = max(int(env.model.vis.global_.offwidth), w)
            env.model.vis.global_.offheight = max(int(env.model.vis.global_.offheight), h)
            self._renderer = MujocoRenderer(
                env.model, env.data, width=w, height=h, camera_name=self.camera_name
            )
        try:
            image = self._renderer.render("rgb_array")
        except Exception as err:
            self._renderer = None
            raise RuntimeError(self._render_error(repr(err))) from err
        if self.camera_name.startswith("corner"):
            image = np.flip(image, (0, 1))  # MetaWorld's corner cameras render upside down
        return np.ascontiguousarray(image)

    @staticmethod
    def _render_error(reason: str) -> str:
        return (
            f"MetaworldStateEnv: rendering failed with MUJOCO_GL={os.environ.get('MUJOCO_GL')!r} ({reason}). "
            "Rendering needs an OpenGL backend: on a headless Linux machine set MUJOCO_GL=egl before "
            "starting Python (osmesa does not work with mujoco 4); or use obs_type='state' without render() "
            "(lerobot-eval renders videos)."
        )

    def close(self):
        if self._renderer is not None:
            try:
                self._renderer.close()
            except Exception:  # a context that never came up
                pass
            self._renderer = None
        if self._env is not None:
            self._env.close()
            self._env = None


if GYM_ID not in gym.registry:
    gym.register(id=GYM_ID, entry_point=f"{__name__}:MetaworldStateEnv", disable_env_checker=True)


# ---------------------------------------------------------------------------------------------
# LeRobot env config
# ---------------------------------------------------------------------------------------------


@EnvConfig.register_subclass(ENV_TYPE)
@dataclass
class MetaworldStateEnvConfig(EnvConfig):
    """``--env.type=metaworld_state``: state-only MetaWorld 3.0.0 tasks."""

    # Task name (push-v3; "metaworld-" prefix accepted), comma list, mt10 / mt25 / mt50, or LeRobot's
    # difficulty groups easy / medium / hard / very_hard. Default: push, as LeRobot's metaworld type.
    task: str = "push-v3"
    # Control rate reported to LeRobot (videos, datasets); LeRobot's metaworld type uses 80.
    fps: int = METAWORLD_FPS
    # Steps before truncation; MetaWorld's max_path_length is 500 (episodes end earlier on success).
    episode_length: int = METAWORLD_MAX_PATH_LENGTH
    # "state": agent_pos (4) + environment_state (39); "pixels_state": also a "pixels" image.
    obs_type: str = "state"
    # "rgb_array" so render() gives frames (lerobot-eval writes videos; needs MUJOCO_GL=egl headless).
    render_mode: str | None = "rgb_array"
    # MetaWorld camera for render() and pixel observations (corner2 as in LeRobot's metaworld type).
    camera_name: str = "corner2"
    # Pixel observation size (obs_type="pixels_state"; render() then uses this size too).
    observation_width: int = 480
    # Pixel observation height (obs_type="pixels_state").
    observation_height: int = 480
    # render() frame size for obs_type="state" (evaluation videos).
    visualization_width: int = 640
    # render() frame height for obs_type="state".
    visualization_height: int = 480
    # The env's observation and action features (obs_type="pixels_state" adds "pixels").
    features: dict[str, PolicyFeature] = field(
        default_factory=lambda: {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(ACTION_DIM,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(AGENT_POS_DIM,)),
            "environment_state": PolicyFeature(type=FeatureType.ENV, shape=(ENV_STATE_DIM,)),
        }
    )
    # The env's keys -> the policy's feature names.
    features_map: dict[str, str] = field(
        default_factory=lambda: {
            ACTION: ACTION,
            "agent_pos": OBS_STATE,
            "environment_state": OBS_ENV_STATE,
            "pixels": OBS_IMAGE,
        }
    )

    def __post_init__(self):
        _validate_obs_options(self.obs_type, self.render_mode)
        for name in (
            "fps",
            "episode_length",
            "observation_width",
            "observation_height",
            "visualization_width",
            "visualization_height",
        ):
            _validate_positive(name, getattr(self, name))
        if self.obs_type == "pixels_state":
            self.features["pixels"] = PolicyFeature(
                type=FeatureType.VISUAL, shape=(self.observation_height, self.observation_width, 3)
            )

    @property
    def package_name(self) -> str:
        return __name__

    @property
    def gym_id(self) -> str:
        return GYM_ID

    @property
    def gym_kwargs(self) -> dict:
        return {
            "obs_type": self.obs_type,
            "render_mode": self.render_mode,
            "camera_name": self.camera_name,
            "episode_length": self.episode_length,
            "fps": self.fps,
            "observation_width": self.observation_width,
            "observation_height": self.observation_height,
            "visualization_width": self.visualization_width,
            "visualization_height": self.visualization_height,
        }

    def create_envs(
        self, n_envs: int, use_async_envs: bool = False
    ) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        """``{suite: {task_id: VectorEnv}}`` with ``n_envs`` copies of each task.

        Async (``use_async_envs`` and ``n_envs > 1``): LeRobot's lazy forkserver AsyncVectorEnv, whose
        workers start on first use, so evaluating mt50 task by task keeps only ``n_envs`` processes.
        """
        _validate_positive("n_envs", n_envs)
        suites = resolve_tasks(self.task)
        kwargs = self.gym_kwargs
        use_async = use_async_envs and n_envs > 1
        template = MetaworldStateEnv(task=suites[0][1][0], **kwargs)  # cheap: MuJoCo is built lazily
        out: dict[str, dict[int, gym.vector.VectorEnv]] = {}
        for suite, tasks in suites:
            out[suite] = {}
            for task_id, task in enumerate(tasks):
                fns = [functools.partial(MetaworldStateEnv, task=task, **kwargs) for _ in range(n_envs)]
                if use_async:
                    out[suite][task_id] = _make_async_vector_env(fns, template)
                else:
                    out[suite][task_id] = gym.vector.SyncVectorEnv(fns)
        logger.info(
            "metaworld_state: %d suite(s), %d task(s), n_envs=%d, async=%s",
            len(out),
            sum(len(v) for v in out.values()),
            n_envs,
            use_async,
        )
        return out


def _make_async_vector_env(fns: list[Callable[[], gym.Env]], template: MetaworldStateEnv):
    try:
        from lerobot.envs.utils import _LazyAsyncVectorEnv
    except ImportError:  # not in this LeRobot version: start the workers now
        return gym.vector.AsyncVectorEnv(fns, context="forkserver", shared_memory=True)
    return _LazyAsyncVectorEnv(fns, template.observation_space, template.action_space, template.metadata)


# ---------------------------------------------------------------------------------------------
