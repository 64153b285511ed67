"""The `baat` policy inside LeRobot's factories: contracts, stages, history, save/load and bad input."""

import copy
import re

import pytest
import torch
from baat_testing import make_dataset, tiny_tokenizer_config
from policy_testing import batches, build, make_optim, tiny_policy_config, train_steps

import lerobot_baat  # noqa: F401  (registers "baat")
from lerobot_baat.policy.modeling_baat import BAATPolicy
from lerobot_baat.policy.processor_baat import LABELS_KEY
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
        "baat_action_tokenizer",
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
    ar_before = copy.deepcopy(policy.ar.state_dict())
    tok_before = copy.deepcopy(policy.tokenizer.state_dict())
    out = train_steps(policy, pre, optimizer, scheduler, it, 6)
    assert out["stage"] == 1 and "rec_loss" in out
    for k, v in policy.ar.state_dict().items():  # no decay, no update of the policy in stage 1
        assert torch.equal(v, ar_before[k]), k
    assert any(not torch.equal(v, tok_before[k]) for k, v in policy.tokenizer.state_dict().items())
    tok_frozen = copy.deepcopy(policy.tokenizer.state_dict())
    out = train_steps(policy, pre, optimizer, scheduler, it, 6)
    assert out["stage"] == 2 and "acc_f0" in out
    for k, v in policy.tokenizer.state_dict().items():  # bit-identical while stage 2 trains
        assert torch.equal(v, tok_frozen[k]), k
    assert any(not torch.equal(v, ar_before[k]) for k, v in policy.ar.state_dict().items())
    assert int(policy.train_step) == 12
    # Stage 2 batches carry labels from the offline table, put there by the processor step.
    batch = pre(next(it))
    assert batch[LABELS_KEY].shape == (16, 4, 4)
    assert policy.labeler.num_lookups > 0 and policy.labeler.cache is not None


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
    labels = batch[LABELS_KEY]  # put there by the baat_action_tokenizer step (offline table)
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
    assert cfg.tokenizer.horizon == 8  # adopted from the saved tokenizer before the dataset is built
    policy, pre, _, ds = build(tiny_dataset, cfg)
    assert not any(p.requires_grad for p in policy.tokenizer.parameters())
    batch = pre(next(batches(ds, 8)))
    out = overfit_one_batch(policy, batch)
    assert min(out[f"acc_f{m}"] for m in range(4)) > 0.95, out
    policy.config.decoding, policy.config.top_k, policy.config.temperature = "sample", 3, 2.0
    labels = policy.predict_labels(obs_batch(64), generator=torch.Generator().manual_seed(0))
    for m, k in enumerate(policy.config.tokenizer.fsq_levels):
        assert labels[..., m].min() >= 0 and labels[..., m].max() < k


def test_ordinal_target_std_trains_soft_distributions_around_the_right_level(tiny_dataset, saved_tokenizer):
    """policy.ordinal_target_std reaches the loss: overfitting one batch with HL-Gauss targets (std 0.75 levels)
    keeps the argmax on the true level but leaves about half the mass beside it, where one-hot targets
    (std 0) put nearly all of it there. FAST's BPE ids are not ordered, so the option is refused for them."""
    from lerobot_baat.policy.configuration_baat import BAATConfig
    from lerobot_baat.tokenizer.config import BAATTokenizerConfig

    def p_true_after_overfitting(std):
        torch.manual_seed(0)
        cfg = tiny_policy_config(tokenizer_path=saved_tokenizer, tokenizer=BAATConfig().tokenizer, ordinal_target_std=std)
        policy, pre, _, ds = build(tiny_dataset, cfg)
        batch = pre(next(batches(ds, 8)))
        out = overfit_one_batch(policy, batch)
        assert min(out[f"acc_f{m}"] for m in range(4)) > 0.95, out
        with torch.no_grad():
            labels = batch[LABELS_KEY] if LABELS_KEY in batch else policy.labeler.labels(batch["action"][:, 1:], batch.get("index"))
            logits = policy.ar(policy._encode_observation(batch), labels)
            return torch.stack([lg.softmax(-1).gather(-1, labels[..., m : m + 1]).mean()
                                for m, lg in enumerate(logits)]).mean().item()

    assert p_true_after_overfitting(0.0) > 0.9
    assert 0.35 < p_true_after_overfitting(0.75) < 0.7
    with pytest.raises(ValueError, match="ordinal_target_std > 0 needs a tokenizer kind with ordered labels"):
        BAATConfig(ordinal_target_std=0.5, tokenizer=BAATTokenizerConfig(kind="fast"))


def test_ema_decay_averages_stage_two_weights_acts_with_them_and_saves_them(tiny_dataset, tmp_path):
    """policy.ema_decay = 0.75: the average follows avg <- 0.75 avg + 0.25 w over the stage-2 steps only (the
    first copies w; stage-1 steps leave it untouched); in eval mode the labels' probabilities are those of a
    policy holding the averaged weights, not the raw ones; training uses the raw ones; a reload from disk holds
    the same average and acts identically."""
    torch.manual_seed(0)
    policy, pre, _, ds = build(tiny_dataset, tiny_policy_config(tokenizer_steps=2, ema_decay=0.75))
    optimizer, scheduler = make_optim(policy, total_steps=10)
    it = batches(ds, 16)
    train_steps(policy, pre, optimizer, scheduler, it, 2)  # stage 1
    assert int(policy.ema.n_averaged) == 0
    raw = policy._policy_network()
    expected = None
    for _ in range(4):  # stage 2
        train_steps(policy, pre, optimizer, scheduler, it, 1)
        w = {k: v.clone() for k, v in raw.named_parameters()}
        expected = w if expected is None else {k: 0.75 * expected[k] + 0.25 * w[k] for k in w}
    assert int(policy.ema.n_averaged) == 4
    averaged = dict(policy.ema.module.named_parameters())
    for k, v in expected.items():
        torch.testing.assert_close(averaged[k], v, rtol=0, atol=1e-6, msg=k)
    assert max((averaged[k] - v).abs().max().item() for k, v in raw.named_parameters()) > 1e-3

    def probs(p):
        p.eval()
        return p.predict_labels(obs_batch(4), return_probs=True)[1]

    holding_average = copy.deepcopy(policy)
    holding_average.ema = None
    holding_average._policy_network().load_state_dict(policy.ema.module.state_dict())
    holding_raw = copy.deepcopy(policy)
    holding_raw.ema = None
    torch.testing.assert_close(probs(policy), probs(holding_average), rtol=0, atol=1e-6)
    assert (probs(policy) - probs(holding_raw)).abs().max() > 1e-3
    policy.train()
    assert policy._acting_network()["ar"] is policy.ar  # training (and its loss) uses the raw weights

    policy.save_pretrained(tmp_path / "ckpt")
    again = BAATPolicy.from_pretrained(tmp_path / "ckpt")
    assert int(again.ema.n_averaged) == 4
    torch.testing.assert_close(probs(again), probs(policy), rtol=0, atol=0)
    with pytest.raises(ValueError, match=r"ema_decay must be in \[0, 1\) \(0 = off\), got 1.0"):
        tiny_policy_config(ema_decay=1.0)


def test_tokenizer_path_conflicts_and_bad_paths(tiny_dataset, saved_tokenizer, tmp_path):
    with pytest.raises(ValueError, match="tokenizer.horizon: given 12, tokenizer has 8"):
        tiny_policy_config(tokenizer_path=saved_tokenizer, tokenizer=tiny_tokenizer_config(horizon=12))
    cfg = tiny_policy_config(tokenizer_path=str(tmp_path / "nowhere"))
    with pytest.raises(FileNotFoundError, match="Cannot read a BAAT tokenizer"):
        build(tiny_dataset, cfg)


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
    for part in ("tokenizer.", "ar.", "obs_encoder."):  # trained, not at init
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

    from lerobot_baat.policy.configuration_baat import BAATConfig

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
    assert all(p.grad is None for p in policy.obs_encoder.parameters())
    assert policy.select_action({k: v for k, v in batch.items() if not k.startswith("action")}).shape == (2, 4)
    state_only = BAATConfig(**{**vars(tiny_policy_config()), "use_task": False,
                               "input_features": {"observation.state": PolicyFeature(FeatureType.STATE, (4,))},
                               "output_features": {"action": PolicyFeature(FeatureType.ACTION, (4,))}})
    assert BAATPolicy(state_only, dataset_stats=stats).select_action({"observation.state": torch.randn(3, 4)}).shape == (3, 4)


# ---------------------------------------------------------------- refusals, each with its message
@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"n_action_steps": 9}, r"n_action_steps must be in \[1, tokenizer.horizon=8\], got 9"),
        ({"n_action_steps": 0}, r"n_action_steps must be in \[1, tokenizer.horizon=8\], got 0"),
        ({"tokenizer_steps": 0}, "tokenizer_steps must be >= 1 when no tokenizer_path is given, got 0"),
        ({"decoding": "beam"}, r"decoding must be one of \['greedy', 'sample', 'expected'\], got 'beam'"),
        ({"temperature": 0.0}, "temperature must be > 0, got 0.0"),
        ({"top_k": 0}, "top_k must be >= 1 or None, got 0"),
        ({"decoder_inference_steps": 0}, "decoder_inference_steps must be >= 1 or None, got 0"),
        ({"n_heads": 3}, "n_heads must divide dim_model, got dim_model=32 n_heads=3"),
        ({"n_layers": 0}, "n_layers must be >= 1, got 0"),
        ({"dim_feedforward": 0}, "dim_feedforward must be >= 1, got 0"),
        ({"dropout": 1.0}, r"dropout must be in \[0, 1\), got 1.0"),
        ({"n_obs_steps": 2}, "n_obs_steps must be 1"),
        ({"ordinal_target_std": -0.5}, r"ordinal_target_std must be >= 0 \(0 = one-hot targets\), got -0.5"),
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


def test_expected_decoding_feeds_the_decoder_the_mean_coordinates(tiny_dataset, saved_tokenizer):
    from lerobot_baat.policy.configuration_baat import BAATConfig
    from lerobot_baat.tokenizer.config import BAATTokenizerConfig

    cfg = tiny_policy_config(tokenizer_path=saved_tokenizer, tokenizer=BAATConfig().tokenizer)
    policy, *_ = build(tiny_dataset, cfg)
    policy.eval()
    obs, history = obs_batch(3), torch.randn(3, 4)
    greedy = policy.predict_action_chunk(obs, history=history)
    _, probs = policy.predict_labels(obs, return_probs=True)
    policy.config.decoding = "expected"
    chunk = policy.predict_action_chunk(obs, history=history)
    expected = policy.tokenizer.decode_coords(policy.tokenizer.expected_coords(probs), history,
                                              num_steps=policy.config.decoder_inference_steps)
    torch.testing.assert_close(chunk, expected, rtol=0, atol=0)
    assert not torch.allclose(chunk, greedy)  # an untrained policy's distributions are far from one-hot
    with pytest.raises(ValueError, match="decoding='expected' needs a tokenizer kind with ordered labels"):
        BAATConfig(decoding="expected", tokenizer=BAATTokenizerConfig(kind="fast"))


def _stage_two_batch(policy, pre, ds, b=8):
    """A preprocessed stage-2 batch whose last 3 chunk steps are padding in every other row."""
    batch = pre(next(batches(ds, b)))
    pad = batch.get("action_is_pad", torch.zeros(batch["action"].shape[:2], dtype=torch.bool)).clone()
    pad[::2, -3:] = True
    batch["action_is_pad"] = pad
    return batch


def test_action_loss_adds_the_l1_of_the_decoded_expected_chunk_to_the_cross_entropy(tiny_dataset, saved_tokenizer):
    """policy.action_loss_weight w: stage 2's loss is the cross-entropy plus w times the mean L1, in the
    tokenizer's normalized units over the valid steps only, between the demonstrated chunk and the chunk the
    tokenizer decodes (with the executed history) from the expected coordinates of the teacher-forced label
    distributions; computed here independently with the public no-grad decoder. w = 0 is eq. (8) alone.
    FAST's BPE ids have no mean coordinate, and a negative weight is no weight: both refused."""
    from lerobot_baat.policy.configuration_baat import BAATConfig
    from lerobot_baat.tokenizer.config import BAATTokenizerConfig

    torch.manual_seed(0)
    cfg = tiny_policy_config(tokenizer_path=saved_tokenizer, tokenizer=BAATConfig().tokenizer, action_loss_weight=0.5)
    policy, pre, _, ds = build(tiny_dataset, cfg)
    batch = _stage_two_batch(policy, pre, ds)
    policy.eval()  # no dropout anyway; the same numbers in both calls
    with torch.no_grad():
        loss, out = policy.forward(batch)
        per_sample, _ = policy.forward(batch, reduction="none")
        policy.config.action_loss_weight = 0.0
        ce, out_ce = policy.forward(batch)
        ce_per_sample, _ = policy.forward(batch, reduction="none")
        policy.config.action_loss_weight = 0.5
        tok = policy.tokenizer
        history, history_mask, chunk, valid = policy._split_action_window(batch)
        labels = policy.labeler.labels(chunk, batch.get("index"))
        logits = policy.ar(policy._encode_observation(batch), labels)
        probs = torch.stack([torch.nn.functional.pad(lg.softmax(-1), (0, 8 - lg.shape[-1])) for lg in logits], dim=2)
        decoded = tok.decode_coords(tok.expected_coords(probs), history, history_mask)
        err = (tok.normalize(decoded) - tok.normalize(chunk)).abs().mean(-1)  # (B, H)
        want_per_sample = torch.stack([err[i][valid[i]].mean() for i in range(len(err))])  # (B,)
        want = want_per_sample.mean()
    assert not valid.all() and valid.any(dim=1).all()
    assert "action_loss" not in out_ce and abs(out["ar_loss"] - out_ce["ar_loss"]) < 1e-6
    torch.testing.assert_close(out["action_loss"], want.item(), rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(loss, ce + 0.5 * want, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(per_sample, ce_per_sample + 0.5 * want_per_sample, rtol=1e-5, atol=1e-6)
    assert want.item() > 0.05  # an untrained policy's decoded chunk is far from the demonstration
    with pytest.raises(ValueError, match="action_loss_weight > 0 needs a tokenizer kind with ordered labels"):
        BAATConfig(action_loss_weight=1.0, tokenizer=BAATTokenizerConfig(kind="fast"))
    with pytest.raises(ValueError, match=r"action_loss_weight must be a finite number >= 0 \(0 = off\), got -0.1"):
        BAATConfig(action_loss_weight=-0.1)


def test_action_loss_trains_the_policy_through_the_frozen_decoder(tiny_dataset, saved_tokenizer):
    """Minimizing the action loss alone (AdamW on the policy, one batch, 40 steps) brings the decoded expected
    chunk from farther than the tokenizer's own reconstruction of the true labels to closer than it: the
    gradient reaches the AR model through the decoder; the tokenizer's weights stay bit-identical (frozen)."""
    from lerobot_baat.policy.action_loss import action_space_loss
    from lerobot_baat.policy.configuration_baat import BAATConfig

    torch.manual_seed(0)
    cfg = tiny_policy_config(tokenizer_path=saved_tokenizer, tokenizer=BAATConfig().tokenizer)
    policy, pre, _, ds = build(tiny_dataset, cfg)
    batch = _stage_two_batch(policy, pre, ds)
    tok_before = copy.deepcopy(policy.tokenizer.state_dict())
    history, history_mask, chunk, valid = policy._split_action_window(batch)
    labels = policy.labeler.labels(chunk, batch.get("index"))
    optimizer = torch.optim.AdamW([*policy.obs_encoder.parameters(), *policy.ar.parameters()], lr=3e-3)
    policy.train()
    losses = []
    for _ in range(40):
        logits = policy.ar(policy._encode_observation(batch), labels)
        loss = action_space_loss(policy.tokenizer, logits, chunk, valid, history, history_mask)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    with torch.no_grad():  # the same distance for the tokenizer's own reconstruction (one-hot distributions)
        own = torch.nn.functional.one_hot(labels, 8).float()  # (B, L, M, K_max)
        floor = action_space_loss(policy.tokenizer, [(own[:, :, m] * 1e4)[..., :k] for m, k in
                                  enumerate(cfg.tokenizer.fsq_levels)], chunk, valid, history, history_mask).item()
    # From above the tokenizer's own reconstruction distance to below it (expected coordinates lie between
    # the levels, where one-hot labels cannot).
    assert losses[0] > 1.1 * floor and losses[-1] < floor, (floor, losses)
    for k, v in policy.tokenizer.state_dict().items():
        assert torch.equal(v, tok_before[k]), k
