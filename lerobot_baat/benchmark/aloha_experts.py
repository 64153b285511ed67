"""The scripted ALOHA expert: absolute joint targets for transfer-cube and insertion from the initial object pose.

The expert plans end-effector waypoints from the initial object pose (the handover of
ACT's scripted ALOHA demonstrations: the right arm descends on the cube, closes, lifts it to a
meeting point in the middle, the left arm comes in with its gripper open and closes on it; for
insertion each arm grasps one object and the two meet). ``gym_aloha`` executes such waypoints with
mocap bodies in a separate end-effector model; here each waypoint pose, linearly interpolated per
step (normalized-lerp for orientations), is turned into absolute joint targets by damped
least-squares inverse kinematics with MuJoCo's Jacobian on a private copy of the model (warm
started from the previous step's solution, so the plan is a smooth joint trajectory; the right
gripper's grasp orientation faces the cube from the arm's shoulder and a soft ``wrist_rotate = 0`` row
keeps the right wrist off its +-pi branch, so every demonstration resolves the wrist's redundancy the
same way: see ``ArmIK`` and ``facing``). The end
effector point is the one ``gym_aloha``'s mocap weld holds (0.1347 m ahead of ``gripper_link``,
between the fingertips). ``run_scripted_episode`` executes the plan in ``aloha_state`` (the env
``lerobot-eval`` uses); the recorder (``record_aloha``) keeps an episode only if it reaches
``gym_aloha``'s max reward and a second, independent replay of the recorded actions succeeds too.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from lerobot_baat.benchmark.envs.aloha_state import (
    ACTION_DIM,
    ALOHA_EPISODE_LENGTH,
    START_ARM_POSE,
    AlohaStateEnv,
    load_model,
    normalize_task_name,
)

logger = logging.getLogger(__name__)

# gym_aloha's mocap weld holds this point of gripper_link's frame (read from the compiled weld's
# relative pose in bimanual_viperx_end_effector_*.xml); the right arm's mocap frame is turned 180
# degrees about z relative to its gripper_link.
TOOL_OFFSET = np.array([0.1347, 0.0, -0.00205])
_MOCAP_TO_GRIPPER = {"left": np.array([1.0, 0.0, 0.0, 0.0]), "right": np.array([0.0, 0.0, 0.0, 1.0])}
_ARM_QPOS = {"left": np.arange(0, 6), "right": np.arange(8, 14)}  # qpos == qvel index for these hinges
_ACTION_SLICE = {"left": slice(0, 6), "right": slice(7, 13)}
_GRIPPER_INDEX = {"left": 6, "right": 13}


# ---------------------------------------------------------------------------------------------
# Quaternion helpers (w, x, y, z)
# ---------------------------------------------------------------------------------------------


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    import mujoco

    out = np.zeros(4)
    mujoco.mju_mulQuat(out, np.asarray(a, float), np.asarray(b, float))
    return out


def _qconj(a: np.ndarray) -> np.ndarray:
    return np.array([a[0], -a[1], -a[2], -a[3]], dtype=float)


def _axis_quat(axis, degrees: float) -> np.ndarray:
    half = np.deg2rad(degrees) / 2
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate([[np.cos(half)], np.sin(half) * axis])


# ---------------------------------------------------------------------------------------------
# Inverse kinematics
# ---------------------------------------------------------------------------------------------


class ArmIK:
    """Damped least-squares IK for both ViperX arms on a private copy of the task's MuJoCo model.

    ``solve(side, pos, quat)`` moves that arm's 6 joints (from the last solution) until the tool point
    reaches ``pos`` and the mocap-frame orientation reaches ``quat`` (wxyz), and returns the joints.

    ``wrist_rotate_weight`` (per arm) adds a soft target ``wrist_rotate = 0`` (a weighted row in the
    least squares) that resolves the ViperX wrist's redundancy the same way in every episode: near a
    straight wrist, forearm roll and wrist rotate turn about nearly one axis, and without the row (0) the
    solution can leave that singularity on either branch (roll ~0 or roll ~+-pi with wrist rotate ~-+pi),
    which made the recorded demonstrations multimodal in those two joints. It is on for the right arm,
    whose grasp depends on the cube's pose; the left arm's plan is the same in every episode and its
    rolled meeting pose needs the wrist rotate (the row there costs the handover: measured 0/6 kept).
    """

    def __init__(
        self,
        task: str = "transfer_cube",
        damping: float = 1e-2,
        iterations: int = 30,
        wrist_rotate_weight: dict[str, float] | None = None,
    ):
        import mujoco

        self.model = load_model(task)
        self.data = mujoco.MjData(self.model)
        self.data.qpos[: len(START_ARM_POSE)] = START_ARM_POSE
        self.damping = float(damping)
        self.iterations = int(iterations)
        self.wrist_rotate_weight = {"left": 0.0, "right": 0.3, **(wrist_rotate_weight or {})}
        self._body = {s: self.model.body(f"vx300s_{s}/gripper_link").id for s in ("left", "right")}
        self._low = self.model.jnt_range[:, 0].copy()
        self._high = self.model.jnt_range[:, 1].copy()
        self._jacp = np.zeros((3, self.model.nv))
        self._jacr = np.zeros((3, self.model.nv))
        self.max_pos_error = 0.0
        self.max_rot_error = 0.0

    def shoulder_xy(self, side: str) -> np.ndarray:
        """The arm's shoulder (waist axis) position on the table plane (2,)."""
        import mujoco

        mujoco.mj_kinematics(self.model, self.data)
        return self.data.body(f"vx300s_{side}/shoulder_link").xpos[:2].copy()

    def tool_pose(self, side: str) -> tuple[np.ndarray, np.ndarray]:
        """Tool point (3,) and mocap-frame orientation (4,) at the current joints."""
        import mujoco

        mujoco.mj_kinematics(self.model, self.data)
        body = self.data.body(self._body[side])
        pos = body.xpos + body.xmat.reshape(3, 3) @ TOOL_OFFSET
        return pos.copy(), _qmul(body.xquat, _qconj(_MOCAP_TO_GRIPPER[side]))

    def solve(self, side: str, pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
        import mujoco

        m, d = self.model, self.data
        idx = _ARM_QPOS[side]
        target_q = _qmul(quat, _MOCAP_TO_GRIPPER[side])
        target_q /= np.linalg.norm(target_q)
        err_p = err_r = np.inf
        for _ in range(self.iterations):
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            body = d.body(self._body[side])
            tool = body.xpos + body.xmat.reshape(3, 3) @ TOOL_OFFSET
            e_pos = np.asarray(pos, float) - tool
            e_rot = np.zeros(3)
            mujoco.mju_quat2Vel(e_rot, _qmul(target_q, _qconj(body.xquat)), 1.0)  # world-frame rotation
            err_p, err_r = float(np.linalg.norm(e_pos)), float(np.linalg.norm(e_rot))
            if err_p < 1e-5 and err_r < 1e-4:
                break
            mujoco.mj_jac(m, d, self._jacp, self._jacr, tool, self._body[side])
            weight = self.wrist_rotate_weight[side]
            rotate = np.zeros(len(idx))
            rotate[-1] = weight  # the soft row: wrist rotate (the arm's last joint) -> 0
            jac = np.vstack([self._jacp[:, idx], self._jacr[:, idx], rotate])  # (7, 6)
            err = np.concatenate([e_pos, e_rot, [-weight * d.qpos[idx[-1]]]])
            rhs = np.linalg.solve(jac @ jac.T + self.damping**2 * np.eye(len(err)), err)
            d.qpos[idx] = np.clip(d.qpos[idx] + jac.T @ rhs, self._low[idx], self._high[idx])
        self.max_pos_error = max(self.max_pos_error, err_p)
        self.max_rot_error = max(self.max_rot_error, err_r)
        return d.qpos[idx].copy()


# ---------------------------------------------------------------------------------------------
# Scripted waypoints
# ---------------------------------------------------------------------------------------------

Waypoint = tuple[int, np.ndarray, np.ndarray, float]  # (step, tool xyz, mocap quat wxyz, gripper 0..1)


def facing(ik: ArmIK, side: str, target: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """``quat`` turned about the world z axis so the gripper points from the arm's shoulder at ``target``.

    A grasp pitched down in the arm's own vertical plane needs no forearm roll: the waist alone turns
    the arm. Without it, a target off the arm's straight-ahead line is reached through the wrist's
    singularity (forearm roll and wrist rotate aligned) and the IK can come out of it on either branch
    (roll ~0 or ~+-pi), which made the recorded demonstrations multimodal in those two joints.
    """
    shoulder = ik.shoulder_xy(side)
    ahead = np.arctan2(0.0, -1.0 if side == "right" else 1.0)  # the arm faces the table's centre (-x / +x)
    offset = np.asarray(target, float)[:2] - shoulder
    yaw = (np.degrees(np.arctan2(offset[1], offset[0]) - ahead) + 180.0) % 360.0 - 180.0
    return _qmul(_axis_quat([0, 0, 1], yaw), quat)


def scripted_waypoints(task: str, env_state: np.ndarray, ik: ArmIK) -> dict[str, list[Waypoint]]:
    """End-effector waypoints of both arms planned from the initial object pose(s)."""
    level = np.array([1.0, 0.0, 0.0, 0.0])
    start = {side: ik.tool_pose(side) for side in ("left", "right")}
    right_down = _qmul(level, _axis_quat([0, 1, 0], -60))  # right gripper pitched down onto the object
    if task == "transfer_cube":
        cube = np.asarray(env_state[:3], float)
        right_grasp = facing(ik, "right", cube, right_down)
        meet = np.array([0.0, 0.5, 0.25])
        left_meet = _axis_quat([1, 0, 0], 90)  # left gripper rolled to face the held cube
        left = [
            (0, *start["left"], 0.0),
            (100, meet + [-0.1, 0, -0.02], left_meet, 1.0),  # approach the meeting point, open
            (260, meet + [0.02, 0, -0.02], left_meet, 1.0),  # around the cube
            (310, meet + [0.02, 0, -0.02], left_meet, 0.0),  # close on it
            (360, meet + [-0.1, 0, -0.02], level, 0.0),  # pull it away
            (400, meet + [-0.1, 0, -0.02], level, 0.0),
        ]
        right = [
            (0, *start["right"], 0.0),
            (90, cube + [0, 0, 0.08], right_grasp, 1.0),  # above the cube, open
            (130, cube + [0, 0, -0.015], right_grasp, 1.0),  # down around it
            (170, cube + [0, 0, -0.015], right_grasp, 0.0),  # close
            (200, meet + [0.05, 0, 0], right_down, 0.0),  # lift towards the meeting point
            (220, meet, right_down, 0.0),
            (310, meet, right_down, 1.0),  # release once the left arm holds it
            (360, meet + [0.1, 0, 0], right_down, 1.0),  # move away
            (400, meet + [0.1, 0, 0], right_down, 1.0),
        ]
        return {"left": left, "right": right}
    peg, socket = np.asarray(env_state[:3], float), np.asarray(env_state[7:10], float)
    meet = np.array([0.0, 0.5, 0.15])
    left_down = _qmul(level, _axis_quat([0, 1, 0], 60))
    lift = 0.00715  # the peg rides slightly higher so it enters the socket's opening
    left = [
        (0, *start["left"], 0.0),
        (120, socket + [0, 0, 0.08], left_down, 1.0),
        (170, socket + [0, 0, -0.03], left_down, 1.0),
        (220, socket + [0, 0, -0.03], left_down, 0.0),
        (285, meet + [-0.1, 0, 0], left_down, 0.0),
        (340, meet + [-0.05, 0, 0], left_down, 0.0),
        (400, meet + [-0.05, 0, 0], left_down, 0.0),
    ]
    right = [
        (0, *start["right"], 0.0),
        (120, peg + [0, 0, 0.08], right_down, 1.0),
        (170, peg + [0, 0, -0.03], right_down, 1.0),
        (220, peg + [0, 0, -0.03], right_down, 0.0),
        (285, meet + [0.1, 0, lift], right_down, 0.0),
        (340, meet + [0.05, 0, lift], right_down, 0.0),
        (400, meet + [0.05, 0, lift], right_down, 0.0),
    ]
    return {"left": left, "right": right}


def _interpolate(waypoints: list[Waypoint], t: float) -> tuple[np.ndarray, np.ndarray, float]:
    for (t0, p0, q0, g0), (t1, p1, q1, g1) in zip(waypoints[:-1], waypoints[1:]):
        if t0 <= t <= t1:
            a = (t - t0) / (t1 - t0)
            q = (1 - a) * np.asarray(q0) + a * np.asarray(q1)
            return (1 - a) * np.asarray(p0) + a * np.asarray(p1), q / np.linalg.norm(q), (1 - a) * g0 + a * g1
    _, p, q, g = waypoints[-1]
    return np.asarray(p), np.asarray(q), g


def scripted_joint_targets(task: str, env_state: np.ndarray, num_steps: int = ALOHA_EPISODE_LENGTH) -> np.ndarray:
    """Joint-target actions (num_steps, 14) of the scripted expert for the initial object pose(s)."""
    task = normalize_task_name(task)
    ik = ArmIK(task)
    plan = scripted_waypoints(task, env_state, ik)
    actions = np.zeros((num_steps, ACTION_DIM), dtype=np.float32)
    for t in range(num_steps):
        for side in ("left", "right"):
            pos, quat, grip = _interpolate(plan[side], t + 1)  # the target of the step's end
            actions[t, _ACTION_SLICE[side]] = ik.solve(side, pos, quat)
            actions[t, _GRIPPER_INDEX[side]] = grip
    if ik.max_pos_error > 5e-3:
        logger.debug("IK residual up to %.4f m (a waypoint out of reach)", ik.max_pos_error)
    return actions


@dataclass
class AlohaEpisode:
    """One executed episode: ``agent_pos[t]``/``environment_state[t]`` are seen before ``actions[t]``."""

    task: str
    seed: int
    agent_pos: np.ndarray  # (T, 14) float32
    environment_state: np.ndarray  # (T, 7 or 14) float32
    actions: np.ndarray  # (T, 14) float32, exactly what was stepped
    success: bool
    max_reward: int

    @property
    def length(self) -> int:
        return int(self.actions.shape[0])


def run_scripted_episode(env: AlohaStateEnv, seed: int, stop_on_success: bool = False) -> AlohaEpisode:
    """Reset ``env`` with ``seed``, plan the scripted joint targets and execute them.

    With ``stop_on_success`` the episode ends where the env terminates (the first max-reward step);
    otherwise the whole plan (``episode_length`` steps) is executed past it, so the demonstration shows
    the complete handover (the left gripper closing and pulling the cube away), not only its first
    contact. ``success`` is whether any step reached the max reward.
    """
    obs, _ = env.reset(seed=int(seed))
    plan = scripted_joint_targets(env.task, obs["environment_state"], env._max_episode_steps)
    agent_pos, env_state, actions = [], [], []
    success, max_reward = False, 0
    for action in plan:
        agent_pos.append(obs["agent_pos"])
        env_state.append(obs["environment_state"])
        actions.append(action)
        obs, _, terminated, truncated, info = env.step(action)
        success = success or bool(info["is_success"])
        max_reward = max(max_reward, int(info["max_reward"]))
        if (terminated and stop_on_success) or truncated:
            break
    return AlohaEpisode(
        task=env.task,
        seed=int(seed),
        agent_pos=np.stack(agent_pos),
        environment_state=np.stack(env_state),
        actions=np.stack(actions),
        success=success,
        max_reward=max_reward,
    )
