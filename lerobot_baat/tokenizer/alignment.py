"""Behavioural alignment (paper Section III-B): the matching space, pair selection and eq. (3).

Matching space. Each chunk becomes a normalized motion sequence tau_i = [u_i^1, ..., u_i^T]:
- the chosen action dims (`matching_dims`; the gripper is left out by default),
- as increments u^h = a^{h+1} - a^h of the normalized actions (`matching_increments=True`, for
  position-target robots) or as the normalized actions themselves (`False`, for delta/velocity actions),
- scaled per chunk by max(RMS(tau), eps) (`matching_normalization="chunk_rms"`), so that the same motion
  at another amplitude matches, while near-still chunks are not blown up by dividing by ~0.

Selection. Soft-DTW (or pointwise L2 for the ablation) over all pairs i < j of the mini-batch; the
K lowest-cost pairs form the set P. Chunks with padded steps never take part (padding would enter the
cost), and pairs sharing the exclusion key (episode by default) are skipped.
"""

from __future__ import annotations

import torch
from torch import Tensor

from lerobot_baat.tokenizer.config import BAATTokenizerConfig
from lerobot_baat.tokenizer.soft_dtw import select_pairs


def pair_groups(batch: dict, exclusion: str) -> Tensor | None:
    """Pair-exclusion keys (B,) of a batch for `pair_exclusion` (episode or task index; None for "none"
    or when the batch has no such key): pairs sharing a key are never selected."""
    key = {"episode": "episode_index", "task": "task_index"}.get(exclusion)
    return None if key is None else batch.get(key)


def matching_sequences(
    actions: Tensor, dims: list[int], increments: bool, normalization: str, eps: float
) -> Tensor:
    """Build tau from normalized action chunks.

    actions: (B, H, D) normalized -> (B, T, len(dims)) with T = H - 1 for increments, else H.
    """
    x = actions[..., dims]  # (B, H, d)
    if increments:
        x = x[:, 1:] - x[:, :-1]  # (B, H - 1, d)
    if normalization == "chunk_rms":
        rms = x.pow(2).mean(dim=(1, 2), keepdim=True).sqrt()  # (B, 1, 1)
        x = x / rms.clamp_min(eps)
    return x


@torch.no_grad()
def select_alignment_pairs(
    actions: Tensor, valid: Tensor | None, groups: Tensor | None, cfg: BAATTokenizerConfig
) -> Tensor:
    """Pick the alignment set P.

    Args:
        actions: (B, H, D) normalized chunks.
        valid: (B, H) bool, False on padded steps, or None when every step is real.
        groups: (B,) exclusion keys (episode or task index), or None.
    Returns:
        (K', 2) int64 pairs (i < j) into the batch, lowest cost first; K' <= cfg.num_pairs.
    """
    if not cfg.alignment_enabled:
        return actions.new_zeros((0, 2), dtype=torch.long)
    keep = torch.arange(actions.shape[0], device=actions.device)
    if valid is not None:
        keep = keep[valid.all(dim=1)]  # whole chunks only
    if keep.numel() < 2:
        return actions.new_zeros((0, 2), dtype=torch.long)
    tau = matching_sequences(
        actions[keep].float(),
        cfg.resolved_matching_dims(),
        cfg.matching_increments,
        cfg.matching_normalization,
        cfg.matching_eps,
    )  # (B', T, d)
    sub_groups = groups[keep] if groups is not None else None
    pairs = select_pairs(tau, k=cfg.num_pairs, gamma=cfg.soft_dtw_gamma, groups=sub_groups, cost=cfg.pairing)
    return keep[pairs]  # (K', 2) back to batch indices


def alignment_loss(z_q: Tensor, pairs: Tensor) -> Tensor:
    """Eq. (3): mean squared distance between the quantized coordinates of each selected pair.

    z_q: (B, L, M) FSQ coordinates (straight-through); pairs: (K, 2). Returns a scalar
    (1 / (|P| L M)) sum_{(i,j) in P} ||Z_q,i - Z_q,j||_F^2, and 0 when P is empty.
    """
    if pairs.numel() == 0:
        return z_q.sum() * 0.0
    diff = z_q[pairs[:, 0]] - z_q[pairs[:, 1]]  # (K, L, M)
    return diff.pow(2).mean()
