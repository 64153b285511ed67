"""Soft-DTW matching cost and pair selection for BAAT's behavioural alignment.

BAAT (paper Sec. III-B, "Behavioral alignment") represents every action chunk of a mini-batch as a
motion-increment sequence tau_i = [u_i^1, ..., u_i^H] and compares chunks with the DTW cost of eq. (2),

    d_DTW(tau_i, tau_j) = min_{pi in Pi} sum_{(p, q) in pi} ||u_i^p - u_j^q||_2^2,

replaced by its smoothed counterpart Soft-DTW (Cuturi & Blondel, "Soft-DTW: a Differentiable Loss
Function for Time-Series", ICML 2017). The K_pair lowest-cost pairs among all 1 <= i < j <= B form the
set P that the alignment loss of eq. (3) acts on. Selection needs no gradient, so everything here runs
under ``torch.no_grad()`` and returns tensors without autograd history.

Written from the papers' definitions. Implementation choices (see the project notes, tokenizer
anchors Sec. 3):
- all pairs of the batch are computed at once in a pairs-last layout (the pair index is the last,
  contiguous dimension), sweeping the 2H-1 anti-diagonals of the DP table; each anti-diagonal touches
  only its valid rows, and its three predecessors are contiguous slices of the two previous
  anti-diagonals (no gathers inside the loop);
- the cost is symmetric, so only pairs i <= j are computed and the result is mirrored;
- the boundary R[i,0] = R[0,j] uses a large finite value instead of inf, so no inf - inf can occur;
- the soft-min subtracts the elementwise minimum before exponentiating (no stack + logsumexp);
- the DP runs in units of gamma*ln(2) (inputs are scaled by 1/sqrt(gamma ln 2), so the local cost
  is already divided by gamma ln 2), which turns the soft-min into base-2 exp2/log2: on CPU, torch's
  exp2 is ~2x faster than exp and, unlike exp, has no slow path for large negative arguments
  (measured 0.3-0.9 ns vs 17-50 ns per element); the result is multiplied back at the end;
- float16/bfloat16 inputs are computed in float32 (and returned as float32); float32 and float64
  inputs are computed and returned in their own dtype.
"""

from __future__ import annotations

import logging
import math
from numbers import Real

import torch
from torch import Tensor

logger = logging.getLogger(__name__)

COSTS = ("soft_dtw", "divergence", "l2")

# Pairs per chunk of the DP. On CPU a chunk small enough for the working set (~10 rows of
# (H, chunk) floats) to stay in cache is faster than one pass over all pairs; on CUDA one pass over
# all pairs is best (fewer kernel launches), so only a memory bound applies there.
_CPU_CHUNK_ELEMENTS = 1 << 16  # H * pairs per chunk on CPU
_CUDA_CHUNK_ELEMENTS = 1 << 26  # H * D * pairs per chunk on CUDA (~256 MiB of float32 per buffer)


# --------------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------------
def _check_x(x: Tensor, name: str = "x") -> Tensor:
    """Validate a (B, H, D) batch of sequences; return it in its compute dtype (float32 or float64)."""
    if not isinstance(x, Tensor):
        raise ValueError(f"{name} must be a torch.Tensor of shape (B, H, D), got {type(x).__name__}")
    if x.dim() != 3:
        raise ValueError(f"{name} must be 3-D with shape (B, H, D), got {x.dim()}-D shape {tuple(x.shape)}")
    if not x.is_floating_point():
        raise ValueError(f"{name} must have a floating-point dtype, got dtype={x.dtype}")
    if min(x.shape) < 1:
        raise ValueError(f"{name} must have B, H, D >= 1, got shape {tuple(x.shape)}")
    if not bool(torch.isfinite(x).all()):
        n_bad = int((~torch.isfinite(x)).sum())
        raise ValueError(f"{name} must be finite, got {n_bad} NaN/inf value(s) in shape {tuple(x.shape)}")
    compute_dtype = torch.float64 if x.dtype == torch.float64 else torch.float32
    return x.detach().to(compute_dtype)


def _check_gamma(gamma: float) -> float:
    if isinstance(gamma, bool) or not isinstance(gamma, Real) or not math.isfinite(float(gamma)):
        raise ValueError(f"gamma must be a finite real number > 0, got gamma={gamma!r}")
    if gamma <= 0:
        raise ValueError(f"gamma must be > 0, got gamma={gamma!r}")
    return float(gamma)


def _check_finite_result(values: Tensor, what: str) -> None:
    if not bool(torch.isfinite(values).all()):
        raise ValueError(
            f"x: {what} overflowed the compute dtype (non-finite result); the magnitude of x is too "
            f"large for it (or gamma too small): rescale x"
        )


def _pairs_upper(batch: int, device: torch.device, diagonal: bool) -> tuple[Tensor, Tensor]:
    """Row-major indices (I, J) of the pairs i <= j (diagonal=True) or i < j, each of shape (P,)."""
    ij = torch.triu_indices(batch, batch, offset=0 if diagonal else 1, device=device)  # (2, P)
    return ij[0], ij[1]


def _chunk_size(horizon: int, dim: int, device: torch.device) -> int:
    if device.type == "cpu":
        return max(1, _CPU_CHUNK_ELEMENTS // horizon)
    return max(1, _CUDA_CHUNK_ELEMENTS // (horizon * max(dim, 3)))


# --------------------------------------------------------------------------------------------------
# Equations
# --------------------------------------------------------------------------------------------------
def squared_euclidean_cost(a: Tensor, b: Tensor, work: Tensor, out: Tensor) -> Tensor:
    """Local matching cost ||u_i^p - u_j^q||_2^2 (the summand of BAAT eq. (2); Cuturi & Blondel's Delta).

    Computed as the sum of squared differences (not ||a||^2 + ||b||^2 - 2ab), so near-identical
    sequences get an accurate, non-negative cost.

    Args:
        a: (D, n, P) steps of the first sequence of each pair, for n cells.
        b: (D, n, P) matching steps of the second sequence.
        work: (D, n, P) scratch buffer.
        out: (n, P) destination.
    Returns:
        ``out``, (n, P).
    """
    torch.sub(a, b, out=work)  # (D, n, P)
    work.mul_(work)
    return torch.sum(work, dim=0, out=out)  # (n, P)


def softmin3(a: Tensor, b: Tensor, c: Tensor, work_min: Tensor, work_exp: Tensor, out: Tensor) -> Tensor:
    """Soft-min in base 2, min_2(a, b, c) = -log2(2^-a + 2^-b + 2^-c).

    Cuturi & Blondel 2017, Sec. 2: min^gamma(a_1..a_n) = -gamma log sum_i exp(-a_i / gamma). With
    values expressed in units of gamma*ln(2) (a' = a / (gamma ln 2)), min^gamma(a) = gamma ln(2) *
    min_2(a'), so the callers work in those units. Stable form: with m = min(a, b, c),
    min_2 = m - log2 sum_i 2^(m - a_i), where every exponent is <= 0 and one of them is 0, so the sum
    is in [1, 3].

    Args:
        a, b, c: (n, P) the three predecessors R[i-1, j-1], R[i-1, j], R[i, j-1].
        work_min: (n, P) scratch, receives m.
        work_exp: (3, n, P) scratch.
        out: (n, P) destination.
    Returns:
        ``out``, (n, P).
    """
    m = torch.minimum(a, b, out=work_min)
    torch.minimum(m, c, out=m)
    torch.sub(m, a, out=work_exp[0])
    torch.sub(m, b, out=work_exp[1])
    torch.sub(m, c, out=work_exp[2])
    work_exp.exp2_()  # (3, n, P)
    torch.sum(work_exp, dim=0, out=out)  # (n, P)
    out.log2_()
    return torch.sub(m, out, out=out)


def _soft_dtw_pairs(xa: Tensor, xb_rev: Tensor, big: float) -> Tensor:
    """Soft-DTW recursion (Cuturi & Blondel 2017, Algorithm 1) for P pairs, in units of gamma ln 2.

    R[0, 0] = 0, R[i, 0] = R[0, j] = big, and for 1 <= i, j <= H
        R[i, j] = cost(i, j) + min_2(R[i-1, j-1], R[i-1, j], R[i, j-1]);
    the value is R[H, H]. The table is swept by anti-diagonals k = i + j = 2..2H; each anti-diagonal
    is stored by row i in an (H+1, P) buffer, so its three predecessors are the contiguous slices
    prev2[lo-1:hi], prev1[lo-1:hi] and prev1[lo:hi+1] of the two previous anti-diagonals.

    Args:
        xa: (D, H, P) first sequence of each pair, already scaled by 1/sqrt(gamma ln 2).
        xb_rev: (D, H, P) second sequence of each pair, time-reversed (step H-1 first) and scaled, so
            that the steps j = k - i of anti-diagonal k form a contiguous ascending slice.
        big: finite stand-in for the infinite boundary.
    Returns:
        (P,) R[H, H] / (gamma ln 2) for every pair.
    """
    dim, horizon, n_pairs = xa.shape
    diags = xa.new_full((3, horizon + 1, n_pairs), big)  # rolling anti-diagonals k-2, k-1, k
    diags[0, 0] = 0.0  # anti-diagonal 0 holds R[0, 0]
    work_cost = xa.new_empty(dim, horizon, n_pairs)
    work_min = xa.new_empty(horizon, n_pairs)
    work_exp = xa.new_empty(3, horizon, n_pairs)
    cost = xa.new_empty(horizon, n_pairs)
    for k in range(2, 2 * horizon + 1):
        lo, hi = max(1, k - horizon), min(horizon, k - 1)  # valid rows i of anti-diagonal k
        n = hi - lo + 1
        prev2, prev1, cur = diags[(k - 2) % 3], diags[(k - 1) % 3], diags[k % 3]
        # cells (i, j = k - i), i = lo..hi: step i-1 of the first sequence, step j-1 of the second,
        # which is index horizon - k + i of the reversed one.
        r0 = horizon - k + lo
        squared_euclidean_cost(
            xa[:, lo - 1 : hi], xb_rev[:, r0 : r0 + n], work_cost[:, :n], cost[:n]
        )  # (n, P)
        out = cur[lo : hi + 1]  # (n, P)
        softmin3(prev2[lo - 1 : hi], prev1[lo - 1 : hi], prev1[lo : hi + 1], work_min[:n], work_exp[:, :n], out)
        out.add_(cost[:n])
        if k <= horizon:  # boundary cells (0, k) and (k, 0), read by anti-diagonals k+1 and k+2
            cur[0] = big
            cur[k] = big
    return diags[(2 * horizon) % 3, horizon].clone()  # (P,)


@torch.no_grad()
def pairwise_soft_dtw(x: Tensor, gamma: float) -> Tensor:
    """Soft-DTW between every pair of sequences of a batch (the matching cost of BAAT Sec. III-B).

    sdtw_gamma(x_i, x_j) = min^gamma over alignment paths of the summed squared Euclidean step costs
    (Cuturi & Blondel 2017, Algorithm 1; the smoothed form of BAAT eq. (2)), with R[0,0] = 0,
    R[i,0] = R[0,j] = inf (a large finite value here), value R[H, H]. It is computed for EVERY pair,
    the diagonal (i, i) included (sdtw(x, x) is not 0 and may be negative), batched over all pairs
    i <= j at once and mirrored, since the cost is symmetric.

    Runs under ``torch.no_grad()``: pair selection needs no gradient; the result carries no autograd
    history. Works on CPU and CUDA. float16/bfloat16 inputs are computed in float32 and the result is
    float32; float32/float64 inputs are computed and returned in their own dtype.

    Args:
        x: (B, H, D) finite sequences (e.g. normalised motion increments).
        gamma: soft-min temperature, > 0; gamma -> 0 gives hard DTW.
    Returns:
        (B, B) symmetric matrix of Soft-DTW values.
    Raises:
        ValueError: x is not a 3-D finite floating-point tensor, or gamma is not a finite number > 0.
    """
    xc = _check_x(x)  # (B, H, D) float32 / float64
    gamma = _check_gamma(gamma)
    batch, horizon, dim = xc.shape
    big = torch.finfo(xc.dtype).max / 4
    unit = gamma * math.log(2.0)  # the DP works in units of gamma ln 2 (base-2 soft-min)
    xt = (xc * (1.0 / math.sqrt(unit))).permute(2, 1, 0).contiguous()  # (D, H, B)
    xt_rev = xt.flip(1).contiguous()  # (D, H, B), step H-1 first
    rows, cols = _pairs_upper(batch, xc.device, diagonal=True)  # (P,), (P,)
    values = torch.empty(rows.numel(), dtype=xc.dtype, device=xc.device)  # (P,)
    chunk = _chunk_size(horizon, dim, xc.device)
    for start in range(0, rows.numel(), chunk):
        r, c = rows[start : start + chunk], cols[start : start + chunk]
        xa = xt.index_select(2, r)  # (D, H, p)
        xb = xt_rev.index_select(2, c)  # (D, H, p)
        values[start : start + chunk] = _soft_dtw_pairs(xa, xb, big)
    values.mul_(unit)
    _check_finite_result(values, "Soft-DTW")
    out = xc.new_empty(batch, batch)  # (B, B)
    out[rows, cols] = values
    out[cols, rows] = values
    return out


@torch.no_grad()
def soft_dtw_divergence(x: Tensor, gamma: float) -> Tensor:
    """Soft-DTW divergence between every pair of sequences of a batch.

    D(x_i, x_j) = sdtw(x_i, x_j) - (sdtw(x_i, x_i) + sdtw(x_j, x_j)) / 2 (Blondel, Mensch & Vert,
    "Differentiable Divergences Between Time Series", AISTATS 2021). Unlike raw Soft-DTW it is 0 on
    the diagonal and >= 0 (up to rounding), so pairs with different self-similarity compare fairly.
    Reuses :func:`pairwise_soft_dtw`; same dtype rules, no gradient.

    Args:
        x: (B, H, D) finite sequences.
        gamma: soft-min temperature, > 0.
    Returns:
        (B, B) symmetric divergence matrix.
    """
    sdtw = pairwise_soft_dtw(x, gamma)  # (B, B)
    self_term = torch.diagonal(sdtw)  # (B,)
    out = sdtw - 0.5 * (self_term[:, None] + self_term[None, :])  # (B, B)
    out.fill_diagonal_(0.0)  # exactly 0 by definition
    return out


@torch.no_grad()
def pairwise_l2(x: Tensor) -> Tensor:
    """Pointwise squared L2 between sequences: sum_h sum_d (x_i[h, d] - x_j[h, d])^2.

    The pointwise matching cost of the paper's ablation (Table "pairs": L2 vs Soft-DTW), i.e. eq. (2)
    restricted to the identity alignment path p = q. Computed from differences (not a Gram matrix),
    for i <= j and mirrored. Same dtype rules as :func:`pairwise_soft_dtw`; no gradient.

    Args:
        x: (B, H, D) finite sequences.
    Returns:
        (B, B) symmetric matrix with a zero diagonal.
    """
    xc = _check_x(x)  # (B, H, D)
    batch = xc.shape[0]
    flat = xc.reshape(batch, -1)  # (B, H*D)
    rows, cols = _pairs_upper(batch, xc.device, diagonal=False)  # (P,)
    values = torch.empty(rows.numel(), dtype=xc.dtype, device=xc.device)
    chunk = max(1, (1 << 22) // flat.shape[1])
    for start in range(0, rows.numel(), chunk):
        diff = flat[rows[start : start + chunk]] - flat[cols[start : start + chunk]]  # (p, H*D)
        values[start : start + chunk] = diff.mul_(diff).sum(dim=1)
    _check_finite_result(values, "L2 cost")
    out = xc.new_zeros(batch, batch)  # (B, B)
    out[rows, cols] = values
    out[cols, rows] = values
    return out


@torch.no_grad()
def select_pairs(
    x: Tensor,
    k: int,
    gamma: float,
    groups: Tensor | None = None,
    cost: str = "soft_dtw",
) -> Tensor:
    """Select the k lowest-cost pairs (i < j) of a batch: the set P of BAAT Sec. III-B.

    Args:
        x: (B, H, D) finite matching sequences (normalised motion increments).
        k: number of pairs K_pair, >= 1.
        gamma: Soft-DTW temperature, > 0 (used by "soft_dtw" and "divergence"; not read for "l2").
        groups: optional (B,) integer tensor; pairs whose two entries share a group (e.g. the same
            episode) are never selected. None: no exclusion.
        cost: "soft_dtw" (raw Soft-DTW, the paper's choice, default), "divergence" (Soft-DTW
            divergence) or "l2" (pointwise squared L2, the paper's ablation).
    Returns:
        (n, 2) int64 tensor on x's device, n = min(k, number of valid pairs): each row (i, j) with
        i < j, rows sorted by increasing cost (ties in the returned set ordered by (i, j)). If fewer
        than k valid pairs exist, all of them are returned (n < k); with none, the shape is (0, 2).
    Raises:
        ValueError: bad x, k, gamma, groups or cost (see the message).
    """
    xc = _check_x(x)
    batch = xc.shape[0]
    if isinstance(k, bool) or not isinstance(k, int) or k < 1:
        raise ValueError(f"k must be an integer >= 1, got k={k!r}")
    if cost not in COSTS:
        raise ValueError(f"cost must be one of {COSTS}, got cost={cost!r}")
    if groups is not None:
        if not isinstance(groups, Tensor):
            raise ValueError(f"groups must be a (B,) integer tensor or None, got {type(groups).__name__}")
        if groups.shape != (batch,):
            raise ValueError(f"groups must have shape (B,) = ({batch},), got shape {tuple(groups.shape)}")
        if groups.is_floating_point() or groups.is_complex():
            raise ValueError(f"groups must have an integer dtype, got dtype={groups.dtype}")
    if cost == "l2":
        costs = pairwise_l2(xc)  # (B, B)
    else:
        gamma = _check_gamma(gamma)
        costs = (pairwise_soft_dtw if cost == "soft_dtw" else soft_dtw_divergence)(xc, gamma)  # (B, B)
    rows, cols = _pairs_upper(batch, xc.device, diagonal=False)  # (P,), P = B(B-1)/2
    values = costs[rows, cols]  # (P,)
    if groups is not None:
        g = groups.to(xc.device)
        keep = g[rows] != g[cols]  # (P,)
        rows, cols, values = rows[keep], cols[keep], values[keep]  # (P_valid,)
    n = min(k, values.numel())
    if n < k:
        logger.debug("select_pairs: only %d valid pairs for k=%d; returning all of them", n, k)
    if n == 0:
        return torch.empty(0, 2, dtype=torch.long, device=xc.device)
    top_values, top_pos = torch.topk(values, n, largest=False, sorted=True)  # (n,)
    # Deterministic order among equal costs: by position (row-major (i, j)), then stable by value.
    by_pos = torch.argsort(top_pos)
    top_pos, top_values = top_pos[by_pos], top_values[by_pos]
    order = torch.sort(top_values, stable=True).indices
    top_pos = top_pos[order]
    return torch.stack([rows[top_pos], cols[top_pos]], dim=1)  # (n, 2)
