"""DDPM corruption with the squared-cosine schedule, x0-prediction, deterministic DDIM sampling (the paper's
decoder).

Schedule, timesteps and update are diffusers' `DDIMScheduler(beta_schedule="squaredcos_cap_v2",
prediction_type="sample", timestep_spacing="trailing", clip_sample=False, set_alpha_to_one=True)`, LeRobot's
Diffusion Policy's sampler, to 1e-6 (tests/test_decoder.py pins them when diffusers is installed). They are
written out rather than imported because they are not the same everywhere: with T not a multiple of the step
count, DDIMScheduler steps to t - T // N, off its own timestep list, where this sampler steps to the next listed
timestep; its float32 cumulative product differs from the float64 one here (so saved tokenizers would decode
differently); and diffusers is not a core dependency (importing it adds ~3 s).
"""

from __future__ import annotations

import torch
from torch import Tensor

from lerobot_baat.tokenizer.decoder.base import ChunkDecoder
from lerobot_baat.tokenizer.decoder.functional import _randint, _randn, blend_prefix, cosine_alpha_bar


class DiffusionChunkDecoder(ChunkDecoder):
    """DDPM corruption with a cosine schedule, x0-prediction, deterministic DDIM (eta = 0) sampling."""

    kind = "diffusion"

    def __init__(self, *, num_train_timesteps: int, **kwargs):
        super().__init__(**kwargs)
        if not isinstance(num_train_timesteps, int) or num_train_timesteps < 2:
            raise ValueError(
                f"DiffusionChunkDecoder expects num_train_timesteps to be an integer >= 2, "
                f"got num_train_timesteps={num_train_timesteps!r}"
            )
        if self.num_inference_steps > num_train_timesteps:
            raise ValueError(
                "DiffusionChunkDecoder expects num_inference_steps <= num_train_timesteps="
                f"{num_train_timesteps}, got num_inference_steps={self.num_inference_steps}"
            )
        self.num_train_timesteps = num_train_timesteps
        self.register_buffer("alpha_bar", cosine_alpha_bar(num_train_timesteps), persistent=False)  # (T,)

    def _noise_level(self, t: Tensor) -> Tensor:
        return t.float() / self.num_train_timesteps

    def _corrupt_uniform(self, clean, generator=None):
        b = clean.shape[0]
        t = _randint(self.num_train_timesteps, b, generator, clean)  # (B,)
        eps = _randn(clean.shape, generator, clean)  # (B, H, D)
        ab = self.alpha_bar[t].to(clean.dtype)[:, None, None]  # (B, 1, 1)
        return ab.sqrt() * clean + (1 - ab).sqrt() * eps, t

    def code_only_start(self, batch, like):
        # DDIM's first step is T-1 (trailing spacing) from x_T = 0.
        t = torch.full((batch,), self.num_train_timesteps - 1, dtype=torch.long, device=like.device)
        return like.new_zeros(batch, self.horizon, self.action_dim), t

    def _check_num_steps(self, num_steps: int) -> None:
        super()._check_num_steps(num_steps)
        if num_steps > self.num_train_timesteps:
            raise ValueError(
                f"DiffusionChunkDecoder expects num_steps <= num_train_timesteps={self.num_train_timesteps}, "
                f"got num_steps={num_steps}"
            )

    def ddim_timesteps(self, num_steps: int) -> list[int]:
        """Descending steps with "trailing" spacing (Lin et al. 2024, arXiv 2305.08891): the first is T-1,
        where alpha_bar ~ 0, so starting from x_T = 0 (the noise mean) matches training."""
        step = self.num_train_timesteps / num_steps
        return [round(self.num_train_timesteps - k * step) - 1 for k in range(num_steps)]

    def _sample(self, z_q, history, history_mask, num_steps, generator, prefix=None, weights=None):
        x = self._initial_sample(z_q, generator)  # (B, H, D)
        steps = self.ddim_timesteps(num_steps)
        for i, t in enumerate(steps):
            t_batch = torch.full((z_q.shape[0],), t, dtype=torch.long, device=z_q.device)
            x0 = self.predict_clean(x, t_batch, z_q, history, history_mask)  # (B, H, D)
            # Inpainting: the clean estimate's prefix rows are replaced before the DDIM update, and eps is
            # the one this blended estimate implies, so a weight-1 row of the next input is exactly
            # sqrt(ab') prefix + sqrt(1 - ab') eps_T, the prefix noised to the next level with the
            # sampler's own initial noise (eps_T = (x_T - sqrt(ab_T) prefix) / sqrt(1 - ab_T)).
            x0 = blend_prefix(x0, prefix, weights)
            if i + 1 < len(steps):
                ab, ab_prev = self.alpha_bar[t], self.alpha_bar[steps[i + 1]]
                eps = (x - ab.sqrt() * x0) / (1 - ab).sqrt()
                x = ab_prev.sqrt() * x0 + (1 - ab_prev).sqrt() * eps
        # The last step goes to alpha_bar = 1, where DDIM returns the clean prediction itself.
        return x0

