"""The single-pass (`transformer`) decoder: no noise, no timestep, one deterministic pass."""

from __future__ import annotations

from lerobot_baat.tokenizer.decoder.base import ChunkDecoder


class TransformerChunkDecoder(ChunkDecoder):
    """Deterministic single pass: no noisy input, no timestep; predicts A directly."""

    kind = "transformer"
    noisy_input = False
    timestep_conditioned = False

    def corrupt(self, clean, generator=None):
        return None, None  # no noise: every pass is already code-only

    def _sample(self, z_q, history, history_mask, num_steps, generator):
        # One pass; num_steps and generator do not apply.
        return self.predict_clean(None, None, z_q, history, history_mask)

