"""The inference-latency measurement of a trained checkpoint (`lerobot_baat.benchmark.latency`, the comparison
harness's `latency` stage): what it times, on a fake clock, and its CLI on a saved LeRobot policy."""

import json
from types import SimpleNamespace

import pytest

from lerobot_baat.benchmark import latency


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


class ChunkingPolicy:
    """Plans a chunk of 4 when its queue is empty (10 ms) and pops one action per step (1 ms), on `clock`."""

    def __init__(self, clock: FakeClock):
        self.config = SimpleNamespace(device="cpu", n_action_steps=4)
        self.clock = clock
        self.queue = 0

    def reset(self):
        self.queue = 0

    def select_action(self, batch):
        if self.queue == 0:
            self.clock.t += 0.010
            self.queue = 4
        self.clock.t += 0.001
        self.queue -= 1
        return batch


def test_a_fresh_chunk_follows_a_reset_and_steps_replan_every_n_action_steps():
    clock = FakeClock()
    policy = ChunkingPolicy(clock)
    calls = []
    def pre(x):  # the processors run at every step
        calls.append(x)
        return x

    post = pre
    out = latency.measure(policy, pre, post, [{"i": i} for i in range(6)], repeats=5, clock=clock)
    assert out["chunk_ms"] == pytest.approx(11.0)  # plan + pop, every repeat after a reset
    assert out["step_ms"] == pytest.approx((11 + 1 + 1 + 1 + 11 + 1) / 6)  # from a reset: a new chunk at steps 0, 4
    assert out["steps"] == 6 and out["repeats"] == 5 and out["n_action_steps"] == 4
    assert len(calls) == 2 * (1 + 5 + 6)  # warm-up, repeats, steps: pre and post each time
    with pytest.raises(ValueError, match="repeats: expected an integer >= 1, got 0"):
        latency.measure(policy, pre, post, [{}], repeats=0, clock=clock)


def test_interleaved_pairs_each_round():
    # Each round's ratio, not the ratio of the medians: rounds (act, baat) of (1, 3), (2, 4), (3, 9) ms have
    # ratios 3, 2, 3 (median 3), while the medians are 2 and 4 (ratio 2).
    clock = FakeClock()

    def calls(times_ms):
        times = iter([times_ms[0], *times_ms])  # the warm-up round first

        def fn():
            clock.t += next(times) / 1000
        return fn

    out = latency.interleaved({"act": calls([1, 2, 3]), "baat": calls([3, 4, 9])}, repeats=3, clock=clock)
    assert out["baat/act"] == pytest.approx(3.0)
    assert out["act"] == pytest.approx(2.0) and out["baat"] == pytest.approx(4.0)
    with pytest.raises(ValueError, match="fns: expected at least two calls"):
        latency.interleaved({"act": calls([1])}, repeats=1, clock=clock)
    with pytest.raises(ValueError, match="repeats: expected an integer >= 1, got 0"):
        latency.interleaved({"a": calls([1]), "b": calls([1])}, repeats=0, clock=clock)


def saved_checkpoint(dataset, folder, policy_type: str, **fields):
    """A freshly built LeRobot policy of ``policy_type`` with its processors, saved as a pretrained_model folder."""
    from lerobot.datasets import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy, make_policy_config, make_pre_post_processors

    repo_id, root = dataset
    cfg = make_policy_config(policy_type, device="cpu", push_to_hub=False, **fields)
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    policy = make_policy(cfg, ds_meta=meta)
    pre, post = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    model = folder / "pretrained_model"
    for obj in (policy, pre, post):
        obj.save_pretrained(model)
    return model


def test_cli_times_a_saved_checkpoint_with_its_processors(tiny_dataset, tmp_path):
    repo_id, root = tiny_dataset
    model = saved_checkpoint(tiny_dataset, tmp_path, "mlp_bc", hidden_dims=(16,))
    out = tmp_path / "latency.json"
    args = [f"--dataset_root={root}", f"--repo_id={repo_id}", f"--out={out}", "--steps=7", "--repeats=3"]
    assert latency.main([f"--policy_path={model}", *args]) == 0
    result = json.loads(out.read_text())
    assert result["policy_type"] == "mlp_bc" and result["steps"] == 7 and result["repeats"] == 3
    assert result["n_action_steps"] == 1 and result["batch_size"] == 1  # the one-step floor: an action per prediction
    assert result["chunk_ms"] > 0 and result["step_ms"] > 0 and len(result["load_avg"]) == 3
    bad = tmp_path / "nothing_here"
    with pytest.raises(FileNotFoundError, match="--policy_path: expected a pretrained_model folder"):
        latency.main([f"--policy_path={bad}", *args[:2], f"--out={tmp_path / 'bad.json'}"])
    assert not (tmp_path / "bad.json").exists()


def test_cli_times_a_checkpoint_at_the_schedule_its_policy_flags_set(tiny_dataset, tmp_path):
    """`--policy.<field>=<value>` changes the saved config before the policy is built (as lerobot-eval's flags do
    with --policy.path): an ACT saved at 4 of 4 is timed replanning every step with temporal ensembling; the config's
    own checks run on the changed fields; an unknown field or a stray flag is refused, with nothing written."""
    repo_id, root = tiny_dataset
    model = saved_checkpoint(tiny_dataset, tmp_path, "act", dim_model=16, n_heads=2, dim_feedforward=32, n_encoder_layers=1,
                             n_decoder_layers=1, use_vae=False, chunk_size=4, n_action_steps=4, pretrained_backbone_weights=None)
    args = [f"--policy_path={model}", f"--dataset_root={root}", f"--repo_id={repo_id}", "--steps=5", "--repeats=2"]
    out = tmp_path / "te.json"
    assert latency.main([*args, f"--out={out}", "--policy.n_action_steps=1", "--policy.temporal_ensemble_coeff=0.01"]) == 0
    result = json.loads(out.read_text())
    assert result["n_action_steps"] == 1
    assert result["policy_overrides"] == {"n_action_steps": 1, "temporal_ensemble_coeff": 0.01}
    loaded, _, _ = latency.load_policy(model, "cpu", {"n_action_steps": 1, "temporal_ensemble_coeff": 0.01})
    assert loaded.config.temporal_ensemble_coeff == 0.01 and loaded.temporal_ensembler is not None
    assert latency.load_policy(model, "cpu")[0].config.n_action_steps == 4  # nothing changed without flags
    bad = tmp_path / "bad.json"
    with pytest.raises(NotImplementedError, match="`n_action_steps` must be 1 when using temporal ensembling"):  # ACTConfig's
        latency.main([*args, f"--out={bad}", "--policy.temporal_ensemble_coeff=0.01"])
    with pytest.raises(ValueError, match=r"--policy.<field>: expected fields of the act config, got \['nope'\]"):
        latency.main([*args, f"--out={bad}", "--policy.nope=1"])
    with pytest.raises(ValueError, match="expected --policy.<field>=<value> beside the named options, got '--bogus'"):
        latency.main([*args, f"--out={bad}", "--bogus"])
    assert not bad.exists()
