"""The auxiliary action-space loss of the AR policy (ours, not the paper's; `BAATConfig.action_loss_weight`).

The cross-entropy of eq. (8) charges every wrong label the same, whether it moves the decoded chunk by a
hair or across the workspace. This loss charges the policy by the action it implies: each slot's
teacher-forced label distributions p(c_l^(m) | c^{<l}, o) give the expected coordinates
E_p[r(c_l^(m))] (`ActionTokenizer.expected_coords`), the frozen tokenizer decodes them with the executed
history (`decode_coords_differentiable`: gradients reach the policy, the tokenizer's weights do not change),
and the loss is the mean L1 distance to the demonstrated chunk in the tokenizer's normalized units, over its
valid (unpadded) steps:

    L_act = mean_{h, d valid} | n(D(E_p[Z_q], a_{t-1}))_{h,d} - n(a_{t:t+H})_{h,d} |

where n is the tokenizer's normalization and D its decoder. It trains what `decoding="expected"` executes.
"""

from __future__ import annotations

import torch
from torch import Tensor
from torch.nn import functional as F


def factor_probs(logits: list[Tensor], k_max: int) -> Tensor:
    """M factor logits (B, L, K_m) -> label distributions (B, L, M, K_max), zero beyond K_m."""
    return torch.stack([F.pad(lg.float().softmax(-1), (0, k_max - lg.shape[-1])) for lg in logits], dim=2)


def action_space_loss(tokenizer, logits: list[Tensor], chunk: Tensor, valid: Tensor, history: Tensor,
                      history_mask: Tensor, reduction: str = "mean") -> Tensor:
    """L_act above.

    Args:
        tokenizer: a frozen `ActionTokenizer` with ordered labels (`expected_coords`) and
            `decode_coords_differentiable`.
        logits: M tensors (B, L, K_m), the AR model's teacher-forced logits.
        chunk: (B, H, D) raw demonstrated actions; valid: (B, H) bool, False on padded steps.
        history: (B, D) raw executed action before the chunk; history_mask: (B,) bool, False where absent.
        reduction: "mean" -> scalar; "none" -> (B,) per-sample losses.
    """
    if reduction not in ("mean", "none"):
        raise ValueError(f"reduction must be 'mean' or 'none', got reduction={reduction!r}")
    k_max = max(lg.shape[-1] for lg in logits)
    z = tokenizer.expected_coords(factor_probs(logits, k_max))  # (B, L, M)
    decoded = tokenizer.decode_coords_differentiable(z, history, history_mask)  # (B, H, D) raw
    err = (tokenizer.normalize(decoded) - tokenizer.normalize(chunk.float())).abs()  # (B, H, D)
    w = valid.to(err.dtype)[..., None].expand_as(err)  # (B, H, D)
    per_sample = (err * w).sum(dim=(1, 2)) / w.sum(dim=(1, 2)).clamp_min(1)  # (B,)
    return per_sample.mean() if reduction == "mean" else per_sample
