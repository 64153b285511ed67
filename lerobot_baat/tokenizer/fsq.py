"""Finite Scalar Quantization (FSQ).

Mentzer et al., "Finite Scalar Quantization: VQ-VAE Made Simple", ICLR 2024 (arXiv 2309.15505).
BAAT uses it as the quantizer Q of eq. (1): each of the M scalars of a latent slot is bounded and
rounded to one of K_m levels, giving a categorical label c in [0, K_m) (the policy's target) and its
coordinate r(c) in [-1, 1] (what the alignment loss and the decoder see).

Written from the paper's definition. Two details follow the measured pitfalls in the project notes:
- even K_m: the bounded value is shifted by half a level so that rounding gives exactly K_m integers
  and z = 0 maps to coordinate 0 (the "atanh shift"); the coordinate grid is then asymmetric
  (K=8 gives {-1, -0.75, ..., 0.75}, no +1);
- labels are computed from integer level digits, never by truncating floats, and quantization runs
  in float32 with autocast disabled, so bf16/fp16 callers cannot produce out-of-range labels.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor, nn


def round_ste(x: Tensor) -> Tensor:
    """Round with a straight-through gradient (identity in the backward pass)."""
    return x + (x.round() - x).detach()


class FSQ(nn.Module):
    """Per-factor finite scalar quantizer.

    Args:
        levels: K_m, the number of levels of each of the M factors, e.g. (8, 5, 5, 5).
        eps: widens the tanh bound slightly so that the extreme levels are reachable.
    """

    def __init__(self, levels: tuple[int, ...] | list[int] = (8, 5, 5, 5), eps: float = 1e-3):
        super().__init__()
        levels = tuple(int(k) for k in levels)
        if len(levels) == 0 or any(k < 2 for k in levels):
            raise ValueError(f"FSQ levels must be a non-empty sequence of integers >= 2, got levels={levels}")
        self.levels = levels
        self.eps = eps
        lv = torch.tensor(levels, dtype=torch.float32)
        half_width = torch.floor(lv / 2)  # K // 2: label of coordinate 0
        half_l = (lv - 1) * (1 + eps) / 2
        offset = torch.where(lv % 2 == 0, 0.5, 0.0)
        shift = torch.atanh(offset / half_l)
        # Derived constants: recomputed from `levels`, so they are not saved in checkpoints.
        self.register_buffer("_levels", lv, persistent=False)
        self.register_buffer("_half_width", half_width, persistent=False)
        self.register_buffer("_half_l", half_l, persistent=False)
        self.register_buffer("_offset", offset, persistent=False)
        self.register_buffer("_shift", shift, persistent=False)

    @property
    def num_factors(self) -> int:
        """M, the number of scalar factors per latent slot."""
        return len(self.levels)

    @property
    def codebook_size(self) -> int:
        """Number of distinct slot codes, prod(K_m)."""
        return math.prod(self.levels)

    def _check_last_dim(self, x: Tensor, name: str) -> None:
        if x.shape[-1] != self.num_factors:
            raise ValueError(
                f"FSQ expects {name} with last dim M={self.num_factors} (levels={self.levels}), "
                f"got shape {tuple(x.shape)}"
            )

    def bound(self, z: Tensor) -> Tensor:
        """Squash z into (-K/2, K/2) so that rounding yields exactly K integer levels."""
        return torch.tanh(z + self._shift) * self._half_l - self._offset

    def forward(self, z: Tensor) -> tuple[Tensor, Tensor]:
        """Quantize.

        Args:
            z: (..., M) pre-quantization scalars.
        Returns:
            z_q: (..., M) coordinates r(labels) in [-1, 1], with straight-through gradients to z.
            labels: (..., M) int64, labels[..., m] in [0, K_m).
        """
        self._check_last_dim(z, "z")
        with torch.autocast(device_type=z.device.type, enabled=False):
            rounded = round_ste(self.bound(z.float()))  # (..., M) integers in [-K//2, K - K//2 - 1]
            z_q = rounded / self._half_width
            labels = (rounded.detach() + self._half_width).round().long()
        return z_q.to(z.dtype) if z.dtype != torch.float32 else z_q, labels

    def labels_to_coords(self, labels: Tensor) -> Tensor:
        """r(labels): (..., M) int in [0, K_m) -> (..., M) float32 coordinates, increasing in the label."""
        self._check_last_dim(labels, "labels")
        self.check_labels(labels)
        return (labels.float() - self._half_width) / self._half_width

    def coords_to_labels(self, z_q: Tensor) -> Tensor:
        """Exact inverse of `labels_to_coords` for coordinates on the FSQ grid."""
        self._check_last_dim(z_q, "z_q")
        labels = (z_q.float() * self._half_width + self._half_width).round().long()
        self.check_labels(labels)
        return labels

    def check_labels(self, labels: Tensor) -> None:
        """Raise a ValueError naming the factor if any label is outside [0, K_m)."""
        if labels.dtype.is_floating_point:
            raise ValueError(f"FSQ labels must be an integer tensor, got dtype {labels.dtype}")
        # One test over every factor (a control step's cost is per op); the message's loop runs on failure only.
        if labels.numel() and bool(((labels < 0) | (labels >= self._levels.to(labels.device))).any()):
            for m, k in enumerate(self.levels):
                lab = labels[..., m]
                if int(lab.min()) < 0 or int(lab.max()) >= k:
                    raise ValueError(
                        f"FSQ label out of range for factor m={m}: expected values in [0, {k}), "
                        f"got min={int(lab.min())} max={int(lab.max())}"
                    )
