"""LeRobot v0.6.1's generic policy tests (tests/policies/test_policies.py), run for `baat` and `mlp_bc`.

`test_get_policy_and_config_classes`, `test_policy_defaults` and `test_save_and_load_pretrained` are
reproduced as LeRobot writes them, offline: the features are those of LeRobot's `dummy_dataset_metadata`
fixture (one 84x84 camera `observation.images.laptop`, a 6-D `observation.state`, a 6-D `action`, plus
LeRobot's default index features), converted by LeRobot's own `dataset_to_policy_features`, and no
dataset statistics are given. `test_policy_defaults` uses the default (paper-sized) configs exactly as
LeRobot does; save/load uses a tiny config so that it takes a second.

Below them: how a `baat` policy built without statistics behaves (refuses to act, takes its statistics
when stage 1 starts).
"""

import inspect

import pytest
import torch
from baat_testing import tiny_tokenizer_config
from lerobot.configs.types import FeatureType, PolicyFeature
from lerobot.policies.factory import get_policy_class, make_policy_config
from lerobot.utils.constants import ACTION, DEFAULT_FEATURES, OBS_IMAGES, OBS_STATE
from lerobot.utils.feature_utils import dataset_to_policy_features
from policy_testing import tiny_policy_config

import lerobot_baat  # noqa: F401  (registers "baat" and "mlp_bc")

POLICIES = ["baat", "mlp_bc"]
MOTORS = ["shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex", "wrist_roll", "gripper"]
# Small enough for a CPU test in about a second, same structure as the defaults.
TINY = {
    "baat": dict(n_action_steps=6, dim_model=32, n_layers=1, n_heads=2, dim_feedforward=64, dropout=0.0),
    "mlp_bc": dict(hidden_dims=(32, 32)),
}


def dummy_dataset_features() -> dict:
    """The features of LeRobot's `dummy_dataset_metadata` fixture (features_factory with use_videos=True)."""
    return {
        ACTION: {"dtype": "float32", "shape": (6,), "names": MOTORS},
        OBS_STATE: {"dtype": "float32", "shape": (6,), "names": MOTORS},
        f"{OBS_IMAGES}.laptop": {
            "dtype": "video", "shape": (84, 84, 3), "names": ["height", "width", "channels"], "info": None,
        },
        **DEFAULT_FEATURES,
    }


def make_config(policy_name: str, tiny: bool = False):
    """`make_policy_config` + features set as LeRobot's tests set them (no stats, no dataset)."""
    kwargs = dict(TINY[policy_name]) if tiny else {}
    if tiny and policy_name == "baat":
        kwargs["tokenizer"] = tiny_tokenizer_config()
    policy_cfg = make_policy_config(policy_name, **kwargs)
    features = dataset_to_policy_features(dummy_dataset_features())
    policy_cfg.output_features = {key: ft for key, ft in features.items() if ft.type is FeatureType.ACTION}
    policy_cfg.input_features = {key: ft for key, ft in features.items() if key not in policy_cfg.output_features}
    return policy_cfg


# ---------------------------------------------------------------- LeRobot's three generic tests
@pytest.mark.parametrize("policy_name", POLICIES)
def test_get_policy_and_config_classes(policy_name: str):
    policy_cls = get_policy_class(policy_name)
    policy_cfg = make_policy_config(policy_name)
    assert policy_cls.name == policy_name
    assert issubclass(policy_cfg.__class__, inspect.signature(policy_cls.__init__).parameters["config"].annotation)


@pytest.mark.parametrize("policy_name", POLICIES)
def test_policy_defaults(policy_name: str):
    policy_cls = get_policy_class(policy_name)
    policy_cfg = make_config(policy_name)
    assert set(policy_cfg.input_features) == {OBS_STATE, f"{OBS_IMAGES}.laptop"}
    assert policy_cfg.input_features[f"{OBS_IMAGES}.laptop"].shape == (3, 84, 84)
    policy_cls(policy_cfg)


@pytest.mark.parametrize("policy_name", POLICIES)
def test_save_and_load_pretrained(tmp_path, policy_name: str):
    policy_cls = get_policy_class(policy_name)
    policy_cfg = make_config(policy_name, tiny=True)
    policy = policy_cls(policy_cfg)
    policy.to(policy_cfg.device)
    save_dir = tmp_path / f"test_save_and_load_pretrained_{policy_cls.__name__}"
    policy.save_pretrained(save_dir)
    loaded_policy = policy_cls.from_pretrained(save_dir, config=policy_cfg)
    torch.testing.assert_close(list(policy.parameters()), list(loaded_policy.parameters()), rtol=0, atol=0)
    # Beyond LeRobot's check: every buffer too (BAAT's not-yet-known action statistics are NaN).
    expected, actual = policy.state_dict(), loaded_policy.state_dict()
    assert expected.keys() == actual.keys()
    for key in expected:
        torch.testing.assert_close(actual[key], expected[key], rtol=0, atol=0, equal_nan=True, msg=key)
    # And without passing the config: config.json alone rebuilds it.
    again = policy_cls.from_pretrained(save_dir)
    torch.testing.assert_close(list(policy.parameters()), list(again.parameters()), rtol=0, atol=0)


# ---------------------------------------------------------------- a baat policy without statistics
def state_only_config(**overrides):
    return tiny_policy_config(
        input_features={OBS_STATE: PolicyFeature(FeatureType.STATE, (4,))},
        output_features={ACTION: PolicyFeature(FeatureType.ACTION, (4,))},
        use_task=False,
        **overrides,
    )


def action_batch(b=16, h=8, seed=0, mean=5.0, std=3.0):
    g = torch.Generator().manual_seed(seed)
    return {
        OBS_STATE: torch.randn(b, 4, generator=g),
        ACTION: mean + std * torch.randn(b, 1 + h, 4, generator=g),
        f"{ACTION}_is_pad": torch.zeros(b, 1 + h, dtype=torch.bool),
    }


def test_baat_without_statistics_refuses_to_act_even_after_reload_until_they_are_filled(tmp_path):
    from lerobot_baat.policy.modeling_baat import BAATPolicy

    policy = BAATPolicy(state_only_config())
    assert not policy.has_action_statistics
    obs = {OBS_STATE: torch.randn(2, 4)}
    for use in (lambda p: p.select_action(obs), lambda p: p.predict_action_chunk(obs)):
        with pytest.raises(ValueError, match="no action statistics yet"):
            use(policy)
    policy.train_step.fill_(policy.config.tokenizer_steps)  # stage 2 without ever running stage 1
    with pytest.raises(ValueError, match="cannot train the policy \\(stage 2\\).*no action statistics"):
        policy.forward(action_batch())
    policy.save_pretrained(tmp_path / "ckpt")
    loaded = BAATPolicy.from_pretrained(tmp_path / "ckpt")
    assert not loaded.has_action_statistics
    with pytest.raises(ValueError, match="no action statistics yet"):
        loaded.select_action(obs)
    # Statistics filled in place after a refusal (stage 1 does so): the policy acts.
    loaded.tokenizer.set_normalization(torch.zeros(4), torch.ones(4))
    assert loaded.select_action(obs).shape == (2, 4)


def test_baat_without_statistics_takes_the_dataset_metadata_at_stage_1(tiny_dataset):
    from lerobot.datasets import LeRobotDatasetMetadata

    from lerobot_baat.policy.modeling_baat import BAATPolicy

    meta = LeRobotDatasetMetadata(tiny_dataset[0], root=tiny_dataset[1])
    cfg = tiny_policy_config(
        input_features={OBS_STATE: PolicyFeature(FeatureType.STATE, (4,))},
        output_features={ACTION: PolicyFeature(FeatureType.ACTION, (4,))},
    )
    policy = BAATPolicy(cfg, dataset_meta=meta)  # metadata but no stats: they are taken when stage 1 starts
    assert not policy.has_action_statistics
    loss, out = policy.forward(action_batch(mean=0.0, std=1.0))
    assert out["stage"] == 1 and torch.isfinite(loss)
    stats = meta.stats[ACTION]
    torch.testing.assert_close(policy.tokenizer.action_loc, torch.as_tensor(stats["mean"], dtype=torch.float32))
    torch.testing.assert_close(policy.tokenizer.action_scale, torch.as_tensor(stats["std"], dtype=torch.float32))
    assert policy.select_action({OBS_STATE: torch.randn(2, 4), "task": ["a", "b"]}).shape == (2, 4)


def test_baat_without_statistics_or_metadata_estimates_them_from_the_first_batch():
    from lerobot_baat.policy.modeling_baat import BAATPolicy

    policy = BAATPolicy(state_only_config())
    batch = action_batch(mean=5.0, std=3.0)
    batch[f"{ACTION}_is_pad"][:, -2:] = True  # padded steps stay out of the estimate
    batch[ACTION][:, -2:] = 1000.0
    loss, out = policy.forward(batch)
    assert out["stage"] == 1 and torch.isfinite(loss)
    valid = batch[ACTION][:, :-2].reshape(-1, 4)
    torch.testing.assert_close(policy.tokenizer.action_loc, valid.mean(0), rtol=0, atol=1e-4)
    torch.testing.assert_close(policy.tokenizer.action_scale, valid.std(0, unbiased=False), rtol=0, atol=1e-4)
    first = policy.tokenizer.action_loc.clone()
    policy.forward(action_batch(seed=1, mean=-5.0))  # later batches do not move them
    assert torch.equal(policy.tokenizer.action_loc, first)
