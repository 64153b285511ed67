"""The decoder backbones shared by every variant: cross-attention over the slots (`ChunkDecoderBackbone`)
or a residual FiLM MLP over the flattened chunk (`MLPDecoderBackbone`), both conditioned through
`GlobalConditioning` (timestep + history embedding -> FiLM)."""

from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor, nn

from lerobot_baat.tokenizer.decoder.functional import linear_act_linear, reuse_while_unchanged, sinusoidal_embedding
from lerobot_baat.tokenizer.layers import feed_forward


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
        self._derived: dict = {}  # values made from the weights, reused while they are unchanged

    def global_condition(
        self, level: Tensor | None, history: Tensor | None, history_mask: Tensor | None, batch: int
    ) -> Tensor:
        """-> c (B, d) from the noise level (B,) (or None), history (B, D) and its presence mask (B,) (None:
        absent everywhere)."""
        c = self.no_history.expand(batch, -1)  # (B, d)
        if self.history_mlp is not None and history is not None:
            c = torch.where(history_mask[:, None], linear_act_linear(self.history_mlp, history, F.silu), c)
        if self.time_mlp is not None:
            c = c + self.time_embedding(level)
        return c

    def time_embedding(self, level: Tensor) -> Tensor:
        """(B,) noise levels -> (B, d), the time MLP of their sinusoidal features. A single level on the CPU
        (one environment's decision; deterministic sampling visits the same levels at every call) is made
        once per level while the weights are unchanged (`reuse_while_unchanged`): it is a dozen small ops."""
        def embed() -> Tensor:
            # x1000 so that the geometric frequencies resolve levels 1/T apart (DDPM's integer-step scale).
            return linear_act_linear(self.time_mlp, sinusoidal_embedding(level * 1000.0, self.no_history.shape[-1]), F.silu)

        if level.numel() != 1 or level.device.type != "cpu":
            return embed()
        first, _, second = self.time_mlp
        return reuse_while_unchanged(self._derived, ("time", float(level), level.dtype),
                                     (first.weight, first.bias, second.weight, second.bias), embed)


def _feed_forward(mlp: nn.Sequential, x: Tensor) -> Tensor:
    """`feed_forward`'s (Linear, GELU, Dropout, Linear) through its layers' functions (as
    `linear_act_linear`)."""
    first, _, dropout, second = mlp
    h = F.gelu(F.linear(x, first.weight, first.bias))
    if dropout.training and dropout.p > 0:
        h = dropout(h)
    return F.linear(h, second.weight, second.bias)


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
        """Arguments and return as `ChunkDecoderBackbone.forward`: r (B, H, D).

        The layers run through their functions on their parameters: one chunk is a few dozen single-row ops,
        and a module call costs about as much as the op inside it."""
        x = F.linear(z_q.flatten(1), self.cond_proj.weight, self.cond_proj.bias)  # (B, d)
        if self.action_in is not None:
            x = x + F.linear(x_t.flatten(1), self.action_in.weight, self.action_in.bias)
        c = self.global_condition(level, history, history_mask, z_q.shape[0])  # (B, d)
        for norm, film, mlp in zip(self.norms, self.films, self.mlps, strict=True):
            scale, shift = F.linear(c, film.weight, film.bias).chunk(2, dim=-1)  # 2 x (B, d)
            h = F.layer_norm(x, norm.normalized_shape, None, None, norm.eps) * (1 + scale) + shift
            x = x + _feed_forward(mlp, h)
        norm_out = self.norm_out
        x = F.layer_norm(x, norm_out.normalized_shape, norm_out.weight, norm_out.bias, norm_out.eps)
        r = F.linear(x, self.head.weight, self.head.bias)  # (B, H * D)
        return r.view(-1, self.horizon, self.action_dim)  # (B, H, D)


DECODER_BACKBONES = {"attention": ChunkDecoderBackbone, "mlp": MLPDecoderBackbone}

