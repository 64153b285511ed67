"""Helpers to build and train a tiny BAAT policy in-process, with LeRobot's own factories."""

from __future__ import annotations

import torch
from baat_testing import tiny_tokenizer_config


def tiny_policy_config(**overrides):
    from lerobot_baat.policy.configuration_baat import BAATConfig

    values = dict(
        tokenizer=tiny_tokenizer_config(), tokenizer_steps=30, n_action_steps=6, dim_model=32, n_layers=1,
        n_heads=2, dim_feedforward=64, dropout=0.0, device="cpu", push_to_hub=False,
        scheduler_warmup_steps=2, optimizer_lr=3e-3, optimizer_tokenizer_lr=3e-3,
    )
    values.update(overrides)
    return BAATConfig(**values)


def build(dataset, cfg):
    """(policy, preprocessor, postprocessor, LeRobotDataset) exactly as lerobot-train builds them."""
    from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata
    from lerobot.datasets.factory import resolve_delta_timestamps
    from lerobot.policies.factory import make_policy, make_pre_post_processors

    repo_id, root = dataset
    meta = LeRobotDatasetMetadata(repo_id, root=root)
    ds = LeRobotDataset(repo_id, root=root, delta_timestamps=resolve_delta_timestamps(cfg, meta))
    policy = make_policy(cfg, ds_meta=meta)
    pre, post = make_pre_post_processors(cfg, dataset_stats=meta.stats)
    return policy, pre, post, ds


def make_optim(policy, total_steps):
    cfg = policy.config
    optimizer = cfg.get_optimizer_preset().build(policy.get_optim_params())
    scheduler = cfg.get_scheduler_preset().build(optimizer, total_steps)
    return optimizer, scheduler


def batches(ds, batch_size, seed=0):
    loader = torch.utils.data.DataLoader(
        ds, batch_size=batch_size, shuffle=True, generator=torch.Generator().manual_seed(seed), drop_last=True
    )
    while True:
        yield from loader


def train_steps(policy, pre, optimizer, scheduler, it, n):
    """The body of lerobot-train's update loop, n times. Returns the last loss dict."""
    out = None
    policy.train()
    for _ in range(n):
        batch = pre(next(it))
        loss, out = policy.forward(batch)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(policy.parameters(), policy.config.optimizer_grad_clip_norm)
        optimizer.step()
        scheduler.step()
        policy.update()
    return out
