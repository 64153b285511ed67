"""The `baat` policy inside LeRobot's factories: contracts, stages, history, save/load, bad input and its
pinned decisions."""

import copy
import re
from pathlib import Path

import pytest
import torch
from baat_testing import make_dataset, tiny_tokenizer_config
from policy_testing import batches, build, make_optim, tiny_policy_config, train_steps

import lerobot_baat  # noqa: F401  (registers "baat")
from lerobot_baat.policy.modeling_baat import BAATPolicy
from lerobot_baat.policy.token_cache import LABELS_KEY
from lerobot_baat.tokenizer.baat_tokenizer import BAATTokenizer


def obs_batch(b=2, seed=0):
    g = torch.Generator().manual_seed(seed)
    return {
        "observation.state": torch.randn(b, 4, generator=g),
        "observation.environment_state": torch.randn(b, 6, generator=g),
        "task": ["reach the red target"] * b,
    }


# ---------------------------------------------------------------- registration and naming contracts
def test_registration_and_processor_names(tiny_dataset):
    from lerobot.policies.factory import get_policy_class, make_policy_config

    assert get_policy_class("baat") is BAATPolicy
    assert BAATPolicy.name == "baat"
    cfg = make_policy_config("baat", device="cpu")
    assert cfg.type == "baat" and cfg.tokenizer.horizon == 20 and cfg.n_action_steps == 16
    policy, pre, post, _ = build(tiny_dataset, tiny_policy_config())
    assert pre.name == "policy_preprocessor" and post.name == "policy_postprocessor"
    pre_names = [getattr(s, "_registry_name", None) for s in pre.steps]
    assert pre_names == [
        "rename_observations_processor", "to_batch_processor", "device_processor", "normalizer_processor",
    ]
    assert [getattr(s, "_registry_name", None) for s in post.steps] == ["unnormalizer_processor", "device_processor"]


def test_default_config_builds_working_policy_from_metadata(tiny_dataset):
    from lerobot.datasets import LeRobotDatasetMetadata
    from lerobot.policies.factory import make_policy, make_policy_config

    meta = LeRobotDatasetMetadata(tiny_dataset[0], root=tiny_dataset[1])
    policy = make_policy(make_policy_config("baat", device="cpu", push_to_hub=False), ds_meta=meta)
    action = policy.select_action(obs_batch(1))
    assert action.shape == (1, 4) and torch.isfinite(action).all()


# ---------------------------------------------------------------- the two stages in one run
def test_stage_switch_freezes_tokenizer_and_spares_policy(tiny_dataset):
    cfg = tiny_policy_config(tokenizer_steps=6)
    policy, pre, _, ds = build(tiny_dataset, cfg)
    optimizer, scheduler = make_optim(policy, total_steps=12)
    it = batches(ds, 16)
    ar_before = copy.deepcopy(policy.model.ar.state_dict())
    tok_before = copy.deepcopy(policy.tokenizer.state_dict())
    out = train_steps(policy, pre, optimizer, scheduler, it, 6)
    assert out["stage"] == 1 and "rec_loss" in out
    for k, v in policy.model.ar.state_dict().items():  # no decay, no update of the policy in stage 1
        assert torch.equal(v, ar_before[k]), k
    assert any(not torch.equal(v, tok_before[k]) for k, v in policy.tokenizer.state_dict().items())
    tok_frozen = copy.deepcopy(policy.tokenizer.state_dict())
    out = train_steps(policy, pre, optimizer, scheduler, it, 6)
    assert out["stage"] == 2 and "acc_f0" in out
    for k, v in policy.tokenizer.state_dict().items():  # bit-identical while stage 2 trains
        assert torch.equal(v, tok_frozen[k]), k
    assert any(not torch.equal(v, ar_before[k]) for k, v in policy.model.ar.state_dict().items())
    assert int(policy.train_step) == 12
    # Stage 2 took its labels from the offline table, by each sample's index.
    assert policy.labeler.num_lookups == 6 and policy.labeler.num_encoded == 0 and policy.labeler.cache is not None
    batch = pre(next(it))
    assert policy.labeler.cache.lookup(batch["index"]).shape == (16, 4, 4)


def test_tokenizer_steps_must_be_below_steps():
    cfg = tiny_policy_config(tokenizer_steps=50)
    opt = torch.optim.AdamW([torch.nn.Parameter(torch.zeros(1))])
    with pytest.raises(ValueError, match="tokenizer_steps=50 must be below --steps=50"):
        cfg.get_scheduler_preset().build(opt, 50)


# ---------------------------------------------------------------- normalization has one owner
@pytest.fixture(scope="module")
def scaled_dataset(tmp_path_factory):
    """Actions with mean 5 and std 2-3 per dim: output left in normalized units cannot pass for raw."""

    def scale(ep, frames):
        frames["action"] = frames["action"] * 3.0 + 5.0

    root = tmp_path_factory.mktemp("datasets") / "baat_scaled"
    return make_dataset(root, repo_id="local/baat_scaled", corrupt=scale)


def test_raw_chunk_round_trip_through_processors(scaled_dataset):
    """raw chunk -> preprocessor (labels) -> decoder -> postprocessor comes back in raw units."""
    cfg = tiny_policy_config(tokenizer_steps=80)
    policy, pre, post, ds = build(scaled_dataset, cfg)
    optimizer, scheduler = make_optim(policy, total_steps=82)
    train_steps(policy, pre, optimizer, scheduler, batches(ds, 32), 81)  # stage 1, then one stage-2 step
    assert policy.labeler.active
    policy.eval()
    idx = [5, 30, 70, 120, 200]
    samples = [ds[i] for i in idx]
    raw = torch.stack([s["action"] for s in samples])  # (5, 1 + H, A) raw units
    obs_keys = ("observation.state", "observation.environment_state")
    batch = pre({
        "action": raw, "action_is_pad": torch.stack([s["action_is_pad"] for s in samples]),
        "index": torch.tensor(idx), **{k: torch.stack([s[k] for s in samples]) for k in obs_keys},
    })
    assert torch.equal(batch["action"], raw)  # ACTION stays raw: IDENTITY in the normalizer
    labels = policy.labeler.labels(batch["action"][:, 1:], batch["index"])  # the offline table's
    assert torch.equal(labels, policy.tokenizer.encode(raw[:, 1:]))
    decoded = post(policy.tokenizer.decode(labels, batch["action"][:, 0]))
    chunk = raw[:, 1:]
    spread, tol = chunk.std(), 0.5
    # The data is chosen so that a chunk left in normalized units misses by far more than the tolerance.
    assert (policy.tokenizer.normalize(chunk) - chunk).abs().mean() / spread > 3 * tol
    err = (decoded - chunk).abs().mean() / spread
    assert err < tol, err
    # The run-time path: observation -> preprocessor -> predict_action_chunk -> postprocessor, raw units
    # too: inside the dataset's action range, where the same chunk in normalized units is not.
    obs = {k: torch.stack([s[k] for s in samples]) for k in obs_keys} | {"task": [s["task"] for s in samples]}
    planned = post(policy.predict_action_chunk(pre(obs)))  # (5, H, A)
    stats = policy._dataset_meta.stats["action"]
    lo, hi = (torch.as_tensor(stats[k], dtype=torch.float32) for k in ("min", "max"))
    margin = 0.25 * (hi - lo)

    def in_range(x):
        return bool(((x >= lo - margin) & (x <= hi + margin)).all())

    assert in_range(planned), (planned.amin(dim=(0, 1)), planned.amax(dim=(0, 1)), lo, hi)
    assert not in_range(policy.tokenizer.normalize(planned))


# ---------------------------------------------------------------- offline tokenization cache
def test_offline_labels_match_encoder_and_cache_rebuilds_after_retraining(tiny_dataset, tmp_path):
    cfg = tiny_policy_config(tokenizer_steps=3, token_cache_dir=str(tmp_path / "cache"))
    policy, pre, _, ds = build(tiny_dataset, cfg)
    optimizer, scheduler = make_optim(policy, total_steps=10)
    it = batches(ds, 16)
    train_steps(policy, pre, optimizer, scheduler, it, 4)
    batch = next(it)
    looked_up = policy.labeler.cache.lookup(batch["index"])
    assert torch.equal(looked_up, policy.tokenizer.encode(batch["action"][:, 1:]))
    first_key = policy.labeler.cache.key
    assert len(list((tmp_path / "cache").glob("*.safetensors"))) == 1
    # "Retrain": new tokenizer weights -> new fingerprint -> a new table, never the stale one.
    with torch.no_grad():
        policy.tokenizer.encoder.project.weight.add_(0.5)
    policy.labeler.active = False
    policy._ensure_frozen()
    assert policy.labeler.cache.key != first_key
    assert len(list((tmp_path / "cache").glob("*.safetensors"))) == 2
    assert torch.equal(policy.labeler.cache.lookup(batch["index"]), policy.tokenizer.encode(batch["action"][:, 1:]))


# ---------------------------------------------------------------- tokenizer_path mode
@pytest.fixture(scope="module")
def saved_tokenizer(tiny_dataset, tmp_path_factory):
    from lerobot_baat.tokenizer.train import TokenizerDatasetConfig, TrainTokenizerConfig, train_tokenizer

    out = tmp_path_factory.mktemp("policy_tok") / "run"
    train_tokenizer(TrainTokenizerConfig(
        dataset=TokenizerDatasetConfig(*tiny_dataset), output_dir=str(out), tokenizer=tiny_tokenizer_config(),
        steps=60, batch_size=32, lr=3e-3, warmup_steps=5, save_freq=0, device="cpu", eval_fraction=0.0,
    ))
    return str(out / "tokenizer")


def overfit_one_batch(policy, batch, steps=150):
    """lerobot-train's update on one batch, `steps` times; the last step's output dict."""
    optimizer, scheduler = make_optim(policy, total_steps=1000)
    policy.train()
    for _ in range(steps):
        loss, out = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        scheduler.step()
        policy.update()
    return out


def test_tokenizer_path_overfits_one_batch_with_labels_in_range(tiny_dataset, saved_tokenizer):
    from lerobot_baat.policy.configuration_baat import BAATConfig

    cfg = tiny_policy_config(tokenizer_path=saved_tokenizer, tokenizer=BAATConfig().tokenizer)
    assert cfg.tokenizer.horizon == 20  # nothing is read at construction
    assert cfg.action_delta_indices == list(range(-1, 8))  # the saved tokenizer's H, read before the dataset is built
    assert cfg.tokenizer.horizon == 8 and cfg.tokenizer.num_slots == 4  # and recorded for config.json
    policy, pre, _, ds = build(tiny_dataset, cfg)
    assert not any(p.requires_grad for p in policy.tokenizer.parameters())
    batch = pre(next(batches(ds, 8)))
    out = overfit_one_batch(policy, batch)
    assert min(out[f"acc_f{m}"] for m in range(4)) > 0.95, out
    policy.config.decoding, policy.config.top_k, policy.config.temperature = "sample", 3, 2.0
    labels = policy.predict_labels(obs_batch(64), generator=torch.Generator().manual_seed(0))
    for m, k in enumerate(policy.config.tokenizer.fsq_levels):
        assert labels[..., m].min() >= 0 and labels[..., m].max() < k


def test_scheduled_sampling_trains_on_the_policys_own_earlier_slots_against_the_true_labels(tiny_dataset,
                                                                                            saved_tokenizer):
    """In training mode the AR transformer's second pass is conditioned on the first pass's argmax (every slot
    at share 1) and scored against the true labels; in eval mode there is one plain teacher-forced pass."""
    from lerobot_baat.policy.configuration_baat import BAATConfig

    cfg = tiny_policy_config(tokenizer_path=saved_tokenizer, tokenizer=BAATConfig().tokenizer, scheduled_sampling=1.0)
    policy, pre, _, ds = build(tiny_dataset, cfg)
    batch = pre(next(batches(ds, 8)))
    ar = policy.model.ar
    calls = []
    plain_forward = ar.forward

    def recording_forward(prefix, labels):
        logits = plain_forward(prefix, labels)
        calls.append((labels.clone(), [lg.detach() for lg in logits]))
        return logits

    ar.forward = recording_forward
    policy.train()
    loss, _ = policy.forward(batch)
    (true, first), (inputs, second) = calls
    torch.testing.assert_close(inputs, torch.stack([lg.argmax(-1) for lg in first], dim=-1))
    assert (inputs != true).any()
    torch.testing.assert_close(loss, ar.loss(second, true)[0])
    loss.backward()
    assert all(p.grad is not None for p in ar.head.parameters())
    calls.clear()
    policy.eval()
    loss, _ = policy.forward(batch)
    [(only, logits)] = calls
    torch.testing.assert_close(only, true)
    torch.testing.assert_close(loss, ar.loss(logits, true)[0])


def test_tokenizer_path_conflicts_and_bad_paths(tiny_dataset, saved_tokenizer, tmp_path):
    """Conflicting nested fields and a missing tokenizer are errors where the tokenizer is first needed."""
    cfg = tiny_policy_config(tokenizer_path=saved_tokenizer, tokenizer=tiny_tokenizer_config(horizon=12))
    with pytest.raises(ValueError, match="tokenizer.horizon: given 12, tokenizer has 8"):
        cfg.action_delta_indices
    cfg = tiny_policy_config(tokenizer_path=saved_tokenizer, tokenizer=tiny_tokenizer_config(), n_action_steps=9)
    with pytest.raises(ValueError, match=r"n_action_steps must be in \[1, tokenizer.horizon=8\], got 9"):
        cfg.chunk_size
    nowhere = str(tmp_path / "nowhere")
    with pytest.raises(FileNotFoundError, match=rf"BAATConfig.tokenizer_path='{re.escape(nowhere)}': no BAAT tokenizer config.json"):
        build(tiny_dataset, tiny_policy_config(tokenizer_path=nowhere))


def test_config_construction_reads_nothing(monkeypatch, tmp_path):
    """Building a config with a tokenizer_path that does not exist reads no file and no hub, also through
    config.json (draccus): the readers are made to fail. The tokenizer is read where it is first needed, and
    a missing one is an error naming the field, the path and the file."""
    import huggingface_hub
    from lerobot.configs import PreTrainedConfig

    from lerobot_baat.tokenizer import base

    def no_reading(*args, **kwargs):
        raise AssertionError(f"read at construction: {args} {kwargs}")

    monkeypatch.setattr(base, "read_tokenizer_config", no_reading)
    monkeypatch.setattr(base.ActionTokenizer, "from_pretrained", classmethod(no_reading))
    monkeypatch.setattr(huggingface_hub, "hf_hub_download", no_reading)
    missing = str(tmp_path / "no_tokenizer_here")
    cfg = tiny_policy_config(tokenizer_path=missing)
    assert not cfg.trains_tokenizer and cfg.get_scheduler_preset().tokenizer_steps == 0
    cfg.save_pretrained(tmp_path / "cfg")
    again = PreTrainedConfig.from_pretrained(tmp_path / "cfg")
    assert again.tokenizer_path == missing
    monkeypatch.undo()
    message = rf"BAATConfig.tokenizer_path='{re.escape(missing)}': no BAAT tokenizer config.json there"
    for first_use in (lambda c: c.action_delta_indices, lambda c: c.chunk_size, BAATPolicy):
        with pytest.raises(FileNotFoundError, match=message):
            first_use(copy.deepcopy(again))


def test_tokenizer_action_dim_must_match_dataset(tiny_dataset, tmp_path):
    other = BAATTokenizer(tiny_tokenizer_config(action_dim=3))
    other.save_pretrained(tmp_path / "tok3")
    from lerobot_baat.policy.configuration_baat import BAATConfig

    cfg = tiny_policy_config(tokenizer_path=str(tmp_path / "tok3"), tokenizer=BAATConfig().tokenizer)
    with pytest.raises(ValueError, match="action_dim=3 does not match the dataset's action dim 4"):
        build(tiny_dataset, cfg)


# ---------------------------------------------------------------- select_action, history, save/load
class RecordingTokenizer:
    """Wraps decode_coords to record the history each new chunk was decoded with."""

    def __init__(self, policy):
        self.calls = []
        original = policy.tokenizer.decode_coords

        def spy(z_q, history=None, *a, **k):
            self.calls.append(None if history is None else history.clone())
            return original(z_q, history, *a, **k)

        policy.tokenizer.decode_coords = spy


def test_select_action_queue_and_history_semantics(tiny_dataset, saved_tokenizer):
    from lerobot_baat.policy.configuration_baat import BAATConfig

    cfg = tiny_policy_config(tokenizer_path=saved_tokenizer, tokenizer=BAATConfig().tokenizer, n_action_steps=6)
    policy, *_ = build(tiny_dataset, cfg)
    rec = RecordingTokenizer(policy)
    obs = obs_batch(2)
    emitted = [policy.select_action(obs) for _ in range(13)]
    assert len(rec.calls) == 3  # chunks planned at steps 0, 6, 12
    assert rec.calls[0] is None  # first chunk of an episode: history absent, as at frame 0 in training
    assert torch.equal(rec.calls[1], emitted[5])  # executed action 6 of 6, not predicted action 8
    assert torch.equal(rec.calls[2], emitted[11])
    policy.reset()
    policy.select_action(obs)
    assert rec.calls[3] is None and len(policy._queue) == 5


def test_temporal_ensembling_executes_the_weighted_mean_of_every_prediction_for_the_step(tiny_dataset, saved_tokenizer,
                                                                                         monkeypatch):
    """With temporal_ensemble_coeff c, step t executes sum_j w_j chunk_j[t - j] / sum_j w_j over the chunks j <= t
    predicted so far, w_j = exp(-c j) (j = 0 the oldest); the executed mean is the next chunk's history; reset()
    forgets the ensemble."""
    import math

    from lerobot_baat.policy.configuration_baat import BAATConfig

    c = 0.5
    cfg = tiny_policy_config(tokenizer_path=saved_tokenizer, tokenizer=BAATConfig().tokenizer, n_action_steps=1,
                             temporal_ensemble_coeff=c)
    policy, *_ = build(tiny_dataset, cfg)
    policy.reset()
    h = cfg.tokenizer.horizon
    chunks = torch.randn(8, 2, h, 4, generator=torch.Generator().manual_seed(3))
    histories = []

    def predicted(batch, history=None, **kwargs):
        histories.append(history)
        return chunks[len(histories) - 1].clone()

    monkeypatch.setattr(policy, "predict_action_chunk", predicted)
    obs = obs_batch(2)
    emitted = [policy.select_action(obs) for _ in range(6)]
    for t, action in enumerate(emitted):
        w = torch.tensor([math.exp(-c * j) for j in range(t + 1)])
        want = sum(w[j] * chunks[j][:, t - j] for j in range(t + 1)) / w.sum()
        torch.testing.assert_close(action, want, rtol=1e-5, atol=1e-6)
    assert not torch.allclose(emitted[3], chunks[3][:, 0]) and not torch.allclose(emitted[3], chunks[0][:, 3])
    assert histories[0] is None and all(torch.equal(histories[t + 1], emitted[t]) for t in range(5))
    policy.reset()
    torch.testing.assert_close(policy.select_action(obs), chunks[6][:, 0])
    assert histories[6] is None
    with pytest.raises(ValueError, match="temporal_ensemble_coeff needs n_action_steps=1 .*, got n_action_steps=16"):
        BAATConfig(temporal_ensemble_coeff=0.01)
    with pytest.raises(ValueError, match="temporal_ensemble_coeff must be a finite number or None"):
        BAATConfig(temporal_ensemble_coeff=float("nan"), n_action_steps=1)


def test_save_load_identical_actions_and_tokenizer_travels(tiny_dataset, saved_tokenizer, tmp_path):
    import shutil

    from lerobot_baat.policy.configuration_baat import BAATConfig

    cfg = tiny_policy_config(tokenizer_path=saved_tokenizer, tokenizer=BAATConfig().tokenizer)
    policy, pre, post, _ = build(tiny_dataset, cfg)
    policy.save_pretrained(tmp_path / "ckpt")
    pre.save_pretrained(tmp_path / "ckpt")
    assert (tmp_path / "ckpt" / "tokenizer" / "model.safetensors").is_file()
    # The named tokenizer may be gone on the machine that loads the checkpoint.
    moved = shutil.copytree(saved_tokenizer, tmp_path / "tok_copy")
    shutil.rmtree(saved_tokenizer)
    try:
        again = BAATPolicy.from_pretrained(tmp_path / "ckpt")
    finally:
        shutil.copytree(moved, saved_tokenizer)
    obs = obs_batch(3)
    torch.manual_seed(0)
    a = policy.predict_action_chunk(obs)
    torch.manual_seed(0)
    b = again.predict_action_chunk(obs)
    assert torch.equal(a, b)
    assert again.tokenizer.fingerprint() == policy.tokenizer.fingerprint()


@pytest.fixture(scope="module")
def trained_checkpoints(tiny_dataset, tmp_path_factory):
    """A policy trained 2 steps (stage 1, tokenizer_steps=3) and saved, then 6 more (3 of stage 2) and saved
    again; each checkpoint holds the policy and both processors, as lerobot-train writes them."""
    out = tmp_path_factory.mktemp("trained")
    policy, pre, post, ds = build(tiny_dataset, tiny_policy_config(tokenizer_steps=3))
    init = copy.deepcopy(policy.state_dict())
    optimizer, scheduler = make_optim(policy, total_steps=8)
    it = batches(ds, 16)
    paths = {}
    for name, n in (("stage1", 2), ("stage2", 6)):
        train_steps(policy, pre, optimizer, scheduler, it, n)
        for obj in (policy, pre, post):
            obj.save_pretrained(out / name)
        paths[name] = out / name
    return {"policy": policy, "pre": pre, "post": post, "ds": ds, "init": init, "paths": paths, "batch": next(it)}


def test_stage_counter_travels_with_the_weights(trained_checkpoints):
    """train_step is saved in model.safetensors, so a reload resumes into the stage it was saved in."""
    ck = trained_checkpoints
    for name, step, stage in (("stage1", 2, 1), ("stage2", 8, 2)):
        loaded = BAATPolicy.from_pretrained(ck["paths"][name])
        assert int(loaded.train_step) == step, name
        assert loaded.in_tokenizer_stage == (stage == 1), name
        batch = {k: v for k, v in ck["batch"].items() if k != LABELS_KEY}
        _, out = loaded.forward(ck["pre"](batch))
        assert out["stage"] == stage, name
        loaded.update()
        assert int(loaded.train_step) == step + 1


def test_trained_policy_reloaded_with_processors_acts_identically(trained_checkpoints):
    """A trained policy and its processors, reloaded from disk, give the same select_action outputs (to float
    rounding) over several chunks (so through the executed history too)."""
    from lerobot.policies.factory import make_pre_post_processors

    ck = trained_checkpoints
    policy, pre, post, ds = ck["policy"], ck["pre"], ck["post"], ck["ds"]
    for part in ("tokenizer.", "model.ar.", "model.obs_encoder."):  # trained, not at init
        assert any(not torch.equal(v, ck["init"][k]) for k, v in policy.state_dict().items() if k.startswith(part))
    torch.manual_seed(1234)  # anything the reload fails to restore gets an init unlike the original's
    loaded = BAATPolicy.from_pretrained(ck["paths"]["stage2"])
    pre2, post2 = make_pre_post_processors(loaded.config, pretrained_path=str(ck["paths"]["stage2"]))
    starts = (0, 100)  # two environments, each replaying an episode's raw observations
    # Greedy decoding (the default), then sampling with the same seeds on both sides: sampled labels
    # follow every logit, so any difference in weights, statistics or observations shows.
    for decoding in ("greedy", "sample"):
        policy.config.decoding = loaded.config.decoding = decoding
        policy.reset()
        loaded.reset()
        emitted = []
        for t in range(14):  # n_action_steps=6: chunks planned at steps 0, 6 and 12
            frames = [ds[i + t] for i in starts]
            obs = {k: torch.stack([f[k] for f in frames]) for k in ("observation.state", "observation.environment_state")}
            obs["task"] = [f["task"] for f in frames]
            seen, seen2 = pre(dict(obs)), pre2(dict(obs))  # the observation statistics came back from disk
            for key in ("observation.state", "observation.environment_state"):
                assert torch.equal(seen2[key], seen[key]) and not torch.equal(seen[key], obs[key]), key
            expected = post(policy.select_action(seen, generator=torch.Generator().manual_seed(t)))
            actual = post2(loaded.select_action(seen2, generator=torch.Generator().manual_seed(t)))
            # Same weights (checked bit for bit by the load) can round differently in the last bit: torch
            # 2.11.0+cu130 on one build host gave 1.5e-8 between the two copies; a wrong weight or statistic
            # moves actions >> 1e-6.
            torch.testing.assert_close(actual, expected, rtol=0, atol=1e-6, msg=f"{decoding} step {t}")
            emitted.append(expected)
        assert not torch.equal(emitted[0], emitted[6]) and not torch.equal(emitted[6], emitted[12])
    policy.config.decoding = "greedy"


def test_checkpoint_with_a_different_tokenizer_than_named(tiny_dataset, saved_tokenizer, tmp_path):
    from lerobot_baat.policy.configuration_baat import BAATConfig

    cfg = tiny_policy_config(tokenizer_path=saved_tokenizer, tokenizer=BAATConfig().tokenizer)
    policy, *_ = build(tiny_dataset, cfg)
    with torch.no_grad():
        policy.tokenizer.encoder.project.bias.add_(1.0)
    policy.save_pretrained(tmp_path / "ckpt")
    with pytest.raises(ValueError, match="differs from the one named by tokenizer_path"):
        BAATPolicy.from_pretrained(tmp_path / "ckpt")


def test_select_action_bad_observations(tiny_dataset, saved_tokenizer):
    from lerobot_baat.policy.configuration_baat import BAATConfig

    cfg = tiny_policy_config(tokenizer_path=saved_tokenizer, tokenizer=BAATConfig().tokenizer)
    policy, *_ = build(tiny_dataset, cfg)
    obs = obs_batch(2)
    del obs["observation.environment_state"]
    with pytest.raises(ValueError, match="'observation.environment_state' .* is missing"):
        policy.select_action(obs)
    obs = obs_batch(2)
    obs["observation.state"][0, 1] = float("nan")
    with pytest.raises(ValueError, match="'observation.state' contains NaN"):
        policy.select_action(obs)
    obs = obs_batch(2)
    obs["observation.state"] = torch.zeros(2, 5)
    with pytest.raises(ValueError, match=r"must have shape \(B, \(4,\)\)"):
        policy.select_action(obs)


def test_cameras_and_state_only_batches():
    """A camera policy trains and acts (ResNet-18 trunk, random init), and a state-only policy needs no task."""
    from lerobot.configs.types import FeatureType, PolicyFeature

    stats = {"action": {"mean": torch.zeros(4), "std": torch.ones(4), "min": -torch.ones(4), "max": torch.ones(4)}}
    cam = tiny_policy_config(
        input_features={
            "observation.state": PolicyFeature(FeatureType.STATE, (4,)),
            "observation.images.front": PolicyFeature(FeatureType.VISUAL, (3, 32, 32)),
        },
        output_features={"action": PolicyFeature(FeatureType.ACTION, (4,))},
    )
    policy = BAATPolicy(cam, dataset_stats=stats)
    batch = {
        "observation.state": torch.randn(2, 4), "observation.images.front": torch.rand(2, 3, 32, 32),
        "action": torch.randn(2, 9, 4), "action_is_pad": torch.zeros(2, 9, dtype=torch.bool), "task": ["a", "b"],
    }
    loss, out = policy.forward(batch)  # stage 1: tokenizer objective
    loss.backward()
    assert out["stage"] == 1 and torch.isfinite(loss)
    assert any(p.grad is not None for p in policy.tokenizer.parameters())
    assert all(p.grad is None for p in policy.model.obs_encoder.parameters())
    assert policy.select_action({k: v for k, v in batch.items() if not k.startswith("action")}).shape == (2, 4)
    state_only = tiny_policy_config(use_task=False, input_features={"observation.state": PolicyFeature(FeatureType.STATE, (4,))},
                                    output_features={"action": PolicyFeature(FeatureType.ACTION, (4,))})
    assert BAATPolicy(state_only, dataset_stats=stats).select_action({"observation.state": torch.randn(3, 4)}).shape == (3, 4)


# ---------------------------------------------------------------- refusals, each with its message
@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"n_action_steps": 9}, r"n_action_steps must be in \[1, tokenizer.horizon=8\], got 9"),
        ({"n_action_steps": 0}, r"n_action_steps must be in \[1, tokenizer.horizon=8\], got 0"),
        ({"tokenizer_steps": 0}, "tokenizer_steps must be >= 1 when no tokenizer_path is given, got 0"),
        ({"decoding": "expected"}, r"decoding must be one of \['greedy', 'sample'\], got 'expected'"),
        ({"temperature": 0.0}, "temperature must be > 0, got 0.0"),
        ({"top_k": 0}, "top_k must be >= 1 or None, got 0"),
        ({"decoder_inference_steps": 0}, "decoder_inference_steps must be >= 1 or None, got 0"),
        ({"n_heads": 3}, "n_heads must divide dim_model, got dim_model=32 n_heads=3"),
        ({"n_layers": 0}, "n_layers must be >= 1, got 0"),
        ({"dim_feedforward": 0}, "dim_feedforward must be >= 1, got 0"),
        ({"dropout": 1.0}, r"dropout must be in \[0, 1\), got 1.0"),
        ({"n_obs_steps": 2}, "n_obs_steps must be 1"),
        ({"scheduled_sampling": 1.5}, r"scheduled_sampling must be a share in \[0, 1\], got 1.5"),
        ({"scheduled_sampling": -0.1}, r"scheduled_sampling must be a share in \[0, 1\], got -0.1"),
    ],
)
def test_config_validation_errors(overrides, message):
    with pytest.raises(ValueError, match=message):
        tiny_policy_config(**overrides)


def state_config(**overrides):
    from lerobot.configs.types import FeatureType, PolicyFeature

    return tiny_policy_config(
        input_features={"observation.state": PolicyFeature(FeatureType.STATE, (4,))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (4,))},
        use_task=False,
        **overrides,
    )


ACTION_STATS = {"action": {"mean": torch.zeros(4), "std": torch.ones(4), "min": -torch.ones(4), "max": torch.ones(4)}}


@pytest.mark.parametrize("mode", ["MEAN_STD", "MIN_MAX", "QUANTILES"])
def test_action_normalization_must_stay_identity(mode, tmp_path):
    """The tokenizer owns action normalization: any other ACTION mode is refused at construction, in a
    config.json, and when the mapping is edited after construction (policy and processor factory)."""
    import json

    from lerobot.configs import NormalizationMode, PreTrainedConfig
    from lerobot.policies.factory import make_pre_post_processors

    message = rf"normalization_mapping\['ACTION'\] must be IDENTITY.*got {mode}"
    mapping = {**state_config().normalization_mapping, "ACTION": NormalizationMode(mode)}
    with pytest.raises(ValueError, match=message):
        state_config(normalization_mapping=mapping)
    with pytest.raises(ValueError, match=message):
        state_config(normalization_mapping={k: v.value for k, v in mapping.items()})  # strings, as in JSON
    cfg = state_config()
    cfg.save_pretrained(tmp_path)
    saved = json.loads((tmp_path / "config.json").read_text())
    saved["normalization_mapping"]["ACTION"] = mode
    (tmp_path / "config.json").write_text(json.dumps(saved))
    with pytest.raises(Exception) as info:  # draccus wraps the ValueError in its ParsingError
        PreTrainedConfig.from_pretrained(tmp_path)
    chain, err = [], info.value
    while err is not None:
        chain.append(err)
        err = err.__cause__ or err.__context__
    assert any(isinstance(e, ValueError) and re.search(message, str(e)) for e in chain), chain
    cfg.normalization_mapping["ACTION"] = NormalizationMode(mode)  # edited after construction
    with pytest.raises(ValueError, match=message):
        make_pre_post_processors(cfg, dataset_stats=ACTION_STATS)
    with pytest.raises(ValueError, match=message):
        BAATPolicy(cfg, dataset_stats=ACTION_STATS)


def test_config_needs_an_observation_and_an_action():
    from lerobot.configs.types import FeatureType, PolicyFeature

    cfg = tiny_policy_config(
        input_features={"observation.state": PolicyFeature(FeatureType.STATE, (4,))}, output_features={}
    )
    with pytest.raises(ValueError, match="BAAT needs an 'action' output feature"):
        BAATPolicy(cfg, dataset_stats=ACTION_STATS)
    cfg = tiny_policy_config(input_features={}, output_features={"action": PolicyFeature(FeatureType.ACTION, (4,))})
    with pytest.raises(ValueError, match="BAAT needs at least one observation input"):
        BAATPolicy(cfg, dataset_stats=ACTION_STATS)


def window_batch(shape, b=4):
    return {"observation.state": torch.randn(b, 4), "action": torch.randn(b, *shape)}


@pytest.mark.parametrize("stage", [1, 2])
def test_bad_action_windows_are_refused(stage, tiny_dataset):
    """forward needs the (B, 1 + H, A) window of action_delta_indices (-1..H-1), in both stages."""
    from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata

    policy = BAATPolicy(state_config(), dataset_stats=ACTION_STATS)
    if stage == 2:
        policy.train_step.fill_(policy.config.tokenizer_steps)
    assert policy.config.action_delta_indices == list(range(-1, 8))
    window = r"must have shape \(B, 1 \+ H=9, A=4\)"
    for shape, message in (
        ((8, 4), window + r".*got \(4, 8, 4\)"),  # the chunk without its history step
        ((10, 4), window + r".*got \(4, 10, 4\)"),
        ((9, 3), window + r".*got \(4, 9, 3\)"),
        ((4,), window + r".*got \(4, 4\)"),  # a single action, as action_delta_indices=None gives
    ):
        with pytest.raises(ValueError, match=message):
            policy.forward(window_batch(shape))
    bad = window_batch((9, 4))
    bad["action"][1, 3, 2] = float("nan")
    with pytest.raises(ValueError, match=r"batch\['action'\] contains NaN or inf"):
        policy.forward(bad)
    # A dataset loaded with other delta indices (the chunk only) is refused through LeRobot's path too.
    repo_id, root = tiny_dataset
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    ds = LeRobotDataset(repo_id, root=root, delta_timestamps={"action": [i / meta.fps for i in range(8)]})
    batch = next(iter(torch.utils.data.DataLoader(ds, batch_size=4)))
    with pytest.raises(ValueError, match=window + r".*got \(4, 8, 4\)"):
        policy.forward(batch)


def test_batch_size_cannot_change_inside_an_episode(tiny_dataset, saved_tokenizer):
    from lerobot_baat.policy.configuration_baat import BAATConfig

    cfg = tiny_policy_config(tokenizer_path=saved_tokenizer, tokenizer=BAATConfig().tokenizer, n_action_steps=3)
    policy, *_ = build(tiny_dataset, cfg)
    message = "select_action got a batch of 3 environments inside an episode of 2; call reset()"
    assert policy.select_action(obs_batch(2)).shape == (2, 4)
    with pytest.raises(ValueError, match=message):  # mid-chunk: the queue holds actions for 2
        policy.select_action(obs_batch(3))
    policy.select_action(obs_batch(2))
    policy.select_action(obs_batch(2))
    assert not policy._queue
    with pytest.raises(ValueError, match=message):  # at the replanning step: the history is for 2
        policy.select_action(obs_batch(3))
    policy.reset()
    assert policy.select_action(obs_batch(3)).shape == (3, 4)
    with pytest.raises(ValueError, match="a batch of 1 environments inside an episode of 3"):
        policy.select_action(obs_batch(1))


# ---------------------------------------------------------------- stage 1 with the tokenizer's continuity losses
def test_stage_one_trains_the_overlap_and_boundary_losses(tiny_dataset):
    """With tokenizer.overlap_weight > 0 the action window also covers the chunk S = overlap_shift steps later
    (action_delta_indices -1..S+H-1), stage 1 hands that chunk and its padding to the tokenizer, and both
    continuity terms are in stage 1's loss and log: on the same batch and seed, the loss with both weights at 1
    exceeds the loss with both at 0 by exactly boundary_loss + overlap_loss. The shifted chunk is the dataset's
    chunk S frames later."""
    import dataclasses

    h, s = 8, 3
    cfg = tiny_policy_config(tokenizer=tiny_tokenizer_config(boundary_weight=1.0, overlap_weight=1.0, overlap_shift=s))
    assert cfg.action_delta_indices == list(range(-1, s + h))
    policy, pre, _, ds = build(tiny_dataset, cfg)
    batch = pre(next(batches(ds, 16)))
    seen = {}
    compute_loss = policy.tokenizer.compute_loss

    def spy(*args, **kwargs):
        seen.update(kwargs)
        return compute_loss(*args, **kwargs)

    policy.tokenizer.compute_loss = spy
    policy.train()
    torch.manual_seed(0)
    loss_on, out_on = policy.forward(batch)
    weighted = policy.tokenizer.config
    policy.tokenizer.config = dataclasses.replace(weighted, boundary_weight=0.0, overlap_weight=0.0)
    torch.manual_seed(0)
    loss_off, out_off = policy.forward(batch)
    policy.tokenizer.config = weighted
    assert out_on["stage"] == 1 and out_on["overlap_loss"] > 0 and out_on["boundary_loss"] > 0
    assert "overlap_loss" not in out_off and "boundary_loss" not in out_off
    torch.testing.assert_close(loss_on - loss_off, torch.tensor(out_on["overlap_loss"] + out_on["boundary_loss"]),
                               rtol=1e-4, atol=1e-6)
    # The chunk S frames later, with its own padding past the episode's end.
    nxt, nxt_valid = seen["next_actions"], seen["next_valid"]
    assert nxt.shape == (16, h, 4) and nxt_valid.shape == (16, h)
    episode_end = {int(e): int(ds.meta.episodes["dataset_to_index"][int(e)]) for e in batch["episode_index"].unique()}
    checked = 0
    for b, (i, e) in enumerate(zip(batch["index"].tolist(), batch["episode_index"].tolist(), strict=True)):
        if i + s < episode_end[e]:
            later = ds[i + s]
            assert torch.equal(nxt[b], later["action"][1 : 1 + h]), b
            assert torch.equal(nxt_valid[b], ~later["action_is_pad"][1 : 1 + h]), b
            checked += 1
    assert checked > 8 and not nxt_valid.all()


# ---------------------------------------------------------------- the pinned decisions
PINNED = Path(__file__).parent / "artifacts" / "baat_pinned_outputs.safetensors"


def pinned_policy():
    """The tiny policy of tests/artifacts/baat_pinned_outputs.safetensors, with that file's weights, and the file.

    The file holds a tiny state-only policy's weights (random, scaled so that the greedy choices are far from
    ties: the smallest top-1/top-2 logit margin is 0.009), three observations and a history, and what the code
    gave on them before the AR decision loop was made faster: the greedy labels, the labels sampled at
    temperature 1 / top-k 3 with generator seed 0, and the decoded chunks with and without the history (decoder
    noise from torch.manual_seed(0)). Regenerate it only for an intended change of decisions, from the code
    before that change, and say so in the changelog; a new parameter layout only renames its weight keys."""
    from lerobot.configs.types import FeatureType, PolicyFeature
    from safetensors.torch import load_file

    pinned = load_file(PINNED)
    cfg = tiny_policy_config(n_layers=2, use_task=False, input_features={
        "observation.state": PolicyFeature(FeatureType.STATE, (4,)),
        "observation.environment_state": PolicyFeature(FeatureType.ENV, (6,)),
    }, output_features={"action": PolicyFeature(FeatureType.ACTION, (4,))})
    policy = BAATPolicy(cfg)
    weights = {k.removeprefix("weights."): v.float() if v.is_floating_point() else v for k, v in pinned.items()
               if k.startswith("weights.")}
    policy.load_state_dict(weights, strict=True)
    return policy.eval(), pinned


def test_decisions_are_pinned():
    """Greedy and sampled labels are exactly the pinned ones, for the batch of three and for one environment
    alone (whose steps take generation's single-row path); the decoded chunks match to float rounding."""
    policy, pinned = pinned_policy()
    obs = {k: pinned[f"inputs.{k}"] for k in ("observation.state", "observation.environment_state")}
    assert torch.equal(policy.predict_labels(obs), pinned["expected.greedy_labels"])
    for row in range(3):
        alone = {k: v[row : row + 1] for k, v in obs.items()}
        assert torch.equal(policy.predict_labels(alone), pinned["expected.greedy_labels"][row : row + 1]), row
    policy.config.decoding, policy.config.temperature, policy.config.top_k = "sample", 1.0, 3
    sampled = policy.predict_labels(obs, generator=torch.Generator().manual_seed(0))
    assert torch.equal(sampled, pinned["expected.sampled_labels"])
    policy.config.decoding, policy.config.top_k = "greedy", None
    for history, key in ((pinned["inputs.history"], "expected.chunk"), (None, "expected.chunk_no_history")):
        torch.manual_seed(0)
        chunk = policy.predict_action_chunk(obs, history=history)
        torch.testing.assert_close(chunk, pinned[key], rtol=0, atol=1e-5, msg=key)


def test_decisions_follow_in_place_weight_updates():
    """What one environment's decisions reuse between calls (the padded head, the decoder's timestep embedding,
    the action-statistics check) is made anew after an in-place change of the weights or statistics, as an
    optimizer step or load_state_dict makes: the decisions then equal those of a policy built with the new
    weights that never decided before."""
    def change(policy):
        with torch.no_grad():
            policy.model.ar.head.weight.copy_(policy.model.ar.head.weight.flip(0))
            first = policy.tokenizer.decoder.backbone.time_mlp[0]
            first.weight.mul_(3.0)
            policy.tokenizer.action_scale.mul_(2.0)

    policy, pinned = pinned_policy()
    obs = {k: pinned[f"inputs.{k}"][:1] for k in ("observation.state", "observation.environment_state")}
    history = pinned["inputs.history"][:1]
    before = policy.predict_labels(obs), policy.predict_action_chunk(obs, history=history)
    change(policy)
    fresh, _ = pinned_policy()
    change(fresh)
    expected = fresh.predict_labels(obs), fresh.predict_action_chunk(obs, history=history)
    after = policy.predict_labels(obs), policy.predict_action_chunk(obs, history=history)
    assert not torch.equal(expected[0], before[0]) and not torch.allclose(expected[1], before[1])
    assert torch.equal(after[0], expected[0])
    torch.testing.assert_close(after[1], expected[1], rtol=0, atol=0)
