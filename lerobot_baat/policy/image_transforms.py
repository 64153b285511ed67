"""Camera image transforms of the `baat` policy: the resize to the trunk's resolution and random shift.

- `resize_images`: (B, C, H, W) float images -> (B, C, S, S), bilinear with antialiasing (a proper low-pass when
  shrinking 480x480 env frames to 96 px), identity when already S x S. The pre-processor applies it to every
  camera (`BAATImageResizeProcessorStep`), at training and at evaluation alike; `resize_frame` is the same
  resize on one uint8 (H, W, 3) frame, which the pixel recorder uses, so that a recorded frame is the env's
  frame as the policy sees it (up to the uint8 rounding, <= 0.5 / 255).
- `random_shift`: DrQ's augmentation (Kostrikov et al., 2020; Yarats et al., 2021): edge-pad by `pad` px and
  crop back to H x W at an offset drawn per sample, i.e. shift each image by up to +-pad px. The observation
  encoder applies it in training mode only.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor


def _check_images(name: str, images: Tensor) -> None:
    if images.dim() != 4 or not images.dtype.is_floating_point:
        raise ValueError(
            f"{name} must be a (B, C, H, W) floating-point tensor, got shape {tuple(images.shape)} dtype "
            f"{images.dtype}"
        )


def resize_images(images: Tensor, size: int) -> Tensor:
    """(B, C, H, W) -> (B, C, size, size), antialiased bilinear; the input itself when already that size."""
    _check_images("images", images)
    if images.shape[-2:] == (size, size):
        return images
    return F.interpolate(images, size=(size, size), mode="bilinear", antialias=True, align_corners=False)


def resize_frame(frame: np.ndarray, size: int) -> np.ndarray:
    """One uint8 (H, W, 3) frame resized like `resize_images` (values / 255), back to uint8 (rounded)."""
    if frame.dtype != np.uint8 or frame.ndim != 3:
        raise ValueError(f"frame must be a uint8 (H, W, C) array, got shape {frame.shape} dtype {frame.dtype}")
    if frame.shape[:2] == (size, size):
        return frame
    x = torch.from_numpy(np.ascontiguousarray(frame)).permute(2, 0, 1)[None].float() / 255.0  # (1, C, H, W)
    y = resize_images(x, size)[0].permute(1, 2, 0)  # (size, size, C)
    return (y * 255.0).round().clamp(0, 255).to(torch.uint8).numpy()


def random_shift(images: Tensor, pad: int, generator: torch.Generator | None = None) -> Tensor:
    """Each of the B images shifted by its own offset in [-pad, pad]^2 px, borders edge-replicated."""
    _check_images("images", images)
    if pad == 0:
        return images
    b, _, h, w = images.shape
    padded = F.pad(images, (pad, pad, pad, pad), mode="replicate")  # (B, C, H + 2p, W + 2p)
    offsets = torch.randint(0, 2 * pad + 1, (2, b), generator=generator, device=generator.device if generator
                            else None).to(images.device)
    rows = offsets[0][:, None] + torch.arange(h, device=images.device)  # (B, H)
    cols = offsets[1][:, None] + torch.arange(w, device=images.device)  # (B, W)
    batch = torch.arange(b, device=images.device)[:, None, None]
    return padded.permute(0, 2, 3, 1)[batch, rows[:, :, None], cols[:, None, :]].permute(0, 3, 1, 2)
