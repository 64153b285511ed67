"""``--env.type=aloha_state`` and ``lerobot-baat-record-aloha``: env behaviour, recorder, lerobot-eval."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets import LeRobotDataset

from lerobot_baat.benchmark.aloha_experts import run_scripted_episode, scripted_joint_targets
from lerobot_baat.benchmark.envs.aloha_state import (
    ACTION_NAMES,
    MAX_REWARD,
    START_ARM_POSE,
    AlohaStateEnv,
    AlohaStateEnvConfig,
    replay_success,
)
from lerobot_baat.benchmark.record_aloha import (
    load_recorded_seeds,
    main,
    parse_args,
    record_aloha,
)
from lerobot_baat.benchmark.recording import SEEDS_FILE

SEED = 100_000
START_ACTION = np.concatenate([START_ARM_POSE[:6], [1.0], START_ARM_POSE[8:14], [1.0]]).astype(np.float32)


@pytest.fixture(scope="module")
def env():
    e = AlohaStateEnv("transfer_cube", render_mode=None)
    yield e
    e.close()


@pytest.fixture(scope="module")
def demo(env):
    return run_scripted_episode(env, SEED)


def rollout(env, seed, actions):
    """Step ``actions`` until the episode ends: (max reward seen, last info, steps, rewards)."""
    env.reset(seed=seed)
    rewards, info = [], {}
    for t, action in enumerate(actions):
        _, reward, terminated, truncated, info = env.step(action)
        rewards.append(reward)
        if terminated or truncated:
            break
    return max(rewards), info, t + 1, rewards


def test_reset_shapes_seeding_and_gym_aloha_cube_draw(env):
    from gym_aloha.utils import sample_box_pose  # gym_aloha's own sampler (no dm_control import)

    obs, info = env.reset(seed=3)
    assert set(obs) == {"agent_pos", "environment_state"} and info["is_success"] is False
    assert obs["agent_pos"].shape == (14,) and obs["agent_pos"].dtype == np.float32
    assert obs["environment_state"].shape == (7,) and obs["environment_state"].dtype == np.float32
    assert env.observation_space.contains(obs) and env.action_space.shape == (14,)
    # agent_pos = 6 joints + normalized gripper per arm, at gym_aloha's start pose.
    np.testing.assert_allclose(obs["agent_pos"][[0, 1, 2, 4, 7, 8, 9, 11]], [0, -0.96, 1.16, -0.3] * 2, atol=1e-6)
    np.testing.assert_allclose(obs["agent_pos"][[6, 13]], (0.02239 - 0.01844) / (0.058 - 0.01844), atol=1e-5)
    np.testing.assert_allclose(obs["environment_state"], sample_box_pose(3), atol=1e-6)
    again, _ = env.reset(seed=3)
    other, _ = env.reset(seed=4)
    np.testing.assert_array_equal(again["environment_state"], obs["environment_state"])
    assert not np.allclose(other["environment_state"][:2], obs["environment_state"][:2])


def test_step_contract_and_errors():
    e = AlohaStateEnv("transfer_cube", render_mode=None, episode_length=5)
    with pytest.raises(RuntimeError, match="reset"):
        e.step(START_ACTION)
    e.reset(seed=0)
    with pytest.raises(ValueError, match="action: expected shape \\(14,\\)"):
        e.step(np.zeros(13, dtype=np.float32))
    with pytest.raises(ValueError, match="action: expected finite"):
        e.step(np.full(14, np.nan, dtype=np.float32))
    for t in range(5):
        obs, reward, terminated, truncated, info = e.step(START_ACTION)
        assert obs["agent_pos"].shape == (14,) and isinstance(reward, float)
    assert truncated and not terminated and info["final_info"]["is_success"] is False
    with pytest.raises(ValueError, match="task: expected one of"):
        AlohaStateEnv("stack_cubes")
    with pytest.raises(ValueError, match="episode_length"):
        AlohaStateEnv(episode_length=0)


def test_actions_are_joint_targets_that_the_arms_track(env):
    env.reset(seed=0)
    target = START_ACTION.copy()
    target[[0, 7]] = [0.3, -0.3]  # waists
    target[[6, 13]] = [1.0, 0.0]  # left gripper open, right closed
    for _ in range(50):
        obs, *_ = env.step(target)
    np.testing.assert_allclose(obs["agent_pos"][[0, 7]], [0.3, -0.3], atol=0.02)
    assert obs["agent_pos"][6] > 0.85 and obs["agent_pos"][13] < 0.15


def test_scripted_demo_succeeds_and_success_is_the_max_reward(env, demo):
    assert demo.success and demo.max_reward == MAX_REWARD
    assert demo.length == 400 and demo.actions.shape == (400, 14)  # the whole plan, past the first success
    best, info, steps, rewards = rollout(env, SEED, demo.actions)
    # Terminated at the first step with reward 4; every step before was below it and not a success.
    assert info["is_success"] and 150 < steps < 400 and rewards[-1] == MAX_REWARD
    short = run_scripted_episode(env, SEED, stop_on_success=True)
    assert short.success and short.length == steps
    np.testing.assert_array_equal(short.actions, demo.actions[:steps])
    assert max(rewards[:-1]) < MAX_REWARD and "final_info" in info
    assert replay_success("transfer_cube", SEED, demo.actions, env=env)
    # The demo is a real pick and lift: stage 2 (lifted by the right gripper) precedes the transfer.
    assert 2 in rewards[:-1]


def test_scripted_plans_are_unimodal_in_the_redundant_wrist_joints(env):
    """Across cube poses the right arm's forearm roll and wrist rotate stay near 0 (no +-pi branch).

    Without the IK's soft wrist-rotate row these two joints end at +-pi, with a sign set by the cube's
    pose, in 6 of these 8 plans (measured): a multimodal target no chunk predictor can average.
    """
    rolls = []
    for seed in range(SEED, SEED + 8):
        plan = scripted_joint_targets("transfer_cube", env.reset(seed=seed)[0]["environment_state"])
        rolls.append(np.abs(plan[:, [10, 12]]).max())
        assert np.abs(np.diff(plan[:, :13], axis=0)).max() < 0.2  # a smooth joint trajectory
    assert max(rolls) < 0.2, rolls


def test_do_nothing_and_partial_demos_are_not_successes(env, demo):
    best, info, steps, _ = rollout(env, SEED, [START_ACTION] * 400)
    assert steps == 400 and not info["is_success"] and best == 0 and info["final_info"]["max_reward"] == 0
    # Right arm only (left arm held at its start pose): the cube is lifted (stage 2) but never transferred.
    right_only = scripted_joint_targets("transfer_cube", env.reset(seed=SEED)[0]["environment_state"])
    right_only[:, :7] = START_ACTION[:7]
    best, info, _, _ = rollout(env, SEED, right_only)
    assert best == 2 and not info["is_success"]
    # Same plan, right gripper never closes: the cube is touched at most, never lifted.
    no_grasp = scripted_joint_targets("transfer_cube", env.reset(seed=SEED)[0]["environment_state"])
    no_grasp[:, 13] = 1.0
    best, info, _, _ = rollout(env, SEED, no_grasp)
    assert best <= 1 and not info["is_success"]
    # A plan for another cube pose fails here.
    assert not replay_success("transfer_cube", SEED + 7, demo.actions, env=env)


def test_reward_stages_and_success_need_the_cube_off_the_table(env):
    """gym_aloha's staged reward, on contact sets (MuJoCo's data.contact replaced by plain pairs)."""
    from types import SimpleNamespace

    from lerobot_baat.benchmark.envs.aloha_state import _ContactReward

    env.reset(seed=0)
    fn = _ContactReward(env.model, "transfer_cube")
    cube, left, right, table = fn.cube, fn.left_finger, fn.right_finger, fn.table

    def reward(*pairs):
        contacts = [SimpleNamespace(geom1=a, geom2=b) for a, b in pairs]
        return fn(SimpleNamespace(ncon=len(contacts), contact=contacts))

    assert reward() == 0 and reward((cube, table)) == 0
    assert reward((cube, right), (cube, table)) == 1  # touched, still on the table
    assert reward((right, cube)) == 2  # lifted (either geom order)
    assert reward((cube, left), (cube, table)) == 3  # the left touches it on the table: not a success
    assert reward((cube, left), (cube, table), (cube, right)) == 3
    assert reward((cube, left)) == MAX_REWARD and reward((cube, left), (cube, right)) == MAX_REWARD


def test_left_gripper_on_a_cube_on_the_table_is_stage_3_not_success(env):
    """The left fingers around the cube while it rests on the table: reward 3, no success, no termination."""
    import mujoco

    from lerobot_baat.benchmark.aloha_experts import ArmIK, _axis_quat

    obs, _ = env.reset(seed=0)
    data = env.data
    cube = np.array([-0.05, data.qpos[17], 0.02])  # within the left arm's reach, resting on the table
    data.qpos[16:19] = cube
    ik = ArmIK()
    for _ in range(4):
        joints = ik.solve("left", cube, _axis_quat([0, 1, 0], 60))
    data.qpos[0:6] = joints
    data.qpos[6], data.qpos[7] = 0.0224, -0.0224  # fingers nearly closed, on the cube's faces
    mujoco.mj_forward(env.model, data)
    action = np.concatenate([joints, [0.1], obs["agent_pos"][7:]]).astype(np.float32)
    steps = [env.step(action)[1:] for _ in range(6)]  # (reward, terminated, truncated, info)
    for reward, terminated, truncated, info in steps[2:]:  # after two settling steps
        assert reward == 3.0 and not info["is_success"] and not terminated and not truncated


def test_insertion_task_shapes():
    e = AlohaStateEnv("insertion", render_mode=None)
    obs, _ = e.reset(seed=0)
    assert obs["environment_state"].shape == (14,)
    _, reward, *_ = e.step(START_ACTION)
    assert reward == 0.0


def test_env_config_for_lerobot():
    from lerobot.envs.configs import EnvConfig
    from lerobot.envs.utils import preprocess_observation

    cfg = EnvConfig.get_choice_class("aloha_state")()
    assert isinstance(cfg, AlohaStateEnvConfig) and cfg.fps == 50 and cfg.episode_length == 400
    assert {k: v.shape for k, v in cfg.features.items()} == {
        "action": (14,), "agent_pos": (14,), "environment_state": (7,)
    }
    assert AlohaStateEnvConfig(task="insertion").features["environment_state"].shape == (14,)
    with pytest.raises(ValueError, match="task"):
        AlohaStateEnvConfig(task="cube")
    envs = AlohaStateEnvConfig(render_mode=None, episode_length=3).create_envs(n_envs=2)
    vec = envs["transfer_cube"][0]
    obs, _ = vec.reset(seed=[5, 6])
    batch = preprocess_observation(obs)
    assert batch["observation.state"].shape == (2, 14)
    assert batch["observation.environment_state"].shape == (2, 7)
    vec.close()


# ------------------------------------------------------------------------------------------- recorder
@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    root = tmp_path_factory.mktemp("aloha_rec") / "data"
    assert main([f"--root={root}", "--episodes_per_task=2", "--repo_id=local/aloha_t", "--seed=500"]) is None
    return root


def test_recorder_writes_a_loadable_dataset_with_seeds(recorded, env):
    ds = LeRobotDataset("local/aloha_t", root=recorded)
    assert ds.num_episodes == 2 and ds.fps == 50
    feats = ds.features
    assert tuple(feats["observation.state"]["shape"]) == (14,)
    assert tuple(feats["observation.environment_state"]["shape"]) == (7,)
    assert tuple(feats["action"]["shape"]) == (14,) and feats["action"]["names"] == ACTION_NAMES
    doc = json.loads((recorded / SEEDS_FILE).read_text())
    assert load_recorded_seeds(recorded) == {"transfer_cube": [500, 501]} and doc["dropped_seeds"] == {"transfer_cube": []}
    # The first frame is the seeded reset; the stored actions replay to success from that seed.
    index = np.array([int(i) for i in ds.hf_dataset["episode_index"]])
    actions = np.stack([a.numpy() for a in ds.hf_dataset["action"]])
    states = np.stack([s.numpy() for s in ds.hf_dataset["observation.environment_state"]])
    for ep, seed in enumerate((500, 501)):
        first = np.flatnonzero(index == ep)[0]
        np.testing.assert_allclose(states[first], env.reset(seed=seed)[0]["environment_state"], atol=1e-6)
        assert replay_success("transfer_cube", seed, actions[index == ep], env=env)
    assert ds[0]["task"].startswith("Pick up the cube")


def test_replay_sr_runs_on_aloha_demos(recorded):
    """replay_sr reads the recorder from the seeds file and replays in aloha_state: the demos replay, a
    reconstruction that holds the start pose does not."""
    from lerobot_baat.benchmark.replay_sr import replay_success_rate

    exact = replay_success_rate(None, "local/aloha_t", str(recorded), reconstruct=lambda a: (a, 0.0))
    assert exact["n_episodes"] == 2 and exact["replay_success_rate"] == 1.0 == exact["ground_truth_replay_success_rate"]
    frozen = replay_success_rate(None, "local/aloha_t", str(recorded), reconstruct=lambda a: (np.repeat(a[:1], len(a), 0), 1.0))
    assert frozen["replay_success_rate"] == 0.0 and frozen["per_task"] == {"transfer_cube": 0.0}


def test_recorder_refuses_bad_input_and_leaves_nothing(tmp_path, recorded):
    with pytest.raises(FileExistsError, match="root"):
        record_aloha(parse_args([f"--root={recorded}", "--episodes_per_task=1"]))
    with pytest.raises(ValueError, match="episodes_per_task"):
        parse_args([f"--root={tmp_path / 'a'}", "--episodes_per_task=0"])
    with pytest.raises(ValueError, match="tasks"):
        parse_args([f"--root={tmp_path / 'a'}", "--tasks=stack"])
    with pytest.raises(ValueError, match="tasks: .* different environment_state"):
        parse_args([f"--root={tmp_path / 'a'}", "--tasks=transfer_cube,insertion"])
    with pytest.raises(ValueError, match="max_attempts_per_task"):
        parse_args([f"--root={tmp_path / 'a'}", "--episodes_per_task=3", "--max_attempts_per_task=2"])
    with pytest.raises(ValueError, match="seed"):
        parse_args([f"--root={tmp_path / 'a'}", "--seed=-1"])
    # 50 steps are too short for the handover: no success, nothing written, no temporary folder left.
    with pytest.raises(RuntimeError, match="no successful episode"):
        record_aloha(parse_args([f"--root={tmp_path / 'b'}", "--episodes_per_task=1", "--episode_length=50"]))
    assert os.listdir(tmp_path) == []


# ------------------------------------------------------------------------------------------- lerobot-eval
def test_lerobot_train_then_eval_on_aloha_state(recorded, tmp_path):
    bin_dir = Path(sys.executable).parent
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1"}
    train = tmp_path / "train"
    subprocess.run(
        [str(bin_dir / "lerobot-train"), "--policy.type=act", "--policy.dim_model=32", "--policy.n_heads=2",
         "--policy.dim_feedforward=64", "--policy.n_encoder_layers=1", "--policy.n_decoder_layers=1",
         "--policy.n_vae_encoder_layers=1", "--policy.chunk_size=10", "--policy.n_action_steps=10",
         "--policy.pretrained_backbone_weights=null", "--policy.device=cpu", "--policy.push_to_hub=false",
         "--dataset.repo_id=local/aloha_t", f"--dataset.root={recorded}", f"--output_dir={train}",
         "--steps=2", "--batch_size=8", "--num_workers=0", "--save_freq=2", "--wandb.enable=false"],
        env=env, check=True, capture_output=True, timeout=300,
    )
    out = tmp_path / "eval"
    proc = subprocess.run(
        [str(bin_dir / "lerobot-eval"), f"--policy.path={train}/checkpoints/last/pretrained_model",
         "--policy.device=cpu", "--env.type=aloha_state", "--env.episode_length=30", "--env.render_mode=null",
         "--eval.n_episodes=2", "--eval.batch_size=2", "--eval.use_async_envs=false", "--seed=1000",
         f"--output_dir={out}"],
        env=env, capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    info = json.loads((out / "eval_info.json").read_text())
    assert info["overall"]["n_episodes"] == 2 and info["overall"]["pc_success"] == 0.0  # 30 steps: no handover
    (task,) = info["per_task"]
    assert task["task_group"] == "transfer_cube" and task["metrics"]["successes"] == [False, False]
