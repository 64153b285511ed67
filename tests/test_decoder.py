"""Tests for lerobot_baat.tokenizer.decoder: the three chunk-decoder variants on tiny CPU configs."""

import math

import pytest
import torch

from lerobot_baat.tokenizer.decoder import (
    DECODER_KINDS,
    DiffusionChunkDecoder,
    cosine_alpha_bar,
    make_decoder,
    masked_smooth_l1,
)

B, H, D, L, M = 3, 8, 4, 4, 4
RESIDUAL_DIMS = [0, 1]
NOISY_KINDS = ("diffusion", "flow")


def tiny(kind, **overrides):
    kwargs = {
        "action_dim": D,
        "horizon": H,
        "num_slots": L,
        "code_dim": M,
        "d_model": 32,
        "n_layers": 2,
        "n_heads": 4,
        "dim_feedforward": 64,
        "dropout": 0.0,
        "residual_dims": RESIDUAL_DIMS,
        "use_history": True,
        "num_train_timesteps": 50,
        "num_inference_steps": 5,
    }
    kwargs.update(overrides)
    torch.manual_seed(0)
    return make_decoder(kind, **kwargs)


def randomize_zero_init(decoder):
    """Give the zero-initialised FiLM and head layers random weights, so every input reaches the output."""
    g = torch.Generator().manual_seed(123)
    with torch.no_grad():
        for name, p in decoder.named_parameters():
            if name.startswith("backbone.head") or ".film." in name:
                p.copy_(torch.randn(p.shape, generator=g) * 0.2)
    return decoder


def inputs(b=B, seed=0):
    """-> actions (b, H, D), z_q (b, L, M) on a 5-level grid, history (b, D), history_mask (b,).

    Row 0's history is absent."""
    g = torch.Generator().manual_seed(seed)
    actions = torch.randn(b, H, D, generator=g)
    z_q = (torch.randint(0, 5, (b, L, M), generator=g).float() - 2) / 2
    history = torch.randn(b, D, generator=g)
    history_mask = torch.ones(b, dtype=torch.bool)
    history_mask[0] = False
    return actions, z_q, history, history_mask


def train(decoder, actions, z_q, history, history_mask, steps, lr):
    opt = torch.optim.Adam(decoder.parameters(), lr=lr)
    decoder.train()
    for _ in range(steps):
        loss = decoder.compute_loss(actions, z_q, history, history_mask)
        opt.zero_grad()
        loss.backward()
        opt.step()
    decoder.eval()
    return loss.item()


@pytest.mark.parametrize("kind", DECODER_KINDS)
def test_shapes(kind):
    dec = tiny(kind)
    actions, z_q, history, history_mask = inputs()
    loss = dec.compute_loss(actions, z_q, history, history_mask)
    assert loss.shape == () and torch.isfinite(loss)
    assert dec.compute_loss(actions, z_q, history, history_mask, reduction="none").shape == (B,)
    assert dec.compute_loss(actions, z_q).shape == ()  # no history at all
    assert dec.sample(z_q, history, history_mask).shape == (B, H, D)
    assert dec.sample(z_q).shape == (B, H, D)
    t = torch.zeros(B, dtype=torch.long) if kind == "diffusion" else torch.full((B,), 0.5)
    assert dec.predict_clean(actions, t, z_q, history, history_mask).shape == (B, H, D)


def test_make_decoder_kinds_and_history_parameters():
    for kind in DECODER_KINDS:
        assert tiny(kind).kind == kind
        assert tiny(kind, use_history=False).backbone.history_mlp is None
    transformer = tiny("transformer").backbone
    assert transformer.action_in is None and transformer.time_mlp is None
    with pytest.raises(ValueError, match=r"kind in \('diffusion', 'flow', 'transformer'\), got kind='vae'"):
        tiny("vae")


@pytest.mark.parametrize("kind", DECODER_KINDS)
def test_sample_is_deterministic(kind):
    dec = randomize_zero_init(tiny(kind)).eval()
    _, z_q, history, history_mask = inputs()
    out = dec.sample(z_q, history, history_mask)
    assert torch.equal(out, dec.sample(z_q, history, history_mask))

    def seeded(seed):
        return dec.sample(z_q, history, history_mask, generator=torch.Generator().manual_seed(seed))

    assert torch.equal(seeded(7), seeded(7))
    if kind in NOISY_KINDS:
        assert not torch.allclose(seeded(7), seeded(8), atol=1e-4)
        assert not torch.allclose(seeded(7), out, atol=1e-4)
    else:  # one pass, no noise: the generator does not apply
        assert torch.equal(seeded(7), out)


@pytest.mark.parametrize("kind", NOISY_KINDS)
def test_single_step_sampler_returns_the_clean_prediction_at_the_noise_end(kind):
    dec = randomize_zero_init(tiny(kind)).eval()
    _, z_q, history, history_mask = inputs()
    x = torch.zeros(B, H, D)
    # Diffusion starts at the last training step; flow at s = 0 (pure noise).
    t = torch.full((B,), dec.num_train_timesteps - 1) if kind == "diffusion" else torch.zeros(B)
    expected = dec.predict_clean(x, t, z_q, history, history_mask)
    torch.testing.assert_close(dec.sample(z_q, history, history_mask, num_steps=1), expected)
    assert not torch.allclose(dec.sample(z_q, history, history_mask, num_steps=4), expected, atol=1e-4)


@pytest.mark.parametrize("kind", NOISY_KINDS)
def test_sampler_with_the_exact_denoiser_transports_noise_to_gaussian_data(kind):
    # For data A ~ N(mu, sd^2) per element, E[A | x] is linear in x. Plugged into the real sampler in place
    # of the network, DDIM / Euler must map N(0, I) noise to N(mu, sd^2), and x = 0 (the noise mean) to mu.
    mu, sd = 0.5, 0.3
    dec = tiny(kind, num_train_timesteps=200)

    def exact_x0(x_t, t, z_q, history=None, history_mask=None):
        if kind == "diffusion":  # x_t = a A + b eps with a = sqrt(alpha_bar), b = sqrt(1 - alpha_bar)
            a = dec.alpha_bar[t].sqrt()[:, None, None]
            b2 = 1 - a**2
        else:  # x_s = s A + (1 - s) noise
            a = t[:, None, None]
            b2 = (1 - a) ** 2
        return mu + a * sd**2 / (a**2 * sd**2 + b2) * (x_t - a * mu)

    dec.predict_clean = exact_x0
    z_q = torch.zeros(512, L, M)
    out = dec.sample(z_q, num_steps=50, generator=torch.Generator().manual_seed(0))  # (512, H, D)
    assert abs(out.mean().item() - mu) < 0.02
    assert abs(out.std().item() - sd) < 0.02
    torch.testing.assert_close(
        dec.sample(z_q[:2], num_steps=10), torch.full((2, H, D), mu), atol=1e-3, rtol=0
    )


@pytest.mark.parametrize("kind", NOISY_KINDS)
def test_forward_process_follows_the_sampler_convention(kind):
    # Same draws, clean chunk doubled: the difference isolates the signal coefficient of the returned t,
    # which must be the one the samplers (and the exact-denoiser test above) assume.
    dec = tiny(kind)
    actions = inputs(b=64)[0]
    x1, t = dec.corrupt(actions, torch.Generator().manual_seed(0))
    x2, t2 = dec.corrupt(2 * actions, torch.Generator().manual_seed(0))
    assert torch.equal(t, t2) and t.shape == (64,)
    coef = dec.alpha_bar[t].sqrt() if kind == "diffusion" else t
    torch.testing.assert_close(x2 - x1, coef[:, None, None] * actions)
    assert len(set(t.tolist())) > 32  # spread over noise levels, not one level per batch
    x_pure, _ = dec.corrupt(torch.zeros(64, H, D), torch.Generator().manual_seed(0))
    noise_scale = (1 - dec.alpha_bar[t]).sqrt() if kind == "diffusion" else 1 - t
    unit = x_pure / noise_scale[:, None, None]  # the N(0, I) draw
    assert abs(unit.std().item() - 1) < 0.05


@pytest.mark.parametrize("kind", NOISY_KINDS)
def test_code_only_rows_sit_where_deterministic_sampling_starts(kind):
    actions = inputs(b=256)[0]
    start_t = 49 if kind == "diffusion" else 0.0  # DDIM's first trailing step T-1; Euler's s = 0
    x, t = tiny(kind, code_only_fraction=0.25).corrupt(actions, torch.Generator().manual_seed(0))
    picked = x.abs().sum(dim=(1, 2)) == 0  # the sampler's x = 0, not a noisy chunk
    assert 0.15 < picked.float().mean() < 0.35  # about a quarter of the rows
    assert (t[picked] == start_t).all()  # at the level where sampling starts
    x_all, t_all = tiny(kind, code_only_fraction=1.0).corrupt(actions, torch.Generator().manual_seed(0))
    assert torch.equal(x_all, torch.zeros_like(x_all)) and (t_all == start_t).all()
    # 0 keeps the uniform schedule draw for draw.
    x0, t0 = tiny(kind, code_only_fraction=0.0).corrupt(actions, torch.Generator().manual_seed(0))
    x_ref, t_ref = tiny(kind)._corrupt_uniform(actions, torch.Generator().manual_seed(0))
    assert torch.equal(x0, x_ref) and torch.equal(t0, t_ref)


@pytest.mark.parametrize("kind", NOISY_KINDS)
def test_code_only_training_improves_one_step_decoding(kind):
    # Same data, budget and seed: training on the start point lowers the one-step decoding error that
    # deterministic decoding makes from z_q alone (the regime uniform levels rarely train).
    torch.manual_seed(0)
    n = 16
    t = torch.linspace(0, 1, H)
    freq = torch.rand(n, 1, D) * 3 + 0.5
    actions = torch.sin(2 * math.pi * freq * t[None, :, None] + torch.rand(n, 1, D) * 6)
    z_q = (torch.randint(0, 5, (n, L, M)).float() - 2) / 2
    errors = {}
    for frac in (0.0, 0.5):
        dec = tiny(kind, code_only_fraction=frac)
        train(dec, actions, z_q, None, None, steps=150, lr=3e-3)
        errors[frac] = ((dec.sample(z_q, num_steps=1) - actions) ** 2).mean().item()
    assert errors[0.5] < 0.5 * errors[0.0], errors


@pytest.mark.parametrize("kind", NOISY_KINDS)
def test_the_timestep_reaches_the_prediction(kind):
    dec = randomize_zero_init(tiny(kind)).eval()
    actions, z_q, history, history_mask = inputs()
    # Little noise vs much noise, in each variant's units.
    low, high = (5, 40) if kind == "diffusion" else (0.9, 0.1)
    low, high = torch.full((B,), low), torch.full((B,), high)
    out_low = dec.predict_clean(actions, low, z_q, history, history_mask)
    out_high = dec.predict_clean(actions, high, z_q, history, history_mask)
    assert (out_low - out_high).abs().max() > 1e-3


@pytest.mark.parametrize("kind", DECODER_KINDS)
def test_zero_head_predicts_the_residual_anchor(kind):
    dec = tiny(kind)
    assert (
        torch.count_nonzero(dec.backbone.head.weight) == 0
        and torch.count_nonzero(dec.backbone.head.bias) == 0
    )
    _, z_q, history, history_mask = inputs()
    m = torch.tensor([1.0, 1.0, 0.0, 0.0])
    expected = m * history[:, None, :] * history_mask[:, None, None]  # (B, 1, D): absent -> zeros
    torch.testing.assert_close(dec.sample(z_q, history, history_mask), expected.expand(B, H, D))
    torch.testing.assert_close(dec.sample(z_q), torch.zeros(B, H, D))  # no history: no anchor
    no_hist = tiny(kind, use_history=False)
    torch.testing.assert_close(no_hist.sample(z_q, history, history_mask), torch.zeros(B, H, D))


@pytest.mark.parametrize("kind", DECODER_KINDS)
def test_absent_history_rows_are_never_read(kind):
    dec = randomize_zero_init(tiny(kind)).eval()
    actions, z_q, history, history_mask = inputs()
    garbage = history.clone()
    garbage[~history_mask] = float("nan")
    zeros = history.clone()
    zeros[~history_mask] = 0.0
    out = dec.sample(z_q, garbage, history_mask)
    assert torch.isfinite(out).all()
    assert torch.equal(out, dec.sample(z_q, zeros, history_mask))
    torch.manual_seed(5)
    loss_garbage = dec.compute_loss(actions, z_q, garbage, history_mask, reduction="none")
    torch.manual_seed(5)
    assert torch.equal(loss_garbage, dec.compute_loss(actions, z_q, zeros, history_mask, reduction="none"))


@pytest.mark.parametrize("kind", DECODER_KINDS)
def test_absent_rows_use_the_learned_no_history_embedding(kind):
    dec = randomize_zero_init(tiny(kind)).eval()
    _, z_q, history, history_mask = inputs()
    before = dec.sample(z_q, history, history_mask)
    with torch.no_grad():
        dec.backbone.no_history.add_(1.0)
    after = dec.sample(z_q, history, history_mask)
    assert torch.equal(before[history_mask], after[history_mask])
    assert (before[~history_mask] - after[~history_mask]).abs().max() > 1e-3


@pytest.mark.parametrize("kind", DECODER_KINDS)
def test_use_history_false_ignores_history(kind):
    dec = randomize_zero_init(tiny(kind, use_history=False)).eval()
    actions, z_q, history, history_mask = inputs()
    ref = dec.sample(z_q)
    assert torch.equal(ref, dec.sample(z_q, history, history_mask))
    assert torch.equal(ref, dec.sample(z_q, history * 5 + 1))
    losses = []
    for hist in (None, history, -history):
        torch.manual_seed(3)
        losses.append(dec.compute_loss(actions, z_q, hist, reduction="none"))
    assert torch.equal(losses[0], losses[1]) and torch.equal(losses[0], losses[2])


@pytest.mark.parametrize("kind", DECODER_KINDS)
def test_history_changes_the_output_after_training(kind):
    # No residual dims: history can only act through FiLM. Targets are the history held over the chunk.
    dec = tiny(kind, residual_dims=[])
    g = torch.Generator().manual_seed(1)
    history = torch.randn(8, D, generator=g)
    actions = history[:, None, :].expand(8, H, D).contiguous()
    z_q = torch.zeros(8, L, M)
    torch.manual_seed(0)
    train(dec, actions, z_q, history, None, steps=20, lr=3e-3)
    out = dec.sample(z_q, history)
    assert (out - dec.sample(z_q, -history)).abs().max() > 1e-2
    absent = torch.zeros(8, dtype=torch.bool)
    assert (out - dec.sample(z_q, history, absent)).abs().max() > 1e-2


@pytest.mark.parametrize("kind", DECODER_KINDS)
def test_masked_loss_ignores_invalid_elements(kind):
    dec = randomize_zero_init(tiny(kind))
    actions, z_q, history, history_mask = inputs()
    step_mask = torch.ones(B, H, dtype=torch.bool)
    step_mask[1, 5:] = False  # padded tail
    elem_mask = torch.ones(B, H, D, dtype=torch.bool)
    elem_mask[2, :, 3] = False  # one unavailable dim
    for valid in (step_mask, elem_mask):
        valid3 = valid if valid.dim() == 3 else valid[:, :, None].expand(B, H, D)
        changed = actions.clone()
        changed[~valid3] = torch.randn(int((~valid3).sum())) * 100
        changed_nan = actions.clone()
        changed_nan[~valid3] = float("nan")

        def loss(a, valid=valid):
            return dec.compute_loss(
                a, z_q, history, history_mask, valid_mask=valid, generator=torch.Generator().manual_seed(0)
            )

        ref = loss(actions)
        assert torch.equal(ref, loss(changed)) and torch.equal(ref, loss(changed_nan))
        valid_changed = actions.clone()
        valid_changed[valid3] += 1.0
        assert not torch.equal(ref, loss(valid_changed))


@pytest.mark.parametrize("kind", DECODER_KINDS)
def test_training_prediction_returns_the_prediction_behind_the_loss(kind):
    dec = randomize_zero_init(tiny(kind))
    actions, z_q, history, history_mask = inputs()
    valid = torch.ones(B, H, dtype=torch.bool)
    valid[1, 6:] = False
    args = (actions, z_q, history, history_mask, valid)
    pred, loss = dec.training_prediction(*args, reduction="none", generator=torch.Generator().manual_seed(0))
    assert pred.shape == (B, H, D)
    torch.testing.assert_close(
        loss, masked_smooth_l1(pred, actions, valid[..., None].expand(B, H, D), dec.smooth_l1_beta, "none")
    )
    same = dec.compute_loss(*args, reduction="none", generator=torch.Generator().manual_seed(0))
    assert torch.equal(loss, same)


def test_masked_smooth_l1_matches_eq5():
    pred = torch.zeros(2, 2, 1)
    target = torch.tensor([[[0.5], [3.0]], [[2.0], [0.0]]])
    valid = torch.tensor([[[True], [True]], [[False], [False]]])
    beta = 1.0
    # rho(0.5) = 0.5 * 0.5^2 / beta, rho(3) = 3 - beta / 2.
    first = (0.125 + 2.5) / 2
    per_sample = masked_smooth_l1(pred, target, valid, beta, reduction="none")
    torch.testing.assert_close(per_sample, torch.tensor([first, 0.0]))
    # The all-invalid second sample does not dilute the mean.
    torch.testing.assert_close(masked_smooth_l1(pred, target, valid, beta), torch.tensor(first))
    rho_small_beta = (0.5 - 0.05 + 3.0 - 0.05) / 2
    torch.testing.assert_close(masked_smooth_l1(pred, target, valid, 0.1)[()], torch.tensor(rho_small_beta))


def test_cosine_schedule_and_ddim_steps():
    ab = cosine_alpha_bar(100)
    assert ab.shape == (100,)
    assert (ab[1:] < ab[:-1]).all() and 0.99 < ab[0] < 1 and 0 < ab[-1] < 1e-4
    # Squared-cosine shape: alpha_bar at the midpoint is close to cos^2 of (0.5 + s) / (1 + s) * pi / 2.
    s = 0.008
    def f(u):
        return math.cos((u + s) / (1 + s) * math.pi / 2) ** 2

    assert abs(ab[49].item() - f(0.5) / f(0)) < 0.01
    dec = tiny("diffusion", num_train_timesteps=100)
    assert dec.ddim_timesteps(10) == [99, 89, 79, 69, 59, 49, 39, 29, 19, 9]
    steps = dec.ddim_timesteps(100)
    assert steps == list(range(99, -1, -1))


# T divisible by the number of steps: there diffusers' DDIM step lands on the next "trailing" timestep, as ours
# does (with a remainder it steps to t - T // N, off its own timestep list, where ours takes the next one).
DDIM_CASES = [(20, 4), (50, 5), (100, 10), (100, 1), (100, 20), (100, 100)]


@pytest.mark.parametrize(("num_train", "num_steps"), DDIM_CASES)
@pytest.mark.parametrize("with_prefix", [False, True])
def test_schedule_timesteps_and_every_ddim_step_match_diffusers(num_train, num_steps, with_prefix, monkeypatch):
    """The hand-written squared-cosine schedule, trailing timesteps and deterministic DDIM update are diffusers'
    DDIMScheduler's (LeRobot's Diffusion Policy uses it) for x0-prediction without clipping, to 1e-6: from each
    network input of the decoder's sampler (seeded noise first), DDIMScheduler.step gives the next input, and
    from the last, the decoded chunk; the real-time-chunking prefix is blended into the clean estimate before
    each step as the decoder does. The steps are compared on one alpha-bar table (ours, once pinned to
    diffusers'): diffusers' float32 cumulative product differs from ours (float64, then rounded) by up to
    ~1e-7, which 1 / sqrt(alpha_bar) amplifies past 1e-6 near pure noise."""
    diffusers = pytest.importorskip("diffusers")
    from lerobot_baat.tokenizer.decoder.functional import blend_prefix

    scheduler = diffusers.DDIMScheduler(
        num_train_timesteps=num_train, beta_schedule="squaredcos_cap_v2", prediction_type="sample",
        timestep_spacing="trailing", clip_sample=False, set_alpha_to_one=True,
    )
    dec = randomize_zero_init(tiny("diffusion", num_train_timesteps=num_train)).eval()
    torch.testing.assert_close(dec.alpha_bar, scheduler.alphas_cumprod, rtol=0, atol=1e-6)
    scheduler.set_timesteps(num_steps)
    assert dec.ddim_timesteps(num_steps) == scheduler.timesteps.tolist()
    scheduler.alphas_cumprod = dec.alpha_bar.clone()

    _, z_q, history, history_mask = inputs()
    g = torch.Generator().manual_seed(5)
    prefix = weights = None
    if with_prefix:
        prefix = torch.randn(B, H, D, generator=g)
        weights = torch.linspace(1.0, 0.0, H).expand(B, H).contiguous()
    seen = []  # (x, t) of each network call of the decoder's sampler
    network = dec.predict_clean

    def spy(x, t, *args):
        seen.append((x.clone(), t.clone()))
        return network(x, t, *args)

    monkeypatch.setattr(dec, "predict_clean", spy)
    ours = dec.sample(z_q, history, history_mask, num_steps=num_steps, generator=torch.Generator().manual_seed(7),
                      prefix=prefix, prefix_weights=weights)
    assert len(seen) == num_steps
    next_inputs = [x for x, _ in seen[1:]] + [ours]  # what each step produced
    with torch.no_grad():
        for (x, t_ours), t, produced in zip(seen, scheduler.timesteps, next_inputs, strict=True):
            assert (t_ours == t).all()
            x0 = blend_prefix(network(x, t_ours, z_q, history, history_mask), prefix, weights)
            torch.testing.assert_close(produced, scheduler.step(x0, t, x).prev_sample, rtol=0, atol=1e-6)


@pytest.mark.parametrize(
    "kind,steps,lr", [("diffusion", 300, 1e-2), ("flow", 300, 1e-2), ("transformer", 150, 3e-3)]
)
def test_overfits_a_tiny_dataset(kind, steps, lr):
    torch.manual_seed(0)
    n = 8
    t = torch.linspace(0, 1, H)
    freq = torch.rand(n, 1, D) * 3 + 0.5
    phase = torch.rand(n, 1, D) * 2 * math.pi
    actions = torch.sin(2 * math.pi * freq * t[None, :, None] + phase)  # (n, H, D) smooth, unit amplitude
    z_q = (torch.randint(0, 5, (n, L, M)).float() - 2) / 2
    history = actions[:, 0] + 0.1 * torch.randn(n, D)
    dec = tiny(kind)
    final_loss = train(dec, actions, z_q, history, None, steps=steps, lr=lr)
    out = dec.sample(z_q, history)
    mse = ((out - actions) ** 2).mean().item()
    assert final_loss < 5e-3, final_loss
    assert mse < 5e-3, mse  # the chunks' variance is 0.5
    assert (out - actions).abs().max() < 0.3


def test_state_dict_round_trip():
    dec = randomize_zero_init(tiny("diffusion")).eval()
    _, z_q, history, history_mask = inputs()
    fresh = tiny("diffusion").eval()
    assert "residual_mask" not in dec.state_dict() and "alpha_bar" not in dec.state_dict()
    fresh.load_state_dict(dec.state_dict())
    assert torch.equal(fresh.sample(z_q, history, history_mask), dec.sample(z_q, history, history_mask))


def _bad_calls():
    actions, z_q, history, history_mask = inputs()
    nan_z = z_q.clone()
    nan_z[0, 0, 0] = float("nan")
    inf_a = actions.clone()
    inf_a[1, 2, 3] = float("inf")
    nan_h = history.clone()
    nan_h[1, 0] = float("nan")  # row 1 is present
    return [
        (
            "z_q wrong L",
            lambda d: d.sample(z_q[:, :3]),
            r"z_q of shape \(B, L=4, M=4\), got shape \(3, 3, 4\)",
        ),
        ("z_q wrong M", lambda d: d.sample(z_q[..., :2]), r"z_q of shape .*got shape \(3, 4, 2\)"),
        ("z_q 2-D", lambda d: d.sample(z_q[0]), r"z_q of shape .*got shape \(4, 4\)"),
        ("z_q NaN", lambda d: d.sample(nan_z), r"z_q to be finite"),
        (
            "actions wrong H",
            lambda d: d.compute_loss(actions[:, :5], z_q),
            r"actions of shape \(B=3, H=8, D=4\)",
        ),
        (
            "actions wrong D",
            lambda d: d.compute_loss(actions[..., :2], z_q),
            r"actions of shape .*\(3, 8, 2\)",
        ),
        ("actions wrong B", lambda d: d.compute_loss(actions[:2], z_q), r"actions of shape .*\(2, 8, 4\)"),
        ("actions inf", lambda d: d.compute_loss(inf_a, z_q), r"actions to be finite"),
        (
            "history shape",
            lambda d: d.sample(z_q, history[:, :2]),
            r"history of shape \(B=3, D=4\), got shape",
        ),
        ("history NaN", lambda d: d.sample(z_q, nan_h, history_mask), r"history to be finite"),
        ("mask shape", lambda d: d.sample(z_q, history, history_mask[:2]), r"history_mask of shape \(B=3,\)"),
        ("mask dtype", lambda d: d.sample(z_q, history, history_mask.float()), r"history_mask of dtype bool"),
        (
            "mask no history",
            lambda d: d.sample(z_q, None, history_mask),
            r"history_mask with True .* history=None",
        ),
        (
            "valid_mask shape",
            lambda d: d.compute_loss(actions, z_q, valid_mask=torch.ones(B, H - 1, dtype=torch.bool)),
            r"valid_mask of shape \(B=3, H=8\) or \(B=3, H=8, D=4\), got shape \(3, 7\)",
        ),
        (
            "valid_mask dtype",
            lambda d: d.compute_loss(actions, z_q, valid_mask=torch.ones(B, H)),
            r"valid_mask of dtype bool",
        ),
        (
            "reduction",
            lambda d: d.compute_loss(actions, z_q, reduction="sum"),
            r"reduction in .*got reduction='sum'",
        ),
        (
            "num_steps",
            lambda d: d.sample(z_q, num_steps=0),
            r"num_steps to be an integer >= 1, got num_steps=0",
        ),
    ]


@pytest.mark.parametrize("call,match", [pytest.param(c, m, id=label) for label, c, m in _bad_calls()])
@pytest.mark.parametrize("kind", DECODER_KINDS)
def test_bad_inputs_raise_value_error_naming_the_argument(kind, call, match):
    with pytest.raises(ValueError, match=match):
        call(tiny(kind))


def test_bad_construction_raises_value_error():
    with pytest.raises(ValueError, match=r"residual_dims to be distinct indices in \[0, action_dim=4\)"):
        tiny("flow", residual_dims=[1, 4])
    with pytest.raises(ValueError, match=r"d_model divisible by n_heads, got d_model=32 n_heads=5"):
        tiny("flow", n_heads=5)
    with pytest.raises(ValueError, match=r"num_inference_steps <= num_train_timesteps=50"):
        tiny("diffusion", num_inference_steps=51)
    with pytest.raises(ValueError, match=r"num_steps <= num_train_timesteps=50, got num_steps=60"):
        tiny("diffusion").sample(inputs()[1], num_steps=60)
    assert isinstance(tiny("diffusion"), DiffusionChunkDecoder)


@pytest.mark.parametrize("kind", DECODER_KINDS)
def test_mlp_backbone_follows_the_same_contract(kind):
    dec = tiny(kind, backbone="mlp")
    assert type(dec.backbone).__name__ == "MLPDecoderBackbone"
    actions, z_q, history, history_mask = inputs()
    # Zero-init head: an untrained MLP decoder predicts exactly the residual anchor, like the attention one.
    anchor = torch.zeros(B, H, D)
    anchor[:, :, RESIDUAL_DIMS] = torch.where(history_mask[:, None], history, 0)[:, None, RESIDUAL_DIMS]
    torch.testing.assert_close(dec.sample(z_q, history, history_mask), anchor)
    dec = randomize_zero_init(dec).eval()
    out = dec.sample(z_q, history, history_mask)
    assert torch.equal(out, dec.sample(z_q, history, history_mask))
    # Every input reaches the output: the code, and the history where present.
    assert (dec.sample(z_q + 0.5, history, history_mask) - out).abs().max() > 1e-3
    moved = dec.sample(z_q, history + 1.0, history_mask)
    assert (moved[1:] - out[1:]).abs().max() > 1e-3 and torch.equal(moved[0], out[0])  # row 0 absent


@pytest.mark.parametrize("kind,steps", [("diffusion", 300), ("transformer", 200)])
def test_mlp_backbone_overfits_a_tiny_dataset(kind, steps):
    torch.manual_seed(0)
    n = 8
    t = torch.linspace(0, 1, H)
    actions = torch.sin(2 * math.pi * (torch.rand(n, 1, D) * 3 + 0.5) * t[None, :, None] + torch.rand(n, 1, D) * 6)
    z_q = (torch.randint(0, 5, (n, L, M)).float() - 2) / 2
    dec = tiny(kind, backbone="mlp", code_only_fraction=0.5 if kind == "diffusion" else 0.0)
    train(dec, actions, z_q, None, None, steps=steps, lr=3e-3)
    mse = ((dec.sample(z_q, num_steps=1) - actions) ** 2).mean().item()
    assert mse < 5e-3, mse  # the chunks' variance is 0.5


def test_unknown_backbone_is_refused():
    with pytest.raises(ValueError, match=r"backbone in \['attention', 'mlp'\], got backbone='cnn'"):
        tiny("diffusion", backbone="cnn")


def test_reuse_while_unchanged_remakes_after_any_change_of_its_tensors():
    """The kept value is returned while its tensors are untouched, and made anew after an in-place update (an
    optimizer step, load_state_dict), a new storage (param.data = ...), a dtype change, or with autograd on."""
    from lerobot_baat.tokenizer.decoder.functional import reuse_while_unchanged

    w = torch.ones(3)
    made = []

    def make():
        made.append(1)
        return w.sum()

    cache = {}
    with torch.no_grad():
        assert reuse_while_unchanged(cache, "k", (w,), make) == 3 and len(made) == 1
        assert reuse_while_unchanged(cache, "k", (w,), make) == 3 and len(made) == 1
        w.mul_(2)
        assert reuse_while_unchanged(cache, "k", (w,), make) == 6 and len(made) == 2
        w.data = torch.full((3,), 5.0)
        assert reuse_while_unchanged(cache, "k", (w,), make) == 15 and len(made) == 3
        w.data = w.data.double()
        assert reuse_while_unchanged(cache, "k", (w,), make) == 15 and len(made) == 4
        assert reuse_while_unchanged(cache, "other", (w,), make) == 15 and len(made) == 5
    reuse_while_unchanged(cache, "k", (w,), make)
    assert len(made) == 6
