"""Eq. (6) inside the tokenizer, and the ablation options exercised where the tokenizer uses them.

Each test names the claim it guards; each was checked by breaking the code (dropping the alignment term,
detaching it, ignoring ``pairing`` / ``pair_cost`` / ``pair_exclusion`` / ``normalization``) and watching
it fail.
"""

import numpy as np
import pytest
import torch
from baat_testing import tiny_tokenizer_config

from lerobot_baat.tokenizer.alignment import matching_sequences, pair_groups, select_alignment_pairs
from lerobot_baat.tokenizer.baat_tokenizer import BAATTokenizer, normalization_from_actions
from lerobot_baat.tokenizer.soft_dtw import pairwise_l2, pairwise_soft_dtw, soft_dtw_divergence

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
    "raw": lambda x, g: pairwise_soft_dtw(x, g),
    "divergence": lambda x, g: soft_dtw_divergence(x, g),
    "l2": lambda x, g: pairwise_l2(x),
}


@pytest.mark.parametrize(
    "options,cost",
    [({"pairing": "soft_dtw", "pair_cost": "raw"}, "raw"), ({"pairing": "soft_dtw", "pair_cost": "divergence"}, "divergence"),
     ({"pairing": "l2"}, "l2")],
)
def test_the_pairing_options_pick_their_own_lowest_cost_pairs(options, cost):
    """The tokenizer's pair selection ranks by the configured cost (checked against that cost directly)."""
    cfg = make_tokenizer(matching_normalization="none", soft_dtw_gamma=1.0, **options).config
    actions, _, _ = batch(seed=3, amplitudes=True)
    expected = top_pairs(COSTS[cost](matching(actions, cfg), cfg.soft_dtw_gamma), cfg.num_pairs)
    assert [tuple(p) for p in select_alignment_pairs(actions, None, None, cfg).tolist()] == expected


def test_the_three_costs_disagree_on_this_batch():
    """Guard for the test above: on its batch the three costs select three different pair lists."""
    cfg = make_tokenizer(matching_normalization="none", soft_dtw_gamma=1.0).config
    actions, _, _ = batch(seed=3, amplitudes=True)
    tau = matching(actions, cfg)
    selected = {name: tuple(top_pairs(fn(tau, cfg.soft_dtw_gamma), cfg.num_pairs)) for name, fn in COSTS.items()}
    assert len(set(selected.values())) == 3, selected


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
    loc, scale = normalization_from_actions(actions, "min_max", eps=1e-6)
    tok = BAATTokenizer(tiny_tokenizer_config(action_dim=D, normalization="min_max"), loc, scale)
    z = tok.normalize(torch.tensor(actions, dtype=torch.float32))
    torch.testing.assert_close(z.min(0).values, -torch.ones(D), atol=1e-5, rtol=0)
    torch.testing.assert_close(z.max(0).values, torch.ones(D), atol=1e-5, rtol=0)
    loc, scale = normalization_from_actions(actions, "mean_std", eps=1e-6)
    z = (torch.tensor(actions) - loc.double()) / scale.double()
    torch.testing.assert_close(z.mean(0), torch.zeros(D, dtype=torch.float64), atol=1e-6, rtol=0)
    torch.testing.assert_close(z.std(0, unbiased=False), torch.ones(D, dtype=torch.float64), atol=1e-6, rtol=0)


def captured_training_history(tok: BAATTokenizer, monkeypatch) -> tuple[torch.Tensor, torch.Tensor]:
    """(normalized true history, history the decoder was trained on) for one compute_loss call."""
    seen = {}
    original = tok.decoder.training_prediction

    def spy(a, z_q, hist, hmask, valid):
        seen["hist"] = hist.detach().clone()
        return original(a, z_q, hist, hmask, valid)

    monkeypatch.setattr(tok.decoder, "training_prediction", spy)
    g = torch.Generator().manual_seed(5)
    actions, history = torch.randn(64, H, D, generator=g), torch.randn(64, D, generator=g)
    tok.compute_loss(actions, history, torch.ones(64, dtype=torch.bool))
    return tok.normalize(history), seen["hist"]


def test_history_noise_perturbs_the_training_history_by_its_std(monkeypatch):
    true, trained_on = captured_training_history(make_tokenizer(history_noise=0.0, pairing="none"), monkeypatch)
    torch.testing.assert_close(trained_on, true, rtol=0, atol=0)
    true, trained_on = captured_training_history(make_tokenizer(history_noise=0.3, pairing="none"), monkeypatch)
    noise = trained_on - true  # normalized units: the std is in the tokenizer's normalized space
    assert abs(noise.mean().item()) < 0.06 and 0.26 < noise.std().item() < 0.34
    with pytest.raises(ValueError, match="history_noise"):
        tiny_tokenizer_config(history_noise=-0.1)


def test_displacement_loss_weighs_an_error_by_how_long_it_persists():
    """The running-sum loss: one step's error eps at step h0 stays in the sums of steps h0..H-1; the gripper
    (the last dim, left out by default) and padded steps add nothing; compute_loss adds weight x the term."""
    from lerobot_baat.tokenizer.baat_tokenizer import displacement_loss

    target = torch.zeros(2, H, D)
    pred = target.clone()
    eps, h0, beta = 0.05, 3, 1.0
    pred[0, h0, 0] = eps
    dims = [0, 1]
    expected = (H - h0) * 0.5 * eps**2 / beta / (2 * H * len(dims))  # quadratic branch of Smooth-L1
    assert displacement_loss(pred, target, None, dims, beta).item() == pytest.approx(expected, rel=1e-5)
    late = target.clone()
    late[0, H - 1, 0] = eps  # the same error at the last step counts once
    assert displacement_loss(late, target, None, dims, beta).item() == pytest.approx(expected / (H - h0), rel=1e-5)
    gripper = target.clone()
    gripper[:, :, D - 1] = 1.0
    assert displacement_loss(gripper, target, None, dims, beta).item() == 0.0
    valid = torch.ones(2, H, dtype=torch.bool)
    valid[0, h0] = False  # the error sits on a padded step (later steps stay valid: it must not enter their sums)
    assert displacement_loss(pred, target, valid, dims, beta).item() == 0.0

    tok = make_tokenizer(displacement_weight=0.5, align_weight=0.0)
    assert tok.config.resolved_displacement_dims() == [0, 1]
    loss, stats, _ = loss_and_encoder_grads(tok)
    assert stats["displacement_loss"] > 1e-4
    assert loss.item() == pytest.approx(stats["rec_loss"] + 0.5 * stats["displacement_loss"], rel=1e-5)
    with pytest.raises(ValueError, match=r"displacement_dims must be distinct indices in \[0, 3\), got \[3\]"):
        tiny_tokenizer_config(action_dim=D, displacement_weight=0.1, displacement_dims=[3])
