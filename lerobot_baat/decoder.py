"""History-conditioned chunk decoder: quantized coordinates (and the previous action) -> action chunk.

BAAT paper, Sec. III-C (eqs. 4-6) and the decoder ablation (Sec. IV, "How does decoder choice affect
downstream control?"). The decoder models p(A_t | Z_q, a_{t-1}) and comes in three variants that share
one backbone (`ChunkDecoderBackbone`):

- "diffusion" (the paper's choice): DDPM forward corruption A~ = alpha_s A + sigma_s eps with the
  squared-cosine alpha-bar schedule (Nichol & Dhariwal 2021, arXiv 2102.09672), x0-prediction, and a
  deterministic DDIM sampler (Song et al. 2021, arXiv 2010.02502, eta = 0) started from x_T = 0.
- "flow": rectified flow / flow matching (Lipman et al. 2023, arXiv 2210.02747; Liu et al. 2023,
  arXiv 2209.03003), x_s = (1 - s) noise + s A with s in [0, 1] (s = 1 is clean), x0-prediction, Euler
  integration of the velocity derived from it.
- "transformer": one deterministic pass, queries are position embeddings only, no noise, no timestep.

Backbone: L condition tokens (z_q projected M -> d_model plus a slot position embedding) are attended to
by H query tokens (the current noisy chunk projected D -> d_model plus a step position embedding). A global
vector c = timestep embedding + history embedding drives FiLM (Perez et al. 2018, arXiv 1709.07871) after
the pre-norms of self-attention and MLP in every block. The output head gives r and the prediction is the
residual parameterisation of Sec. III-C, A^ = r + m * a_{t-1}, with m a fixed binary mask of "residual
dims" (the paper's arm joints); the other dims are absolute targets.

Written from the papers' definitions. The Euler loop is our own rather than
`lerobot.policies.common.flow_matching.euler_integrate`: importing that module imports all of
`lerobot.policies` (about 5 s), and it integrates in the reversed time convention (t = 1 is noise).

Notation: B batch, H horizon (chunk length), D action dim, L latent slots, M FSQ factors per slot.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence

import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor, nn

from lerobot_baat.layers import feed_forward

logger = logging.getLogger(__name__)

DECODER_KINDS = ("diffusion", "flow", "transformer")
REDUCTIONS = ("mean", "none")


# ---------------------------------------------------------------------------------------------------
# Stateless pieces: the eq. 5 loss, the noise schedule, the timestep embedding.


def masked_smooth_l1(
    pred: Tensor, target: Tensor, valid_mask: Tensor | None, beta: float, reduction: str = "mean"
) -> Tensor:
    """Eq. 5: per sample, sum_{h,d} M_hd rho(pred - target) / sum_{h,d} M_hd, rho = Smooth-L1(beta).

    Args:
        pred, target: (B, H, D).
        valid_mask: (B, H, D) bool (True = valid element) or None (all valid).
        reduction: "none" -> (B,) per-sample losses; "mean" -> the mean over samples that have at least
            one valid element (the expectation of eq. 5), 0 if none has.
    """
    rho = F.smooth_l1_loss(pred, target, reduction="none", beta=beta)  # (B, H, D)
    if valid_mask is None:
        per_sample = rho.flatten(1).mean(dim=1)  # (B,)
        has_valid = torch.ones_like(per_sample, dtype=torch.bool)
    else:
        m = valid_mask.to(rho.dtype)
        # where(), not rho * m: an invalid element may hold inf/NaN and 0 * NaN is NaN.
        num = torch.where(valid_mask, rho, torch.zeros_like(rho)).flatten(1).sum(dim=1)  # (B,)
        den = m.flatten(1).sum(dim=1)  # (B,)
        per_sample = num / den.clamp(min=1.0)
        has_valid = den > 0
    if reduction == "none":
        return per_sample
    return per_sample.sum() / has_valid.sum().clamp(min=1)


def cosine_alpha_bar(num_train_timesteps: int, s: float = 0.008, max_beta: float = 0.999) -> Tensor:
    """Squared-cosine cumulative signal rate alpha_bar_t, t = 0..T-1 (Nichol & Dhariwal 2021, eq. 17).

    beta_t = min(1 - f((t+1)/T) / f(t/T), max_beta) with f(u) = cos^2((u + s) / (1 + s) * pi / 2), and
    alpha_bar_t = prod_{i <= t} (1 - beta_i). The clip makes alpha_bar_{T-1} ~ 0 (pure noise) but not 0.
    Computed in float64, returned as float32 (T,).
    """
    u = torch.arange(num_train_timesteps + 1, dtype=torch.float64) / num_train_timesteps
    f = torch.cos((u + s) / (1 + s) * math.pi / 2) ** 2  # (T+1,)
    betas = (1 - f[1:] / f[:-1]).clamp(max=max_beta)  # (T,)
    return torch.cumprod(1 - betas, dim=0).float()


def sinusoidal_embedding(x: Tensor, dim: int, max_period: float = 10000.0) -> Tensor:
    """(B,) floats -> (B, dim) [sin | cos] features at geometric frequencies (Vaswani et al. 2017)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, device=x.device, dtype=torch.float32) / half)
    args = x.float()[:, None] * freqs[None]  # (B, half)
    emb = torch.cat([torch.sin(args), torch.cos(args)], dim=-1)  # (B, 2 * half)
    if dim % 2:
        emb = F.pad(emb, (0, 1))
    return emb


# ---------------------------------------------------------------------------------------------------
# The backbone, shared by all variants.


class DecoderBlock(nn.Module):
    """FiLM pre-norm self-attention over queries, pre-norm cross-attention to the condition, FiLM MLP."""

    def __init__(self, d_model: int, n_heads: int, dim_feedforward: int, dropout: float):
        super().__init__()
        # The FiLM'd norms have no affine of their own: FiLM's bias is the learned affine.
        self.norm_sa = nn.LayerNorm(d_model, elementwise_affine=False)
        self.self_attn = nn.MultiheadAttention(d_model, n_heads, dropout=dropout, batch_first=True)
        self.norm_ca = nn.LayerNorm(d_model)
        self.cross_attn = nn.MultiheadAttention(d_model, n_heads, dropout=dropout, batch_first=True)
        self.norm_mlp = nn.LayerNorm(d_model, elementwise_affine=False)
        self.mlp = feed_forward(d_model, dim_feedforward, dropout)
        self.dropout = nn.Dropout(dropout)
        # FiLM: c -> (scale_sa, shift_sa, scale_mlp, shift_mlp); zero-init so x * (1 + 0) + 0 at start.
        self.film = nn.Linear(d_model, 4 * d_model)
        nn.init.zeros_(self.film.weight)
        nn.init.zeros_(self.film.bias)

    def forward(self, x: Tensor, cond: Tensor, c: Tensor) -> Tensor:
        """x: (B, H, d) queries, cond: (B, L, d) condition tokens, c: (B, d) global vector -> (B, H, d)."""
        scale_sa, shift_sa, scale_mlp, shift_mlp = self.film(c)[:, None].chunk(4, dim=-1)  # 4 x (B, 1, d)
        h = self.norm_sa(x) * (1 + scale_sa) + shift_sa
        x = x + self.dropout(self.self_attn(h, h, h, need_weights=False)[0])
        h = self.norm_ca(x)
        x = x + self.dropout(self.cross_attn(h, cond, cond, need_weights=False)[0])
        h = self.norm_mlp(x) * (1 + scale_mlp) + shift_mlp
        return x + self.dropout(self.mlp(h))


class GlobalConditioning(nn.Module):
    """The global vector c that drives FiLM in both backbones: the embedded a_{t-1} where present, the
    learned "no history" embedding where absent, plus the timestep embedding (diffusion, flow)."""

    def _build_conditioning(self, action_dim: int, d_model: int, use_history: bool, timestep_conditioned: bool):
        self.time_mlp = (
            nn.Sequential(nn.Linear(d_model, d_model), nn.SiLU(), nn.Linear(d_model, d_model))
            if timestep_conditioned
            else None
        )
        self.history_mlp = (
            nn.Sequential(nn.Linear(action_dim, d_model), nn.SiLU(), nn.Linear(d_model, d_model))
            if use_history
            else None
        )
        self.no_history = nn.Parameter(torch.randn(d_model) * 0.02)

    def global_condition(self, level: Tensor | None, history: Tensor, history_mask: Tensor, batch: int) -> Tensor:
        """-> c (B, d) from the noise level (B,) (or None), history (B, D) and its presence mask (B,)."""
        c = self.no_history.expand(batch, -1)  # (B, d)
        if self.history_mlp is not None:
            c = torch.where(history_mask[:, None], self.history_mlp(history), c)
        if self.time_mlp is not None:
            # x1000 so that the geometric frequencies resolve levels 1/T apart (DDPM's integer-step scale).
            c = c + self.time_mlp(sinusoidal_embedding(level * 1000.0, c.shape[-1]))
        return c


class ChunkDecoderBackbone(GlobalConditioning):
    """The network r = f(x_t, level, z_q, a_{t-1}) -> (B, H, D), before the residual anchor.

    Args:
        noisy_input: whether queries carry a projection of the current noisy chunk (diffusion, flow).
        timestep_conditioned: whether c includes a timestep embedding (diffusion, flow).
        use_history: whether a_{t-1} is embedded; if False only the "no history" embedding is used and no
            history parameters exist.
    """

    def __init__(
        self,
        action_dim: int,
        horizon: int,
        num_slots: int,
        code_dim: int,
        d_model: int,
        n_layers: int,
        n_heads: int,
        dim_feedforward: int,
        dropout: float,
        use_history: bool,
        noisy_input: bool,
        timestep_conditioned: bool,
    ):
        super().__init__()
        self.use_history = use_history
        self.cond_proj = nn.Linear(code_dim, d_model)
        self.slot_pos = nn.Parameter(torch.randn(num_slots, d_model) * 0.02)
        self.cond_norm = nn.LayerNorm(d_model)
        self.step_pos = nn.Parameter(torch.randn(horizon, d_model) * 0.02)
        self.action_in = nn.Linear(action_dim, d_model) if noisy_input else None
        self._build_conditioning(action_dim, d_model, use_history, timestep_conditioned)
        self.blocks = nn.ModuleList(
            DecoderBlock(d_model, n_heads, dim_feedforward, dropout) for _ in range(n_layers)
        )
        self.norm_out = nn.LayerNorm(d_model)
        # Zero-init head: an untrained decoder predicts exactly the anchor m * a_{t-1} ("hold the last
        # action" on the residual dims, 0 on the absolute ones); see DiT (Peebles & Xie 2023) for the idea.
        self.head = nn.Linear(d_model, action_dim)
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)

    def forward(
        self, x_t: Tensor | None, level: Tensor | None, z_q: Tensor, history: Tensor, history_mask: Tensor
    ) -> Tensor:
        """
        Args:
            x_t: (B, H, D) noisy chunk, or None when `noisy_input` is False.
            level: (B,) noise level in [0, 1] (1 = pure noise), or None when not timestep-conditioned.
            z_q: (B, L, M) quantized coordinates.
            history: (B, D) a_{t-1}, zeros where absent; history_mask: (B,) bool, True = present.
        Returns:
            r: (B, H, D).
        """
        cond = self.cond_norm(self.cond_proj(z_q) + self.slot_pos)  # (B, L, d)
        x = self.step_pos.expand(z_q.shape[0], -1, -1)  # (B, H, d)
        if self.action_in is not None:
            x = x + self.action_in(x_t)
        c = self.global_condition(level, history, history_mask, z_q.shape[0])  # (B, d)
        for block in self.blocks:
            x = block(x, cond, c)
        return self.head(self.norm_out(x))  # (B, H, D)


class MLPDecoderBackbone(GlobalConditioning):
    """The `backbone="mlp"` network r = f(x_t, level, z_q, a_{t-1}): one token per chunk.

    The flattened Z_q (plus the flattened noisy chunk) is embedded to d_model, refined by residual MLP
    blocks whose pre-norm is FiLM-modulated by the same global vector c (history + timestep) as the
    attention backbone, and a zero-initialised head emits the flattened (H, D) chunk. Same arguments,
    attributes (`history_mlp`, `no_history`, `time_mlp`, `head`) and forward as `ChunkDecoderBackbone`.
    """

    def __init__(
        self,
        action_dim: int,
        horizon: int,
        num_slots: int,
        code_dim: int,
        d_model: int,
        n_layers: int,
        n_heads: int,
        dim_feedforward: int,
        dropout: float,
        use_history: bool,
        noisy_input: bool,
        timestep_conditioned: bool,
    ):
        super().__init__()
        del n_heads  # an MLP has no heads
        self.horizon, self.action_dim = horizon, action_dim
        self.cond_proj = nn.Linear(num_slots * code_dim, d_model)
        self.action_in = nn.Linear(horizon * action_dim, d_model) if noisy_input else None
        self._build_conditioning(action_dim, d_model, use_history, timestep_conditioned)
        self.norms = nn.ModuleList(nn.LayerNorm(d_model, elementwise_affine=False) for _ in range(n_layers))
        self.films = nn.ModuleList(nn.Linear(d_model, 2 * d_model) for _ in range(n_layers))
        for film in self.films:  # x * (1 + 0) + 0 at start, as in DecoderBlock
            nn.init.zeros_(film.weight)
            nn.init.zeros_(film.bias)
        self.mlps = nn.ModuleList(feed_forward(d_model, dim_feedforward, dropout) for _ in range(n_layers))
        self.norm_out = nn.LayerNorm(d_model)
        self.head = nn.Linear(d_model, horizon * action_dim)
        nn.init.zeros_(self.head.weight)
        nn.init.zeros_(self.head.bias)

    def forward(self, x_t, level, z_q, history, history_mask):
        """Arguments and return as `ChunkDecoderBackbone.forward`: r (B, H, D)."""
        x = self.cond_proj(z_q.flatten(1))  # (B, d)
        if self.action_in is not None:
            x = x + self.action_in(x_t.flatten(1))
        c = self.global_condition(level, history, history_mask, z_q.shape[0])  # (B, d)
        for norm, film, mlp in zip(self.norms, self.films, self.mlps, strict=True):
            scale, shift = film(c).chunk(2, dim=-1)  # 2 x (B, d)
            x = x + mlp(norm(x) * (1 + scale) + shift)
        return self.head(self.norm_out(x)).view(-1, self.horizon, self.action_dim)  # (B, H, D)


DECODER_BACKBONES = {"attention": ChunkDecoderBackbone, "mlp": MLPDecoderBackbone}


# ---------------------------------------------------------------------------------------------------
# The decoders.


class ChunkDecoder(nn.Module):
    """Base class: validation, history handling, the residual anchor and the eq. 5 loss.

    Subclasses define the corruption used in training (`corrupt`) and the sampler (`_sample`).
    `history` is the normalized previous executed action a_{t-1} (B, D); `history_mask` (B,) bool says
    where it is present (False at an episode's first frame). `history=None` means absent for all;
    `history_mask=None` with a history means present for all. Absent rows are never read (they may hold
    anything, NaN included) and count as zeros in the anchor.
    """

    kind: str = ""
    noisy_input: bool = True
    timestep_conditioned: bool = True

    def __init__(
        self,
        *,
        action_dim: int,
        horizon: int,
        num_slots: int,
        code_dim: int,
        d_model: int,
        n_layers: int,
        n_heads: int,
        dim_feedforward: int,
        dropout: float,
        residual_dims: Sequence[int],
        use_history: bool,
        num_inference_steps: int,
        smooth_l1_beta: float,
        code_only_fraction: float = 0.0,
        backbone: str = "attention",
    ):
        # Defaults and argument docs live in `make_decoder`, the one public constructor.
        super().__init__()
        for name, value in (
            ("action_dim", action_dim),
            ("horizon", horizon),
            ("num_slots", num_slots),
            ("code_dim", code_dim),
            ("d_model", d_model),
            ("n_layers", n_layers),
            ("n_heads", n_heads),
            ("dim_feedforward", dim_feedforward),
            ("num_inference_steps", num_inference_steps),
        ):
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"ChunkDecoder expects {name} to be an integer >= 1, got {name}={value!r}")
        if d_model % n_heads:
            raise ValueError(
                f"ChunkDecoder expects d_model divisible by n_heads, got d_model={d_model} n_heads={n_heads}"
            )
        if not 0.0 <= dropout < 1.0:
            raise ValueError(f"ChunkDecoder expects dropout in [0, 1), got dropout={dropout}")
        if not smooth_l1_beta > 0:
            raise ValueError(f"ChunkDecoder expects smooth_l1_beta > 0, got smooth_l1_beta={smooth_l1_beta}")
        if backbone not in DECODER_BACKBONES:
            raise ValueError(f"ChunkDecoder expects backbone in {list(DECODER_BACKBONES)}, got backbone={backbone!r}")
        if not 0.0 <= code_only_fraction <= 1.0:
            raise ValueError(
                f"ChunkDecoder expects code_only_fraction in [0, 1], got code_only_fraction={code_only_fraction}"
            )
        residual_dims = [int(d) for d in residual_dims]
        if len(set(residual_dims)) != len(residual_dims) or any(
            not 0 <= d < action_dim for d in residual_dims
        ):
            raise ValueError(
                f"ChunkDecoder expects residual_dims to be distinct indices in [0, action_dim={action_dim}), "
                f"got residual_dims={residual_dims}"
            )
        self.action_dim = action_dim
        self.horizon = horizon
        self.num_slots = num_slots
        self.code_dim = code_dim
        self.use_history = use_history
        self.residual_dims = residual_dims
        self.num_inference_steps = num_inference_steps
        self.smooth_l1_beta = smooth_l1_beta
        self.code_only_fraction = float(code_only_fraction)
        mask = torch.zeros(action_dim)
        mask[residual_dims] = 1.0
        # Derived from `residual_dims` (a constructor argument), so not saved in checkpoints.
        self.register_buffer("residual_mask", mask, persistent=False)  # (D,)
        self.backbone = DECODER_BACKBONES[backbone](
            action_dim,
            horizon,
            num_slots,
            code_dim,
            d_model,
            n_layers,
            n_heads,
            dim_feedforward,
            dropout,
            use_history=use_history,
            noisy_input=self.noisy_input,
            timestep_conditioned=self.timestep_conditioned,
        )

    # ----- the single network call ---------------------------------------------------------------------

    def predict_clean(
        self,
        x_t: Tensor | None,
        t: Tensor | None,
        z_q: Tensor,
        history: Tensor | None = None,
        history_mask: Tensor | None = None,
    ) -> Tensor:
        """One network call: the clean-chunk prediction A^ = r + m * a_{t-1}, (B, H, D).

        Args:
            x_t: (B, H, D) the current noisy chunk (ignored by "transformer", may be None there).
            t: (B,) noise index in the variant's own units: the integer diffusion step in [0, T) for
                "diffusion", s in [0, 1] (1 = clean) for "flow"; ignored by "transformer".
            z_q, history, history_mask: as in `compute_loss`. Inputs are not validated here; the public
                `compute_loss` and `sample` do that once per call.
        """
        history, history_mask = self._resolve_history(history, history_mask, z_q)
        level = self._noise_level(t) if self.timestep_conditioned else None
        r = self.backbone(x_t if self.noisy_input else None, level, z_q, history, history_mask)  # (B, H, D)
        if not self.use_history:
            return r
        return r + self.residual_mask * history[:, None, :]  # anchor broadcast over H

    def _resolve_history(
        self, history: Tensor | None, history_mask: Tensor | None, z_q: Tensor
    ) -> tuple[Tensor, Tensor]:
        """-> (history (B, D) with zeros where absent, history_mask (B,) bool); all absent if unused."""
        b = z_q.shape[0]
        if not self.use_history or history is None:
            zeros = z_q.new_zeros(b, self.action_dim)
            return zeros, torch.zeros(b, dtype=torch.bool, device=z_q.device)
        if history_mask is None:
            history_mask = torch.ones(b, dtype=torch.bool, device=z_q.device)
        history = torch.where(history_mask[:, None], history, torch.zeros_like(history))
        return history.to(z_q.dtype), history_mask

    def _noise_level(self, t: Tensor) -> Tensor:
        """Variant units -> (B,) level in [0, 1], 1 = pure noise, for the timestep embedding."""
        raise NotImplementedError

    # ----- training ------------------------------------------------------------------------------------

    def compute_loss(
        self,
        actions: Tensor,
        z_q: Tensor,
        history: Tensor | None = None,
        history_mask: Tensor | None = None,
        valid_mask: Tensor | None = None,
        reduction: str = "mean",
        generator: torch.Generator | None = None,
    ) -> Tensor:
        """Eq. 5 at one uniformly sampled noise level per sample.

        Args:
            actions: (B, H, D) normalized clean chunk A.
            z_q: (B, L, M) quantized coordinates (gradients flow back to the encoder through them).
            history: (B, D) normalized a_{t-1} or None; history_mask: (B,) bool or None (see class doc).
            valid_mask: (B, H) or (B, H, D) bool, True = valid (e.g. ~action_is_pad), or None. Invalid
                elements are replaced by 0 before corruption, so they influence neither the noisy input
                nor the loss.
            reduction: "mean" -> scalar; "none" -> (B,) per-sample losses.
            generator: optional torch.Generator for the noise level and the noise.
        """
        return self.training_prediction(
            actions, z_q, history, history_mask, valid_mask, reduction=reduction, generator=generator
        )[1]

    def training_prediction(
        self,
        actions: Tensor,
        z_q: Tensor,
        history: Tensor | None = None,
        history_mask: Tensor | None = None,
        valid_mask: Tensor | None = None,
        reduction: str = "mean",
        generator: torch.Generator | None = None,
    ) -> tuple[Tensor, Tensor]:
        """`compute_loss` that also returns the clean-chunk prediction (B, H, D) it was computed on, for
        auxiliary losses on the same prediction (the tokenizer's boundary and overlap losses)."""
        valid = self._validate(z_q, history, history_mask, actions=actions, valid_mask=valid_mask)
        if reduction not in REDUCTIONS:
            raise ValueError(f"compute_loss expects reduction in {REDUCTIONS}, got reduction={reduction!r}")
        clean = actions if valid is None else torch.where(valid, actions, torch.zeros_like(actions))
        x_t, t = self.corrupt(clean, generator)
        pred = self.predict_clean(x_t, t, z_q, history, history_mask)  # (B, H, D)
        return pred, masked_smooth_l1(pred, clean, valid, self.smooth_l1_beta, reduction)

    def corrupt(
        self, clean: Tensor, generator: torch.Generator | None = None
    ) -> tuple[Tensor | None, Tensor | None]:
        """The forward process at a uniformly sampled noise level: (B, H, D) clean chunk -> (x_t, t).

        x_t is (B, H, D) and t (B,) in the units `predict_clean` takes; (None, None) for "transformer".
        A `code_only_fraction` of the rows is put at the sampler's deterministic start instead
        (`code_only_start`): the input deterministic decoding sees first, where the chunk must come
        from z_q and a_{t-1} alone.
        """
        x_t, t = self._corrupt_uniform(clean, generator)
        if self.code_only_fraction <= 0.0:
            return x_t, t
        start_x, start_t = self.code_only_start(clean.shape[0], clean)
        pick = _rand(clean.shape[0], generator, clean) < self.code_only_fraction  # (B,)
        x_t = torch.where(pick[:, None, None], start_x, x_t)
        return x_t, torch.where(pick, start_t.to(t.dtype), t)

    def _corrupt_uniform(self, clean: Tensor, generator: torch.Generator | None) -> tuple[Tensor, Tensor]:
        raise NotImplementedError

    def code_only_start(self, batch: int, like: Tensor) -> tuple[Tensor, Tensor]:
        """(x, t) where deterministic sampling starts: x = 0 (B, H, D) at the pure-noise level (B,)."""
        raise NotImplementedError

    # ----- inference -----------------------------------------------------------------------------------

    @torch.no_grad()
    def sample(
        self,
        z_q: Tensor,
        history: Tensor | None = None,
        history_mask: Tensor | None = None,
        num_steps: int | None = None,
        generator: torch.Generator | None = None,
    ) -> Tensor:
        """Decode (B, L, M) coordinates to a (B, H, D) normalized chunk.

        Deterministic: starts from x = 0 unless a `generator` is given, in which case from Gaussian noise
        drawn with it (same seed, same output). `num_steps` overrides `num_inference_steps`. Runs in the
        module's current mode: call `.eval()` first when dropout > 0.
        """
        self._validate(z_q, history, history_mask)
        num_steps = self.num_inference_steps if num_steps is None else num_steps
        self._check_num_steps(num_steps)
        return self._sample(z_q, history, history_mask, num_steps, generator)

    def _sample(self, z_q, history, history_mask, num_steps, generator) -> Tensor:
        raise NotImplementedError

    def _check_num_steps(self, num_steps: int) -> None:
        if not isinstance(num_steps, int) or isinstance(num_steps, bool) or num_steps < 1:
            raise ValueError(f"sample expects num_steps to be an integer >= 1, got num_steps={num_steps!r}")

    def _initial_sample(self, z_q: Tensor, generator: torch.Generator | None) -> Tensor:
        """x at the noise end: zeros (deterministic decoding) or seeded N(0, I) noise, (B, H, D)."""
        shape = (z_q.shape[0], self.horizon, self.action_dim)
        if generator is None:
            return z_q.new_zeros(shape)
        return _randn(shape, generator, z_q)

    # ----- validation ----------------------------------------------------------------------------------

    def _validate(
        self,
        z_q: Tensor,
        history: Tensor | None,
        history_mask: Tensor | None,
        actions: Tensor | None = None,
        valid_mask: Tensor | None = None,
    ) -> Tensor | None:
        """Raise ValueError naming the argument on bad shapes, dtypes or non-finite values.

        Returns valid_mask broadcast to (B, H, D), or None.
        """
        lm = (self.num_slots, self.code_dim)
        if not isinstance(z_q, Tensor) or z_q.dim() != 3 or tuple(z_q.shape[1:]) != lm:
            raise ValueError(
                f"ChunkDecoder expects z_q of shape (B, L={lm[0]}, M={lm[1]}), got {_shape(z_q)}"
            )
        if not z_q.is_floating_point() or not torch.isfinite(z_q).all():
            raise ValueError(
                f"ChunkDecoder expects z_q to be finite floats, got dtype {z_q.dtype} with NaN/inf"
            )
        b = z_q.shape[0]
        if history_mask is not None:
            if not isinstance(history_mask, Tensor) or tuple(history_mask.shape) != (b,):
                raise ValueError(
                    f"ChunkDecoder expects history_mask of shape (B={b},), got {_shape(history_mask)}"
                )
            if history_mask.dtype != torch.bool:
                raise ValueError(f"ChunkDecoder expects history_mask of dtype bool, got {history_mask.dtype}")
            if history is None and bool(history_mask.any()):
                raise ValueError("ChunkDecoder got history_mask with True entries but history=None")
        if history is not None:
            if not isinstance(history, Tensor) or tuple(history.shape) != (b, self.action_dim):
                raise ValueError(
                    f"ChunkDecoder expects history of shape (B={b}, D={self.action_dim}), "
                    f"got {_shape(history)}"
                )
            present = history if history_mask is None else history[history_mask]
            if not history.is_floating_point() or not torch.isfinite(present).all():
                raise ValueError(
                    f"ChunkDecoder expects history to be finite floats where present, "
                    f"got dtype {history.dtype} with NaN/inf"
                )
        if actions is None:
            return None
        hd = (self.horizon, self.action_dim)
        if not isinstance(actions, Tensor) or actions.dim() != 3 or tuple(actions.shape) != (b, *hd):
            raise ValueError(
                f"ChunkDecoder expects actions of shape (B={b}, H={hd[0]}, D={hd[1]}), got {_shape(actions)}"
            )
        valid = None
        if valid_mask is not None:
            if not isinstance(valid_mask, Tensor) or tuple(valid_mask.shape) not in ((b, hd[0]), (b, *hd)):
                raise ValueError(
                    f"ChunkDecoder expects valid_mask of shape (B={b}, H={hd[0]}) or (B={b}, H={hd[0]}, "
                    f"D={hd[1]}), got {_shape(valid_mask)}"
                )
            if valid_mask.dtype != torch.bool:
                raise ValueError(f"ChunkDecoder expects valid_mask of dtype bool, got {valid_mask.dtype}")
            valid = valid_mask if valid_mask.dim() == 3 else valid_mask[:, :, None].expand(-1, -1, hd[1])
        checked = actions if valid is None else actions[valid]
        if not actions.is_floating_point() or not torch.isfinite(checked).all():
            raise ValueError(
                f"ChunkDecoder expects actions to be finite floats where valid, got dtype {actions.dtype} "
                "with NaN/inf"
            )
        return valid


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

    def _sample(self, z_q, history, history_mask, num_steps, generator):
        x = self._initial_sample(z_q, generator)  # (B, H, D)
        steps = self.ddim_timesteps(num_steps)
        for i, t in enumerate(steps):
            t_batch = torch.full((z_q.shape[0],), t, dtype=torch.long, device=z_q.device)
            x0 = self.predict_clean(x, t_batch, z_q, history, history_mask)  # (B, H, D)
            if i + 1 < len(steps):
                ab, ab_prev = self.alpha_bar[t], self.alpha_bar[steps[i + 1]]
                eps = (x - ab.sqrt() * x0) / (1 - ab).sqrt()
                x = ab_prev.sqrt() * x0 + (1 - ab_prev).sqrt() * eps
        # The last step goes to alpha_bar = 1, where DDIM returns the clean prediction itself.
        return x0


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

    def _sample(self, z_q, history, history_mask, num_steps, generator):
        x = self._initial_sample(z_q, generator)  # (B, H, D) at s = 0
        ds = 1.0 / num_steps
        for k in range(num_steps):
            s = k * ds
            s_batch = torch.full((z_q.shape[0],), s, device=z_q.device)
            x0 = self.predict_clean(x, s_batch, z_q, history, history_mask)  # (B, H, D)
            # Velocity dx/ds = A - noise, with noise = (x - s A^) / (1 - s); s < 1 at every step. The last
            # step (s = 1 - ds) lands exactly on A^.
            velocity = (x0 - x) / (1.0 - s)
            x = x + ds * velocity
        return x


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


_DECODER_CLASSES: dict[str, type[ChunkDecoder]] = {
    cls.kind: cls for cls in (DiffusionChunkDecoder, FlowChunkDecoder, TransformerChunkDecoder)
}


def make_decoder(
    kind: str = "diffusion",
    *,
    action_dim: int,
    horizon: int,
    num_slots: int,
    code_dim: int,
    d_model: int = 256,
    n_layers: int = 4,
    n_heads: int = 8,
    dim_feedforward: int = 1024,
    dropout: float = 0.0,
    residual_dims: Sequence[int] = (),
    use_history: bool = True,
    num_train_timesteps: int = 100,
    num_inference_steps: int = 10,
    smooth_l1_beta: float = 0.1,
    code_only_fraction: float = 0.0,
    backbone: str = "attention",
) -> ChunkDecoder:
    """Build the decoder variant `kind`.

    Args:
        kind: "diffusion" (the paper's), "flow" or "transformer" (see the module docstring).
        action_dim: D. horizon: H, the chunk length. num_slots: L. code_dim: M, FSQ factors per slot.
        d_model, n_layers, n_heads, dim_feedforward, dropout: backbone size; d_model % n_heads == 0.
        residual_dims: action dims predicted as offsets from a_{t-1} (the paper's arm joints); the
            others are absolute. Ignored when use_history is False.
        use_history: condition on a_{t-1}; if False history arguments are accepted and ignored.
        num_train_timesteps: T of the discrete cosine schedule ("diffusion" only).
        num_inference_steps: default sampler steps ("diffusion": DDIM steps <= T; "flow": Euler steps).
        smooth_l1_beta: rho's quadratic-to-linear switch in eq. 5, in normalized action units. 0.1
            measured slightly better than 1.0 held-out (README "Decoder"); 1.0 is nearly MSE there.
        code_only_fraction: share of each training batch ("diffusion", "flow") put at the sampler's
            deterministic start (x = 0 at the pure-noise level) instead of a uniform noise level, so the
            code-only regime where decoding starts gets its share of the gradient. 0 = uniform levels.
        backbone: "attention" (H query tokens cross-attending to L slot tokens) or "mlp" (one token per
            chunk, residual FiLM MLP blocks; ~10x cheaper per step on a CPU).
    """
    if kind not in _DECODER_CLASSES:
        raise ValueError(f"make_decoder expects kind in {DECODER_KINDS}, got kind={kind!r}")
    kwargs = {
        "action_dim": action_dim,
        "horizon": horizon,
        "num_slots": num_slots,
        "code_dim": code_dim,
        "d_model": d_model,
        "n_layers": n_layers,
        "n_heads": n_heads,
        "dim_feedforward": dim_feedforward,
        "dropout": dropout,
        "residual_dims": residual_dims,
        "use_history": use_history,
        "num_inference_steps": num_inference_steps,
        "smooth_l1_beta": smooth_l1_beta,
        "code_only_fraction": code_only_fraction,
        "backbone": backbone,
    }
    if kind == "diffusion":
        kwargs["num_train_timesteps"] = num_train_timesteps
    decoder = _DECODER_CLASSES[kind](**kwargs)
    logger.debug("built %s decoder with %d parameters", kind, sum(p.numel() for p in decoder.parameters()))
    return decoder


# ---------------------------------------------------------------------------------------------------
# Helpers: random draws from an optional generator (drawn on the generator's device, then moved).


def _device_of(generator: torch.Generator | None, like: Tensor) -> torch.device:
    return like.device if generator is None else generator.device


def _randn(shape, generator: torch.Generator | None, like: Tensor) -> Tensor:
    out = torch.randn(shape, generator=generator, device=_device_of(generator, like), dtype=like.dtype)
    return out.to(like.device)


def _rand(n: int, generator: torch.Generator | None, like: Tensor) -> Tensor:
    return torch.rand(n, generator=generator, device=_device_of(generator, like)).to(like.device)


def _randint(high: int, n: int, generator: torch.Generator | None, like: Tensor) -> Tensor:
    return torch.randint(high, (n,), generator=generator, device=_device_of(generator, like)).to(like.device)


def _shape(x) -> str:
    return f"shape {tuple(x.shape)}" if isinstance(x, Tensor) else f"{type(x).__name__}"
