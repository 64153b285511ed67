"""The action tokenizer (paper §III-A..C): raw action chunks <-> integer labels, and its training CLI.

Imports point one way: nothing here imports the policy or the benchmark.

- `config`: `TokenizerConfig`, a choice registry with one config per type (`BAATTokenizerConfig`, `OATTokenizerConfig`,
  `BinTokenizerConfig`, `FastTokenizerConfig`), each with only its own fields.
- `base`: `ActionTokenizer`, what every kind shares (normalization, checks, artifact on disk / hub).
- `baat_tokenizer`: `BAATTokenizer` (kind "baat") and the objective, eq. (6) = reconstruction + lambda * alignment.
- `bin_tokenizer`: `BinTokenizer` (kind "bin"), the per-dim uniform bins baseline.
- `fast_tokenizer`: `FastTokenizer` (kind "fast"), DCT + BPE, fitted offline (needs `tokenizers` to fit or use).
- `oat_tokenizer`: `OATTokenizer` (kind "oat"), `BAATTokenizer` under OAT's recipe (ordered slots, nested dropout).
- `encoder`, `fsq`, `decoder/`: the encoder, finite scalar quantization, the history-conditioned decoders.
- `soft_dtw`, `alignment`: the Soft-DTW cost (fast kernel + readable reference) and the pair selection / loss.
- `chunks`, `metrics`, `schedule`, `layers`: action windows from episodes, held-out metrics, the LR factor,
  shared layers.
- `train`: `lerobot-baat-train-tokenizer`.
"""

from lerobot_baat.tokenizer.baat_tokenizer import BAATTokenizer
from lerobot_baat.tokenizer.base import ActionTokenizer
from lerobot_baat.tokenizer.bin_tokenizer import BinTokenizer
from lerobot_baat.tokenizer.config import (
    BAATTokenizerConfig,
    BinTokenizerConfig,
    FastTokenizerConfig,
    OATTokenizerConfig,
    TokenizerConfig,
)
from lerobot_baat.tokenizer.fsq import FSQ
from lerobot_baat.tokenizer.oat_tokenizer import OATTokenizer

__all__ = [
    "FSQ", "ActionTokenizer", "BAATTokenizer", "BAATTokenizerConfig", "BinTokenizer", "BinTokenizerConfig",
    "FastTokenizerConfig", "OATTokenizer", "OATTokenizerConfig", "TokenizerConfig",
]
