"""The `mlp_bc` floor inside LeRobot's factories: registration, training to overfit, save/load, bad input, and its
chunking control (chunk_size H > 1: the loss over the chunk, the action queue)."""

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
        ({"chunk_size": 0}, "chunk_size: expected an integer >= 1, got 0"),
        ({"chunk_size": 2, "n_action_steps": 3}, r"n_action_steps: expected an integer in \[1, chunk_size=2\], got 3"),
        ({"n_action_steps": 0}, r"n_action_steps: expected an integer in \[1, chunk_size=1\], got 0"),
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


def chunk_policy(chunk_size: int, n_action_steps: int = 1, loss: str = "l1") -> MLPBCPolicy:
    """A policy built from features alone (no dataset): inputs are already "normalized"."""
    from lerobot.configs import FeatureType, PolicyFeature

    torch.manual_seed(0)
    cfg = MLPBCConfig(
        device="cpu", chunk_size=chunk_size, n_action_steps=n_action_steps, loss=loss, hidden_dims=(16,),
        input_features={"observation.state": PolicyFeature(FeatureType.STATE, (STATE_DIM,))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (ACTION_DIM,))},
    )
    return MLPBCPolicy(cfg)


@pytest.mark.parametrize("loss", ["l1", "mse"])
def test_chunk_loss_covers_every_kept_step_of_the_chunk(loss):
    """Target = prediction + an offset c[b, h] on every dim of step h: the loss is the mean of |c| (or c^2) over the
    (sample, step) pairs action_is_pad keeps, so a dropped mask (the padded steps' huge offsets count), a loss on the
    first step only, or a per-sample mean that ignores the mask each give another value."""
    h = 4
    policy = chunk_policy(h, loss=loss)
    batch = {"observation.state": torch.randn(3, STATE_DIM)}
    pred = policy.predict_chunk(batch).detach()  # (B, H, A)
    c = torch.tensor([[0.1, 0.2, 0.3, 0.4], [0.5, 0.6, 9.0, 9.0], [0.7, 9.0, 9.0, 9.0]])  # 9: padded steps
    pad = torch.tensor([[False] * 4, [False, False, True, True], [False, True, True, True]])
    batch.update({"action": pred + c[..., None], "action_is_pad": pad})
    kept = c[~pad] if loss == "l1" else c[~pad] ** 2
    mean, _ = policy.forward(batch)
    torch.testing.assert_close(mean, kept.mean())
    per_sample, _ = policy.forward(batch, reduction="none")
    f = (lambda x: x) if loss == "l1" else (lambda x: x**2)
    torch.testing.assert_close(per_sample, torch.stack([f(c[0]).mean(), f(c[1, :2]).mean(), f(c[2, :1]).mean()]))
    # Gradients reach every kept step's outputs and none of the padded ones.
    policy.zero_grad()
    policy.forward(batch)[0].backward()
    last = policy.model.net[-1].bias.grad.reshape(h, ACTION_DIM)
    assert (last.abs().sum(-1) > 0).all()  # step 3 is kept in sample 0
    with pytest.raises(ValueError, match=r"batch\['action'\]: expected shape \(B, chunk_size=4, A=4\)"):
        policy.forward({**batch, "action": batch["action"][:, :1]})


def test_queue_executes_n_action_steps_then_replans_from_the_current_observation():
    """chunk 5, 2 executed: calls 1-2 return steps 0-1 of the chunk predicted at call 1, call 3 predicts again from
    its own observation; reset() drops what is left in the queue."""
    policy = chunk_policy(5, n_action_steps=2)
    obs = [{"observation.state": torch.randn(2, STATE_DIM)} for _ in range(5)]
    chunks = [policy.predict_action_chunk(o) for o in obs]
    assert chunks[0].shape == (2, 5, ACTION_DIM)
    policy.reset()
    got = [policy.select_action(o) for o in obs]
    expected = [chunks[0][:, 0], chunks[0][:, 1], chunks[2][:, 0], chunks[2][:, 1], chunks[4][:, 0]]
    for g, e in zip(got, expected, strict=True):
        torch.testing.assert_close(g, e)
    policy.reset()  # a new episode starts with a fresh chunk, not the leftover chunks[4][:, 1]
    torch.testing.assert_close(policy.select_action(obs[1]), chunks[1][:, 0])


def test_chunk_size_1_is_the_one_step_floor():
    """The defaults keep the one-step floor: one delta index, an output layer of A units (so checkpoints saved before
    chunking load), a prediction at every step, and the loss on the current action masked by its pad flag."""
    policy = chunk_policy(1, loss="mse")
    assert policy.config.action_delta_indices == [0] and policy.model.net[-1].out_features == ACTION_DIM
    obs = [{"observation.state": torch.randn(3, STATE_DIM)} for _ in range(3)]
    for o in obs:
        torch.testing.assert_close(policy.select_action(o), policy.model(o["observation.state"]))
    batch = {**obs[0], "action": torch.randn(3, 1, ACTION_DIM), "action_is_pad": torch.tensor([[False], [True], [False]])}
    per_sample = (policy.model(obs[0]["observation.state"]) - batch["action"][:, 0]).pow(2).mean(-1)
    torch.testing.assert_close(policy.forward(batch)[0], per_sample[[0, 2]].mean())


def test_chunk_model_save_load_round_trip(tiny_dataset, tmp_path):
    """A chunk model trained a few steps through LeRobot's factories: the dataset gives it H actions per frame, and
    the loaded checkpoint keeps chunk_size / n_action_steps and predicts the same chunk and the same queue."""
    from lerobot.policies.factory import make_pre_post_processors

    policy, pre, post, ds = build(tiny_dataset, chunk_size=5, n_action_steps=2, loss="l1", hidden_dims=(32,))
    assert ds[0]["action"].shape == (5, ACTION_DIM) and ds[0]["action_is_pad"].shape == (5,)
    train(policy, pre, ds, steps=5, batch_size=16)
    policy.save_pretrained(tmp_path)
    pre.save_pretrained(tmp_path)
    post.save_pretrained(tmp_path)
    loaded = MLPBCPolicy.from_pretrained(tmp_path)
    assert (loaded.config.chunk_size, loaded.config.n_action_steps, loaded.config.loss) == (5, 2, "l1")
    pre2, _ = make_pre_post_processors(loaded.config, pretrained_path=str(tmp_path))
    obs = obs_batch(4, seed=2)
    expected = policy.predict_action_chunk(pre(dict(obs)))
    torch.testing.assert_close(loaded.predict_action_chunk(pre2(dict(obs))), expected)
    assert expected.shape == (4, 5, ACTION_DIM)
    policy.reset()
    loaded.reset()
    for _ in range(3):
        torch.testing.assert_close(loaded.select_action(pre2(dict(obs))), policy.select_action(pre(dict(obs))))
