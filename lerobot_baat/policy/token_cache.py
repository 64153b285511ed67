"""Offline tokenization (paper Section III-D: "tokenize expert chunks offline").

Every chunk of a dataset -- one per frame, padded past an episode's end exactly as LeRobot pads
(`action_is_pad`: the last action repeated) -- is encoded once per frozen tokenizer and kept as a table
of labels indexed by the dataset's global frame `index`. Training then looks labels up instead of
running the encoder on every batch.

Cache key (design note 4): the tokenizer's fingerprint (hash of its config and weights), the horizon,
and the dataset's identity (repo id, frame count and a hash of its action column). Retraining the
tokenizer or changing the data gives a new key, so a stale table is never used. Tables live in
`token_cache_dir` (default `$HF_LEROBOT_HOME/baat_token_cache`) as safetensors files.

`TokenLabeler` is the single place labels come from: a plain attribute of the policy (`policy.labeler`),
whose stage-2 `forward` looks up each sample's labels by its `index`. It is not a processor step:
LeRobot builds the processors from the config alone (`make_pre_post_processors`, and from their saved
JSON on resume), so a step could reach the policy's tokenizer, trained in the same run, only through
global state.
"""

from __future__ import annotations

import hashlib
import logging
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file
from torch import Tensor
from tqdm import tqdm

from lerobot_baat.tokenizer.chunks import EpisodeActions, load_episode_actions, padded_chunk_rows

# The batch key of a chunk's labels (B, L, M) when the caller brings its own (the policy's forward then
# uses them instead of the token cache's).
LABELS_KEY = "action.baat_labels"

logger = logging.getLogger(__name__)


def default_cache_dir() -> Path:
    from lerobot.utils.constants import HF_LEROBOT_HOME

    return Path(HF_LEROBOT_HOME) / "baat_token_cache"


def label_dtype(levels: tuple[int, ...]) -> torch.dtype:
    """The smallest stored dtype that holds labels in [0, max(levels)): uint8 up to 256 levels."""
    return torch.uint8 if max(levels) <= 256 else torch.int32


def dataset_identity(repo_id: str, data: EpisodeActions) -> str:
    h = hashlib.sha256()
    h.update(repo_id.encode())
    h.update(np.ascontiguousarray(data.actions).tobytes())
    h.update(np.ascontiguousarray(data.global_index).tobytes())
    h.update(np.ascontiguousarray(data.episode_index).tobytes())
    return h.hexdigest()[:16]


class OfflineTokenCache:
    """Labels (N, L, M) of every frame's chunk of one dataset under one tokenizer."""

    def __init__(self, labels: Tensor, global_index: Tensor, key: str):
        self.labels = labels  # (N, L, M) uint8 (int32 above 256 levels)
        self.key = key
        size = int(global_index.max()) + 1 if len(global_index) else 0
        self.row_of = torch.full((size,), -1, dtype=torch.long)
        self.row_of[global_index] = torch.arange(len(global_index))

    @classmethod
    def build(
        cls,
        tokenizer,
        repo_id: str,
        root: str | None,
        cache_dir: str | Path | None = None,
        batch_size: int = 512,
    ) -> OfflineTokenCache:
        """Load the table for (tokenizer, dataset) from the cache directory, or encode it and save it."""
        data = load_episode_actions(repo_id, root)
        d = tokenizer.config.action_dim
        if data.action_dim != d:
            raise ValueError(f"Dataset {repo_id!r} has action dim {data.action_dim}, the tokenizer expects {d}")
        key = f"{tokenizer.fingerprint()}-h{tokenizer.config.horizon}-{dataset_identity(repo_id, data)}"
        directory = Path(cache_dir) if cache_dir else default_cache_dir()
        path = directory / f"{key}.safetensors"
        global_index = torch.from_numpy(data.global_index)
        if path.is_file():
            stored = load_file(str(path))
            logger.info("Loaded offline BAAT labels from %s", path)
            return cls(stored["labels"], stored["global_index"], key)
        rows = torch.from_numpy(padded_chunk_rows(data, tokenizer.config.horizon))
        actions = torch.from_numpy(data.actions)
        device = tokenizer.action_loc.device
        dtype = label_dtype(tokenizer.config.levels)
        out = []
        t0 = time.perf_counter()
        for s in tqdm(range(0, len(rows), batch_size), desc="offline tokenization", leave=False):
            chunk = actions[rows[s : s + batch_size]].to(device)  # (b, H, D)
            out.append(tokenizer.encode(chunk).to(dtype).cpu())
        labels = torch.cat(out) if out else torch.zeros((0, tokenizer.config.num_slots, tokenizer.config.num_factors), dtype=dtype)
        logger.info("Encoded %d chunks in %.1f s", len(labels), time.perf_counter() - t0)
        directory.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=directory, suffix=".tmp")
        os.close(fd)
        save_file({"labels": labels.contiguous(), "global_index": global_index.contiguous()}, tmp)
        os.replace(tmp, path)
        return cls(labels, global_index, key)

    def lookup(self, index: Tensor) -> Tensor | None:
        """Labels (B, L, M) int64 of the chunks at these global frame indices; None if any is unknown."""
        idx = index.detach().long().cpu().reshape(-1)
        if len(idx) == 0 or int(idx.max()) >= len(self.row_of) or int(idx.min()) < 0:
            return None
        rows = self.row_of[idx]
        if (rows < 0).any():
            return None
        return self.labels[rows].long()


class TokenLabeler:
    """Labels for training chunks: from the offline table when one matches, else by encoding."""

    def __init__(self, tokenizer, cache_dir: str | None = None):
        self.tokenizer = tokenizer
        self.cache_dir = cache_dir
        self.cache: OfflineTokenCache | None = None
        self._cache_fingerprint: str | None = None
        self.active = False  # True once the tokenizer is frozen (stage 2)
        self.num_lookups = 0
        self.num_encoded = 0

    def activate(self, dataset_meta=None) -> None:
        """Freeze-time hook: build (or load) the offline table for this dataset and tokenizer."""
        self.active = True
        if dataset_meta is None:
            logger.warning("No dataset metadata: BAAT labels will be encoded on the fly for every batch")
            return
        fp = self.tokenizer.fingerprint()
        if self.cache is not None and self._cache_fingerprint == fp:
            return
        self.cache = OfflineTokenCache.build(
            self.tokenizer, dataset_meta.repo_id, str(dataset_meta.root), cache_dir=self.cache_dir
        )
        self._cache_fingerprint = fp

    def labels(self, chunk: Tensor, index: Tensor | None) -> Tensor:
        """chunk: (B, H, D) raw actions (padded as LeRobot pads); index: (B,) global frame indices."""
        if self.cache is not None and index is not None:
            found = self.cache.lookup(index)
            if found is not None:
                self.num_lookups += 1
                return found.to(chunk.device)
        self.num_encoded += 1
        return self.tokenizer.encode(chunk)
