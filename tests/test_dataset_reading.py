"""LeRobot 0.6.1's windowed reads through `lerobot_baat.dataset_reading`: the same tensors as LeRobot's own read,
on state and image columns, episode subsets and reloaded datasets, installed by importing the plugin."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import torch
from lerobot.datasets import LeRobotDataset
from lerobot.datasets.dataset_reader import DatasetReader

import lerobot_baat  # noqa: F401  (installs the patch)
from lerobot_baat.dataset_reading import lerobots_own_read, query_columns

CAM = "observation.image"


@pytest.fixture(scope="module")
def image_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("datasets") / "images"
    features = {
        CAM: {"dtype": "image", "shape": (12, 12, 3), "names": ["height", "width", "channels"]},
        "observation.state": {"dtype": "float32", "shape": (4,), "names": None},
        "action": {"dtype": "float32", "shape": (4,), "names": None},
    }
    ds = LeRobotDataset.create(repo_id="local/images", fps=10, features=features, root=root, use_videos=False)
    rng = np.random.default_rng(0)
    for _ in range(4):
        for _ in range(int(rng.integers(6, 10))):
            ds.add_frame({
                CAM: rng.integers(0, 256, (12, 12, 3), dtype=np.uint8),
                "observation.state": rng.normal(size=4).astype(np.float32),
                "action": rng.normal(size=4).astype(np.float32),
                "task": "t",
            })
        ds.save_episode()
    ds.finalize()
    return "local/images", str(root)


def _open(repo_id, root, keys, episodes=None):
    window = {"action": [i / 10 for i in range(-1, 5)]} | {k: [-0.1, 0.0] for k in keys}
    return LeRobotDataset(repo_id, root=root, delta_timestamps=window, episodes=episodes)


def _lerobots_item(ds, idx):
    """`ds[idx]` read with LeRobot's own `_query_hf_dataset`."""
    with lerobots_own_read():
        return ds[idx]


def _assert_same_items(ds, indices):
    for idx in indices:
        ours, theirs = ds[idx], _lerobots_item(ds, idx)
        assert ours.keys() == theirs.keys()
        for key, value in theirs.items():
            if isinstance(value, torch.Tensor):
                assert ours[key].dtype == value.dtype and torch.equal(ours[key], value), (idx, key)
            else:
                assert ours[key] == value, (idx, key)


def test_the_plugin_reads_windows_one_column_at_a_time():
    assert DatasetReader._query_hf_dataset.reads_one_column
    with lerobots_own_read():  # what the equality tests below compare against
        assert not getattr(DatasetReader._query_hf_dataset, "reads_one_column", False)
    assert DatasetReader._query_hf_dataset.reads_one_column


@pytest.mark.parametrize("episodes", [None, [1, 3]], ids=["all", "subset"])
def test_windows_equal_lerobots_on_image_and_state_columns(image_dataset, episodes):
    """Every window (padded at both episode ends too), frame and state, equal to LeRobot's read; with an episode
    subset the rows are the subset's (`_absolute_to_relative_idx`)."""
    ds = _open(*image_dataset, keys=[CAM, "observation.state"], episodes=episodes)
    _assert_same_items(ds, range(len(ds)))


def test_windows_follow_a_reloaded_dataset(tiny_dataset):
    """A reader whose `hf_dataset` is reloaded with other episodes reads the new rows, not a stale view's."""
    ds = _open(*tiny_dataset, keys=["observation.state"], episodes=[0, 1])
    _assert_same_items(ds, [0, 5])
    ds.reader.episodes = [4, 5]
    ds.episodes = [4, 5]
    ds.reader.load_and_activate()
    _assert_same_items(ds, [0, 5, len(ds) - 1])


def test_query_columns_skips_video_keys(tiny_dataset, monkeypatch):
    """The video decoder reads video keys; `hf_dataset` has no column for them."""
    reader = _open(*tiny_dataset, keys=[]).reader
    monkeypatch.setattr(type(reader._meta), "video_keys", property(lambda self: ["action"]))
    assert list(query_columns(reader, {"action": [0, 1], "observation.state": [0]})) == ["observation.state"]


@pytest.mark.parametrize("order", ["plugin first", "reader first"])
def test_importing_the_plugin_installs_the_read_in_either_order(order):
    """As `lerobot-eval` (plugin, then the reader on use) and `lerobot-train` (the reader, then the plugin) do."""
    imports = ["import lerobot_baat", "from lerobot.datasets.dataset_reader import DatasetReader"]
    code = "; ".join(imports if order == "plugin first" else imports[::-1])
    code += "; assert DatasetReader._query_hf_dataset.reads_one_column"
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_a_reader_unpickled_where_the_plugin_was_never_imported_reads_one_column(image_dataset, tmp_path):
    """What a DataLoader worker spawned by lerobot-train does: unpickle the dataset, nothing imported before."""
    import pickle

    ds = _open(*image_dataset, keys=[CAM])
    expected = _lerobots_item(ds, 3)
    (tmp_path / "ds.pkl").write_bytes(pickle.dumps(ds))
    torch.save(expected[CAM], tmp_path / "frames.pt")
    code = (
        "import pickle, sys, torch\n"
        "ds = pickle.loads(open(sys.argv[1], 'rb').read())\n"
        "from lerobot.datasets.dataset_reader import DatasetReader\n"
        "assert 'lerobot_baat' in sys.modules and DatasetReader._query_hf_dataset.reads_one_column\n"
        "assert torch.equal(ds[3]['observation.image'], torch.load(sys.argv[2]))\n"
    )
    subprocess.run([sys.executable, "-c", code, str(tmp_path / "ds.pkl"), str(tmp_path / "frames.pt")],
                   check=True, timeout=120)
