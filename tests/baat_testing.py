"""Helpers shared by the tests (importable as `baat_testing`: tests/ is on sys.path under pytest)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np

STATE_DIM, ENV_DIM, ACTION_DIM = 4, 6, 4
TASKS = ("reach the red target", "push the block left")


def synthetic_episode(rng: np.random.Generator, length: int, task_id: int) -> dict[str, np.ndarray]:
    """A smooth reaching-like motion: actions are velocity commands, state integrates them."""
    t = np.linspace(0, 1, length)
    speed = rng.uniform(0.7, 1.3)
    phase = rng.uniform(0, 2 * np.pi)
    xyz = np.stack([np.sin(2 * np.pi * speed * t + phase + k) for k in range(3)], axis=1)
    if task_id == 1:
        xyz[:, 0] *= -1
    grip = np.where(t > 0.5, 1.0, -1.0)[:, None]
    action = np.concatenate([xyz, grip], axis=1).astype(np.float32)  # (T, 4)
    state = np.concatenate([np.cumsum(xyz, axis=0) * 0.05, grip], axis=1).astype(np.float32)
    env = np.concatenate([state, np.full((length, 2), task_id, dtype=np.float32)], axis=1)
    return {"action": action, "observation.state": state, "observation.environment_state": env.astype(np.float32)}


def make_dataset(root, repo_id="local/baat_tiny", num_episodes=6, lengths=(40, 60), seed=0, corrupt=None):
    """Write a LeRobotDataset v3 to `root` (must not exist). `corrupt(ep, frames)` may edit frames."""
    from lerobot.datasets import LeRobotDataset

    features = {
        "observation.state": {"dtype": "float32", "shape": (STATE_DIM,), "names": None},
        "observation.environment_state": {"dtype": "float32", "shape": (ENV_DIM,), "names": None},
        "action": {"dtype": "float32", "shape": (ACTION_DIM,), "names": None},
    }
    ds = LeRobotDataset.create(repo_id=repo_id, fps=10, features=features, root=root, use_videos=False)
    rng = np.random.default_rng(seed)
    for ep in range(num_episodes):
        length = int(rng.integers(lengths[0], lengths[1] + 1))
        task_id = ep % len(TASKS)
        frames = synthetic_episode(rng, length, task_id)
        if corrupt is not None:
            corrupt(ep, frames)
        for i in range(length):
            ds.add_frame({k: v[i] for k, v in frames.items()} | {"task": TASKS[task_id]})
        ds.save_episode()
    ds.finalize()
    return repo_id, str(root)


def tiny_tokenizer_config(type: str = "baat", **overrides):
    """A tiny tokenizer config of `type`: the sizes below that the type has, then `overrides`."""
    import dataclasses

    from lerobot_baat.tokenizer.config import TokenizerConfig

    klass = TokenizerConfig.get_choice_class(type)
    values = dict(
        horizon=8, num_slots=4, dim_model=32, n_encoder_layers=1, n_decoder_layers=1, n_heads=2,
        dim_feedforward=64, dropout=0.0, num_train_timesteps=20, num_inference_steps=4,
        num_pairs=8, matching_increments=False,
    )
    fields = {f.name for f in dataclasses.fields(klass)}
    return klass(**{**{k: v for k, v in values.items() if k in fields}, **overrides})


SCRIPTS_DIR = Path(__file__).resolve().parent.parent / "scripts"


def load_script(name: str):
    """Import ``scripts/<name>.py`` as a module (scripts/ is not a package; its scripts import each other)."""
    if str(SCRIPTS_DIR) not in sys.path:
        sys.path.insert(0, str(SCRIPTS_DIR))
    spec = importlib.util.spec_from_file_location(name, SCRIPTS_DIR / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses resolve annotations through sys.modules
    spec.loader.exec_module(module)
    return module


def record_reach_demos(root, repo_id: str):
    """One scripted reach-v3 demonstration recorded from seed 2000 (seeds 2000.. are the recorder's)."""
    from lerobot_baat.benchmark.record_metaworld import parse_args, record_metaworld

    record_metaworld(parse_args(["--tasks=reach-v3", "--episodes_per_task=1", f"--root={root}", "--seed=2000",
                                 f"--repo_id={repo_id}"]))
    return root
