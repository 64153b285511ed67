"""Real-time chunking (RTC): the decoder inpaints the previous chunk's leftover, the policy takes LeRobot's
`predict_action_chunk(batch, inference_delay=d, prev_chunk_left_over=P)`, and LeRobot's own RTC machinery
(its `ActionQueue`, and `lerobot-rollout` itself on the driver-free `baat_sim` robot) drives it. CPU, seconds.
"""

from __future__ import annotations

import itertools
import sys
import time

import pytest
import torch
from test_decoder import NOISY_KINDS, D, H, L, M, inputs, randomize_zero_init, tiny

from lerobot_baat.tokenizer.decoder import DECODER_KINDS

STATE_DIM, ACTION_DIM = 4, 4


def hard_weights(d: int, soft: tuple[float, ...] = ()) -> torch.Tensor:
    """(H,) weights: 1 on the first d steps, then `soft`, then 0."""
    w = torch.zeros(H)
    w[:d] = 1.0
    w[d : d + len(soft)] = torch.tensor(soft)
    return w


def leftover(seed: int = 5, b: int = 3) -> torch.Tensor:
    return torch.randn(b, H, D, generator=torch.Generator().manual_seed(seed))


# ---------------------------------------------------------------------------------------------------------
# The decoder (tokenizer/decoder): inpainting inside the samplers
# ---------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", DECODER_KINDS)
@pytest.mark.parametrize("steps", [1, 5])
def test_weight_one_rows_are_the_prefix(kind, steps):
    dec = randomize_zero_init(tiny(kind)).eval()
    _, z_q, history, history_mask = inputs()
    p, w = leftover(), hard_weights(3, (0.75, 0.25))
    out = dec.sample(z_q, history, history_mask, num_steps=steps, prefix=p, prefix_weights=w)
    torch.testing.assert_close(out[:, :3], p[:, :3], atol=1e-5, rtol=0)
    unsteered = dec.sample(z_q, history, history_mask, num_steps=steps)
    assert (out[:, :3] - unsteered[:, :3]).abs().max() > 0.1  # the prefix was not what it decodes anyway


@pytest.mark.parametrize("kind,steps", [("transformer", 1), ("diffusion", 1), ("flow", 1)])
def test_one_network_call_is_blended_and_untouched_beyond_the_schedule(kind, steps):
    # One network call sees no prefix (the single pass has no noisy input; a 1-step sampler's only input is
    # x = 0 at the noise end): the result is the un-steered prediction blended with the prefix, exactly.
    dec = randomize_zero_init(tiny(kind)).eval()
    _, z_q, history, history_mask = inputs()
    p, w = leftover(), hard_weights(2, (0.75, 0.5, 0.25))
    u = dec.sample(z_q, history, history_mask, num_steps=steps)
    out = dec.sample(z_q, history, history_mask, num_steps=steps, prefix=p, prefix_weights=w)
    assert torch.equal(out[:, 5:], u[:, 5:])  # weight 0: bit for bit
    torch.testing.assert_close(out, torch.lerp(u, p, w[None, :, None]), atol=1e-6, rtol=0)


@pytest.mark.parametrize("kind", DECODER_KINDS)
def test_zero_weights_or_no_prefix_is_the_unsteered_decoding_bit_for_bit(kind):
    dec = randomize_zero_init(tiny(kind)).eval()
    _, z_q, history, history_mask = inputs()
    u = dec.sample(z_q, history, history_mask)
    p = leftover()
    p[:, 4:] = float("nan")  # rows of weight 0 are never read
    assert torch.equal(dec.sample(z_q, history, history_mask, prefix=p, prefix_weights=torch.zeros(H)), u)
    out = dec.sample(z_q, history, history_mask, prefix=p, prefix_weights=hard_weights(2))
    assert torch.isfinite(out).all()


@pytest.mark.parametrize("kind", NOISY_KINDS)
def test_every_step_feeds_the_network_the_prefix_noised_to_its_level(kind):
    # The network's input at step k holds, on weight-1 rows, the prefix at the forward process's point for
    # that level, with the sampler's own initial noise x_init: flow x_s = (1 - s) x_init + s P; diffusion
    # x_t = sqrt(ab_t) P + sqrt(1 - ab_t) eps_T, eps_T = (x_init - sqrt(ab_T) P) / sqrt(1 - ab_T).
    dec = randomize_zero_init(tiny(kind)).eval()
    _, z_q, history, history_mask = inputs()
    p, w, d = leftover(), hard_weights(3, (0.5,)), 3
    seen = []
    real = dec.predict_clean

    def spy(x_t, t, *args, **kwargs):
        seen.append((x_t.clone(), t.clone()))
        return real(x_t, t, *args, **kwargs)

    dec.predict_clean = spy
    for generator in (None, torch.Generator().manual_seed(3)):
        seen.clear()
        init = dec._initial_sample(z_q, None if generator is None else torch.Generator().manual_seed(3))
        out = dec.sample(z_q, history, history_mask, num_steps=6, generator=generator, prefix=p, prefix_weights=w)
        assert len(seen) == 6
        for x_t, t in seen:
            if kind == "flow":
                s = float(t[0])
                expected = (1 - s) * init[:, :d] + s * p[:, :d]
            else:
                ab, ab_start = dec.alpha_bar[int(t[0])], dec.alpha_bar[dec.num_train_timesteps - 1]
                eps = (init[:, :d] - ab_start.sqrt() * p[:, :d]) / (1 - ab_start).sqrt()
                expected = ab.sqrt() * p[:, :d] + (1 - ab).sqrt() * eps
            torch.testing.assert_close(x_t[:, :d], expected, atol=1e-5, rtol=1e-5)
    # The free rows were decoded from inputs that held the prefix: they moved (not a post-hoc blend) ...
    dec.predict_clean = real
    u = dec.sample(z_q, history, history_mask, num_steps=6)
    out = dec.sample(z_q, history, history_mask, num_steps=6, prefix=p, prefix_weights=w)
    assert (out[:, 4:] - u[:, 4:]).abs().max() > 1e-3


def smooth_prior_denoiser(dec, kind, cov):
    """E[A | x] for A ~ N(0, cov) over the H steps (the same for every dim), in the decoder's convention."""
    h = cov.shape[0]

    def exact_x0(x_t, t, z_q, history=None, history_mask=None):
        if kind == "diffusion":
            a = dec.alpha_bar[t].double().sqrt()
            b2 = 1 - a**2
        else:
            a = t.double()
            b2 = (1 - a) ** 2
        eye = torch.eye(h, dtype=torch.float64)
        gain = torch.stack([ai * cov @ torch.linalg.inv(ai**2 * cov + bi * eye) for ai, bi in zip(a, b2, strict=True)])
        return (gain @ x_t.double()).float()

    return exact_x0


@pytest.mark.parametrize("kind", NOISY_KINDS)
def test_inpainting_with_the_exact_denoiser_of_a_smooth_prior(kind):
    # With the exact denoiser of a smooth Gaussian prior over the chunk (squared-exponential covariance,
    # length 2 steps) in place of the network, the un-steered deterministic chunk is the prior mean 0 and the
    # ideal steered one is the conditional mean E[A | A[:d] = P]. Replacement inpainting (gradient-free,
    # DDIM / Euler from x = 0) recovers part of it: measured, the first free row's error to the conditional
    # mean drops to ~0.53x the un-steered one at 10 steps; far rows, uncorrelated with the prefix, stay put.
    idx = torch.arange(H, dtype=torch.float64)
    cov = torch.exp(-((idx[:, None] - idx[None]) ** 2) / 8.0) + 1e-6 * torch.eye(H, dtype=torch.float64)
    dec = tiny(kind, num_train_timesteps=200)
    dec.predict_clean = smooth_prior_denoiser(dec, kind, cov)
    d = 3
    g = torch.Generator().manual_seed(0)
    p = (torch.linalg.cholesky(cov) @ torch.randn(H, D, generator=g, dtype=torch.float64)).float()[None]
    cond = (cov[d:, :d] @ torch.linalg.inv(cov[:d, :d]) @ p[0, :d].double()).float()  # (H - d, D)
    z_q = torch.zeros(1, L, M)
    u = dec.sample(z_q, num_steps=10)
    out = dec.sample(z_q, num_steps=10, prefix=p, prefix_weights=hard_weights(d))
    torch.testing.assert_close(out[0, :d], p[0, :d], atol=1e-5, rtol=0)
    err_steered = (out[0, d] - cond[0]).norm()
    err_unsteered = (u[0, d] - cond[0]).norm()
    assert err_steered < 0.7 * err_unsteered, (err_steered, err_unsteered)
    # the last row's prior correlation with the prefix is exp(-25/8) = 0.04: it barely moves
    assert (out[0, -1] - u[0, -1]).norm() < 0.05 * p[0, :d].norm(dim=-1).mean()


@pytest.mark.parametrize(
    "kwargs,match",
    [
        ({"prefix": torch.zeros(B := 3, H, D)}, "both or neither"),
        ({"prefix_weights": torch.zeros(H)}, "both or neither"),
        ({"prefix": torch.zeros(3, H + 1, D), "prefix_weights": torch.zeros(H)}, "prefix of shape"),
        ({"prefix": torch.zeros(3, H, D), "prefix_weights": torch.zeros(H + 1)}, "prefix_weights of shape"),
        ({"prefix": torch.zeros(3, H, D), "prefix_weights": torch.full((H,), 1.5)}, r"in \[0, 1\]"),
        ({"prefix": torch.full((3, H, D), float("nan")), "prefix_weights": hard_weights(1)}, "finite"),
    ],
)
def test_bad_prefix_arguments_raise_naming_them(kwargs, match):
    dec = tiny("diffusion").eval()
    _, z_q, history, history_mask = inputs()
    with pytest.raises(ValueError, match=match):
        dec.sample(z_q, history, history_mask, **kwargs)


# ---------------------------------------------------------------------------------------------------------
# The policy: LeRobot's arguments, raw units, padding, history, supports_rtc
# ---------------------------------------------------------------------------------------------------------


def tiny_state_policy(decoder="diffusion", tokenizer_type="baat", **tok):
    """A state-only `baat` policy with non-trivial action statistics and random weights everywhere."""
    from baat_testing import tiny_tokenizer_config
    from lerobot.configs.types import FeatureType, PolicyFeature
    from policy_testing import tiny_policy_config

    from lerobot_baat.policy.modeling_baat import BAATPolicy

    torch.manual_seed(0)
    tok = ({"decoder": decoder} if tokenizer_type == "baat" else {}) | tok
    cfg = tiny_policy_config(tokenizer=tiny_tokenizer_config(tokenizer_type, **tok))
    cfg.input_features = {"observation.state": PolicyFeature(FeatureType.STATE, (STATE_DIM,))}
    cfg.output_features = {"action": PolicyFeature(FeatureType.ACTION, (ACTION_DIM,))}
    g = torch.Generator().manual_seed(1)
    actions = torch.randn(500, ACTION_DIM, generator=g) * torch.tensor([1.0, 2.0, 0.5, 1.0]) + 0.3
    stats = {
        "observation.state": {"mean": torch.zeros(STATE_DIM), "std": torch.ones(STATE_DIM),
                              "min": -3 * torch.ones(STATE_DIM), "max": 3 * torch.ones(STATE_DIM)},
        "action": {"mean": actions.mean(0), "std": actions.std(0), "min": actions.min(0).values,
                   "max": actions.max(0).values, "q01": actions.quantile(0.01, 0), "q99": actions.quantile(0.99, 0)},
    }
    policy = BAATPolicy(cfg, dataset_stats=stats)
    with torch.no_grad():  # untrained output layers start at zero: give every weight a value
        for p in policy.parameters():
            p.add_(torch.randn(p.shape, generator=g) * 0.2)
    return policy, stats


def obs(seed=0, b=1):
    return {"observation.state": torch.randn(b, STATE_DIM, generator=torch.Generator().manual_seed(seed)),
            "task": ["t"] * b}


def raw_leftover(n, pad_to=None, seed=7):
    """(n, A) raw actions padded with zero rows to pad_to, as LeRobot's RTC engine sends them."""
    p = torch.randn(n, ACTION_DIM, generator=torch.Generator().manual_seed(seed)) * 2 + 1
    if pad_to is not None and pad_to > n:
        p = torch.cat([p, torch.zeros(pad_to - n, ACTION_DIM)])
    return p


@pytest.mark.parametrize("decoder", DECODER_KINDS)
def test_rtc_chunk_starts_with_the_leftover_in_raw_units(decoder):
    from lerobot.policies.rtc.configuration_rtc import RTCConfig

    policy, _ = tiny_state_policy(decoder)
    h = policy.config.chunk_size  # 8
    p = raw_leftover(5, pad_to=10)  # 5 real rows, LeRobot's zero padding to execution_horizon 10
    out = policy.predict_action_chunk(obs(), inference_delay=2, prev_chunk_left_over=p)
    assert out.shape == (1, h, ACTION_DIM) and torch.isfinite(out).all()
    torch.testing.assert_close(out[0, :2], p[:2], atol=1e-5, rtol=1e-5)  # raw units, as P came
    # Un-steered, with the history the RTC call used (rtc_history "first_leftover": P[0]):
    u = policy.predict_action_chunk(obs(), history=p[:1])
    # LINEAR schedule with end = min(execution_horizon 10, real rows 5): 1 on d = 2 rows, then 3/4, 1/2, 1/4
    w = torch.tensor([1, 1, 0.75, 0.5, 0.25, 0, 0, 0])
    if decoder == "transformer" or policy.tokenizer.decoder.num_inference_steps == 1:
        torch.testing.assert_close(out[0], torch.lerp(u[0], torch.cat([p[:5], torch.zeros(3, 4)]), w[:, None]),
                                   atol=1e-5, rtol=1e-5)
    # The schedule of the run's RTCConfig: ZEROS replaces only the first d steps.
    policy.config.rtc_config = RTCConfig(prefix_attention_schedule="ZEROS")
    out_zeros = policy.predict_action_chunk(obs(), inference_delay=3, prev_chunk_left_over=p)
    torch.testing.assert_close(out_zeros[0, :3], p[:3], atol=1e-5, rtol=1e-5)
    if decoder == "transformer":
        assert torch.equal(out_zeros[0, 3:], u[0, 3:])


def test_delay_beyond_the_real_rows_is_capped_and_batches_broadcast():
    policy, _ = tiny_state_policy("diffusion")
    p = raw_leftover(2, pad_to=6)
    out = policy.predict_action_chunk(obs(), inference_delay=5, prev_chunk_left_over=p)  # only 2 real rows
    torch.testing.assert_close(out[0, :2], p[:2], atol=1e-5, rtol=1e-5)
    assert (out[0, 2] - p[2]).abs().max() > 1e-3  # row 2 of P is padding: never a target
    two = policy.predict_action_chunk(obs(b=2), inference_delay=2, prev_chunk_left_over=p)  # (T, A) to both rows
    torch.testing.assert_close(two[:, :2], p[:2].expand(2, -1, -1), atol=1e-5, rtol=1e-5)
    per_row = torch.stack([p, raw_leftover(2, pad_to=6, seed=8)])
    two = policy.predict_action_chunk(obs(b=2), inference_delay=2, prev_chunk_left_over=per_row)
    torch.testing.assert_close(two[:, :2], per_row[:, :2], atol=1e-5, rtol=1e-5)
    with pytest.raises(ValueError, match="prev_chunk_left_over must have shape"):
        policy.predict_action_chunk(obs(), inference_delay=2, prev_chunk_left_over=torch.ones(3, ACTION_DIM + 1))


@pytest.mark.parametrize("decoder", ["diffusion", "transformer"])
def test_no_delay_no_leftover_padding_only_or_rtc_disabled_is_the_unsteered_chunk(decoder):
    from lerobot.policies.rtc.configuration_rtc import RTCConfig

    policy, _ = tiny_state_policy(decoder)
    p = raw_leftover(4, pad_to=10)
    u = policy.predict_action_chunk(obs())
    for d, left in [(0, p), (None, p), (3, None), (3, torch.zeros(10, ACTION_DIM)), (3, torch.zeros(0, ACTION_DIM))]:
        assert torch.equal(policy.predict_action_chunk(obs(), inference_delay=d, prev_chunk_left_over=left), u)
    hist = p[:1] * 0.5
    assert torch.equal(policy.predict_action_chunk(obs(), history=hist, inference_delay=0, prev_chunk_left_over=p),
                       policy.predict_action_chunk(obs(), history=hist))
    policy.config.rtc_config = RTCConfig(enabled=False)  # LeRobot's queue then appends: never steer
    assert torch.equal(policy.predict_action_chunk(obs(), inference_delay=3, prev_chunk_left_over=p), u)


@pytest.mark.parametrize("mode,row", [("first_leftover", 0), ("junction", 2), ("none", None)])
def test_the_history_of_a_steered_chunk(mode, row):
    policy, _ = tiny_state_policy("diffusion")
    policy.config.rtc_history = mode
    seen = []
    real = policy.tokenizer.decode_coords

    def spy(z_q, history=None, *args, **kwargs):
        seen.append(history)
        return real(z_q, history, *args, **kwargs)

    policy.tokenizer.decode_coords = spy
    p = raw_leftover(5, pad_to=10)
    policy.predict_action_chunk(obs(), inference_delay=3, prev_chunk_left_over=p)
    assert (seen[-1] is None) if row is None else torch.equal(seen[-1], p[row : row + 1])
    given = torch.full((1, ACTION_DIM), 0.25)
    policy.predict_action_chunk(obs(), history=given, inference_delay=3, prev_chunk_left_over=p)
    assert seen[-1] is given  # an explicit history always wins


def test_supports_rtc_is_false_for_a_tokenizer_that_cannot_decode_onto_a_prefix():
    from lerobot.rollout.inference.rtc import supports_rtc_inference

    policy, _ = tiny_state_policy("diffusion")
    assert policy.supports_rtc() and supports_rtc_inference(policy)  # LeRobot's own check
    policy.tokenizer.supports_prefix = False  # e.g. a tokenizer kind without prefix decoding
    assert not policy.supports_rtc() and not supports_rtc_inference(policy)
    with pytest.raises(ValueError, match="real-time chunking"):
        policy.predict_action_chunk(obs(), inference_delay=2, prev_chunk_left_over=raw_leftover(4))
    policy.predict_action_chunk(obs(), inference_delay=0, prev_chunk_left_over=raw_leftover(4))  # un-steered: fine


def test_bin_tokenizer_blends_its_bin_centres():
    policy, _ = tiny_state_policy(tokenizer_type="bin", num_bins=16)
    p = raw_leftover(4, pad_to=10)
    u = policy.predict_action_chunk(obs(), history=p[:1])
    out = policy.predict_action_chunk(obs(), inference_delay=2, prev_chunk_left_over=p)
    w = torch.tensor([1, 1, 2 / 3, 1 / 3, 0, 0, 0, 0])  # LINEAR, d = 2, end = 4 real rows
    torch.testing.assert_close(out[0], torch.lerp(u[0], torch.cat([p[:4], torch.zeros(4, 4)]), w[:, None]),
                               atol=1e-5, rtol=1e-5)


# ---------------------------------------------------------------------------------------------------------
# LeRobot's own RTC machinery
# ---------------------------------------------------------------------------------------------------------


def test_lerobot_action_queue_executes_a_continuous_sequence():
    # LeRobot's ActionQueue driven as its RTC engine drives it, without threads: at every inference the
    # leftover P = queue.get_left_over() (the policy's own output, raw) padded to the execution horizon, d
    # steps are consumed while the chunk is computed, then merge(..., real_delay=d) drops the chunk's first
    # d rows. The executed stream must then be the leftover's d actions followed by the new chunk's row d,
    # and the chunk's first d rows are those d executed actions.
    from lerobot.policies.rtc import ActionQueue, RTCConfig
    from lerobot.rollout.inference.rtc import _normalize_prev_actions_length

    policy, _ = tiny_state_policy("diffusion")
    cfg = RTCConfig(execution_horizon=6)
    policy.config.rtc_config = cfg
    queue = ActionQueue(cfg)
    executed, d = [], 2
    for step in range(5):
        idx_before = queue.get_action_index()
        p = queue.get_left_over()
        if p is not None:
            p = _normalize_prev_actions_length(p, target_steps=cfg.execution_horizon)
        chunk = policy.predict_action_chunk(obs(step), inference_delay=d if p is not None else 0,
                                            prev_chunk_left_over=p).squeeze(0)
        during = [queue.get() for _ in range(d)] if p is not None else []  # executed while inferring
        queue.merge(chunk.clone(), chunk.clone(), d if p is not None else 0, idx_before)
        if p is not None:
            torch.testing.assert_close(chunk[:d], torch.stack(during), atol=1e-5, rtol=1e-5)
            nxt = queue.get()
            assert torch.equal(nxt, chunk[d])  # the queue continues at row d
            executed += [*during, nxt]
        else:
            executed.append(queue.get())
        executed += [queue.get() for _ in range(3)]  # the robot runs on; 8 - d - 4 rows stay as leftover
    a = torch.stack(executed)
    assert a.shape[1] == ACTION_DIM and torch.isfinite(a).all()


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    from lerobot.policies.factory import make_pre_post_processors

    policy, stats = tiny_state_policy("diffusion")
    pre, post = make_pre_post_processors(policy.config, dataset_stats=stats)
    out = tmp_path_factory.mktemp("rtc") / "pretrained_model"
    for o in (policy, pre, post):
        o.save_pretrained(out)
    return out


def run_rollout(monkeypatch, tmp_path, argv, slow_s=0.0):
    """`lerobot-rollout ARGV` in process on the `baat_sim` robot -> (calls, robot)."""
    from lerobot.scripts import lerobot_rollout

    from lerobot_baat.benchmark.sim_robot import BAATSim
    from lerobot_baat.policy.modeling_baat import BAATPolicy

    calls, robots = [], []
    real_predict, real_init, real_send = BAATPolicy.predict_action_chunk, BAATSim.__init__, BAATSim.send_action

    def predict(self, batch, *args, **kwargs):
        if slow_s:
            time.sleep(slow_s)  # a slower model: LeRobot's latency tracker turns it into a delay d > 1
        sent = len(robots[0].actions)
        out = real_predict(self, batch, *args, **kwargs)
        calls.append({"args": args, "kwargs": kwargs, "out": out.clone(), "sent_before": sent,
                      "last_sent": list(robots[0].actions[-1]) if sent else None})
        return out

    def init(self, config):
        real_init(self, config)
        robots.append(self)

    monkeypatch.setattr(BAATPolicy, "predict_action_chunk", predict)
    monkeypatch.setattr(BAATSim, "__init__", init)
    monkeypatch.setattr(BAATSim, "send_action", real_send)
    monkeypatch.setenv("HF_LEROBOT_CALIBRATION", str(tmp_path / "calibration"))
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", ["lerobot-rollout", *argv])
    lerobot_rollout.rollout()
    return calls, robots[0]


def rows_of(chunks, action):
    return any(torch.equal(torch.tensor(action, dtype=c.dtype), row) for c in chunks for row in c[0])


def test_lerobot_rollout_rtc_on_the_sim_robot(checkpoint, monkeypatch, tmp_path):
    calls, robot = run_rollout(monkeypatch, tmp_path, [
        "--robot.type=baat_sim", f"--policy.path={checkpoint}", "--strategy.type=base", "--inference.type=rtc",
        "--inference.queue_threshold=4", "--inference.rtc.execution_horizon=6", "--duration=3", "--fps=30",
        "--task=t", "--device=cpu", "--return_to_initial_position=false",
    ], slow_s=0.07)
    assert len(calls) >= 3
    first = calls[0]["kwargs"]
    assert first["inference_delay"] == 0 and first["prev_chunk_left_over"] is None  # LeRobot's first call
    steered = 0
    for prev, call in itertools.pairwise(calls):
        d, p = call["kwargs"]["inference_delay"], call["kwargs"]["prev_chunk_left_over"]
        assert set(call["kwargs"]) == {"inference_delay", "prev_chunk_left_over"} and not call["args"]
        assert isinstance(d, int) and d >= 1  # ceil(max latency * fps), latency >= 70 ms at 30 fps
        assert p.shape == (6, ACTION_DIM)  # padded or truncated to the execution horizon
        n = int((p != 0).any(dim=1).nonzero().max()) + 1 if (p != 0).any() else 0
        if n == 0:
            continue  # the queue had run dry: all padding, decoded un-steered
        # P's real rows are a contiguous run of the previous chunk as predict_action_chunk returned it (raw)
        src = prev["out"][0]
        assert any(torch.equal(p[:n], src[k : k + n]) for k in range(src.shape[0] - n + 1))
        k = min(d, n)
        torch.testing.assert_close(call["out"][0, :k], p[:k], atol=1e-5, rtol=1e-5)
        steered += 1
    assert steered >= 1
    assert len(robot.actions) > 10
    chunks = [c["out"] for c in calls]
    assert all(len(a) == ACTION_DIM and rows_of(chunks, a) for a in robot.actions)  # raw rows, unchanged


def test_lerobot_rollout_sync_keeps_the_executed_history(checkpoint, monkeypatch, tmp_path):
    calls, robot = run_rollout(monkeypatch, tmp_path, [
        "--robot.type=baat_sim", f"--policy.path={checkpoint}", "--strategy.type=base", "--duration=1.5",
        "--fps=30", "--task=t", "--device=cpu", "--return_to_initial_position=false",
    ])
    # select_action replans every n_action_steps = 6 with the last executed action as history
    assert len(calls) >= 3 and calls[0]["kwargs"].get("history") is None
    for call in calls[1:]:
        assert call["sent_before"] % 6 == 0
        torch.testing.assert_close(call["kwargs"]["history"][0], torch.tensor(call["last_sent"]).float())
    chunks = [c["out"] for c in calls]
    assert all(rows_of(chunks, a) for a in robot.actions)
