"""Real-time chunking for BAAT (LeRobot's `--inference.type=rtc`): LeRobot's arguments -> the decoder's prefix.

LeRobot's RTC engine hands `predict_action_chunk` the previous chunk's unexecuted rest P and the delay d
(the steps executed from P while the new chunk is computed). BAAT's tokens still come from the AR model;
only the decoding is steered: the tokenizer decodes onto a prefix (`decode_coords(..., prefix,
prefix_weights)`), so that the first d actions are P's and the following ones blend from P into the new plan.
"""

from __future__ import annotations

import torch
from torch import Tensor


def rtc_steering(
    rtc_config, horizon: int, action_dim: int, prev_chunk_left_over: Tensor | None, inference_delay: int | None,
    batch_size: int, execution_horizon: int | None = None, device: torch.device | None = None,
) -> tuple[Tensor, Tensor, int] | None:
    """LeRobot's RTC arguments -> (prefix (B, H, A) raw, weights (H,), d) for the decoder, or None
    (un-steered: no leftover, d = 0, RTC disabled on `rtc_config`, or nothing but padding).

    P is the previous chunk's unexecuted rest, as `predict_action_chunk` returned it (raw units: the
    `baat` post-processor does not change actions), (T, A) or (B, T, A). LeRobot's engine truncates it
    to `execution_horizon` and right-pads it with exact zero rows; trailing all-zero rows are taken for
    that padding (GR00T's rule in LeRobot), so d and the schedule's end are capped by the real rows.
    Weights: LeRobot's `RTCProcessor.get_prefix_weights(d, end, H)` for `prefix_attention_schedule`
    (LINEAR, the default: 1 on the first d steps, then linearly down to 0 at end = min(execution
    horizon, real rows); ZEROS: the first d steps only). `rtc_config` None is LeRobot's default `RTCConfig`.
    """
    if rtc_config is not None and not rtc_config.enabled:
        return None  # LeRobot's queue then appends chunks: the new one starts after the leftover
    if prev_chunk_left_over is None or inference_delay is None or int(inference_delay) <= 0:
        return None
    from lerobot.policies.rtc.configuration_rtc import RTCConfig
    from lerobot.policies.rtc.modeling_rtc import RTCProcessor

    rtc_config = rtc_config or RTCConfig()
    p = torch.as_tensor(prev_chunk_left_over).to(device=device, dtype=torch.float32)
    if p.ndim == 2:
        p = p.unsqueeze(0)
    if p.ndim != 3 or p.shape[-1] != action_dim or p.shape[0] not in (1, batch_size):
        raise ValueError(
            f"prev_chunk_left_over must have shape (T, A={action_dim}) or (B={batch_size}, T, A={action_dim}), "
            f"got {tuple(p.shape)}"
        )
    p = p.expand(batch_size, -1, -1)
    real = (p != 0).any(dim=2).any(dim=0)  # (T,) rows that are not LeRobot's zero padding
    if not bool(real.any()):
        return None
    n = min(int(real.nonzero()[-1]) + 1, horizon)
    if not torch.isfinite(p[:, :n]).all():
        raise ValueError("prev_chunk_left_over contains NaN or inf values")
    d = min(int(inference_delay), n)
    end = min(int(execution_horizon or rtc_config.execution_horizon), n)
    weights = RTCProcessor(rtc_config).get_prefix_weights(d, max(end, d), horizon).to(p)  # (H,)
    prefix = p.new_zeros(batch_size, horizon, action_dim)
    prefix[:, :n] = p[:, :n]
    return prefix, weights, d


def default_history(mode: str, prefix: Tensor, d: int) -> Tensor | None:
    """The decoder history of a steered chunk when the caller gave none (`BAATConfig.rtc_history`):
    "first_leftover" P[0], "junction" P[d-1], "none" absent."""
    if mode == "first_leftover":
        return prefix[:, 0]
    if mode == "junction":
        return prefix[:, d - 1]
    return None


def decoding_arguments(tokenizer, config, history: Tensor | None, prev_chunk_left_over: Tensor | None,
                       inference_delay: int | None, execution_horizon: int | None, z_q: Tensor) -> dict:
    """`decode_coords`'s keyword arguments for the chunk of coordinates z_q (B, L, M): the `history`, and when
    LeRobot's arguments steer it (`rtc_steering`), the prefix and its weights, with `config.rtc_history`'s
    history when `history` is None. A tokenizer that cannot decode onto a prefix (`supports_prefix`) is then
    an error."""
    tcfg = tokenizer.config
    steer = rtc_steering(getattr(config, "rtc_config", None), tcfg.horizon, tcfg.action_dim, prev_chunk_left_over,
                         inference_delay, z_q.shape[0], execution_horizon, z_q.device)
    if steer is None:
        return {"history": history}
    if not getattr(tokenizer, "supports_prefix", False):
        raise ValueError(
            f"BAAT tokenizer type {tokenizer.kind!r} cannot decode onto a prefix, so real-time chunking "
            "(inference_delay > 0 with prev_chunk_left_over) is not supported; use --inference.type=sync "
            "or a tokenizer kind with supports_prefix"
        )
    prefix, weights, d = steer
    if history is None:
        history = default_history(config.rtc_history, prefix, d)
    return {"history": history, "prefix": prefix, "prefix_weights": weights}
