"""Chunk encoder E_phi and slot projection P_omega of eq. (1).

An action chunk of H steps is embedded step by step; L learned slot ("register") tokens are appended and a
transformer mixes them, bidirectionally (BAAT) or with `register_attention="causal"` (OAT, `causal_register_mask`):
step tokens attend to step tokens only and slot l to every step and to slots <= l, so slot l's output
depends on no later slot. The L slot outputs are the latent slots; a LayerNorm and a
small-initialised linear projection map each to the M pre-quantization scalars of FSQ. Keeping those
scalars O(1) matters: FSQ bounds them with tanh and its straight-through gradient vanishes when they
saturate (measured in the project notes: dq/dz drops from ~0.9 at 0 to <0.01 at |z| = 3).

`MLPChunkEncoder` is the `backbone="mlp"` alternative: the flattened chunk through residual MLP blocks, then
the same norm and projection to L x M scalars. One token per chunk instead of H + L makes a training step
~10x cheaper on a CPU (scripts/benchmark_tokenizer.py measures it).
"""

from __future__ import annotations

import torch
from torch import Tensor, nn

from lerobot_baat.tokenizer.layers import feed_forward


def causal_register_mask(horizon: int, num_slots: int) -> Tensor:
    """(H + L, H + L) bool attention mask, True = may NOT attend (PyTorch's convention), over [steps, slots]:
    steps see steps; slot l sees every step and slots 0..l (OAT's "causal last" pattern)."""
    n = horizon + num_slots
    blocked = torch.zeros(n, n, dtype=torch.bool)
    blocked[:horizon, horizon:] = True  # steps never read a slot: no path from a later slot to an earlier one
    blocked[horizon:, horizon:] = torch.triu(torch.ones(num_slots, num_slots, dtype=torch.bool), diagonal=1)
    return blocked


class ChunkEncoder(nn.Module):
    """(B, H, D) normalized action chunk -> (B, L, M) pre-quantization scalars."""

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
        register_attention: str = "bidirectional",
    ):
        super().__init__()
        if register_attention not in ("bidirectional", "causal"):
            raise ValueError(
                f"ChunkEncoder expects register_attention in ['bidirectional', 'causal'], got {register_attention!r}"
            )
        self.horizon = horizon
        self.action_dim = action_dim
        self.action_in = nn.Linear(action_dim, d_model)
        self.step_pos = nn.Parameter(torch.randn(horizon, d_model) * 0.02)
        self.slot_tokens = nn.Parameter(torch.randn(num_slots, d_model) * 0.02)
        layer = nn.TransformerEncoderLayer(
            d_model, n_heads, dim_feedforward, dropout, activation="gelu", batch_first=True, norm_first=True
        )
        self.transformer = nn.TransformerEncoder(layer, n_layers, enable_nested_tensor=False)
        # Derived from `register_attention` (a config field), so not saved: BAAT's state dict is unchanged.
        mask = causal_register_mask(horizon, num_slots) if register_attention == "causal" else None
        self.register_buffer("attn_mask", mask, persistent=False)
        self.out_norm = nn.LayerNorm(d_model)
        # P_omega: linear projection of each slot to M scalars.
        self.project = nn.Linear(d_model, code_dim)
        nn.init.normal_(self.project.weight, std=0.02)
        nn.init.zeros_(self.project.bias)

    def forward(self, actions: Tensor) -> Tensor:
        """actions: (B, H, D) normalized -> (B, L, M) scalars for FSQ."""
        b = actions.shape[0]
        steps = self.action_in(actions) + self.step_pos  # (B, H, d)
        slots = self.slot_tokens.unsqueeze(0).expand(b, -1, -1)  # (B, L, d)
        tokens = torch.cat([steps, slots], dim=1)  # (B, H + L, d)
        hidden = self.transformer(tokens, mask=self.attn_mask)[:, self.horizon :]  # (B, L, d)
        return self.project(self.out_norm(hidden))  # (B, L, M)


class ResidualMLPBlock(nn.Module):
    """x + W2 GELU(W1 LN(x)): the block of the MLP encoder (`MLPDecoderBackbone` FiLM-modulates the norm instead)."""

    def __init__(self, d_model: int, dim_feedforward: int, dropout: float):
        super().__init__()
        self.norm = nn.LayerNorm(d_model)
        self.mlp = feed_forward(d_model, dim_feedforward, dropout)

    def forward(self, x: Tensor) -> Tensor:
        return x + self.mlp(self.norm(x))


class MLPChunkEncoder(nn.Module):
    """(B, H, D) normalized action chunk -> (B, L, M) pre-quantization scalars, through a residual MLP."""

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
        register_attention: str = "bidirectional",
    ):
        super().__init__()
        del n_heads  # same signature as ChunkEncoder; an MLP has no heads
        if register_attention != "bidirectional":
            raise ValueError(f"MLPChunkEncoder has no register tokens: register_attention must be 'bidirectional', got {register_attention!r}")
        self.num_slots, self.code_dim = num_slots, code_dim
        self.action_in = nn.Linear(horizon * action_dim, d_model)
        self.blocks = nn.Sequential(*(ResidualMLPBlock(d_model, dim_feedforward, dropout) for _ in range(n_layers)))
        self.out_norm = nn.LayerNorm(d_model)
        self.project = nn.Linear(d_model, num_slots * code_dim)
        nn.init.normal_(self.project.weight, std=0.02)
        nn.init.zeros_(self.project.bias)

    def forward(self, actions: Tensor) -> Tensor:
        """actions: (B, H, D) normalized -> (B, L, M) scalars for FSQ."""
        hidden = self.blocks(self.action_in(actions.flatten(1)))  # (B, d)
        return self.project(self.out_norm(hidden)).view(-1, self.num_slots, self.code_dim)  # (B, L, M)


ENCODER_BACKBONES = {"attention": ChunkEncoder, "mlp": MLPChunkEncoder}
