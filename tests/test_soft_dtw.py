"""Soft-DTW matching cost and pair selection (lerobot_baat/tokenizer/soft_dtw.py) against brute-force references."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from lerobot_baat.tokenizer import soft_dtw
from lerobot_baat.tokenizer.soft_dtw import COSTS, pairwise_l2, pairwise_soft_dtw, select_pairs

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


# ------------------------------------------------------------------------------------------------
# Brute-force float64 references, one pair at a time
# ------------------------------------------------------------------------------------------------
def ref_soft_dtw(a: np.ndarray, b: np.ndarray, gamma: float) -> float:
    """Cuturi & Blondel 2017, Algorithm 1, with inf boundaries, in float64."""
    n, m = len(a), len(b)
    cost = ((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)
    r = np.full((n + 1, m + 1), np.inf)
    r[0, 0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            z = -np.array([r[i - 1, j - 1], r[i - 1, j], r[i, j - 1]]) / gamma
            zmax = z.max()
            r[i, j] = cost[i - 1, j - 1] - gamma * (zmax + np.log(np.exp(z - zmax).sum()))
    return float(r[n, m])


def ref_hard_dtw(a: np.ndarray, b: np.ndarray) -> float:
    n, m = len(a), len(b)
    cost = ((a[:, None, :] - b[None, :, :]) ** 2).sum(-1)
    r = np.full((n + 1, m + 1), np.inf)
    r[0, 0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            r[i, j] = cost[i - 1, j - 1] + min(r[i - 1, j - 1], r[i - 1, j], r[i, j - 1])
    return float(r[n, m])


def ref_matrix(x: torch.Tensor, fn) -> np.ndarray:
    xs = x.double().cpu().numpy()
    return np.array([[fn(xs[i], xs[j]) for j in range(len(xs))] for i in range(len(xs))])


def ref_select(costs: np.ndarray, k: int, groups=None) -> list[tuple[int, int]]:
    batch = len(costs)
    pairs = [
        (costs[i, j], i, j)
        for i in range(batch)
        for j in range(i + 1, batch)
        if groups is None or groups[i] != groups[j]
    ]
    return [(i, j) for _, i, j in sorted(pairs)[:k]]


def delannoy(n: int, m: int) -> int:
    """Number of monotone alignment paths between sequences of lengths n+1 and m+1."""
    return sum(math.comb(m, k) * math.comb(n, k) * 2**k for k in range(min(n, m) + 1))


# ------------------------------------------------------------------------------------------------
# pairwise_soft_dtw
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("gamma", [0.01, 0.1, 1.0])
@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("horizon", [4, 5, 6, 7])
def test_matches_brute_force(horizon, dim, gamma):
    x = torch.randn(5, horizon, dim, dtype=torch.float64)
    ref = ref_matrix(x, lambda a, b: ref_soft_dtw(a, b, gamma))
    out = pairwise_soft_dtw(x, gamma)
    assert out.shape == (5, 5) and out.dtype == torch.float64
    np.testing.assert_allclose(out.numpy(), ref, rtol=1e-4, atol=1e-4 * np.abs(ref).max())
    out32 = pairwise_soft_dtw(x.float(), gamma)
    np.testing.assert_allclose(out32.double().numpy(), ref, rtol=1e-4, atol=1e-4 * np.abs(ref).max())


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("batch", [1, 2, 7, 12])
def test_several_blocks_and_batch_sizes(monkeypatch, device, batch):
    """Tiny blocks force the multi-block path (with the cyclic wrap-around of the last block)."""
    monkeypatch.setattr(soft_dtw, "_CPU_BLOCK_CELLS", 5 * 9)
    monkeypatch.setattr(soft_dtw, "_CUDA_BLOCK_COSTS", 25 * 9)
    x = torch.randn(batch, 5, 3, dtype=torch.float64)
    ref = ref_matrix(x, lambda a, b: ref_soft_dtw(a, b, 0.1))
    out = pairwise_soft_dtw(x.to(device), 0.1)
    assert out.device.type == device
    np.testing.assert_allclose(out.cpu().numpy(), ref, rtol=1e-4, atol=1e-4 * np.abs(ref).max())


@pytest.mark.parametrize("batch", [5, 8])
def test_symmetric_and_diagonal_included(batch):
    x = torch.randn(batch, 6, 2)
    out = pairwise_soft_dtw(x, 0.5)
    assert torch.equal(out, out.T)
    # The diagonal is computed, not assumed: sdtw(x, x) != 0 (here < 0 with gamma = 0.5).
    diag_ref = np.array([ref_soft_dtw(s, s, 0.5) for s in x.double().numpy()])
    np.testing.assert_allclose(torch.diagonal(out).double().numpy(), diag_ref, rtol=1e-4, atol=1e-5)
    assert (torch.diagonal(out) < 0).all()


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32, torch.bfloat16, torch.float16])
def test_dtypes(dtype):
    x = torch.randn(6, 5, 3).to(dtype)
    out = pairwise_soft_dtw(x, 0.1)
    expected_dtype = torch.float64 if dtype == torch.float64 else torch.float32
    assert out.dtype == expected_dtype
    ref = ref_matrix(x, lambda a, b: ref_soft_dtw(a, b, 0.1))  # reference on the rounded input
    np.testing.assert_allclose(out.double().numpy(), ref, rtol=1e-4, atol=1e-4 * np.abs(ref).max())


def test_small_gamma_approaches_hard_dtw():
    horizon = 6
    x = torch.randn(5, horizon, 2, dtype=torch.float64)
    hard = ref_matrix(x, ref_hard_dtw)
    # -gamma log(#paths) <= sdtw - dtw <= 0: the soft-min lies below the min by at most gamma log(n).
    n_paths = delannoy(horizon - 1, horizon - 1)
    gaps = []
    for gamma in (0.1, 1e-2, 1e-3):
        gap = pairwise_soft_dtw(x, gamma).numpy() - hard
        assert (gap <= 1e-9).all()
        assert (gap >= -gamma * math.log(n_paths) - 1e-9).all()
        gaps.append(np.abs(gap).max())
    assert gaps[0] > gaps[1] > gaps[2]
    soft = pairwise_soft_dtw(x, 1e-3).numpy()
    np.testing.assert_allclose(soft, hard, rtol=0, atol=1e-3 * math.log(n_paths))


def test_offset_data_keep_accuracy_in_float32():
    """A large common offset must not wreck the float32 local costs."""
    x = torch.randn(5, 6, 3, dtype=torch.float64) * 0.1 + 100.0
    ref = ref_matrix(x, lambda a, b: ref_soft_dtw(a, b, 0.01))
    out = pairwise_soft_dtw(x.float(), 0.01).double().numpy()
    np.testing.assert_allclose(out, ref, rtol=1e-3, atol=1e-3 * np.abs(ref).max())


def test_no_gradient_history():
    x = torch.randn(4, 5, 2, requires_grad=True)
    for out in (pairwise_soft_dtw(x, 0.1), pairwise_l2(x)):
        assert not out.requires_grad and out.grad_fn is None


# ------------------------------------------------------------------------------------------------
# L2
# ------------------------------------------------------------------------------------------------
def test_pairwise_l2_matches_brute_force():
    x = torch.randn(7, 5, 3, dtype=torch.float64)
    ref = ref_matrix(x, lambda a, b: float(((a - b) ** 2).sum()))
    np.testing.assert_allclose(pairwise_l2(x).numpy(), ref, rtol=1e-12, atol=1e-12)
    assert pairwise_l2(x.bfloat16()).dtype == torch.float32


# ------------------------------------------------------------------------------------------------
# select_pairs
# ------------------------------------------------------------------------------------------------
def reference_costs(x: torch.Tensor, cost: str) -> np.ndarray:
    if cost == "l2":
        return ref_matrix(x, lambda a, b: float(((a - b) ** 2).sum()))
    return ref_matrix(x, lambda a, b: ref_soft_dtw(a, b, 0.1))


def amplitude_varied(seed: int = 0) -> torch.Tensor:
    """(9, 5, 2) sequences at amplitudes e^N(0, 1): the costs rank their pairs differently on them."""
    g = torch.Generator().manual_seed(seed)
    amplitude = torch.randn(9, 1, 1, generator=g, dtype=torch.float64).exp()
    return torch.randn(9, 5, 2, generator=g, dtype=torch.float64) * amplitude


def test_the_costs_select_different_pairs_on_the_test_sequences():
    """Guard for the test below: a cost computed as another one would select other pairs."""
    x = amplitude_varied()
    assert len({tuple(ref_select(reference_costs(x, cost), 10)) for cost in COSTS}) == len(COSTS)


@pytest.mark.parametrize("cost", COSTS)
def test_select_pairs_order_matches_brute_force(cost):
    x = amplitude_varied()
    costs = reference_costs(x, cost)
    pairs = select_pairs(x, k=10, gamma=0.1, cost=cost)
    assert pairs.shape == (10, 2) and pairs.dtype == torch.long
    assert (pairs[:, 0] < pairs[:, 1]).all()
    values = costs[pairs[:, 0].numpy(), pairs[:, 1].numpy()]
    assert (np.diff(values) >= 0).all()  # lowest first
    assert [tuple(p) for p in pairs.tolist()] == ref_select(costs, 10)


def test_select_pairs_default_cost_is_raw_soft_dtw():
    x = torch.randn(8, 5, 2, dtype=torch.float64)
    assert torch.equal(select_pairs(x, 6, 0.1), select_pairs(x, 6, 0.1, cost="soft_dtw"))


def test_select_pairs_groups_excluded():
    x = torch.randn(10, 5, 2, dtype=torch.float64)
    groups = torch.tensor([0, 0, 1, 1, 1, 2, 2, 3, 3, 3])
    pairs = select_pairs(x, k=12, gamma=0.1, groups=groups)
    assert pairs.shape == (12, 2)
    assert (groups[pairs[:, 0]] != groups[pairs[:, 1]]).all()
    costs = ref_matrix(x, lambda a, b: ref_soft_dtw(a, b, 0.1))
    assert [tuple(p) for p in pairs.tolist()] == ref_select(costs, 12, groups.tolist())


def test_select_pairs_fewer_valid_pairs_than_k():
    x = torch.randn(4, 5, 2)
    pairs = select_pairs(x, k=10, gamma=0.1, groups=torch.tensor([0, 0, 1, 1]))
    assert pairs.shape == (4, 2)  # only the 4 cross-group pairs exist
    assert {tuple(p) for p in pairs.tolist()} == {(0, 2), (0, 3), (1, 2), (1, 3)}
    assert select_pairs(x, k=3, gamma=0.1, groups=torch.zeros(4, dtype=torch.long)).shape == (0, 2)
    assert select_pairs(x[:1], k=3, gamma=0.1).shape == (0, 2)
    assert select_pairs(x, k=100, gamma=0.1).shape == (6, 2)


def test_select_pairs_ties_are_deterministic():
    x = torch.zeros(6, 4, 2)  # all pairs tie
    pairs = select_pairs(x, k=15, gamma=0.1)
    assert [tuple(p) for p in pairs.tolist()] == [(i, j) for i in range(6) for j in range(i + 1, 6)]


# ------------------------------------------------------------------------------------------------
# Bad inputs
# ------------------------------------------------------------------------------------------------
def test_bad_inputs_raise_value_error_naming_the_argument():
    x = torch.randn(4, 5, 2)
    bad_x = x.clone()
    bad_x[1, 2, 0] = float("nan")
    with pytest.raises(ValueError, match=r"x must be finite.*1 NaN"):
        pairwise_soft_dtw(bad_x, 0.1)
    with pytest.raises(ValueError, match=r"x must be finite"):
        select_pairs(bad_x, 2, 0.1)
    with pytest.raises(ValueError, match=r"x must be 3-D.*2-D shape \(4, 10\)"):
        pairwise_soft_dtw(x.reshape(4, 10), 0.1)
    with pytest.raises(ValueError, match=r"x must be 3-D"):
        pairwise_l2(x[0])
    with pytest.raises(ValueError, match=r"x must have a floating-point dtype"):
        pairwise_soft_dtw(torch.ones(4, 5, 2, dtype=torch.long), 0.1)
    with pytest.raises(ValueError, match=r"x: values too large for Soft-DTW"):
        pairwise_soft_dtw(x * 1e18, 0.1)
    for gamma in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match=r"gamma must be .*> 0, got gamma="):
            pairwise_soft_dtw(x, gamma)
    with pytest.raises(ValueError, match=r"gamma must be > 0, got gamma=-0.5"):
        select_pairs(x, 2, -0.5)
    for k in (0, -3, 2.0):
        with pytest.raises(ValueError, match=r"k must be an integer >= 1, got k="):
            select_pairs(x, k, 0.1)
    with pytest.raises(ValueError, match=r"groups must have shape \(B,\) = \(4,\), got shape \(3,\)"):
        select_pairs(x, 2, 0.1, groups=torch.tensor([0, 1, 2]))
    with pytest.raises(ValueError, match=r"groups must have shape .* got shape \(4, 1\)"):
        select_pairs(x, 2, 0.1, groups=torch.zeros(4, 1, dtype=torch.long))
    with pytest.raises(ValueError, match=r"groups must have an integer dtype, got dtype=torch.float32"):
        select_pairs(x, 2, 0.1, groups=torch.zeros(4))
    expected = r"cost must be one of \('soft_dtw', 'l2'\), got cost='dtw'"
    with pytest.raises(ValueError, match=expected):
        select_pairs(x, 2, 0.1, cost="dtw")
