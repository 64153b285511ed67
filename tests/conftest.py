"""Shared fixtures: a tiny local LeRobotDataset and tiny BAAT configs (CPU, seconds)."""

from __future__ import annotations

import os
import random

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest
import torch
from baat_testing import make_dataset

# Tiny models are dominated by per-op overhead: one thread is faster and immune to oversubscription.
torch.set_num_threads(1)


@pytest.fixture(autouse=True)
def _seed():
    random.seed(0)
    np.random.seed(0)
    torch.manual_seed(0)


@pytest.fixture(scope="session", autouse=True)
def _lerobot_home(tmp_path_factory):
    home = tmp_path_factory.mktemp("hf_lerobot_home")
    os.environ["HF_LEROBOT_HOME"] = str(home)
    from lerobot.utils import constants

    constants.HF_LEROBOT_HOME = home
    yield home


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("datasets") / "baat_tiny"
    return make_dataset(root)
