"""Eq. (6) inside the tokenizer, and the ablation options exercised where the tokenizer uses them.

Each test names the claim it guards; each was checked by breaking the code (dropping the alignment, boundary or
overlap term, detaching it, shifting the overlap, ignoring ``pairing`` / ``pair_exclusion`` /
``normalization``) and watching it fail.
"""

import numpy as np
import pytest
import torch
from baat_testing import tiny_tokenizer_config

from lerobot_baat.tokenizer.alignment import matching_sequences, pair_groups, select_alignment_pairs
from lerobot_baat.tokenizer.baat_tokenizer import BAATTokenizer, normalization_from_actions
from lerobot_baat.tokenizer.soft_dtw import pairwise_l2, pairwise_soft_dtw

B, H, D = 12, 8, 3


def make_tokenizer(**overrides) -> BAATTokenizer:
    torch.manual_seed(0)
    cfg = tiny_tokenizer_config(**{"action_dim": D, "num_pairs": 6, "history_dropout": 0.0, **overrides})
    # scale 0.2: the untrained encoder's codes are otherwise nearly all equal and L_align ~ 0
    return BAATTokenizer(cfg, torch.zeros(D), torch.full((D,), 0.2))


def batch(seed: int = 0, amplitudes: bool = False):
    """Noisy sines with random phases (and, with ``amplitudes``, a random amplitude per chunk)."""
    g = torch.Generator().manual_seed(seed)
    t = torch.linspace(0, 1, H)
    phase = torch.rand(B, 1, D, generator=g) * 6.28
    actions = torch.sin(6.28 * t[None, :, None] + phase) + 0.1 * torch.randn(B, H, D, generator=g)
    if amplitudes:
        actions = actions * torch.exp(torch.randn(B, 1, 1, generator=g))
    history = torch.randn(B, D, generator=g)
    return actions, history, torch.ones(B, dtype=torch.bool)


def loss_and_encoder_grads(tok: BAATTokenizer, seed: int = 1):
    actions, history, hmask = batch()
    tok.zero_grad()
    torch.manual_seed(seed)  # the decoder's noise levels and noise
    loss, stats = tok.compute_loss(actions, history, hmask, groups=torch.arange(B))
    loss.backward()
    grads = [p.grad.clone() for p in tok.encoder.parameters() if p.grad is not None]
    return loss, stats, grads


def test_loss_is_reconstruction_plus_lambda_times_alignment():
    """eq. (6): L = L_rec + lambda * L_align, with a non-trivial alignment term."""
    tok = make_tokenizer(align_weight=0.1)
    loss, stats, _ = loss_and_encoder_grads(tok)
    assert stats["align_loss"] > 1e-3 and stats["num_pairs"] == 6
    assert loss.item() == pytest.approx(stats["rec_loss"] + 0.1 * stats["align_loss"], rel=1e-6)


def test_alignment_gradient_reaches_the_encoder_scaled_by_lambda():
    """The encoder's gradient at lambda = 0.1 is the lambda = 0 gradient plus 0.1 x the alignment gradient."""
    _, stats_a, with_align = loss_and_encoder_grads(make_tokenizer(align_weight=0.1))
    _, _, rec_only = loss_and_encoder_grads(make_tokenizer(align_weight=0.0))
    _, _, double = loss_and_encoder_grads(make_tokenizer(align_weight=0.2))
    assert "align_loss" not in loss_and_encoder_grads(make_tokenizer(align_weight=0.0))[1]
    delta = [a - r for a, r in zip(with_align, rec_only)]
    assert sum(d.abs().sum().item() for d in delta) > 1e-4  # the term moves the encoder
    for d, dd, r in zip(delta, double, rec_only):
        torch.testing.assert_close(dd - r, 2 * d, rtol=1e-3, atol=1e-7)  # linear in lambda


def test_pairing_none_turns_the_term_off():
    tok = make_tokenizer(pairing="none")
    loss, stats, _ = loss_and_encoder_grads(tok)
    assert "align_loss" not in stats and loss.item() == pytest.approx(stats["rec_loss"], rel=1e-6)
    actions, _, _ = batch()
    assert select_alignment_pairs(actions, None, None, tok.config).shape == (0, 2)


def top_pairs(cost: torch.Tensor, k: int) -> list[tuple[int, int]]:
    """The k lowest-cost pairs i < j of a (B, B) cost matrix, lowest first (brute force)."""
    n = cost.shape[0]
    pairs = [(float(cost[i, j]), i, j) for i in range(n) for j in range(i + 1, n)]
    return [(i, j) for _, i, j in sorted(pairs)[:k]]


def matching(actions, cfg):
    return matching_sequences(actions, cfg.resolved_matching_dims(), cfg.matching_increments,
                              cfg.matching_normalization, cfg.matching_eps)


COSTS = {
    "soft_dtw": lambda x, g: pairwise_soft_dtw(x, g),
    "l2": lambda x, g: pairwise_l2(x),
}


@pytest.mark.parametrize(
    "options,cost",
    [({"pairing": "soft_dtw"}, "soft_dtw"), ({"pairing": "l2"}, "l2")],
)
def test_the_pairing_options_pick_their_own_lowest_cost_pairs(options, cost):
    """The tokenizer's pair selection ranks by the configured cost (checked against that cost directly)."""
    cfg = make_tokenizer(matching_normalization="none", soft_dtw_gamma=1.0, **options).config
    actions, _, _ = batch(seed=3, amplitudes=True)
    expected = top_pairs(COSTS[cost](matching(actions, cfg), cfg.soft_dtw_gamma), cfg.num_pairs)
    assert [tuple(p) for p in select_alignment_pairs(actions, None, None, cfg).tolist()] == expected


def test_the_costs_disagree_on_this_batch():
    """Guard for the test above: on its batch the two costs select different pair lists."""
    cfg = make_tokenizer(matching_normalization="none", soft_dtw_gamma=1.0).config
    actions, _, _ = batch(seed=3, amplitudes=True)
    tau = matching(actions, cfg)
    selected = {name: tuple(top_pairs(fn(tau, cfg.soft_dtw_gamma), cfg.num_pairs)) for name, fn in COSTS.items()}
    assert len(set(selected.values())) == 2, selected


def test_task_exclusion_never_pairs_chunks_of_one_task():
    """pair_exclusion=task: the training loop's groups are task indices, and no selected pair shares one."""
    cfg = make_tokenizer(pair_exclusion="task", num_pairs=20).config
    actions, _, _ = batch(seed=4)
    task = torch.arange(B) % 3
    window = {"episode_index": torch.arange(B), "task_index": task}
    groups = pair_groups(window, cfg.pair_exclusion)
    pairs = select_alignment_pairs(actions, None, groups, cfg)
    assert pairs.shape[0] == 20
    assert bool((task[pairs[:, 0]] != task[pairs[:, 1]]).all())
    # With episode exclusion (every chunk its own episode here) same-task pairs are allowed and chosen.
    episode_pairs = select_alignment_pairs(actions, None, pair_groups(window, "episode"), cfg)
    assert bool((task[episode_pairs[:, 0]] == task[episode_pairs[:, 1]]).any())
    assert pair_groups(window, "none") is None and pair_groups({}, "task") is None


def test_min_max_normalization_maps_each_dim_onto_minus_one_one():
    rng = np.random.default_rng(0)
    actions = rng.normal(size=(500, D)) * [1.0, 5.0, 0.1] + [0.0, 3.0, -2.0]
    loc, scale = normalization_from_actions(actions, "MIN_MAX", eps=1e-6)
    tok = BAATTokenizer(tiny_tokenizer_config(action_dim=D, normalization="MIN_MAX"), loc, scale)
    z = tok.normalize(torch.tensor(actions, dtype=torch.float32))
    torch.testing.assert_close(z.min(0).values, -torch.ones(D), atol=1e-5, rtol=0)
    torch.testing.assert_close(z.max(0).values, torch.ones(D), atol=1e-5, rtol=0)
    loc, scale = normalization_from_actions(actions, "MEAN_STD", eps=1e-6)
    z = (torch.tensor(actions) - loc.double()) / scale.double()
    torch.testing.assert_close(z.mean(0), torch.zeros(D, dtype=torch.float64), atol=1e-6, rtol=0)
    torch.testing.assert_close(z.std(0, unbiased=False), torch.ones(D, dtype=torch.float64), atol=1e-6, rtol=0)


# ---------------------------------------------------------------- continuity losses (Section III-C)
S = 3  # overlap_shift of the overlap tests (< H)


def window_batch(seed: int = 0):
    """Chunks cut from longer noisy sines: (actions (B, H, D), history (B, D), history mask (B,), the chunk S
    steps later (B, H, D), its valid mask (B, H)); the history is the step before each chunk."""
    g = torch.Generator().manual_seed(seed)
    t = torch.linspace(0, 1.5, 1 + H + S)
    phase = torch.rand(B, 1, D, generator=g) * 6.28
    seq = torch.sin(6.28 * t[None, :, None] + phase) + 0.1 * torch.randn(B, 1 + H + S, D, generator=g)
    present, next_valid = torch.ones(B, dtype=torch.bool), torch.ones(B, H, dtype=torch.bool)
    return seq[:, 1 : 1 + H], seq[:, 0], present, seq[:, 1 + S :], next_valid


def decoding_tokenizer(**overrides) -> BAATTokenizer:
    """A tokenizer without alignment whose decoder's output differs from step to step (its head is zero at
    init, which predicts the anchor m * a_{t-1} at every step: a shifted or misaligned step would go unseen)."""
    tok = make_tokenizer(pairing="none", **overrides)
    torch.nn.init.normal_(tok.decoder.backbone.head.weight, std=0.1)
    return tok


def continuity_loss(tok: BAATTokenizer, monkeypatch, hmask=None, next_valid=None, seed: int = 1):
    """(loss, stats, every parameter's gradient, the decoder's training_prediction calls (inputs and pred))."""
    actions, history, mask, nxt, valid = window_batch()
    calls = []
    original = tok.decoder.training_prediction

    def spy(a, codes, hist, hm, v):
        pred, rec = original(a, codes, hist, hm, v)
        calls.append({"a": a.detach(), "hist": hist.detach(), "hmask": hm.clone(), "pred": pred.detach()})
        return pred, rec

    monkeypatch.setattr(tok.decoder, "training_prediction", spy)
    tok.zero_grad()
    torch.manual_seed(seed)  # the decoder's noise levels and noise
    loss, stats = tok.compute_loss(actions, history, mask if hmask is None else hmask, next_actions=nxt,
                                   next_valid=valid if next_valid is None else next_valid)
    loss.backward()
    grads = [torch.zeros_like(p) if p.grad is None else p.grad.clone() for p in tok.parameters()]
    return loss, stats, grads, calls


def assert_adds_weight_times_term(term: str, monkeypatch, **options):
    """The term is logged > 0, the total is the total without it plus weight x term, and its gradient is
    linear in the weight (it reaches the parameters, undetached)."""
    weight = f"{term}_weight"
    loss0, stats0, g0, _ = continuity_loss(decoding_tokenizer(**options), monkeypatch)
    loss1, stats1, g1, _ = continuity_loss(decoding_tokenizer(**{weight: 0.5}, **options), monkeypatch)
    _, _, g2, _ = continuity_loss(decoding_tokenizer(**{weight: 1.0}, **options), monkeypatch)
    assert f"{term}_loss" not in stats0
    assert stats1["rec_loss"] == stats0["rec_loss"]  # the same draws: only the term differs
    assert stats1[f"{term}_loss"] > 1e-3
    assert loss1.item() == pytest.approx(loss0.item() + 0.5 * stats1[f"{term}_loss"], rel=1e-6)
    delta = [a - r for a, r in zip(g1, g0, strict=True)]
    assert sum(d.abs().sum().item() for d in delta) > 1e-4
    for d, dd, r in zip(delta, g2, g0, strict=True):
        torch.testing.assert_close(dd - r, 2 * d, rtol=1e-3, atol=1e-6)


def test_boundary_loss_adds_weight_times_the_term(monkeypatch):
    assert_adds_weight_times_term("boundary", monkeypatch)


def test_boundary_loss_is_the_first_increment_error_where_history_is_present(monkeypatch):
    """Smooth-L1 between the predicted and true first increment a_0 - a_{-1}, over the rows with a history."""
    tok = decoding_tokenizer(boundary_weight=0.5)
    hmask = torch.arange(B) % 3 != 0
    _, stats, _, calls = continuity_loss(tok, monkeypatch, hmask=hmask)
    (call,) = calls
    pred, a, hist = call["pred"], call["a"], call["hist"]
    expected = torch.nn.functional.smooth_l1_loss(pred[hmask, 0] - hist[hmask], a[hmask, 0] - hist[hmask],
                                                  beta=tok.config.smooth_l1_beta)
    assert stats["boundary_loss"] == pytest.approx(expected.item(), rel=1e-6)
    _, stats, _, _ = continuity_loss(tok, monkeypatch, hmask=torch.zeros(B, dtype=torch.bool))
    assert stats["boundary_loss"] == 0.0  # no history anywhere: no first increment to match


def test_overlap_loss_adds_weight_times_the_term(monkeypatch):
    assert_adds_weight_times_term("overlap", monkeypatch, overlap_shift=S)


def test_overlap_loss_compares_the_two_reconstructions_on_their_overlap(monkeypatch):
    """The chunk S steps later is decoded with the action before it (a_{S-1}, inside this chunk) as its
    history, and the two reconstructions agree on their H - S shared steps; next_valid masks them."""
    tok = decoding_tokenizer(overlap_weight=0.5, overlap_shift=S)
    _, stats, _, calls = continuity_loss(tok, monkeypatch)
    this, later = calls
    torch.testing.assert_close(later["a"], tok.normalize(window_batch()[3]), rtol=0, atol=0)
    torch.testing.assert_close(later["hist"], this["a"][:, S - 1], rtol=0, atol=0)
    assert bool(later["hmask"].all())
    diff = torch.nn.functional.smooth_l1_loss(this["pred"][:, S:], later["pred"][:, : H - S],
                                              beta=tok.config.smooth_l1_beta, reduction="none")  # (B, H - S, D)
    assert stats["overlap_loss"] == pytest.approx(diff.mean().item(), rel=1e-6)
    next_valid = torch.ones(B, H, dtype=torch.bool)
    next_valid[: B // 2, 1 : H - S] = False  # steps of the later chunk marked padding are left out
    _, stats, _, calls = continuity_loss(tok, monkeypatch, next_valid=next_valid)
    this, later = calls
    diff = torch.nn.functional.smooth_l1_loss(this["pred"][:, S:], later["pred"][:, : H - S],
                                              beta=tok.config.smooth_l1_beta, reduction="none")
    kept = next_valid[:, : H - S, None].expand_as(diff)
    assert stats["overlap_loss"] == pytest.approx(diff[kept].mean().item(), rel=1e-6)


def test_overlap_loss_without_the_later_chunk_is_refused():
    tok = make_tokenizer(pairing="none", overlap_weight=0.5, overlap_shift=S)
    actions, history, mask, _, _ = window_batch()
    with pytest.raises(ValueError, match=r"overlap_weight=0.5 needs next_actions \(the chunk overlap_shift=3 steps"):
        tok.compute_loss(actions, history, mask)
    with pytest.raises(ValueError, match=r"overlap_shift must be < horizon=8 for the overlap loss, got 8"):
        tiny_tokenizer_config(action_dim=D, overlap_weight=0.5, overlap_shift=H)
