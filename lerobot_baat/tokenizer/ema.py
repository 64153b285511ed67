"""Exponential moving average of a module's weights (the tokenizer's `--ema_decay`, the policy's
`BAATConfig.ema_decay`): after every optimizer step, avg <- decay * avg + (1 - decay) * w, the first update
copying w. torch's `AveragedModel` does the bookkeeping (its `n_averaged` buffer counts the updates)."""

from __future__ import annotations

from torch import nn
from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn


def make_ema(module: nn.Module, decay: float, average_buffers: bool = True) -> AveragedModel | None:
    """A frozen deep copy of `module` that `update_parameters(module)` moves toward it; None when decay is 0.

    `average_buffers`: average the floating buffers too (True), or copy every buffer from `module` at each
    update (False: for modules with integer buffers, which cannot be averaged)."""
    if decay <= 0:
        return None
    ema = AveragedModel(module, multi_avg_fn=get_ema_multi_avg_fn(decay), use_buffers=average_buffers)
    ema.requires_grad_(False)
    return ema
