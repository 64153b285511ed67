"""Stateless pieces of the decoders: the eq. 5 loss, the noise schedule, the timestep embedding, and
random draws from an optional generator (drawn on the generator's device, then moved)."""

from __future__ import annotations

import contextlib
import math
import threading

import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor, nn

from lerobot_baat.tokenizer.config import REC_LOSSES

REDUCTIONS = ("mean", "none")


def masked_smooth_l1(
    pred: Tensor, target: Tensor, valid_mask: Tensor | None, beta: float, reduction: str = "mean"
) -> Tensor:
    """Eq. 5: per sample, sum_{h,d} M_hd rho(pred - target) / sum_{h,d} M_hd, rho = Smooth-L1(beta)."""
    return masked_reconstruction_loss(pred, target, valid_mask, "smooth_l1", beta, reduction)


def masked_reconstruction_loss(
    pred: Tensor, target: Tensor, valid_mask: Tensor | None, loss: str, beta: float, reduction: str = "mean"
) -> Tensor:
    """Per sample, sum_{h,d} M_hd rho(pred - target) / sum_{h,d} M_hd, rho = Smooth-L1(beta) (eq. 5,
    loss="smooth_l1") or the squared error (loss="mse", OAT's; beta unused).

    Args:
        pred, target: (B, H, D).
        valid_mask: (B, H, D) bool (True = valid element) or None (all valid).
        reduction: "none" -> (B,) per-sample losses; "mean" -> the mean over samples that have at least
            one valid element (the expectation of eq. 5), 0 if none has.
    """
    if loss == "smooth_l1":
        rho = F.smooth_l1_loss(pred, target, reduction="none", beta=beta)  # (B, H, D)
    elif loss == "mse":
        rho = F.mse_loss(pred, target, reduction="none")  # (B, H, D)
    else:
        raise ValueError(f"masked_reconstruction_loss expects loss in {REC_LOSSES}, got loss={loss!r}")
    if valid_mask is None:
        per_sample = rho.flatten(1).mean(dim=1)  # (B,)
        has_valid = torch.ones_like(per_sample, dtype=torch.bool)
    else:
        m = valid_mask.to(rho.dtype)
        # where(), not rho * m: an invalid element may hold inf/NaN and 0 * NaN is NaN.
        num = torch.where(valid_mask, rho, torch.zeros_like(rho)).flatten(1).sum(dim=1)  # (B,)
        den = m.flatten(1).sum(dim=1)  # (B,)
        per_sample = num / den.clamp(min=1.0)
        has_valid = den > 0
    if reduction == "none":
        return per_sample
    return per_sample.sum() / has_valid.sum().clamp(min=1)


def cosine_alpha_bar(num_train_timesteps: int, s: float = 0.008, max_beta: float = 0.999) -> Tensor:
    """Squared-cosine cumulative signal rate alpha_bar_t, t = 0..T-1 (Nichol & Dhariwal 2021, eq. 17).

    beta_t = min(1 - f((t+1)/T) / f(t/T), max_beta) with f(u) = cos^2((u + s) / (1 + s) * pi / 2), and
    alpha_bar_t = prod_{i <= t} (1 - beta_i). The clip makes alpha_bar_{T-1} ~ 0 (pure noise) but not 0.
    Computed in float64, returned as float32 (T,).
    """
    u = torch.arange(num_train_timesteps + 1, dtype=torch.float64) / num_train_timesteps
    f = torch.cos((u + s) / (1 + s) * math.pi / 2) ** 2  # (T+1,)
    betas = (1 - f[1:] / f[:-1]).clamp(max=max_beta)  # (T,)
    return torch.cumprod(1 - betas, dim=0).float()


def sinusoidal_embedding(x: Tensor, dim: int, max_period: float = 10000.0) -> Tensor:
    """(B,) floats -> (B, dim) [sin | cos] features at geometric frequencies (Vaswani et al. 2017)."""
    half = dim // 2
    freqs = torch.exp(-math.log(max_period) * torch.arange(half, device=x.device, dtype=torch.float32) / half)
    args = x.float()[:, None] * freqs[None]  # (B, half)
    emb = torch.cat([torch.sin(args), torch.cos(args)], dim=-1)  # (B, 2 * half)
    if dim % 2:
        emb = F.pad(emb, (0, 1))
    return emb


def blend_prefix(estimate: Tensor, prefix: Tensor | None, weights: Tensor | None) -> Tensor:
    """Real-time-chunking inpainting of a clean-chunk estimate: w * prefix + (1 - w) * estimate per step.

    Args:
        estimate: (B, H, D) the sampler's current clean-chunk estimate (normalized units).
        prefix: (B, H, D) the target for the chunk's first steps (the previous chunk's leftover, normalized),
            or None (returns `estimate` itself). Rows of weight 0 are never read (must be finite).
        weights: (B, H) in [0, 1]; 1 = replaced by the prefix, 0 = left as estimated.

    `torch.lerp` is exact at both ends: weight-1 rows are the prefix and weight-0 rows the estimate, bit for bit.
    """
    if prefix is None:
        return estimate
    return torch.lerp(estimate, prefix.to(estimate.dtype), weights.to(estimate.dtype)[:, :, None])


def linear_act_linear(mlp: nn.Sequential, x: Tensor, activation) -> Tensor:
    """A (Linear, activation, Linear) `mlp` applied through its layers' functions, `activation` being the
    function of its middle module: at batch 1 a module call costs about as much as the product inside it."""
    first, _, second = mlp
    return F.linear(activation(F.linear(x, first.weight, first.bias)), second.weight, second.bias)


_ONEDNN_LOCK = threading.Lock()
_onednn_off = {"users": 0, "was_enabled": True}  # `without_onednn`'s blocks running now, in any thread


@contextlib.contextmanager
def without_onednn(device: torch.device):
    """On the CPU, run the block without oneDNN (restored when the last such block exits); elsewhere a no-op.

    oneDNN's GELU costs several times PyTorch's own kernel on a single row (measured on a 2-core CPU: about
    25 us against 3 us in an AR decoding step), and inference at batch 1 is made of single rows: the policy's
    AR decoding runs two GELUs per slot, the decoder's sampler one per MLP per step. Float32 matrix products
    go to BLAS either way, so GELU is the only kernel this changes there (by float rounding). The flag is
    process-wide: another thread's convolutions take PyTorch's own kernels while it is off."""
    if device.type != "cpu":
        yield
        return
    with _ONEDNN_LOCK:
        if _onednn_off["users"] == 0:
            _onednn_off["was_enabled"] = torch.backends.mkldnn.enabled
            torch.backends.mkldnn.enabled = False
        _onednn_off["users"] += 1
    try:
        yield
    finally:
        with _ONEDNN_LOCK:
            _onednn_off["users"] -= 1
            if _onednn_off["users"] == 0:
                torch.backends.mkldnn.enabled = _onednn_off["was_enabled"]


def _device_of(generator: torch.Generator | None, like: Tensor) -> torch.device:
    return like.device if generator is None else generator.device


def _randn(shape, generator: torch.Generator | None, like: Tensor) -> Tensor:
    out = torch.randn(shape, generator=generator, device=_device_of(generator, like), dtype=like.dtype)
    return out.to(like.device)


def _rand(n: int, generator: torch.Generator | None, like: Tensor) -> Tensor:
    return torch.rand(n, generator=generator, device=_device_of(generator, like)).to(like.device)


def _randint(high: int, n: int, generator: torch.Generator | None, like: Tensor) -> Tensor:
    return torch.randint(high, (n,), generator=generator, device=_device_of(generator, like)).to(like.device)


def _shape(x) -> str:
    return f"shape {tuple(x.shape)}" if isinstance(x, Tensor) else f"{type(x).__name__}"


def reuse_while_unchanged(cache: dict, key, tensors, compute):
    """`compute()`, kept in `cache[key]` and returned again while every tensor of `tensors` (the parameters it
    is made from) holds the same storage, dtype and in-place version, so an optimizer step, a
    `load_state_dict` or a `.to()` makes it anew. For values read at every control step that depend only on
    the weights (a padded head, a timestep embedding): remaking them costs several small ops a decision.
    With autograd recording it always computes (a kept value would carry an old graph)."""
    if torch.is_grad_enabled():
        return compute()
    stamp = tuple((t.data_ptr(), t.dtype, t.device, t._version) for t in tensors)
    hit = cache.get(key)
    if hit is not None and hit[0] == stamp:
        return hit[1]
    value = compute()
    cache[key] = (stamp, value)
    return value
