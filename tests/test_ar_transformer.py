"""Tests of the factorized autoregressive transformer (paper Sec. III-D, eq. 8)."""

from __future__ import annotations

import threading

import pytest
import torch

from lerobot_baat.policy.ar_transformer import FactorizedARTransformer

LEVELS = (8, 5, 5, 5)
L = 6
P = 3
D = 32


def make_model(seed: int = 0, d_model: int = D, n_layers: int = 2, dropout: float = 0.0, **kw):
    torch.manual_seed(seed)
    return FactorizedARTransformer(
        levels=LEVELS,
        num_slots=L,
        d_model=d_model,
        n_layers=n_layers,
        n_heads=4,
        dim_feedforward=4 * d_model,
        dropout=dropout,
        **kw,
    ).eval()


def random_labels(b: int, n: int = L, seed: int = 1) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.stack([torch.randint(0, k, (b, n), generator=g) for k in LEVELS], dim=-1)  # (B, L, M)


def random_prefix(b: int, p: int = P, seed: int = 2, d_model: int = D) -> torch.Tensor:
    return torch.randn(b, p, d_model, generator=torch.Generator().manual_seed(seed))


def greedy_uncached(model: FactorizedARTransformer, prefix: torch.Tensor) -> torch.Tensor:
    """Greedy decoding by one full teacher-forced forward pass per slot (no cache)."""
    labels = torch.zeros(prefix.shape[0], L, len(LEVELS), dtype=torch.long)
    for slot in range(L):
        logits = model(prefix, labels)
        labels[:, slot] = torch.stack([lg[:, slot].argmax(-1) for lg in logits], dim=-1)
    return labels


def test_forward_shapes_and_loss_reductions():
    model = make_model()
    labels = random_labels(5)
    logits = model(random_prefix(5), labels)
    assert [tuple(lg.shape) for lg in logits] == [(5, L, k) for k in LEVELS]
    loss, acc = model.loss(logits, labels)
    assert loss.dim() == 0 and torch.isfinite(loss)
    assert len(acc) == len(LEVELS) and all(isinstance(a, float) and 0.0 <= a <= 1.0 for a in acc)
    per_sample, _ = model.loss(logits, labels, reduction="none")
    assert per_sample.shape == (5,)
    torch.testing.assert_close(per_sample.mean(), loss)
    # eq. (8): mean over L * M of the per-factor NLL; at init the logits are near-uniform.
    uniform = torch.tensor([torch.log(torch.tensor(float(k))) for k in LEVELS]).mean()
    assert abs(loss.item() - uniform.item()) < 0.1
    with pytest.raises(ValueError, match="reduction"):
        model.loss(logits, labels, reduction="sum")


def test_loss_matches_manual_factorized_nll():
    model = make_model()
    labels = random_labels(3)
    logits = model(random_prefix(3), labels)
    loss, _ = model.loss(logits, labels, reduction="none")
    manual = torch.zeros(3)
    for m, lg in enumerate(logits):
        logp = lg.log_softmax(-1).gather(-1, labels[..., m : m + 1]).squeeze(-1)  # (B, L)
        manual -= logp.sum(1)
    torch.testing.assert_close(loss, manual / (L * len(LEVELS)))


def test_causality_over_slots():
    model = make_model()
    prefix = random_prefix(4)
    labels = random_labels(4)
    base = model(prefix, labels)
    for slot in range(L):
        changed = labels.clone()
        changed[:, slot:] = random_labels(4, seed=100 + slot)[:, slot:]
        out = model(prefix, changed)
        for lg0, lg1 in zip(base, out, strict=True):
            # Slot j's logits depend on labels < j only: slots <= `slot` are unaffected.
            torch.testing.assert_close(lg0[:, : slot + 1], lg1[:, : slot + 1], rtol=0, atol=1e-6)
        if slot + 1 < L:
            # ... and the next slot does see the change (teacher forcing is wired in).
            assert not torch.allclose(base[0][:, slot + 1], out[0][:, slot + 1])


def test_prefix_influence_and_prefix_does_not_see_slots():
    model = make_model()
    prefix = random_prefix(4)
    labels = random_labels(4)
    base = model(prefix, labels)
    for p in range(P):
        changed = prefix.clone()
        changed[:, p] += torch.randn(D, generator=torch.Generator().manual_seed(p))
        out = model(changed, labels)
        for lg0, lg1 in zip(base, out, strict=True):
            diff = (lg0 - lg1).abs().amax(dim=(0, 2))  # (L,)
            assert bool((diff > 1e-4).all()), f"prefix token {p} must influence every slot, got {diff}"
    # Prefix hidden states do not depend on the slot labels.
    h0 = model.hidden_states(prefix, labels)[:, :P]
    h1 = model.hidden_states(prefix, random_labels(4, seed=7))[:, :P]
    torch.testing.assert_close(h0, h1, rtol=0, atol=0)


def test_overfits_small_batch():
    torch.manual_seed(0)
    model = FactorizedARTransformer(
        LEVELS, L, d_model=32, n_layers=2, n_heads=4, dim_feedforward=64, dropout=0.0
    )
    prefix = random_prefix(16)
    labels = random_labels(16)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    model.train()
    for _ in range(200):
        loss, acc = model.loss(model(prefix, labels), labels)
        opt.zero_grad()
        loss.backward()
        opt.step()
    model.eval()
    _, acc = model.loss(model(prefix, labels), labels)
    assert min(acc) > 0.95, f"per-factor accuracy {acc}, loss {loss.item():.4f}"
    # Greedy generation reproduces the memorized labels from the prefix alone.
    gen = model.generate(prefix)
    assert (gen == labels).float().mean().item() > 0.95


def test_generate_greedy_shape_range_and_cache_equivalence():
    model = make_model().double()
    prefix = random_prefix(8).double()
    gen = model.generate(prefix)
    assert gen.shape == (8, L, len(LEVELS)) and gen.dtype == torch.long
    for m, k in enumerate(LEVELS):
        assert int(gen[..., m].min()) >= 0 and int(gen[..., m].max()) < k
    torch.testing.assert_close(gen, greedy_uncached(model, prefix), rtol=0, atol=0)


def test_generate_cache_equivalence_float32_trained_model_and_empty_prefix():
    # A briefly trained float32 model (peaked logits) and P = 0 (BOS only in the first pass).
    model = make_model(seed=3)
    prefix = random_prefix(8)
    labels = random_labels(8)
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    for _ in range(30):
        loss, _ = model.loss(model(prefix, labels), labels)
        opt.zero_grad()
        loss.backward()
        opt.step()
    torch.testing.assert_close(model.generate(prefix), greedy_uncached(model, prefix), rtol=0, atol=0)
    # One environment: its single-row steps take generation's matrix-vector path (`_linear`), the same numbers.
    for row in range(8):
        one = prefix[row : row + 1]
        torch.testing.assert_close(model.generate(one), greedy_uncached(model, one), rtol=0, atol=0)
    empty = prefix[:, :0]
    torch.testing.assert_close(model.generate(empty), greedy_uncached(model, empty), rtol=0, atol=0)


def test_scripted_steps_equal_the_python_functions(monkeypatch):
    # Generation runs `_slot_step` / `_greedy_slots` as TorchScript where torch has it, else as plain Python:
    # both give the same labels, greedy (the whole loop in one function) and sampled (a step per call).
    from lerobot_baat.policy import ar_transformer

    model = make_model(seed=4).eval()
    prefix = random_prefix(3)
    scripted = type(ar_transformer._scripted("_greedy_slots")).__name__
    greedy = model.generate(prefix), model.generate(prefix[:1])
    sampled = model.generate(prefix, temperature=1.0, generator=torch.Generator().manual_seed(0))
    monkeypatch.setattr(ar_transformer, "_scripted", lambda name: getattr(ar_transformer, name))
    assert torch.equal(model.generate(prefix), greedy[0]) and torch.equal(model.generate(prefix[:1]), greedy[1])
    assert torch.equal(model.generate(prefix, temperature=1.0, generator=torch.Generator().manual_seed(0)), sampled)
    assert scripted == "ScriptFunction" or not hasattr(torch.jit, "script")


def test_generate_reused_cache_across_sizes_threads_and_train_mode():
    # A single environment's cache is reused across calls of one size on one thread: calls of other prefix
    # lengths and batch sizes in between, and other threads generating at the same time, leave it exact.
    onednn = torch.backends.mkldnn.enabled
    model = make_model(seed=3)
    prefixes = [random_prefix(1, p=p, seed=s) for s, p in ((4, 3), (5, 2), (6, 3), (7, 0))] + [random_prefix(3)]
    expected = [greedy_uncached(model, pr) for pr in prefixes]
    for _ in range(2):
        for pr, want in zip(prefixes, expected, strict=True):
            torch.testing.assert_close(model.generate(pr), want, rtol=0, atol=0)

    def worker(k: int) -> None:
        for _ in range(20):
            for pr, want in zip(prefixes[k::2], expected[k::2], strict=True):
                results.append(torch.equal(model.generate(pr), want))

    results: list[bool] = []
    threads = [threading.Thread(target=worker, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert len(results) == 100 and all(results)
    # oneDNN, off inside generation on the CPU (several threads at once here), is back as it was.
    assert torch.backends.mkldnn.enabled == onednn
    # Training mode (dropout active) runs the blocks' own forward at each step, through the same cache;
    # with zero dropout that is the same decoding.
    model.train()
    torch.testing.assert_close(model.generate(prefixes[0]), expected[0], rtol=0, atol=0)


def test_sampling_range_top_k_and_determinism():
    model = make_model()
    prefix = random_prefix(1).expand(512, P, D).contiguous()
    for temperature, top_k in ((1.0, None), (2.0, None), (1.0, 2), (0.7, 3)):
        gen = model.generate(
            prefix, temperature=temperature, top_k=top_k, generator=torch.Generator().manual_seed(0)
        )
        assert gen.shape == (512, L, len(LEVELS)) and gen.dtype == torch.long
        for m, k in enumerate(LEVELS):
            assert int(gen[..., m].min()) >= 0 and int(gen[..., m].max()) < k
        # Sampling is random: a near-uniform model yields several distinct values per factor.
        assert all(gen[:, 0, m].unique().numel() >= min(k, top_k or k) for m, k in enumerate(LEVELS))
        if top_k is not None:
            # Teacher forcing on the sampled labels recomputes the logits each step sampled from.
            logits = model(prefix, gen)
            for m, lg in enumerate(logits):
                kth = lg.topk(top_k, dim=-1).values[..., -1]  # (B, L)
                chosen = lg.gather(-1, gen[..., m : m + 1]).squeeze(-1)  # (B, L)
                assert bool((chosen >= kth - 1e-5).all()), f"factor {m} sampled outside top-{top_k}"
    # top_k = 1 is greedy.
    torch.testing.assert_close(
        model.generate(prefix[:4], temperature=1.0, top_k=1), model.generate(prefix[:4]), rtol=0, atol=0
    )
    # Seeded generators reproduce; different seeds differ.
    a = model.generate(prefix, temperature=1.0, generator=torch.Generator().manual_seed(42))
    b = model.generate(prefix, temperature=1.0, generator=torch.Generator().manual_seed(42))
    c = model.generate(prefix, temperature=1.0, generator=torch.Generator().manual_seed(43))
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert not torch.equal(a, c)


def test_sampling_follows_model_distribution():
    # Temperature sampling of slot 0 matches softmax(logits / T).
    model = make_model()
    prefix = random_prefix(1)
    logits0 = [lg[0, 0] for lg in model(prefix, random_labels(1))]
    many = prefix.expand(4000, P, D).contiguous()
    gen = model.generate(many, temperature=0.5, generator=torch.Generator().manual_seed(0))
    for m, k in enumerate(LEVELS):
        expected = (logits0[m] / 0.5).softmax(-1)
        observed = torch.bincount(gen[:, 0, m], minlength=k).float() / 4000
        assert (observed - expected).abs().max().item() < 0.05


def test_input_validation():
    model = make_model(max_prefix_len=4)
    labels = random_labels(2)
    with pytest.raises(ValueError, match="max_prefix_len"):
        model(random_prefix(2, p=5), labels)
    with pytest.raises(ValueError, match="d_model"):
        model(torch.zeros(2, 3, D + 1), labels)
    bad = labels.clone()
    bad[0, 0, 1] = 5  # K_1 = 5
    with pytest.raises(ValueError, match="out of range"):
        model(random_prefix(2), bad)
    with pytest.raises(ValueError, match="labels must have shape"):
        model(random_prefix(2), labels[..., :3])
    with pytest.raises(ValueError, match="integer"):
        model(random_prefix(2), labels.float())
    with pytest.raises(ValueError, match="top_k"):
        model.generate(random_prefix(2), temperature=1.0, top_k=0)
    with pytest.raises(ValueError, match="temperature"):
        model.generate(random_prefix(2), temperature=-1.0)
    with pytest.raises(ValueError, match="n_heads"):
        FactorizedARTransformer(LEVELS, L, d_model=30, n_layers=1, n_heads=4, dim_feedforward=8, dropout=0.0)


def test_scheduled_sampling_inputs_are_whole_slots_of_the_teacher_forced_argmax_or_the_true_labels():
    model = make_model()
    prefix, labels = random_prefix(256), random_labels(256)
    own = torch.stack([lg.argmax(-1) for lg in model(prefix, labels)], dim=-1)  # (B, L, M)
    differs = (own != labels).any(-1)  # (B, L): slots where a replacement is visible
    assert differs.float().mean() > 0.9
    torch.testing.assert_close(model.scheduled_sampling_inputs(prefix, labels, 0.0), labels)
    torch.testing.assert_close(model.scheduled_sampling_inputs(prefix, labels, 1.0), own)
    torch.manual_seed(0)
    mixed = model.scheduled_sampling_inputs(prefix, labels, 0.3)
    assert not mixed.requires_grad and mixed.dtype == torch.long
    assert ((mixed == own).all(-1) | (mixed == labels).all(-1)).all()  # a slot is replaced with all its factors
    share = (mixed != labels).any(-1)[differs].float().mean()
    assert 0.25 < share < 0.35, share  # 0.3 of the slots, over ~1500 of them
