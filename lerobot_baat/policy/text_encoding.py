"""Offline task-string encoder: hashed word unigrams and character n-grams, mean-pooled.

No tokenizer or pretrained model is downloaded. A string is lowercased and split into words
(`\\w+` runs); its features are each word ("w:<word>") and each character n-gram of each word padded
with boundary marks ("c:<n-gram>" over "#word#"). Features are hashed into `num_buckets` buckets with
zlib.crc32, which is stable across processes and platforms (unlike Python's salted `hash()`). The bag
of bucket embeddings is averaged (nn.EmbeddingBag, mode="mean") and layer-normalized. A string with no
word characters (e.g. "") maps to one dedicated extra bucket.
"""

from __future__ import annotations

import functools
import logging
import re
import zlib

import torch
from torch import Tensor, nn

logger = logging.getLogger(__name__)

_WORD = re.compile(r"\w+")


@functools.lru_cache(maxsize=4096)
def hashed_bucket_ids(text: str, num_buckets: int, ngram: int) -> tuple[int, ...]:
    """Bucket ids in [0, num_buckets) of the features of `text`; () if it has no word characters.

    Deterministic: depends only on the arguments, never on PYTHONHASHSEED or the process.
    """
    ids = []
    for word in _WORD.findall(text.lower()):
        ids.append(zlib.crc32(f"w:{word}".encode()) % num_buckets)
        padded = f"#{word}#"
        for i in range(max(1, len(padded) - ngram + 1)):
            ids.append(zlib.crc32(f"c:{padded[i : i + ngram]}".encode()) % num_buckets)
    return tuple(ids)


class HashedTextEncoder(nn.Module):
    """Task strings -> (B, d_model) embeddings, deterministic and download-free.

    Args:
        d_model: output dimension.
        num_buckets: hash buckets for word and character n-gram features (one more bucket is added
            for strings without any word character, e.g. "").
        ngram: character n-gram length.
    """

    def __init__(self, d_model: int, num_buckets: int = 4096, ngram: int = 3):
        super().__init__()
        if num_buckets < 1:
            raise ValueError(f"num_buckets must be >= 1, got num_buckets={num_buckets}")
        if ngram < 1:
            raise ValueError(f"ngram must be >= 1, got ngram={ngram}")
        self.d_model = d_model
        self.num_buckets = num_buckets
        self.ngram = ngram
        self.empty_bucket = num_buckets  # the dedicated bucket of feature-less strings
        self.embedding = nn.EmbeddingBag(num_buckets + 1, d_model, mode="mean")
        self.norm = nn.LayerNorm(d_model)
        self._bag_cache: dict = {}

    def bucket_ids(self, text: str) -> list[int]:
        """The bucket ids that `text` is pooled over (the empty bucket if it has no features)."""
        return list(hashed_bucket_ids(text, self.num_buckets, self.ngram)) or [self.empty_bucket]

    def forward(self, texts: list[str]) -> Tensor:
        """
        Args:
            texts: B strings.
        Returns:
            (B, d_model) layer-normalized mean of the strings' bucket embeddings.
        """
        if isinstance(texts, str) or not all(isinstance(t, str) for t in texts):
            raise ValueError(f"texts must be a list of str, got {type(texts).__name__}: {texts!r:.200}")
        if len(texts) == 0:
            raise ValueError("texts must contain at least one string, got an empty list")
        flat, offsets = self._bags(tuple(texts), self.embedding.weight.device)
        return self.norm(self.embedding(flat, offsets))  # (B, d_model)

    def _bags(self, texts: tuple[str, ...], device: torch.device) -> tuple[Tensor, Tensor]:
        """EmbeddingBag's (flat ids (N,), offsets (B,)) of `texts` on `device`. Kept for the last batches seen:
        an episode asks for the same strings at every control step, and building the two index tensors
        costs about as much as the lookup."""
        key = (texts, device)
        bags = self._bag_cache.get(key)
        if bags is None:
            ids = [self.bucket_ids(t) for t in texts]
            flat = torch.tensor([i for bag in ids for i in bag], dtype=torch.long, device=device)  # (N,)
            lengths = torch.tensor([0] + [len(bag) for bag in ids[:-1]], dtype=torch.long)
            if len(self._bag_cache) >= 64:  # training batches rarely repeat: keep only a few
                self._bag_cache.clear()
            bags = self._bag_cache[key] = (flat, lengths.cumsum(0).to(device))  # (N,), (B,)
        return bags
