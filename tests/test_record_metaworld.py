"""Tests of the MetaWorld demonstration recorder (``lerobot-baat-record-metaworld``)."""

import os

os.environ["HF_HUB_OFFLINE"] = "1"

import json
import math

import numpy as np
import pytest
from lerobot.datasets import LeRobotDataset

from lerobot_baat.benchmark.envs.metaworld_state import (
    TASK_DESCRIPTIONS,
    MetaworldStateEnv,
)
from lerobot_baat.benchmark.metaworld_experts import replay_success
from lerobot_baat.benchmark.record_metaworld import (
    HumanLikePerturbation,
    PerturbationConfig,
    RecordMetaworldConfig,
    load_recorded_episodes,
    load_recorded_seeds,
    main,
    parse_args,
    record_metaworld,
)
from lerobot_baat.benchmark.recording import SEEDS_FILE

TASKS = "reach-v3,window-close-v3"  # two short expert tasks (~50 and ~80 steps)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """The same two tasks x 2 episodes recorded with and without perturbation (CLI flags)."""
    base = tmp_path_factory.mktemp("record")
    roots = {perturb: base / f"perturb_{perturb}" for perturb in ("true", "false")}
    args = [f"--tasks={TASKS}", "--episodes_per_task=2"]
    # The console-script entry point returns None (sys.exit(main()) must exit 0).
    assert main([*args, f"--root={roots['true']}", "--perturb=true"]) is None
    summary = record_metaworld(parse_args([*args, f"--root={roots['false']}", "--perturb=false"]))
    assert summary.root == roots["false"] and summary.num_episodes == 4 and summary.num_frames > 100
    assert {task: (s.kept, s.dropped) for task, s in summary.per_task.items()} == {
        "reach-v3": (2, 0),
        "window-close-v3": (2, 0),
    }
    return roots


def _episode_actions(dataset: LeRobotDataset) -> dict[int, np.ndarray]:
    actions = np.stack([a.numpy() for a in dataset.hf_dataset["action"]])  # (N, 4)
    index = np.array([int(i) for i in dataset.hf_dataset["episode_index"]])  # (N,)
    return {ep: actions[index == ep] for ep in np.unique(index).tolist()}


def test_dataset_loads_offline_with_expected_content(recorded):
    root = recorded["true"]
    dataset = LeRobotDataset("local/metaworld_reach-v3_window-close-v3", root=root)
    assert dataset.num_episodes == 4 and dataset.fps == 80
    shapes = {k: tuple(v["shape"]) for k, v in dataset.features.items()}
    assert shapes["observation.state"] == (4,)
    assert shapes["observation.environment_state"] == (39,)
    assert shapes["action"] == (4,)
    assert set(dataset.meta.tasks.index) == {
        TASK_DESCRIPTIONS["reach-v3"],
        TASK_DESCRIPTIONS["window-close-v3"],
    }
    frame = dataset[0]
    assert frame["task"] == TASK_DESCRIPTIONS["reach-v3"]
    np.testing.assert_array_equal(frame["observation.state"], frame["observation.environment_state"][:4])
    assert "observation.state" in dataset.meta.stats
    # Seeds and per-episode records, aligned with the dataset's episode order.
    assert load_recorded_seeds(root) == {"reach-v3": [100000, 100001], "window-close-v3": [100000, 100001]}
    episodes = load_recorded_episodes(root)
    assert [e["episode_index"] for e in episodes] == [0, 1, 2, 3]
    lengths = {ep: len(a) for ep, a in _episode_actions(dataset).items()}
    assert lengths == {e["episode_index"]: e["length"] for e in episodes}
    assert sum(lengths.values()) == dataset.num_frames
    doc = json.loads((root / SEEDS_FILE).read_text())
    assert doc["perturb"] is True and doc["perturbation"]["speed_min"] == 0.7
    assert all(0.7 <= e["perturbation"]["speed"] <= 1.3 for e in episodes)
    assert not any(p.name.startswith(".") for p in root.parent.iterdir())  # no temp dir left


def test_recorded_actions_replay_to_success(recorded):
    envs = {
        task: MetaworldStateEnv(task, render_mode=None) for task in TASKS.split(",")
    }  # reused across replays
    try:
        for perturb in ("true", "false"):
            dataset = LeRobotDataset("local/metaworld_reach-v3_window-close-v3", root=recorded[perturb])
            actions = _episode_actions(dataset)
            for record in load_recorded_episodes(recorded[perturb]):
                episode_actions = actions[record["episode_index"]]
                assert replay_success(
                    record["task"], record["seed"], episode_actions, env=envs[record["task"]]
                )
        # A fresh env (the default) gives the same answer.
        assert replay_success(record["task"], record["seed"], episode_actions)
    finally:
        for env in envs.values():
            env.close()


def test_replay_sr_strict_and_with_a_tail(recorded):
    """A recorded episode ends at its first success, so a reconstruction one step late fails the strict
    replay; with a tail of the padded demo it succeeds one step later."""
    from lerobot_baat.benchmark.replay_sr import replay_success_rate

    root, repo = str(recorded["false"]), "local/metaworld_reach-v3_window-close-v3"

    def late(actions):  # one no-op step first (zero motion, the gripper as the first command)
        still = np.concatenate([np.zeros_like(actions[:1, :3]), actions[:1, 3:]], axis=1)
        return np.concatenate([still, actions[:-1]]), 0.0

    strict = replay_success_rate(None, repo, root, reconstruct=late)
    assert strict["replay_success_rate"] == 0.0 and "replay_success_rate_tail" not in strict
    tail = replay_success_rate(None, repo, root, reconstruct=late, tail_steps=2)
    assert tail["replay_success_rate"] == 0.0 and tail["replay_success_rate_tail"] == 1.0 and tail["tail_steps"] == 2
    exact = replay_success_rate(None, repo, root, reconstruct=lambda a: (a, 0.0), tail_steps=2)
    assert exact["replay_success_rate"] == 1.0 == exact["replay_success_rate_tail"]
    with pytest.raises(ValueError, match="tail_steps: expected >= 0, got -1"):
        replay_success_rate(None, repo, root, reconstruct=late, tail_steps=-1)


def test_perturbation_changes_episode_lengths(recorded):
    plain = {(e["task"], e["seed"]): e for e in load_recorded_episodes(recorded["false"])}
    perturbed = {(e["task"], e["seed"]): e for e in load_recorded_episodes(recorded["true"])}
    assert plain.keys() == perturbed.keys()
    assert all(e["perturbation"] is None for e in plain.values())
    assert any(plain[k]["length"] != perturbed[k]["length"] for k in plain)
    assert any(perturbed[k]["perturbation"]["pauses"] for k in perturbed)  # default pause rate shows up


def test_refuses_existing_root(tmp_path):
    root = tmp_path / "exists"
    root.mkdir()
    (root / "keep.txt").write_text("mine")
    cfg = RecordMetaworldConfig(tasks="reach-v3", episodes_per_task=1, root=root)
    with pytest.raises(FileExistsError, match="root: expected a path that does not exist yet"):
        record_metaworld(cfg)
    assert [p.name for p in root.iterdir()] == ["keep.txt"]


def test_failure_leaves_nothing_behind(tmp_path):
    # One-step episodes never succeed: every attempt is dropped and recording fails.
    root = tmp_path / "never"
    cfg = RecordMetaworldConfig(
        tasks="reach-v3", episodes_per_task=1, max_attempts_per_task=2, episode_length=1, root=root
    )
    with pytest.raises(RuntimeError, match="no successful episode"):
        record_metaworld(cfg)
    assert list(tmp_path.iterdir()) == []


def test_bad_inputs_raise_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="tasks: unknown MetaWorld task or group 'pick-v3'.*'push-v3'"):
        main(["--tasks=push-v3,pick-v3", f"--root={tmp_path / 'a'}"])
    with pytest.raises(ValueError, match="episodes_per_task: expected an integer >= 1, got 0"):
        main(["--episodes_per_task=0", f"--root={tmp_path / 'b'}"])
    with pytest.raises(
        ValueError, match=r"max_attempts_per_task: expected an integer >= episodes_per_task \(5\)"
    ):
        RecordMetaworldConfig(tasks="reach-v3", episodes_per_task=5, max_attempts_per_task=2)
    with pytest.raises(ValueError, match="perturbation.speed_min/speed_max"):
        PerturbationConfig(speed_min=1.5, speed_max=1.0)
    with pytest.raises(ValueError, match="perturbation.pause_prob"):
        PerturbationConfig(pause_prob=2.0)
    assert list(tmp_path.iterdir()) == []
    cfg = RecordMetaworldConfig(tasks="mt10", root=tmp_path / "c")
    assert cfg.repo_id == "local/metaworld_mt10" and len(cfg.task_names) == 10
    assert cfg.max_attempts_per_task == 2 * 50 + 10


@pytest.mark.parametrize("kind,expected_rho", [("smooth", math.exp(-1 / 10)), ("iid", 0.0)])
def test_noise_has_the_per_step_std_and_the_filter_correlation(kind, expected_rho):
    cfg = PerturbationConfig(noise_kind=kind, noise_time_constant=10.0, noise_std=0.05, pause_prob=0.0)
    transform = HumanLikePerturbation(cfg, np.random.default_rng(0))
    zero = np.zeros(4, dtype=np.float32)
    noise = np.stack([transform(zero, step)[:3] for step in range(20000)])  # (T, 3): speed * 0 + noise
    assert abs(noise.std() - 0.05) < 0.003  # same per-step std as the i.i.d. noise
    lag1 = np.mean([np.corrcoef(noise[:-1, i], noise[1:, i])[0, 1] for i in range(3)])
    assert abs(lag1 - expected_rho) < 0.03, lag1


def test_noise_options_are_validated():
    with pytest.raises(ValueError, match="perturbation.noise_kind: expected one of \\['smooth', 'iid'\\], got 'pink'"):
        PerturbationConfig(noise_kind="pink")
    with pytest.raises(ValueError, match="perturbation.noise_time_constant: expected a finite value > 0"):
        PerturbationConfig(noise_time_constant=0.0)
