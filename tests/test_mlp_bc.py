"""The `mlp_bc` floor inside LeRobot's factories: registration, training to overfit, save/load, bad input."""

import pytest
import torch
from baat_testing import ACTION_DIM, ENV_DIM, STATE_DIM

import lerobot_baat.baselines.mlp_bc.configuration_mlp_bc  # noqa: F401  (registers "mlp_bc")
from lerobot_baat.baselines.mlp_bc.configuration_mlp_bc import MLPBCConfig
from lerobot_baat.baselines.mlp_bc.modeling_mlp_bc import MLPBCPolicy


def build(dataset, **overrides):
    """(policy, preprocessor, postprocessor, LeRobotDataset) as lerobot-train builds them."""
    from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.policies.factory import make_policy, make_policy_config, make_pre_post_processors

    repo_id, root = dataset
    cfg = make_policy_config("mlp_bc", device="cpu", push_to_hub=False, **overrides)
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    ds = LeRobotDataset(repo_id, root=root, delta_timestamps=resolve_delta_timestamps(cfg, meta))
    policy = make_policy(cfg, ds_meta=meta)
    pre, post = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    return policy, pre, post, ds


def obs_batch(b=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    return {
        "observation.state": torch.randn(b, STATE_DIM, generator=g),
        "observation.environment_state": torch.randn(b, ENV_DIM, generator=g),
        "task": ["reach the red target"] * b,
    }


def test_registration_and_lerobot_contracts(tiny_dataset):
    from lerobot.policies.factory import get_policy_class

    assert get_policy_class("mlp_bc") is MLPBCPolicy
    policy, pre, post, ds = build(tiny_dataset)
    assert policy.config.type == "mlp_bc" and policy.config.action_delta_indices == [0]
    assert pre.name == "policy_preprocessor" and post.name == "policy_postprocessor"
    assert [getattr(s, "_registry_name", None) for s in pre.steps] == [
        "rename_observations_processor", "to_batch_processor", "device_processor", "normalizer_processor",
    ]
    assert [getattr(s, "_registry_name", None) for s in post.steps] == ["unnormalizer_processor", "device_processor"]
    assert policy.input_keys == ["observation.environment_state", "observation.state"]
    assert ds[0]["action"].shape == (1, ACTION_DIM)  # delta index [0]
    policy.reset()
    action = post(policy.select_action(pre(obs_batch(3))))
    assert action.shape == (3, ACTION_DIM) and torch.isfinite(action).all()
    assert policy.predict_action_chunk(pre(obs_batch(2))).shape == (2, 1, ACTION_DIM)


def train(policy, pre, ds, steps, batch_size=64):
    """lerobot-train's update loop on mini-batches drawn from the whole dataset, loaded once."""
    cfg = policy.config
    optimizer = cfg.get_optimizer_preset().build(policy.get_optim_params())
    scheduler = cfg.get_scheduler_preset().build(optimizer, steps)
    frames = next(iter(torch.utils.data.DataLoader(ds, batch_size=len(ds))))  # LeRobotDataset items, collated
    g = torch.Generator().manual_seed(0)
    losses = []
    policy.train()
    for _ in range(steps):
        idx = torch.randint(0, len(ds), (batch_size,), generator=g)
        batch = {k: v[idx] for k, v in frames.items() if isinstance(v, torch.Tensor)}
        loss, out = policy.forward(pre(batch))
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), cfg.optimizer_grad_clip_norm)
        optimizer.step()
        scheduler.step()
        losses.append(out["loss"])
    return losses


def test_training_overfits_the_tiny_dataset(tiny_dataset):
    policy, pre, post, ds = build(tiny_dataset, scheduler_warmup_steps=10)
    losses = train(policy, pre, ds, steps=300)
    assert losses[-1] < 0.05 * losses[0], (losses[0], losses[-1])
    # Greedy actions reproduce the demonstrations (in action units, after unnormalization).
    frames = [ds[i] for i in range(0, len(ds), 7)]
    batch = {k: torch.stack([f[k] for f in frames]) for k in ("observation.state", "observation.environment_state")}
    policy.eval()
    pred = post(policy.select_action(pre(batch)))  # (N, A)
    target = torch.stack([f["action"][0] for f in frames])
    assert (pred - target).abs().mean() < 0.1


def test_reduction_none_gives_per_sample_losses(tiny_dataset):
    policy, pre, _, ds = build(tiny_dataset, loss="l1")
    batch = pre(next(iter(torch.utils.data.DataLoader(ds, batch_size=8))))
    per_sample, _ = policy.forward(batch, reduction="none")
    mean, _ = policy.forward(batch)
    assert per_sample.shape == (8,) and torch.allclose(per_sample.mean(), mean)


def test_save_load_gives_equal_actions(tiny_dataset, tmp_path):
    from lerobot.policies.factory import make_pre_post_processors

    policy, pre, post, ds = build(tiny_dataset, hidden_dims=(32, 32), activation="relu")
    train(policy, pre, ds, steps=5, batch_size=16)
    policy.save_pretrained(tmp_path)
    pre.save_pretrained(tmp_path)
    post.save_pretrained(tmp_path)
    loaded = MLPBCPolicy.from_pretrained(tmp_path)
    assert loaded.config.hidden_dims == (32, 32) and loaded.config.activation == "relu"
    pre2, post2 = make_pre_post_processors(loaded.config, pretrained_path=str(tmp_path))
    policy.eval()
    obs = obs_batch(4, seed=1)
    expected = post(policy.select_action(pre(dict(obs))))
    actual = post2(loaded.select_action(pre2(dict(obs))))
    torch.testing.assert_close(actual, expected)


@pytest.mark.parametrize(
    ("overrides", "field"),
    [
        ({"activation": "tanh"}, "activation"),
        ({"loss": "huber"}, "loss"),
        ({"hidden_dims": ()}, "hidden_dims"),
        ({"dropout": 1.0}, "dropout"),
        ({"n_obs_steps": 2}, "n_obs_steps"),
    ],
)
def test_bad_config_values_name_the_field(overrides, field):
    with pytest.raises(ValueError, match=field):
        MLPBCConfig(device="cpu", **overrides)


def test_needs_a_state_input():
    from lerobot.configs import FeatureType, PolicyFeature

    cfg = MLPBCConfig(
        device="cpu",
        input_features={"observation.images.top": PolicyFeature(FeatureType.VISUAL, (3, 8, 8))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (ACTION_DIM,))},
    )
    with pytest.raises(ValueError, match="STATE or ENV"):
        MLPBCPolicy(cfg)
