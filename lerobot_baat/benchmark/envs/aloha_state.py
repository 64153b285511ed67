"""State-only ALOHA bimanual tasks for LeRobot: ``--env.type=aloha_state``.

LeRobot's ``aloha`` env type wraps ``gym_aloha.AlohaEnv``, which renders three 640x480 cameras at
every step (``obs_type="state"`` raises ``NotImplementedError``) and runs through dm_control. This
module builds the same MuJoCo task directly from ``gym_aloha``'s XML assets (only the assets are
used; ``gym_aloha``'s Python modules and dm_control are not imported) and never renders unless
``render()`` is called:

* Model: ``gym_aloha/assets/bimanual_viperx_<task>.xml`` (two ViperX 300s arms with position
  actuators, a table, a red cube; for insertion a peg and a socket). Physics timestep 2 ms, 10
  substeps per control step: 50 Hz, as ``gym_aloha`` (``DT = 0.02``).
* Observation ``{"agent_pos": (14,), "environment_state": (7,) or (14,)}`` float32:
  ``agent_pos`` is what ``gym_aloha`` reports as ``agent_pos`` (its ``qpos``): per arm the 6 joint
  angles (waist, shoulder, elbow, forearm_roll, wrist_angle, wrist_rotate) and the gripper opening
  normalized to [0, 1] (0 closed, 1 open) from the left finger's slide position;
  ``environment_state`` is the object pose(s) (xyz + quaternion wxyz; the cube for transfer_cube,
  peg then socket for insertion).
* Action (14,): absolute joint targets in the same layout, gripper targets normalized (0 closed,
  1 open) and mapped to finger positions as ``gym_aloha`` does. Actions are clipped to the action
  space (the actuators' control ranges; [0, 1] for the grippers).
* ``reset(seed=s)``: arms at ``gym_aloha``'s start pose, cube position drawn uniformly in
  x [0, 0.2], y [0.4, 0.6] (z 0.05, upright) from ``np.random.RandomState(s)`` (the same draw as
  ``gym_aloha``'s ``sample_box_pose``, so a seed gives the same cube as ``AlohaEnv`` would).
  ``reset()`` without a seed draws the next pose from the env's own RNG.
* Reward: ``gym_aloha``'s staged contact reward (transfer_cube: 1 right gripper touches the cube,
  2 lifted by the right, 3 left gripper touches it, 4 left holds it off the table; insertion: 4 when
  the peg touches the pin). ``info["is_success"]`` is ``reward == 4`` (the max reward); the episode
  terminates on success, as ``AlohaEnv`` does, and is truncated after ``episode_length`` steps
  (default 400, LeRobot's ``aloha`` env config). ``info["max_reward"]`` is the best stage so far.

``AlohaStateEnvConfig`` registers ``--env.type=aloha_state`` (``--env.task=transfer_cube`` or
``insertion``). ``replay_success(task, seed, actions)`` replays joint targets from a seeded start.
MuJoCo is imported lazily; rendering (``render()``) needs ``MUJOCO_GL=egl`` on a headless machine.
"""

from __future__ import annotations

import functools
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE

logger = logging.getLogger(__name__)

ENV_TYPE = "aloha_state"
GYM_ID = "lerobot_baat/AlohaState-v0"
ALOHA_FPS = 50
CONTROL_DT = 0.02  # s per control step (gym_aloha's DT)
ALOHA_EPISODE_LENGTH = 400  # LeRobot's aloha env config
ACTION_DIM = 14
AGENT_POS_DIM = 14
MAX_REWARD = 4
TASKS = ("transfer_cube", "insertion")
ENV_STATE_DIMS = {"transfer_cube": 7, "insertion": 14}
TASK_DESCRIPTIONS = {
    "transfer_cube": "Pick up the cube with the right arm and hand it over to the left arm.",
    "insertion": "Pick up the socket and the peg and insert the peg into the socket.",
}

_ARM_JOINTS = ("waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate")
JOINT_NAMES = [f"{side}_{j}" for side in ("left", "right") for j in (*_ARM_JOINTS, "gripper")]
ACTION_NAMES = list(JOINT_NAMES)
AGENT_POS_NAMES = list(JOINT_NAMES)


def env_state_names(task: str) -> list[str]:
    objs = ("cube",) if task == "transfer_cube" else ("peg", "socket")
    return [f"{o}_{c}" for o in objs for c in ("x", "y", "z", "qw", "qx", "qy", "qz")]


# Start pose of the 16 arm joints (6 arm joints + 2 finger slides per arm), gym_aloha's START_ARM_POSE.
START_ARM_POSE = np.array(
    [0, -0.96, 1.16, 0, -0.3, 0, 0.02239, -0.02239, 0, -0.96, 1.16, 0, -0.3, 0, 0.02239, -0.02239]
)
# Finger slide positions of a fully closed / open puppet gripper (gym_aloha constants).
GRIPPER_POS_CLOSE = 0.01844
GRIPPER_POS_OPEN = 0.05800


def normalize_gripper(pos):
    """Finger slide position (m) -> normalized opening (0 closed, 1 open)."""
    return (pos - GRIPPER_POS_CLOSE) / (GRIPPER_POS_OPEN - GRIPPER_POS_CLOSE)


def unnormalize_gripper(x):
    """Normalized opening -> finger slide position (m)."""
    return x * (GRIPPER_POS_OPEN - GRIPPER_POS_CLOSE) + GRIPPER_POS_CLOSE


def sample_cube_pose(rng: np.random.RandomState) -> np.ndarray:
    """Cube xyz + quat (7,): x in [0, 0.2], y in [0.4, 0.6], z 0.05, upright."""
    low, high = np.array([0.0, 0.4, 0.05]), np.array([0.2, 0.6, 0.05])
    return np.concatenate([rng.uniform(low, high), [1.0, 0.0, 0.0, 0.0]])


def sample_insertion_poses(rng: np.random.RandomState) -> np.ndarray:
    """Peg pose then socket pose (14,): peg x in [0.1, 0.2], socket x in [-0.2, -0.1], y in [0.4, 0.6]."""
    quat = [1.0, 0.0, 0.0, 0.0]
    peg = rng.uniform([0.1, 0.4, 0.05], [0.2, 0.6, 0.05])
    socket = rng.uniform([-0.2, 0.4, 0.05], [-0.1, 0.6, 0.05])
    return np.concatenate([peg, quat, socket, quat])


def normalize_task_name(name: str) -> str:
    task = str(name).strip().removeprefix("aloha_").removeprefix("Aloha")
    task = {"TransferCube": "transfer_cube", "Insertion": "insertion"}.get(task, task)
    if task not in TASKS:
        raise ValueError(f"task: expected one of {list(TASKS)}, got {name!r}")
    return task


def assets_dir() -> Path:
    """``gym_aloha``'s assets folder (found without importing gym_aloha, i.e. without dm_control)."""
    import importlib.util

    spec = importlib.util.find_spec("gym_aloha")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("env.type=aloha_state needs gym_aloha's MuJoCo models: pip install 'lerobot_policy_baat[aloha]'")
    path = Path(next(iter(spec.submodule_search_locations))) / "assets"
    if not path.is_dir():
        raise ImportError(f"gym_aloha is installed but has no assets folder at {path}")
    return path


@functools.cache
def _model_xml_path(task: str) -> str:
    return str(assets_dir() / f"bimanual_viperx_{task}.xml")


def load_model(task: str):
    """A fresh ``mujoco.MjModel`` of ``task`` (joint-position-controlled arms)."""
    try:
        import mujoco
    except ImportError as err:
        raise ImportError("env.type=aloha_state needs MuJoCo: pip install 'lerobot_policy_baat[aloha]'") from err
    return mujoco.MjModel.from_xml_path(_model_xml_path(normalize_task_name(task)))


class _ContactReward:
    """``gym_aloha``'s staged contact reward, on geom ids resolved once per model."""

    def __init__(self, model, task: str):
        import mujoco

        def gid(name: str) -> int:
            i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
            if i < 0:
                raise ValueError(f"task {task!r}: model has no geom {name!r}")
            return i

        self.task = task
        self.left_finger = gid("vx300s_left/10_left_gripper_finger")
        self.right_finger = gid("vx300s_right/10_right_gripper_finger")
        self.table = gid("table")
        if task == "transfer_cube":
            self.cube = gid("red_box")
        else:
            self.peg = gid("red_peg")
            self.sockets = {gid(f"socket-{i}") for i in range(1, 5)}
            self.pin = gid("pin")

    def __call__(self, data) -> int:
        pairs = set()
        for i in range(data.ncon):
            c = data.contact[i]
            pairs.add((int(c.geom1), int(c.geom2)))
            pairs.add((int(c.geom2), int(c.geom1)))
        if self.task == "transfer_cube":
            touch_left = (self.cube, self.left_finger) in pairs
            touch_right = (self.cube, self.right_finger) in pairs
            on_table = (self.cube, self.table) in pairs
            reward = 0
            if touch_right:
                reward = 1
            if touch_right and not on_table:
                reward = 2
            if touch_left:
                reward = 3
            if touch_left and not on_table:
                reward = 4
            return reward
        touch_right = (self.peg, self.right_finger) in pairs
        touch_left = any((s, self.left_finger) in pairs for s in self.sockets)
        peg_table = (self.peg, self.table) in pairs
        socket_table = any((s, self.table) in pairs for s in self.sockets)
        peg_socket = any((self.peg, s) in pairs for s in self.sockets)
        reward = 0
        if touch_left and touch_right:
            reward = 1
        if touch_left and touch_right and not peg_table and not socket_table:
            reward = 2
        if peg_socket and not peg_table and not socket_table:
            reward = 3
        if (self.peg, self.pin) in pairs:
            reward = 4
        return reward


def _validate_positive(name: str, value: Any) -> None:
    if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 1:
        raise ValueError(f"{name}: expected a positive integer, got {value!r}")


class AlohaStateEnv(gym.Env):
    """ALOHA bimanual task with state observations and joint-target actions (module docstring).

    Args:
        task: ``"transfer_cube"`` or ``"insertion"``.
        render_mode: ``"rgb_array"`` (``render()`` returns the ``top`` camera) or None.
        episode_length: steps before truncation (400).
        visualization_width, visualization_height: ``render()`` frame size.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": ALOHA_FPS}

    def __init__(
        self,
        task: str = "transfer_cube",
        render_mode: str | None = "rgb_array",
        episode_length: int = ALOHA_EPISODE_LENGTH,
        visualization_width: int = 640,
        visualization_height: int = 480,
    ):
        super().__init__()
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: expected 'rgb_array' or None, got {render_mode!r}")
        for name, value in (
            ("episode_length", episode_length),
            ("visualization_width", visualization_width),
            ("visualization_height", visualization_height),
        ):
            _validate_positive(name, value)
        self.task = normalize_task_name(task)
        self.task_description = TASK_DESCRIPTIONS[self.task]
        self.render_mode = render_mode
        self._max_episode_steps = int(episode_length)
        self._render_size = (int(visualization_width), int(visualization_height))
        env_dim = ENV_STATE_DIMS[self.task]
        self.observation_space = spaces.Dict(
            {
                "agent_pos": spaces.Box(-np.inf, np.inf, shape=(AGENT_POS_DIM,), dtype=np.float32),
                "environment_state": spaces.Box(-np.inf, np.inf, shape=(env_dim,), dtype=np.float32),
            }
        )
        low, high = self._action_bounds()
        self.action_space = spaces.Box(low, high, dtype=np.float32)
        self._model = None
        self._data = None
        self._reward_fn = None
        self._renderer = None
        self._pose_rng = np.random.RandomState()
        self._elapsed = -1  # -1: not reset yet
        self._max_reward = 0

    # -- construction -------------------------------------------------------------------------
    @staticmethod
    def _action_bounds() -> tuple[np.ndarray, np.ndarray]:
        # Control ranges of the arm actuators (identical for both arms and both tasks), grippers [0, 1].
        arm_low = [-3.14158, -1.85005, -1.76278, -3.14158, -1.8675, -3.14158]
        arm_high = [3.14158, 1.25664, 1.6057, 3.14158, 2.23402, 3.14158]
        low = np.array(arm_low + [0.0] + arm_low + [0.0], dtype=np.float32)
        high = np.array(arm_high + [1.0] + arm_high + [1.0], dtype=np.float32)
        return low, high

    def _ensure_model(self):
        if self._model is None:
            import mujoco

            self._model = load_model(self.task)
            self._data = mujoco.MjData(self._model)
            self._reward_fn = _ContactReward(self._model, self.task)
            self._n_substeps = int(round(CONTROL_DT / self._model.opt.timestep))
        return self._model, self._data

    @property
    def model(self):
        return self._ensure_model()[0]

    @property
    def data(self):
        return self._ensure_model()[1]

    # -- gym API ------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        import mujoco

        super().reset(seed=seed)
        model, data = self._ensure_model()
        if seed is not None:
            self._pose_rng = np.random.RandomState(int(seed))
        if self.task == "transfer_cube":
            object_pose = sample_cube_pose(self._pose_rng)
        else:
            object_pose = sample_insertion_poses(self._pose_rng)
        mujoco.mj_resetData(model, data)
        data.qpos[:16] = START_ARM_POSE
        data.qpos[16:] = object_pose
        data.ctrl[:] = START_ARM_POSE
        mujoco.mj_forward(model, data)
        self._elapsed = 0
        self._max_reward = 0
        return self._observation(), {"is_success": False, "task": self.task}

    def step(self, action):
        import mujoco

        if self._elapsed < 0:
            raise RuntimeError("AlohaStateEnv: call reset() before step()")
        action = np.asarray(action, dtype=np.float64)
        if action.shape != (ACTION_DIM,):
            raise ValueError(f"action: expected shape ({ACTION_DIM},), got {action.shape}")
        if not np.all(np.isfinite(action)):
            raise ValueError("action: expected finite values, got NaN or inf")
        action = np.clip(action, self.action_space.low, self.action_space.high)
        model, data = self._model, self._data
        left_g = unnormalize_gripper(action[6])
        right_g = unnormalize_gripper(action[13])
        data.ctrl[:] = np.concatenate([action[:6], [left_g, -left_g], action[7:13], [right_g, -right_g]])
        mujoco.mj_step(model, data, nstep=self._n_substeps)
        mujoco.mj_forward(model, data)  # contacts of the new state (what the reward reads)
        reward = self._reward_fn(data)
        self._max_reward = max(self._max_reward, reward)
        self._elapsed += 1
        is_success = reward == MAX_REWARD
        terminated = is_success
        truncated = not terminated and self._elapsed >= self._max_episode_steps
        info = {"is_success": is_success, "max_reward": self._max_reward, "task": self.task}
        if terminated or truncated:
            info["final_info"] = {"task": self.task, "is_success": is_success, "max_reward": self._max_reward}
        return self._observation(), float(reward), terminated, truncated, info

    def _observation(self) -> dict[str, np.ndarray]:
        q = self._data.qpos
        agent_pos = np.concatenate(
            [q[0:6], [normalize_gripper(q[6])], q[8:14], [normalize_gripper(q[14])]]
        ).astype(np.float32)
        return {"agent_pos": agent_pos, "environment_state": q[16:].astype(np.float32)}

    def render(self):
        if self.render_mode is None:
            return None
        model, data = self._ensure_model()
        if self._renderer is None:
            import mujoco

            w, h = self._render_size
            model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), w)
            model.vis.global_.offheight = max(int(model.vis.global_.offheight), h)
            try:
                self._renderer = mujoco.Renderer(model, height=h, width=w)
            except Exception as err:
                raise RuntimeError(
                    f"AlohaStateEnv: rendering failed with MUJOCO_GL={os.environ.get('MUJOCO_GL')!r} ({err!r}); "
                    "on a headless Linux machine set MUJOCO_GL=egl before starting Python"
                ) from err
        self._renderer.update_scene(data, camera="top")
        return self._renderer.render().copy()

    def close(self):
        if self._renderer is not None:
            try:
                self._renderer.close()
            except Exception:
                pass
            self._renderer = None


if GYM_ID not in gym.registry:
    gym.register(id=GYM_ID, entry_point=f"{__name__}:AlohaStateEnv", disable_env_checker=True)


# ---------------------------------------------------------------------------------------------
# LeRobot env config
# ---------------------------------------------------------------------------------------------


@EnvConfig.register_subclass(ENV_TYPE)
@dataclass
class AlohaStateEnvConfig(EnvConfig):
    """``--env.type=aloha_state``: ALOHA bimanual tasks with state observations, no cameras."""

    # transfer_cube (default) or insertion.
    task: str = "transfer_cube"
    # Control rate (gym_aloha: 50 Hz).
    fps: int = ALOHA_FPS
    # Steps before truncation (LeRobot's aloha env: 400); episodes end earlier on success.
    episode_length: int = ALOHA_EPISODE_LENGTH
    # "rgb_array": render() gives the top camera (evaluation videos; needs MUJOCO_GL=egl headless).
    render_mode: str | None = "rgb_array"
    # render() frame width (evaluation videos).
    visualization_width: int = 640
    # render() frame height.
    visualization_height: int = 480
    # The env's observation and action features; set from the task (its environment_state size).
    features: dict[str, PolicyFeature] = field(default_factory=dict)
    # The env's keys -> the policy's feature names.
    features_map: dict[str, str] = field(
        default_factory=lambda: {
            ACTION: ACTION,
            "agent_pos": OBS_STATE,
            "environment_state": OBS_ENV_STATE,
        }
    )

    def __post_init__(self):
        self.task = normalize_task_name(self.task)
        if self.render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: expected 'rgb_array' or None, got {self.render_mode!r}")
        for name in ("fps", "episode_length", "visualization_width", "visualization_height"):
            _validate_positive(name, getattr(self, name))
        self.features = {
            ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(ACTION_DIM,)),
            "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(AGENT_POS_DIM,)),
            "environment_state": PolicyFeature(type=FeatureType.ENV, shape=(ENV_STATE_DIMS[self.task],)),
        }

    @property
    def package_name(self) -> str:
        return __name__

    @property
    def gym_id(self) -> str:
        return GYM_ID

    @property
    def gym_kwargs(self) -> dict:
        return {
            "task": self.task,
            "render_mode": self.render_mode,
            "episode_length": self.episode_length,
            "visualization_width": self.visualization_width,
            "visualization_height": self.visualization_height,
        }

    def create_envs(self, n_envs: int, use_async_envs: bool = False) -> dict[str, dict[int, gym.vector.VectorEnv]]:
        """``{"aloha_state": {0: VectorEnv}}`` with ``n_envs`` copies of the task."""
        _validate_positive("n_envs", n_envs)
        kwargs = self.gym_kwargs
        fns = [functools.partial(AlohaStateEnv, **kwargs) for _ in range(n_envs)]
        if use_async_envs and n_envs > 1:
            vec = gym.vector.AsyncVectorEnv(fns, context="forkserver", shared_memory=True)
        else:
            vec = gym.vector.SyncVectorEnv(fns)
        return {self.task: {0: vec}}


# ---------------------------------------------------------------------------------------------
# Replay
# ---------------------------------------------------------------------------------------------


def replay_success(task: str, seed: int, actions: np.ndarray, env: AlohaStateEnv | None = None) -> bool:
    """Execute joint targets ``actions`` (T, 14) from ``reset(seed=seed)``; True once reward is max."""
    actions = np.asarray(actions, dtype=np.float32)
    if actions.ndim != 2 or actions.shape[1] != ACTION_DIM or actions.shape[0] < 1:
        raise ValueError(f"actions: expected shape (T, {ACTION_DIM}) with T >= 1, got {actions.shape}")
    task = normalize_task_name(task)
    own = env is None
    if own:
        env = AlohaStateEnv(task=task, render_mode=None, episode_length=max(len(actions), 1))
    elif env.task != task:
        raise ValueError(f"env: expected an AlohaStateEnv for task {task!r}, got one for {env.task!r}")
    try:
        env.reset(seed=int(seed))
        for action in actions:
            _, _, terminated, truncated, info = env.step(action)
            if info["is_success"]:
                return True
            if terminated or truncated:
                return False
        return False
    finally:
        if own:
            env.close()
