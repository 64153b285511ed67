"""The pixel path on a CUDA device: skipped where there is none (scripts/device_check.py runs it on a GPU)."""

import pytest
import torch

from lerobot_baat.policy.image_transforms import random_shift, resize_images
from lerobot_baat.policy.observation_encoder import ObservationEncoder

pytestmark = pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
CAM = "observation.image"


def test_pixel_encoder_trains_on_cuda_like_on_cpu():
    """Resize, random shift and the GroupNorm ResNet trunk run on CUDA, and in eval mode give the CPU's tokens."""
    torch.manual_seed(0)
    enc = ObservationEncoder(32, state_dim=4, env_state_dim=None, camera_keys=[CAM], use_task=False, random_shift=4)
    frames = torch.rand(4, 3, 480, 480)
    obs = {"state": torch.randn(4, 4), "images": {CAM: resize_images(frames, 96)}}
    enc.eval()
    expected = enc(**obs)
    enc_cuda = enc.cuda()
    cuda_obs = {"state": obs["state"].cuda(), "images": {CAM: resize_images(frames.cuda(), 96)}}
    torch.testing.assert_close(enc_cuda(**cuda_obs).cpu(), expected, atol=1e-3, rtol=1e-3)
    enc_cuda.train()
    enc_cuda(**cuda_obs).square().mean().backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in enc_cuda.backbone.parameters())
    g = torch.Generator(device="cuda").manual_seed(0)
    assert random_shift(cuda_obs["images"][CAM], 4, generator=g).device.type == "cuda"
