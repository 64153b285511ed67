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
- the cost is symmetric, so each unordered pair is computed once and the result is mirrored; pairs
  are enumerated cyclically, (i, (i + o) mod B) for o = 0..B//2, so that every row has the same
  number of partners and the local costs of a block of rows are one batched GEMM;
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
from numbers import Integral, Real

import torch
from torch import Tensor

logger = logging.getLogger(__name__)

# What `select_pairs` ranks by, named as `BAATTokenizerConfig.pairing` names it: raw Soft-DTW (the paper) or
# pointwise "l2" (its ablation).
COSTS = ("soft_dtw", "l2")

# Pairs per block of the DP. On CPU a block small enough for the DP's working set (about 10 rows of
# (H, pairs) values) to stay in cache is faster than one pass over all pairs (measured on a 2-core
# EPYC); on CUDA one pass over all pairs is best (fewer kernel launches), so only a memory bound
# applies there: the (H, H, pairs) cost tensor and the GEMM output before it dominate.
_CPU_BLOCK_CELLS = 1 << 16  # H * pairs per block on CPU
_CUDA_BLOCK_COSTS = 1 << 26  # H * H * pairs per block on CUDA (256 MiB of float32 per cost buffer)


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


def _pairs_per_block(horizon: int, device: torch.device) -> int:
    if device.type == "cpu":
        return max(1, _CPU_BLOCK_CELLS // horizon)
    return max(1, _CUDA_BLOCK_COSTS // (horizon * horizon))


# --------------------------------------------------------------------------------------------------
# Equations
# --------------------------------------------------------------------------------------------------
def squared_euclidean_cost(xa: Tensor, xb_window: Tensor, out: Tensor) -> Tensor:
    """Local matching cost ||u_i^p - u_j^q||_2^2 for every cell of a block of pairs (BAAT eq. (2)).

    The summand of eq. (2) and Cuturi & Blondel's Delta(x, y). Expanded as
    ||u||^2 + ||v||^2 - 2 u.v, i.e. one batched GEMM of augmented vectors [u, ||u||^2, 1] and
    [-2v, 1, ||v||^2]; the rounding of the expansion (a few float eps times ||u||^2 + ||v||^2) can
    make a cost slightly negative, so it is clamped at 0. Written pairs-last: cell-major, pair index
    contiguous.

    Args:
        xa: (Bi, H, K) augmented steps [u, ||u||^2, 1] of the first sequence of each block row i.
        xb_window: (Bi, K, H, O) augmented steps [-2v, 1, ||v||^2] of the second sequences, one per
            pair (i, o): xb_window[i, :, q, o] is step q of the sequence paired with row i at offset o.
        out: (H, H, Bi, O) destination, out[p, q, i, o] = cost between step p of the first and step q
            of the second sequence of pair (i, o).
    Returns:
        ``out``.
    """
    n_rows, horizon, k_aug = xa.shape
    gram = torch.bmm(xa, xb_window.reshape(n_rows, k_aug, -1))  # (Bi, H, H*O)
    gram = gram.view(n_rows, horizon, horizon, -1).permute(1, 2, 0, 3)  # (H, H, Bi, O) view
    return torch.clamp_min(gram, 0.0, out=out)  # (H, H, Bi, O), one pass: clamp + transpose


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


class _SoftDTWBlock:
    """Soft-DTW recursion (Cuturi & Blondel 2017, Algorithm 1) for a block of pairs, in units of gamma ln 2.

    R[0, 0] = 0, R[i, 0] = R[0, j] = big, and for 1 <= i, j <= H
        R[i, j] = cost(i, j) + min_2(R[i-1, j-1], R[i-1, j], R[i, j-1]);
    the value is R[H, H]. The table is swept by anti-diagonals k = i + j = 2..2H, all pairs at once.
    Each anti-diagonal is stored by row i in an (H+1, P) buffer (P = Bi*O pairs, contiguous), so the
    three predecessors of its valid rows lo..hi are the contiguous slices prev2[lo-1:hi],
    prev1[lo-1:hi] and prev1[lo:hi+1], and its costs cost[i-1, k-i-1] are the rows of a strided view
    of the (H, H, P) cost tensor. Buffers and all per-anti-diagonal views are built once and reused
    for every block of the same shape.
    """

    def __init__(self, horizon: int, n_pairs: int, dtype: torch.dtype, device: torch.device, big: float):
        self.big = big
        self.cost = torch.empty(horizon, horizon, n_pairs, dtype=dtype, device=device)  # (H, H, P)
        self.diags = torch.empty(3, horizon + 1, n_pairs, dtype=dtype, device=device)  # k-2, k-1, k
        work_min = torch.empty(horizon, n_pairs, dtype=dtype, device=device)
        work_exp = torch.empty(3, horizon, n_pairs, dtype=dtype, device=device)
        step = (horizon - 1) * n_pairs  # cost[p, q] -> cost[p + 1, q - 1]: one row down the anti-diagonal
        self.steps = []
        for k in range(2, 2 * horizon + 1):
            lo, hi = max(1, k - horizon), min(horizon, k - 1)  # valid rows i of anti-diagonal k
            n = hi - lo + 1
            prev2, prev1, cur = self.diags[(k - 2) % 3], self.diags[(k - 1) % 3], self.diags[k % 3]
            # cells (i, j = k - i), i = lo..hi -> cost[i - 1, j - 1]
            first = ((lo - 1) * horizon + (k - lo - 1)) * n_pairs
            cost_k = self.cost.as_strided((n, n_pairs), (step, 1), self.cost.storage_offset() + first)
            self.steps.append(
                (prev2[lo - 1 : hi], prev1[lo - 1 : hi], prev1[lo : hi + 1], work_min[:n], work_exp[:, :n],
                 cur[lo : hi + 1], cost_k)
            )  # fmt: skip
        self.result = self.diags[(2 * horizon) % 3, horizon]  # (P,) R[H, H]

    def run(self) -> Tensor:
        """Run the recursion on the current content of ``self.cost``; returns a view of R[H, H], (P,)."""
        # Rows 0 and k of anti-diagonal k are the boundary cells (0, k) and (k, 0). Computed rows never
        # include row 0, and row k of a buffer is first written after anti-diagonal k, so one fill
        # keeps them all `big`; R[0, 0] = 0 is reset to `big` once anti-diagonal 2 has read it.
        self.diags.fill_(self.big)
        self.diags[0, 0] = 0.0
        for index, (a, b, c, work_min, work_exp, out, cost_k) in enumerate(self.steps):
            softmin3(a, b, c, work_min, work_exp, out)
            out.add_(cost_k)
            if index == 0:
                self.diags[0, 0] = self.big
        return self.result


@torch.no_grad()
def pairwise_soft_dtw(x: Tensor, gamma: float) -> Tensor:
    """Soft-DTW between every pair of sequences of a batch (the matching cost of BAAT Sec. III-B).

    sdtw_gamma(x_i, x_j) = min^gamma over alignment paths of the summed squared Euclidean step costs
    (Cuturi & Blondel 2017, Algorithm 1; the smoothed form of BAAT eq. (2)), with R[0,0] = 0,
    R[i,0] = R[0,j] = inf (a large finite value here), value R[H, H]. It is computed for EVERY pair,
    the diagonal (i, i) included (sdtw(x, x) is not 0 and may be negative), batched over all pairs
    at once; the cost is symmetric, so each unordered pair is computed once and mirrored.

    Pairs are enumerated cyclically as (i, (i + o) mod B), o = 0..B//2: every unordered pair {i, j}
    (and every (i, i)) appears once (for even B the B/2 pairs at o = B/2 are computed twice and one
    copy is dropped), and each row i has the same number of partners, so a block of rows is one
    batched GEMM for the local costs and one dense pairs-last DP. A pair may thus be computed as
    sdtw(x_j, x_i) with j < i, which is the same quantity (the recursion is symmetric under
    transposing the cost matrix). On CPU the rows are processed in cache-sized blocks (a short loop
    over blocks of pairs, not over pairs); on CUDA all pairs usually fit in one block.

    Precision: the local costs use the expanded form ||u||^2 + ||v||^2 - 2 u.v on centred data; in
    float32 the values agree with a float64 per-pair recursion to a few 1e-7 relative (measured
    ~6e-5 absolute on values ~190 for H=20, D=4, gamma=0.1).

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
    device, dtype = xc.device, xc.dtype
    unit = gamma * math.log(2.0)  # the DP works in units of gamma ln 2 (base-2 soft-min)
    # Centre first (distances are translation invariant): it keeps ||u||^2 small relative to
    # ||u - v||^2 when the data share an offset, which bounds the rounding of the expanded cost.
    xs = (xc - xc.mean(dim=(0, 1))) * (1.0 / math.sqrt(unit))  # (B, H, D); ||xs_p - xs_q||^2 = cost / unit
    sq = (xs * xs).sum(-1, keepdim=True)  # (B, H, 1)
    ones = torch.ones_like(sq)
    x_aug = torch.cat([xs, sq, ones], dim=-1)  # (B, H, K), K = D + 2
    y_aug = torch.cat([-2.0 * xs, ones, sq], dim=-1)  # (B, H, K)
    k_aug = dim + 2
    big = torch.finfo(dtype).max / 4
    # Every path value must stay far below the boundary `big`: bound it by (2H - 1) cells of at most
    # (2 max ||u||)^2 each.
    bound = (2 * horizon - 1) * 4.0 * float(sq.max())
    if not bound < big / 16:
        raise ValueError(
            f"x: values too large for Soft-DTW in {dtype} with gamma={gamma} (path costs up to ~{bound:.3g} "
            f"in units of gamma ln 2, limit {big / 16:.3g}); rescale x or increase gamma"
        )

    n_offsets = batch // 2 + 1  # O partners (i + o) mod B per row
    rows_max = max(1, min(batch, _pairs_per_block(horizon, device) // n_offsets))
    n_blocks = -(-batch // rows_max)
    rows_per_block = -(-batch // n_blocks)  # balanced blocks; the last one wraps around cyclically
    n_rows_total = n_blocks * rows_per_block  # <= B + n_blocks - 1 < 2B
    # Cyclic extensions, so that rows i >= B and partners i + o >= B need no modulo.
    x_ext = x_aug.repeat(2, 1, 1)  # (2B, H, K)
    y_ext = y_aug.repeat(3, 1, 1).permute(2, 1, 0).contiguous()  # (K, H, 3B)
    length = y_ext.shape[-1]

    block = _SoftDTWBlock(horizon, rows_per_block * n_offsets, dtype, device, big)
    cost_view = block.cost.view(horizon, horizon, rows_per_block, n_offsets)  # (H, H, Bi, O)
    values = torch.empty(n_rows_total, n_offsets, dtype=dtype, device=device)  # (rows, O)
    for b in range(n_blocks):
        i0 = b * rows_per_block
        # window[i, k, q, o] = y_ext[k, q, i0 + i + o]
        window = y_ext.as_strided(
            (rows_per_block, k_aug, horizon, n_offsets),
            (1, horizon * length, length, 1),
            y_ext.storage_offset() + i0,
        )  # (Bi, K, H, O) view
        squared_euclidean_cost(x_ext[i0 : i0 + rows_per_block], window.contiguous(), cost_view)
        values[i0 : i0 + rows_per_block] = block.run().view(rows_per_block, n_offsets)
    values = values[:batch].mul_(unit)  # (B, O)
    _check_finite_result(values, "Soft-DTW")
    rows = torch.arange(batch, device=device)[:, None].expand(batch, n_offsets)  # (B, O)
    offsets = torch.arange(n_offsets, device=device)[None, :].expand(batch, n_offsets)  # (B, O)
    cols = (rows + offsets) % batch  # (B, O)
    # Even B: offset B/2 reaches each of its pairs from both ends; keep one, so that every entry of
    # the result is written exactly once (exact symmetry, deterministic scatter).
    keep = ~((2 * offsets == batch) & (rows >= batch // 2))  # (B, O)
    rows, cols, values = rows[keep], cols[keep], values[keep]  # (B(B+1)/2,)
    out = torch.empty(batch, batch, dtype=dtype, device=device)  # (B, B)
    out[rows, cols] = values
    out[cols, rows] = values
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
        gamma: Soft-DTW temperature, > 0 (not read for "l2").
        groups: optional (B,) integer tensor; pairs whose two entries share a group (e.g. the same
            episode) are never selected. None: no exclusion.
        cost: "soft_dtw" (raw Soft-DTW, the paper's choice, default) or "l2" (pointwise squared L2,
            the paper's ablation).
    Returns:
        (n, 2) int64 tensor on x's device, n = min(k, number of valid pairs): each row (i, j) with
        i < j, rows sorted by increasing cost (ties in the returned set ordered by (i, j)). If fewer
        than k valid pairs exist, all of them are returned (n < k); with none, the shape is (0, 2).
    Raises:
        ValueError: bad x, k, gamma, groups or cost (see the message).
    """
    xc = _check_x(x)
    batch = xc.shape[0]
    if isinstance(k, bool) or not isinstance(k, Integral) or k < 1:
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
        costs = pairwise_soft_dtw(xc, gamma)  # (B, B)
    rows, cols = _pairs_upper(batch, xc.device, diagonal=False)  # (P,), P = B(B-1)/2
    values = costs[rows, cols]  # (P,)
    if groups is not None:
        g = groups.to(xc.device)
        keep = g[rows] != g[cols]  # (P,)
        rows, cols, values = rows[keep], cols[keep], values[keep]  # (P_valid,)
    k = int(k)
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
