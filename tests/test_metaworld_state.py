"""Tests of the state-only MetaWorld env plugin (``--env.type=metaworld_state``)."""

import os

os.environ["HF_HUB_OFFLINE"] = "1"
os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering on this headless machine

from dataclasses import dataclass

import draccus
import gymnasium as gym
import numpy as np
import pytest
from lerobot.envs.configs import EnvConfig
from lerobot.envs.factory import make_env, make_env_config
from lerobot.envs.utils import NEW_ROLLOUT_OPTION, close_envs, preprocess_observation
from lerobot.utils.constants import OBS_ENV_STATE, OBS_STATE

from lerobot_baat.benchmark.envs.metaworld_state import (
    GYM_ID,
    TASK_DESCRIPTIONS,
    MetaworldStateEnv,
    MetaworldStateEnvConfig,
    resolve_tasks,
    task_list,
)
from lerobot_baat.benchmark.metaworld_experts import make_expert_policy, replay_success, run_expert_episode


@pytest.fixture(scope="module")
def push_env():
    env = MetaworldStateEnv("push-v3")
    yield env
    env.close()


def test_task_descriptions_cover_metaworld_and_are_distinct():
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS

    assert set(TASK_DESCRIPTIONS) == set(ALL_V3_ENVIRONMENTS)
    assert len(set(TASK_DESCRIPTIONS.values())) == 50
    for task in ("assembly-v3", "window-open-v3"):  # an expert exists for every task
        assert hasattr(make_expert_policy(task), "get_action")


def test_task_selection():
    mt10 = resolve_tasks("mt10")
    assert [suite for suite, _ in mt10] == ["mt10"]
    assert len(mt10[0][1]) == 10 and mt10[0][1][0] == "reach-v3"
    assert len(task_list("MT50")) == 50
    from lerobot.envs.metaworld import DIFFICULTY_TO_TASKS

    assert task_list("easy") == DIFFICULTY_TO_TASKS["easy"]
    assert resolve_tasks("metaworld-push-v3, reach-v3") == [
        ("push-v3", ["push-v3"]),
        ("reach-v3", ["reach-v3"]),
    ]
    assert task_list("reach-v3,mt10")[:2] == ["reach-v3", "push-v3"]  # de-duplicated
    with pytest.raises(ValueError, match="task: unknown MetaWorld task or group 'push-v2'.*reach-v3"):
        resolve_tasks("push-v2")
    with pytest.raises(ValueError, match="task"):
        resolve_tasks(" , ")


def test_spaces_and_observation(push_env):
    space = push_env.observation_space
    assert set(space.spaces) == {"agent_pos", "environment_state"}
    assert space["agent_pos"].shape == (4,) and space["agent_pos"].dtype == np.float32
    assert space["environment_state"].shape == (39,) and space["environment_state"].dtype == np.float32
    assert push_env.action_space == gym.spaces.Box(-1.0, 1.0, (4,), np.float32)
    obs, info = push_env.reset(seed=3)
    assert info["is_success"] is False
    assert space.contains(obs)
    np.testing.assert_array_equal(obs["agent_pos"], obs["environment_state"][:4])
    np.testing.assert_allclose(obs["environment_state"], push_env.raw_observation, rtol=1e-6)
    assert push_env.task == "push-v3"
    assert push_env.task_description == TASK_DESCRIPTIONS["push-v3"]
    assert push_env._max_episode_steps == 500
    assert push_env.metadata["render_fps"] == 80


def test_reset_is_deterministic_under_a_seed(push_env):
    first, _ = push_env.reset(seed=11)
    push_env.step(np.ones(4, dtype=np.float32))
    other, _ = push_env.reset(seed=12)
    again, _ = push_env.reset(seed=11)
    np.testing.assert_array_equal(first["environment_state"], again["environment_state"])
    # Object (4:7) and goal (36:39) positions differ between seeds; the hand starts in the same place.
    assert np.abs(first["environment_state"][4:7] - other["environment_state"][4:7]).max() > 1e-3
    assert np.abs(first["environment_state"][36:39] - other["environment_state"][36:39]).max() > 1e-3
    fresh = MetaworldStateEnv("push-v3", render_mode=None)
    try:
        fresh_obs, _ = fresh.reset(seed=11)
    finally:
        fresh.close()
    np.testing.assert_array_equal(first["environment_state"], fresh_obs["environment_state"])


def test_expert_rollout_succeeds_and_replays(push_env):
    episode = run_expert_episode(push_env, seed=5)
    assert episode.success
    assert 20 < episode.length < 500  # terminated on success, long before truncation
    assert episode.actions.shape == (episode.length, 4) and episode.actions.dtype == np.float32
    assert episode.environment_state.shape == (episode.length, 39)
    assert np.abs(episode.actions).max() <= 1.0
    # The same seed and actions reproduce the success, in a fresh env and in a reused one.
    assert replay_success("push-v3", 5, episode.actions)
    assert replay_success("push-v3", 5, episode.actions, env=push_env)
    assert not replay_success("push-v3", 5, episode.actions[: episode.length // 2])
    with pytest.raises(ValueError, match=r"actions: expected shape \(T, 4\)"):
        replay_success("push-v3", 5, episode.actions[:, :3])
    with pytest.raises(ValueError, match="env: expected a MetaworldStateEnv for task 'reach-v3'"):
        replay_success("reach-v3", 5, episode.actions, env=push_env)


def test_truncation_and_step_info():
    env = MetaworldStateEnv("reach-v3", render_mode=None, episode_length=3)
    try:
        env.reset(seed=0)
        for step in range(3):
            _, _, terminated, truncated, info = env.step(np.zeros(4, dtype=np.float32))
            assert not terminated
            assert truncated == (step == 2)
        assert info["final_info"] == {"task": "reach-v3", "is_success": False}
        with pytest.raises(ValueError, match=r"action: expected shape \(4,\)"):
            env.step(np.zeros(3))
    finally:
        env.close()


def test_config_parses_from_cli_and_validates():
    @dataclass
    class Cli:
        env: EnvConfig | None = None

    cfg = draccus.parse(
        Cli, args=["--env.type=metaworld_state", "--env.task=mt10", "--env.episode_length=120"]
    ).env
    assert isinstance(cfg, MetaworldStateEnvConfig) and cfg.type == "metaworld_state"
    assert cfg.task == "mt10" and cfg.episode_length == 120 and cfg.fps == 80
    assert {k: v.shape for k, v in cfg.features.items()} == {
        "action": (4,),
        "agent_pos": (4,),
        "environment_state": (39,),
    }
    assert cfg.features_map["agent_pos"] == OBS_STATE
    assert cfg.features_map["environment_state"] == OBS_ENV_STATE
    assert GYM_ID in gym.registry
    with pytest.raises(ValueError, match="obs_type: expected one of"):
        MetaworldStateEnvConfig(obs_type="pixels")
    with pytest.raises(ValueError, match="episode_length: expected a positive integer, got 0"):
        MetaworldStateEnvConfig(episode_length=0)
    with pytest.raises(ValueError, match="task: expected a MetaWorld 3.0 task name"):
        MetaworldStateEnv("push")


def _rollout_start(vec_env, seeds):
    obs, _ = vec_env.reset(seed=seeds, options={NEW_ROLLOUT_OPTION: True})
    for _ in range(2):
        obs, reward, terminated, truncated, info = vec_env.step(np.zeros((len(seeds), 4), dtype=np.float32))
    assert reward.shape == (len(seeds),) and not terminated.any() and not truncated.any()
    assert list(info["is_success"]) == [False] * len(seeds)
    return obs


def test_make_env_sync_multi_task():
    cfg = make_env_config("metaworld_state", task="push-v3,reach-v3")
    envs = make_env(cfg, n_envs=2, use_async_envs=False)
    try:
        assert {suite: list(tasks) for suite, tasks in envs.items()} == {"push-v3": [0], "reach-v3": [0]}
        vec = envs["reach-v3"][0]
        assert isinstance(vec, gym.vector.SyncVectorEnv) and vec.num_envs == 2
        obs = _rollout_start(vec, [0, 1])
        batch = preprocess_observation(obs)  # what lerobot-eval feeds the policy
        assert batch[OBS_STATE].shape == (2, 4) and batch[OBS_ENV_STATE].shape == (2, 39)
        assert list(vec.call("task_description")) == [TASK_DESCRIPTIONS["reach-v3"]] * 2
        assert list(vec.call("task")) == ["reach-v3"] * 2
        assert vec.call("_max_episode_steps")[0] == 500
    finally:
        close_envs(envs)


def test_make_env_async_matches_sync():
    cfg = make_env_config("metaworld_state", task="reach-v3")
    sync_envs = make_env(cfg, n_envs=2, use_async_envs=False)
    async_envs = make_env(cfg, n_envs=2, use_async_envs=True)
    try:
        async_vec = async_envs["reach-v3"][0]
        assert not isinstance(async_vec, gym.vector.SyncVectorEnv)
        sync_obs = _rollout_start(sync_envs["reach-v3"][0], [7, 8])
        async_obs = _rollout_start(async_vec, [7, 8])  # forkserver workers
        np.testing.assert_array_equal(sync_obs["environment_state"], async_obs["environment_state"])
        assert list(async_vec.call("task_description")) == [TASK_DESCRIPTIONS["reach-v3"]] * 2
        assert async_vec.call("_max_episode_steps")[0] == 500
    finally:
        close_envs(sync_envs)
        close_envs(async_envs)


def test_render_and_pixel_observations(push_env, monkeypatch):
    push_env.reset(seed=0)
    frame = push_env.render()
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8 and frame.std() > 5
    env = MetaworldStateEnv("reach-v3", obs_type="pixels_state", observation_width=64, observation_height=48)
    try:
        obs, _ = env.reset(seed=0)
        assert obs["pixels"].shape == (48, 64, 3) and obs["pixels"].dtype == np.uint8
        assert env.observation_space.contains(obs)
        assert env.render().shape == (48, 64, 3)
    finally:
        env.close()
    # No usable GL backend: a clear error, not a MuJoCo crash.
    broken = MetaworldStateEnv("reach-v3")
    try:
        broken.reset(seed=0)
        monkeypatch.setenv("MUJOCO_GL", "no-such-backend")
        with pytest.raises(RuntimeError, match="MUJOCO_GL=egl"):
            broken.render()
    finally:
        broken.close()
    assert MetaworldStateEnv("reach-v3", render_mode=None).render() is None
