"""scripts/benchmark_boundary_jumps.py and lerobot_baat.benchmark.closed_loop on a scripted env and policy (no sim)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch
from baat_testing import load_script

H, A, REPLAN, STEPS = 4, 2, 3, 10
SCALE = torch.tensor([0.5, 2.0])


class ScriptedEnv:
    task_description = "scripted"

    def reset(self, seed=None):
        self.t = 0
        return self._obs(), {}

    def _obs(self):
        return {"agent_pos": np.full(A, 7.0, np.float32), "environment_state": np.zeros(3, np.float32)}

    def step(self, action):
        self.t += 1
        done = self.t >= STEPS
        return self._obs(), 0.0, False, done, {"is_success": done, "max_reward": 1}


class ScriptedPolicy:
    """Chunk i starts at history + 0.1 (or at 10 * i without history) and rises by 0.01 per step."""

    def __init__(self):
        self.histories = []
        self.tokenizer = SimpleNamespace(action_loc=torch.tensor([1.0, -1.0]), action_scale=SCALE,
                                         normalize=lambda a: (a - torch.tensor([1.0, -1.0])) / SCALE)

    def predict_action_chunk(self, batch, history=None):
        assert batch["observation.state"].shape == (1, A)
        self.histories.append(None if history is None else history.clone())
        start = (history + 0.1) if history is not None else torch.full((1, A), 10.0 * len(self.histories))
        return start.unsqueeze(1) + 0.01 * torch.arange(H).view(1, H, 1)


@pytest.mark.parametrize("variant", ["executed", "none"])
def test_jumps_are_new_first_minus_last_executed(variant):
    bench = load_script("benchmark_boundary_jumps")
    policy = ScriptedPolicy()
    res = bench.rollout_jumps(ScriptedEnv(), policy, lambda b: b, [0], variant, REPLAN)
    # Chunks at steps 0, 3, 6, 9: three replannings; the episode's first chunk has no jump and no history.
    assert len(res["jumps_raw"]) == 3 and policy.histories[0] is None
    if variant == "executed":
        # the history is the last executed action: the third action of the previous chunk
        for prev, h in zip(policy.histories[:-1], policy.histories[1:]):
            base = prev + 0.1 if prev is not None else torch.full((1, A), 10.0)
            assert torch.allclose(h, base + 0.02)
        jump = torch.full((A,), 0.1)
    else:
        assert all(h is None for h in policy.histories)
        jump = torch.full((A,), 10.0 - 0.02)  # chunk i+1 starts at 10 (i+1), chunk i ended at 10 i + 0.02
    assert np.allclose(res["jumps_raw"], float(jump.norm()), atol=1e-5)
    assert np.allclose(res["jumps_norm"], float((jump / SCALE).norm()), atol=1e-5)
    # 9 executed steps, 3 of them across a boundary: 6 inside chunks, each of 0.01 per dim
    assert len(res["inside_raw"]) == 6 and np.allclose(res["inside_raw"], 0.01 * np.sqrt(A), atol=1e-5)
    assert np.allclose(res["inside_norm"], float((torch.full((A,), 0.01) / SCALE).norm()), atol=1e-5)
    assert res["successes"] == 1 and res["episodes"] == 1


def test_demo_step_changes_of_the_named_tasks(tiny_dataset):
    from baat_testing import TASKS
    from lerobot.datasets import LeRobotDataset

    bench = load_script("benchmark_boundary_jumps")
    repo_id, root = tiny_dataset
    loc, scale = np.zeros(4, np.float32), np.full(4, 2.0, np.float32)
    out = bench.demo_step_changes(repo_id, root, {TASKS[1]}, loc, scale)
    ds = LeRobotDataset(repo_id, root=root)
    table = ds.hf_dataset.with_format("numpy")[:]
    expected = []
    for ep in sorted(set(table["episode_index"].tolist())):
        rows = table["episode_index"] == ep
        if ds.meta.tasks.index[int(table["task_index"][rows][0])] != TASKS[1]:
            continue
        a = np.stack(table["action"][rows])
        expected.append(np.linalg.norm(np.diff(a, axis=0), axis=1))
    expected = np.concatenate(expected)
    assert out["episodes"] == 3 and np.allclose(out["raw"], expected) and np.allclose(out["norm"], expected / 2)
    with pytest.raises(ValueError, match="none of the tasks"):
        bench.demo_step_changes(repo_id, root, {"no such task"}, loc, scale)


def test_diagnose_closed_loop_keeps_its_cli():
    diag = load_script("diagnose_closed_loop")
    args = diag.parse_args(["--policy-path", "p", "--dataset-root", "d", "--repo-id", "r", "--out", "o",
                            "--variants", "executed,state_all", "--replan", "4"])
    assert args.variants == ["executed", "state_all"] and args.replan == 4
    with pytest.raises(SystemExit):
        diag.parse_args(["--policy-path", "p", "--dataset-root", "d", "--repo-id", "r", "--out", "o",
                         "--variants", "bogus"])


class ScriptedRTCPolicy:
    """Chunk i is 10 * i + 0.01 * step (every dim); records the keyword arguments of each call."""

    def __init__(self, horizon):
        self.config = SimpleNamespace(chunk_size=horizon)
        self.horizon = horizon
        self.calls = []
        self.tokenizer = ScriptedPolicy().tokenizer

    def predict_action_chunk(self, batch, **kwargs):
        self.calls.append(kwargs)
        base = 10.0 * (len(self.calls) - 1)
        return (base + 0.01 * torch.arange(self.horizon, dtype=torch.float32)).view(1, -1, 1).expand(1, -1, A)


@pytest.mark.parametrize("variant", ["off", "rtc", "rtc_executed"])
def test_delayed_rollout_executes_the_leftover_during_inference(variant):
    from lerobot_baat.benchmark.closed_loop import run_episode_delayed

    horizon, replan, delay = 6, 4, 2
    policy, junctions = ScriptedRTCPolicy(horizon), []
    r = run_episode_delayed(ScriptedEnv(), policy, lambda b: b, 0, variant, replan, delay, execution_horizon=3,
                            on_junction=lambda new, last: junctions.append((float(new[0, 0]), float(last[0, 0]))))
    # steps 0-3: chunk 0 rows 0-3; obs at 4: rows 4, 5 of chunk 0 run during inference, then chunk 1 rows 2, 3;
    # obs at 8: chunk 1 rows 4, 5 run during inference, and the episode ends (10 steps) before chunk 2 starts
    expected = [0.0, 0.01, 0.02, 0.03, 0.04, 0.05, 10.02, 10.03, 10.04, 10.05]
    assert np.allclose(r["executed"][:, 0], expected, atol=1e-6)
    assert r["boundaries"] == [6] and np.allclose(junctions, [(10.02, 0.05)])
    assert policy.calls[0] == {}  # the episode's first chunk: no delay, no leftover, no history
    for call, last in zip(policy.calls[1:], [0.03, 10.03]):
        assert ("history" in call) == (variant != "rtc")
        if variant != "rtc":
            assert np.allclose(call["history"].numpy(), last)  # a_{t-1}: executed just before the observation
        if variant == "off":
            assert "inference_delay" not in call
        else:
            assert call["inference_delay"] == delay
            p = call["prev_chunk_left_over"]  # the 2 unexecuted rows, zero-padded to execution_horizon 3
            assert p.shape == (3, A) and torch.equal(p[2], torch.zeros(A))
            assert np.allclose(p[:2, 0].numpy(), [last + 0.01, last + 0.02])
    bench = load_script("benchmark_boundary_jumps")
    res = bench.rollout_jumps_delayed(ScriptedEnv(), ScriptedRTCPolicy(horizon), lambda b: b, [0], variant, replan,
                                      delay, execution_horizon=3)
    assert np.allclose(res["jumps_raw"], np.sqrt(A) * (10.02 - 0.05), atol=1e-4)
    assert len(res["inside_raw"]) == 8 and res["episode_jumps_raw"] == [res["jumps_raw"]]
    with pytest.raises(ValueError, match="delay must be in"):
        run_episode_delayed(ScriptedEnv(), policy, lambda b: b, 0, variant, replan, 3)


def test_bootstrap_interval_resamples_whole_episodes():
    bench = load_script("benchmark_boundary_jumps")
    lo, hi = bench.bootstrap_ci([[1.0, 1.0], [3.0, 3.0]], 50)
    assert lo == 1.0 and hi == 3.0  # resampled whole: one episode twice is the 25% case at either end
    assert bench.bootstrap_ci([[], []], 50) is None


def test_paired_ratio_interval_uses_the_same_episodes():
    bench = load_script("benchmark_boundary_jumps")
    a = [[1.0, 1.0], [10.0, 10.0]]
    assert bench.paired_ratio_ci(a, [[0.5, 0.5], [5.0, 5.0]], 50) == [0.5, 0.5]  # half in every episode
    assert bench.paired_ratio_ci(a, [[0.5]], 50) is None
