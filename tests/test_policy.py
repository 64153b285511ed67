"""The `baat` policy inside LeRobot's factories: contracts, stages, history, save/load and bad input."""

import copy

import pytest
import torch
from baat_testing import tiny_tokenizer_config
from policy_testing import batches, build, make_optim, tiny_policy_config, train_steps

import lerobot_baat  # noqa: F401  (registers "baat")
from lerobot_baat.modeling_baat import BAATPolicy
from lerobot_baat.processor_baat import LABELS_KEY
from lerobot_baat.tokenizer import BAATTokenizer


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
def test_raw_chunk_round_trip_through_processors(tiny_dataset, tmp_path):
    """raw chunk -> preprocessor -> labels -> decoder -> postprocessor == raw chunk within recon error."""
    cfg = tiny_policy_config(tokenizer_steps=80)
    policy, pre, post, ds = build(tiny_dataset, cfg)
    optimizer, scheduler = make_optim(policy, total_steps=81)
    train_steps(policy, pre, optimizer, scheduler, batches(ds, 32), 80)
    policy.eval()
    samples = [ds[i] for i in (5, 30, 70)]
    raw = torch.stack([s["action"] for s in samples])  # (3, 1 + H, A) raw units
    batch = pre({
        "action": raw, "action_is_pad": torch.zeros(3, 9, dtype=torch.bool), "index": torch.tensor([5, 30, 70]),
        **{k: torch.stack([s[k] for s in samples]) for k in ("observation.state", "observation.environment_state")},
    })
    assert torch.equal(batch["action"], raw)  # ACTION stays raw: IDENTITY in the normalizer
    labels = policy.tokenizer.encode(batch["action"][:, 1:])
    decoded = post(policy.tokenizer.decode(labels, batch["action"][:, 0]))
    err = (decoded - raw[:, 1:]).abs().mean() / raw[:, 1:].abs().mean()
    assert err < 0.5, err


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
    from lerobot_baat.train_tokenizer import TokenizerDatasetConfig, TrainTokenizerConfig, train_tokenizer

    out = tmp_path_factory.mktemp("policy_tok") / "run"
    train_tokenizer(TrainTokenizerConfig(
        dataset=TokenizerDatasetConfig(*tiny_dataset), output_dir=str(out), tokenizer=tiny_tokenizer_config(),
        steps=60, batch_size=32, lr=3e-3, warmup_steps=5, save_freq=0, device="cpu", eval_fraction=0.0,
    ))
    return str(out / "tokenizer")


def test_tokenizer_path_overfits_one_batch_with_labels_in_range(tiny_dataset, saved_tokenizer):
    from lerobot_baat.configuration_baat import BAATConfig

    cfg = tiny_policy_config(tokenizer_path=saved_tokenizer, tokenizer=BAATConfig().tokenizer)
    assert cfg.tokenizer.horizon == 8  # adopted from the saved tokenizer before the dataset is built
    policy, pre, _, ds = build(tiny_dataset, cfg)
    assert not any(p.requires_grad for p in policy.tokenizer.parameters())
    batch = pre(next(batches(ds, 8)))
    optimizer, scheduler = make_optim(policy, total_steps=1000)
    policy.train()
    for _ in range(150):
        loss, out = policy.forward(batch)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        scheduler.step()
        policy.update()
    assert min(out[f"acc_f{m}"] for m in range(4)) > 0.95, out
    policy.config.decoding, policy.config.top_k, policy.config.temperature = "sample", 3, 2.0
    labels = policy.predict_labels(obs_batch(64), generator=torch.Generator().manual_seed(0))
    for m, k in enumerate(policy.config.tokenizer.fsq_levels):
        assert labels[..., m].min() >= 0 and labels[..., m].max() < k


def test_tokenizer_path_conflicts_and_bad_paths(tiny_dataset, saved_tokenizer, tmp_path):
    with pytest.raises(ValueError, match="tokenizer.horizon: given 12, tokenizer has 8"):
        tiny_policy_config(tokenizer_path=saved_tokenizer, tokenizer=tiny_tokenizer_config(horizon=12))
    cfg = tiny_policy_config(tokenizer_path=str(tmp_path / "nowhere"))
    with pytest.raises(FileNotFoundError, match="Cannot read a BAAT tokenizer"):
        build(tiny_dataset, cfg)
    with pytest.raises(ValueError, match="n_action_steps must be in"):
        tiny_policy_config(n_action_steps=9)


def test_tokenizer_action_dim_must_match_dataset(tiny_dataset, tmp_path):
    other = BAATTokenizer(tiny_tokenizer_config(action_dim=3))
    other.save_pretrained(tmp_path / "tok3")
    from lerobot_baat.configuration_baat import BAATConfig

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
    from lerobot_baat.configuration_baat import BAATConfig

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


def test_save_load_identical_actions_and_tokenizer_travels(tiny_dataset, saved_tokenizer, tmp_path):
    import shutil

    from lerobot_baat.configuration_baat import BAATConfig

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


def test_checkpoint_with_a_different_tokenizer_than_named(tiny_dataset, saved_tokenizer, tmp_path):
    from lerobot_baat.configuration_baat import BAATConfig

    cfg = tiny_policy_config(tokenizer_path=saved_tokenizer, tokenizer=BAATConfig().tokenizer)
    policy, *_ = build(tiny_dataset, cfg)
    with torch.no_grad():
        policy.tokenizer.encoder.project.bias.add_(1.0)
    policy.save_pretrained(tmp_path / "ckpt")
    with pytest.raises(ValueError, match="differs from the one named by tokenizer_path"):
        BAATPolicy.from_pretrained(tmp_path / "ckpt")


def test_select_action_bad_observations(tiny_dataset, saved_tokenizer):
    from lerobot_baat.configuration_baat import BAATConfig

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

    from lerobot_baat.configuration_baat import BAATConfig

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
