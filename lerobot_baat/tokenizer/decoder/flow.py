"""Rectified flow / flow matching decoder: x0-prediction, Euler integration."""

from __future__ import annotations

import torch
from torch import Tensor

from lerobot_baat.tokenizer.decoder.base import ChunkDecoder
from lerobot_baat.tokenizer.decoder.functional import _rand, _randn, blend_prefix


class FlowChunkDecoder(ChunkDecoder):
    """Rectified flow: x_s = (1 - s) noise + s A, x0-prediction, Euler integration from s = 0 to 1."""

    kind = "flow"

    def _noise_level(self, t: Tensor) -> Tensor:
        return 1.0 - t.float()

    def code_only_start(self, batch, like):
        # Euler starts at s = 0 from x = 0.
        return like.new_zeros(batch, self.horizon, self.action_dim), like.new_zeros(batch)

    def _corrupt_uniform(self, clean, generator=None):
        s = _rand(clean.shape[0], generator, clean)  # (B,) uniform in [0, 1)
        noise = _randn(clean.shape, generator, clean)  # (B, H, D)
        s3 = s.to(clean.dtype)[:, None, None]
        return (1 - s3) * noise + s3 * clean, s

    def _sample(self, z_q, history, history_mask, num_steps, generator, prefix=None, weights=None):
        x = self._initial_sample(z_q, generator)  # (B, H, D) at s = 0
        ds = 1.0 / num_steps
        for k in range(num_steps):
            s = k * ds
            s_batch = torch.full((z_q.shape[0],), s, device=z_q.device)
            x0 = self.predict_clean(x, s_batch, z_q, history, history_mask)  # (B, H, D)
            # Inpainting: with the clean estimate's weight-1 rows replaced by the prefix, the Euler step
            # keeps them on the straight path x_s = (1 - s) x_0 + s prefix (x_0 the initial sample).
            x0 = blend_prefix(x0, prefix, weights)
            # Velocity dx/ds = A - noise, with noise = (x - s A^) / (1 - s); s < 1 at every step. The last
            # step (s = 1 - ds) lands exactly on A^.
            velocity = (x0 - x) / (1.0 - s)
            x = x + ds * velocity
        return x

