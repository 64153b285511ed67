"""Blocks shared by the tokenizer's encoder and decoder networks (used by two modules or more)."""

from __future__ import annotations

from torch import nn


def feed_forward(d_model: int, dim_feedforward: int, dropout: float) -> nn.Sequential:
    """The position-wise MLP of a transformer block: d_model -> dim_feedforward -> d_model, GELU."""
    return nn.Sequential(
        nn.Linear(d_model, dim_feedforward), nn.GELU(), nn.Dropout(dropout), nn.Linear(dim_feedforward, d_model)
    )
