"""LeRobot 0.6.1's windowed reads, one column at a time.

`DatasetReader._query_hf_dataset` reads a key's window (e.g. the 21 actions of a BAAT sample) as
`hf_dataset[key][rows]`. On LeRobot 0.6.1 with `datasets` 4 that formats the whole rows and then keeps one
column, so every other column of every row of the window is converted too: on an image dataset the frames of
all 21 rows are decoded and thrown away, and a sample costs several times what its columns do
(`scripts/benchmark_dataset_reading.py`; docs/benchmarks.md has the rows). Upstream LeRobot reads the column
alone (huggingface/lerobot#4392). `patch_dataset_reader` gives 0.6.x the same read: each key's rows are taken
from a one-column view of `hf_dataset`, kept on the reader while its `hf_dataset` stays the same object; a
reader unpickled in a spawned DataLoader worker patches its class there (`rebuild_reader`). The tensors
returned are the same (`tests/test_dataset_reading.py`), for every policy of the process, so `lerobot-train`
loads samples faster whatever it trains; other LeRobot versions are left as they are.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from contextlib import contextmanager

import torch

from lerobot_baat.post_import import when_imported

logger = logging.getLogger(__name__)

# The LeRobot versions whose reader formats whole rows (0.6.1 measured; the upstream fix came after it).
PATCHED_VERSIONS = ("0.6.",)


def query_columns(reader, query_indices: dict[str, list[int]]) -> dict[str, torch.Tensor]:
    """`DatasetReader._query_hf_dataset`, each key's rows read from a one-column view of `hf_dataset`.

    `query_indices` maps a key to absolute frame indices; video keys are skipped (the video decoder reads
    them), as LeRobot does.
    """
    views = reader.__dict__.setdefault("_column_views", {})
    result: dict[str, torch.Tensor] = {}
    for key, q_idx in query_indices.items():
        if key in reader._meta.video_keys:
            continue
        rows = (
            q_idx
            if reader._absolute_to_relative_idx is None
            else [reader._absolute_to_relative_idx[idx] for idx in q_idx]
        )
        source, view = views.get(key, (None, None))
        if source is not reader.hf_dataset:  # a new or reloaded dataset: its own view
            view = reader.hf_dataset.select_columns([key])
            views[key] = (reader.hf_dataset, view)
        result[key] = torch.stack(view[rows][key])
    return result


def rebuild_reader(reader_class, state: dict):
    """Unpickles a `DatasetReader`: importing this module (as unpickling this function does) patches its class in
    a process that never imported the plugin, such as a DataLoader worker spawned by `lerobot-train`."""
    reader = reader_class.__new__(reader_class)
    reader.__dict__.update(state)
    return reader


def _reduce_reader(self):
    state = {k: v for k, v in self.__dict__.items() if k != "_column_views"}  # views are remade on first use
    return rebuild_reader, (type(self), state)


def patch_dataset_reader(dataset_reader_module) -> None:
    """Route LeRobot 0.6.x's `DatasetReader._query_hf_dataset` through `query_columns` (no-op twice or elsewhere)."""
    import lerobot

    reader_class = dataset_reader_module.DatasetReader
    if getattr(reader_class._query_hf_dataset, "reads_one_column", False):
        return
    if not lerobot.__version__.startswith(PATCHED_VERSIONS):
        logger.debug("LeRobot %s: its dataset reader is left as it is", lerobot.__version__)
        return

    def _query_hf_dataset(self, query_indices: dict[str, list[int]]) -> dict:
        return query_columns(self, query_indices)

    _query_hf_dataset.reads_one_column = True
    _query_hf_dataset.lerobot_original = reader_class._query_hf_dataset  # for `lerobots_own_read`
    _query_hf_dataset.__doc__ = query_columns.__doc__
    reader_class._query_hf_dataset = _query_hf_dataset
    # LeRobot's DataLoader workers are spawned (`--dataloader_multiprocessing_context`, default "spawn"): they
    # unpickle the dataset without importing the plugin, so the reader pickles as a call to `rebuild_reader`.
    reader_class.__reduce__ = _reduce_reader


@contextmanager
def lerobots_own_read() -> Iterator[None]:
    """Within it, `DatasetReader` reads as LeRobot 0.6.x itself does (to compare the two reads, tensors or time)."""
    from lerobot.datasets.dataset_reader import DatasetReader

    patched = DatasetReader._query_hf_dataset
    DatasetReader._query_hf_dataset = patched.lerobot_original
    try:
        yield
    finally:
        DatasetReader._query_hf_dataset = patched


def install() -> None:
    """Patch LeRobot's dataset reader now if it is imported, else on its import (importing it costs ~1 s)."""
    when_imported("lerobot.datasets.dataset_reader", patch_dataset_reader)


install()
