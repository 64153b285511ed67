"""BinTokenizer: per-dimension uniform binning of every action of the chunk (`type="bin"`).

The paper's "Bin" baseline, after RT-1 / RT-2 (Brohan et al., arXiv 2212.06817 and 2307.15818): each of
the D dims of each of the H actions of a chunk is quantized on its own into one of K = `num_bins` uniform
bins over a per-dim range fitted on the dataset's actions (`normalization`: the 1st..99th percentiles by
default, or min..max). Values outside the range fall into the end bins (clipped). This is exactly the
factorized AR policy's label layout: L = H slots (one per time step) x M = D factors (one per dim), with
levels (K,) * D.

In normalized units u = (a - loc) / scale the range is [-1, 1] (loc = (lo + hi) / 2, scale = (hi - lo) / 2,
the shared normalization buffers), bin k covers [-1 + 2k/K, -1 + 2(k+1)/K) and decodes to its centre
-1 + (2k + 1)/K. An in-range action therefore decodes within half a bin, scale / K = (hi - lo) / (2K), in
raw units. Decoding has no history: the history arguments are checked and unused. Nothing is trained:
the only state is the range, fitted by `lerobot-baat-train-tokenizer` or from the dataset statistics.
"""

from __future__ import annotations

import torch
from torch import Tensor

from lerobot_baat.tokenizer.base import ActionTokenizer
from lerobot_baat.tokenizer.config import BinTokenizerConfig


class BinTokenizer(ActionTokenizer, config_class=BinTokenizerConfig):
    """Action chunk (B, H, D) in raw units <-> bin labels (B, H, D), labels in [0, num_bins)."""

    card_title = "Bin action tokenizer"
    supports_prefix = True  # no decoder to steer: the bin centres are blended with the prefix

    def __init__(self, config: BinTokenizerConfig, action_loc: Tensor | None = None, action_scale: Tensor | None = None):
        super().__init__(config, action_loc, action_scale)
        self.num_bins = config.num_bins

    def quantize(self, actions_norm: Tensor) -> tuple[Tensor, Tensor]:
        """Normalized chunk (B, H, D) -> (bin centres (B, H, D) in [-1, 1], labels (B, H, D) int64)."""
        k = self.num_bins
        labels = torch.floor((actions_norm.float() + 1) * (k / 2)).clamp_(0, k - 1).long()
        return self.coords_from_labels(labels), labels

    def coords_from_labels(self, labels: Tensor) -> Tensor:
        """Labels (B, H, D) -> normalized bin centres (B, H, D); labels outside [0, num_bins) raise."""
        k = self.num_bins
        if labels.dtype.is_floating_point or labels.dtype == torch.bool:
            raise ValueError(f"bin labels must be an integer tensor, got dtype {labels.dtype}")
        bad = (labels < 0) | (labels >= k)
        if bad.any():
            dim = int(bad.nonzero()[0, -1])
            raise ValueError(
                f"bin label out of range for action dim {dim}: expected values in [0, num_bins={k}), got "
                f"min={int(labels[..., dim].min())} max={int(labels[..., dim].max())}"
            )
        return (2 * labels.float() + 1) / k - 1

    @torch.no_grad()
    def decode_coords(self, z_q: Tensor, history: Tensor | None = None, history_mask: Tensor | None = None,
                      num_steps: int | None = None, generator: torch.Generator | None = None,
                      prefix: Tensor | None = None, prefix_weights: Tensor | None = None) -> Tensor:
        """Bin centres (B, H, D) -> raw chunk (B, H, D). History, num_steps and generator are unused.

        `prefix` / `prefix_weights` (real-time chunking): nothing is sampled, so the centres are blended
        with the prefix, w * prefix + (1 - w) * centre per step (weight-0 steps are the centres exactly)."""
        b = z_q.shape[0]
        self.check_history(history, b)
        self.check_prefix(prefix, prefix_weights, b)
        return self.unnormalize(self.blend_prefix_once(z_q.float(), prefix, prefix_weights))

    def card_lines(self) -> list[str]:
        c = self.config
        return [
            "Per-dimension uniform bins (RT-2, the BAAT paper's Bin baseline): every action dim of every step",
            "of the chunk is one label. Load it with",
            "`lerobot_baat.tokenizer.base.ActionTokenizer.from_pretrained(<this repo or dir>)`, or train a",
            "BAAT policy on it with `lerobot-train --policy.type=baat --policy.tokenizer_path=<this repo or dir>`.",
            "",
            *super().card_lines(),
            f"- {c.num_bins} bins per dim over the `{c.normalization.value}` range (normalization.json: low, high)",
        ]
