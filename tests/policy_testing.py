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


# ------------------------------------------------------------------ lerobot-train on a saved tokenizer of any kind
TINY_POLICY_FLAGS = ["--policy.n_action_steps=6", "--policy.dim_model=32", "--policy.n_layers=1", "--policy.n_heads=2",
                     "--policy.dim_feedforward=64", "--policy.device=cpu", "--policy.push_to_hub=false",
                     "--policy.scheduler_warmup_steps=2"]


def lerobot_train_on_tokenizer(tokenizer_dir, dataset: tuple[str, object], out, kind: str):
    """`lerobot-train --policy.type=baat` for 4 steps on a saved tokenizer; checks the run trained the AR policy and
    that the checkpoint's policy and tokenizer configs record `kind`. Returns the checkpoint's pretrained_model dir."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    repo_id, root = dataset
    cmd = [str(Path(sys.executable).parent / "lerobot-train"), "--policy.type=baat", *TINY_POLICY_FLAGS,
           f"--policy.tokenizer_path={tokenizer_dir}", f"--dataset.repo_id={repo_id}", f"--dataset.root={root}",
           "--batch_size=16", "--num_workers=0", "--steps=4", "--save_freq=4", "--log_freq=2", f"--output_dir={out}"]
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "OMP_NUM_THREADS": "1", "TOKENIZERS_PARALLELISM": "false"}
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, (proc.stdout + proc.stderr)[-4000:]
    assert "ar_loss" in proc.stdout + proc.stderr
    model = Path(out) / "checkpoints" / "000004" / "pretrained_model"
    assert json.loads((model / "config.json").read_text())["tokenizer"]["type"] == kind
    assert json.loads((model / "tokenizer" / "config.json").read_text())["config"]["type"] == kind
    return model


def reload_and_act(model_dir, horizon: int, action_dim: int):
    """Reload a trained policy with its processors from disk, predict one chunk, then run `select_action` past one
    replanning: checks shapes, finiteness and that the greedy chunk is executed in order. Returns
    (policy, chunk (1, H, D) in raw units)."""
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_baat.policy.modeling_baat import BAATPolicy

    policy = BAATPolicy.from_pretrained(model_dir)
    pre, post = make_pre_post_processors(policy.config, pretrained_path=str(model_dir))
    obs = {"observation.state": torch.randn(4), "observation.environment_state": torch.randn(6), "task": "reach"}
    chunk = policy.predict_action_chunk(pre(obs))  # what LeRobot's async server calls
    assert chunk.shape == (1, horizon, action_dim) and torch.isfinite(chunk).all()
    policy.reset()
    actions = [post(policy.select_action(pre(obs))) for _ in range(7)]  # replans after n_action_steps=6
    assert all(a.shape == (1, action_dim) for a in actions)
    assert torch.equal(torch.cat(actions[:6]), chunk[0, :6])  # greedy: the same chunk, executed in order
    return policy, chunk
