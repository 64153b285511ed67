"""The single-pass (`transformer`) decoder: no noise, no timestep, one deterministic pass."""

from __future__ import annotations

from lerobot_baat.tokenizer.decoder.base import ChunkDecoder
from lerobot_baat.tokenizer.decoder.functional import blend_prefix


class TransformerChunkDecoder(ChunkDecoder):
    """Deterministic single pass: no noisy input, no timestep; predicts A directly."""

    kind = "transformer"
    noisy_input = False
    timestep_conditioned = False

    def corrupt(self, clean, generator=None):
        return None, None  # no noise: every pass is already code-only

    def _sample(self, z_q, history, history_mask, num_steps, generator, prefix=None, weights=None):
        # One pass; num_steps and generator do not apply. No sampler to steer: real-time chunking blends
        # the one prediction with the prefix (weight-1 rows replaced, soft rows cross-faded, weight-0 rows
        # exactly the un-steered prediction, since the network never sees the prefix).
        return blend_prefix(self.predict_clean(None, None, z_q, history, history_mask), prefix, weights)

