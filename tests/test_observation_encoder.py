"""Tests of the observation encoder and the offline hashed task-string encoder."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from lerobot_baat.policy.observation_encoder import ObservationEncoder, sinusoid_2d
from lerobot_baat.policy.text_encoding import HashedTextEncoder

D = 32
B = 2


def images(shapes: dict[str, tuple[int, int, int]], b: int = B) -> dict[str, torch.Tensor]:
    g = torch.Generator().manual_seed(0)
    return {k: torch.randn(b, *s, generator=g) for k, s in shapes.items()}


def test_state_only():
    enc = ObservationEncoder(D, state_dim=4, env_state_dim=None, camera_keys=[], use_task=False)
    out = enc(state=torch.randn(B, 4))
    assert out.shape == (B, 1, D) == (B, enc.num_tokens({}), D)
    assert enc.backbone is None and enc.task_encoder is None


def test_state_and_env_state():
    enc = ObservationEncoder(D, state_dim=4, env_state_dim=39, camera_keys=[], use_task=False)
    s, e = torch.randn(B, 4), torch.randn(B, 39)
    out = enc(state=s, env_state=e)
    assert out.shape == (B, 2, D) and enc.num_tokens() == 2
    # Token 0 is the state, token 1 the environment state.
    out2 = enc(state=s, env_state=e + 1.0)
    torch.testing.assert_close(out[:, 0], out2[:, 0])
    assert not torch.allclose(out[:, 1], out2[:, 1])


def test_one_camera():
    enc = ObservationEncoder(D, state_dim=4, env_state_dim=None, camera_keys=["top"], use_task=False).eval()
    shapes = {"top": (3, 64, 64)}
    out = enc(state=torch.randn(B, 4), images=images(shapes))
    # ResNet-18 downsamples 32x: 64x64 -> 2x2 = 4 tokens, + 1 state token.
    assert out.shape == (B, 5, D) and enc.num_tokens(shapes) == 5
    assert torch.isfinite(out).all()


def test_two_cameras_same_and_different_sizes_with_task():
    keys = ["left", "wrist"]
    enc = ObservationEncoder(D, state_dim=4, env_state_dim=None, camera_keys=keys, use_task=True).eval()
    for shapes in ({"left": (3, 64, 64), "wrist": (3, 64, 64)}, {"left": (3, 64, 64), "wrist": (3, 48, 80)}):
        imgs = images(shapes)
        task = ["pick up the red block", "open the drawer"]
        out = enc(state=torch.randn(B, 4), images=imgs, task=task)
        assert out.shape == (B, enc.num_tokens(shapes), D)
    # Same-size cameras are batched through the shared trunk; the result equals one pass per camera.
    shapes = {"left": (3, 64, 64), "wrist": (3, 64, 64)}
    imgs = images(shapes)
    both = enc._encode_cameras(imgs, B)
    for c, key in enumerate(keys):
        feat = enc.feature_proj(enc.backbone(imgs[key]))  # (B, d, 2, 2)
        expected = feat.flatten(2).transpose(1, 2) + sinusoid_2d(2, 2, D, feat.device, feat.dtype)
        torch.testing.assert_close(both[c], expected + enc.camera_embedding[c], atol=1e-5, rtol=1e-5)
    # Changing one camera changes only that camera's tokens (state token 0, left 1..4, wrist 5..8).
    state = torch.randn(B, 4)
    task = ["a", "b"]
    out = enc(state=state, images=imgs, task=task)
    changed = dict(imgs, wrist=imgs["wrist"] + 1.0)
    out2 = enc(state=state, images=changed, task=task)
    torch.testing.assert_close(out[:, :5], out2[:, :5])
    torch.testing.assert_close(out[:, 9:], out2[:, 9:])
    assert not torch.allclose(out[:, 5:9], out2[:, 5:9])


def test_num_tokens_matches_forward_for_odd_sizes():
    enc = ObservationEncoder(
        D, state_dim=None, env_state_dim=None, camera_keys=["cam"], use_task=False
    ).eval()
    for hw in ((33, 47), (96, 128), (1, 1)):
        shapes = {"cam": (3, *hw)}
        assert enc(images=images(shapes, b=1)).shape[1] == enc.num_tokens(shapes)


def test_task_only_and_task_tokens():
    enc = ObservationEncoder(D, state_dim=None, env_state_dim=None, camera_keys=[], use_task=True)
    out = enc(task=["push the button", "push the button", "close the window"])
    assert out.shape == (3, 1, D)
    torch.testing.assert_close(out[0], out[1])
    assert not torch.allclose(out[0], out[2])


def test_missing_modalities_raise():
    enc = ObservationEncoder(D, state_dim=4, env_state_dim=3, camera_keys=["top"], use_task=True)
    s, e, imgs, task = torch.randn(B, 4), torch.randn(B, 3), images({"top": (3, 32, 32)}), ["a", "b"]
    with pytest.raises(ValueError, match="^state is required"):
        enc(state=None, env_state=e, images=imgs, task=task)
    with pytest.raises(ValueError, match="^env_state is required"):
        enc(state=s, env_state=None, images=imgs, task=task)
    with pytest.raises(ValueError, match="images"):
        enc(state=s, env_state=e, images=None, task=task)
    with pytest.raises(ValueError, match="'top'"):
        enc(state=s, env_state=e, images={"other": imgs["top"]}, task=task)
    with pytest.raises(ValueError, match="task"):
        enc(state=s, env_state=e, images=imgs, task=None)
    with pytest.raises(ValueError, match="task"):
        enc(state=s, env_state=e, images=imgs, task=["only one"])
    with pytest.raises(ValueError, match="state must have shape"):
        enc(state=torch.randn(B, 5), env_state=e, images=imgs, task=task)
    with pytest.raises(ValueError, match="floating-point"):
        enc(state=s, env_state=e, images={"top": (imgs["top"] * 100).to(torch.uint8)}, task=task)
    with pytest.raises(ValueError, match="image_shapes"):
        enc.num_tokens({})
    with pytest.raises(ValueError, match="at least one modality"):
        ObservationEncoder(D, state_dim=None, env_state_dim=None, camera_keys=[], use_task=False)
    with pytest.raises(ValueError, match="image_backbone"):
        ObservationEncoder(
            D, state_dim=4, env_state_dim=None, camera_keys=["top"], use_task=False, image_backbone="vit_b_16"
        )
    with pytest.raises(ValueError, match="pretrained_backbone_weights"):  # rejected before any download
        ObservationEncoder(
            D,
            state_dim=4,
            env_state_dim=None,
            camera_keys=["top"],
            use_task=False,
            pretrained_backbone_weights="ResNet18_Weights.NOT_A_WEIGHT",
        )


def test_gradients_reach_every_submodule():
    enc = ObservationEncoder(D, state_dim=4, env_state_dim=3, camera_keys=["top"], use_task=True)
    out = enc(
        state=torch.randn(B, 4),
        env_state=torch.randn(B, 3),
        images=images({"top": (3, 32, 32)}),
        task=["a b", "c"],
    )
    out.square().sum().backward()
    for name, p in enc.named_parameters():
        if name.startswith("task_encoder.embedding"):
            assert p.grad is not None and p.grad.abs().sum() > 0
        elif p.requires_grad:
            assert p.grad is not None, name


# ------------------------------------------------------------------------------------- text encoder
TEXTS = ["Pick up the red block", "pick up the red block", "open the drawer", "", "   ", "reach-v3"]


def test_hashed_text_encoder_stable_across_instances_and_processes():
    a, b = HashedTextEncoder(D), HashedTextEncoder(D)
    ids = [a.bucket_ids(t) for t in TEXTS]
    assert ids == [b.bucket_ids(t) for t in TEXTS]
    assert all(0 <= i <= a.num_buckets for bag in ids for i in bag)
    # Lowercasing: case does not matter. Feature-less strings share the dedicated empty bucket.
    assert ids[0] == ids[1]
    assert ids[3] == ids[4] == [a.empty_bucket]
    # A fresh process with another hash seed gives the same bucket ids.
    # The child loads the module file alone (it needs only torch), skipping the package's LeRobot import.
    path = Path(__file__).resolve().parents[1] / "lerobot_baat" / "policy" / "text_encoding.py"
    code = (
        "import importlib.util as u; "
        f"s = u.spec_from_file_location('text_encoding', {str(path)!r}); mod = u.module_from_spec(s); "
        "s.loader.exec_module(mod); e = mod.HashedTextEncoder(8); "
        f"print([e.bucket_ids(t) for t in {TEXTS!r}])"
    )
    # This process's str hash seed is random unless PYTHONHASHSEED is set; the child's is fixed.
    env = dict(os.environ, PYTHONHASHSEED="12345")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert res.stdout.strip() == str(ids)


def test_hashed_text_encoder_embeddings():
    enc = HashedTextEncoder(D, num_buckets=512)
    out = enc(TEXTS)
    assert out.shape == (len(TEXTS), D) and torch.isfinite(out).all()
    torch.testing.assert_close(out[0], out[1])
    assert not torch.allclose(out[0], out[2])
    assert not torch.allclose(out[2], out[5])
    torch.testing.assert_close(out[3], out[4])  # "" and whitespace: the empty bucket
    assert not torch.allclose(out[3], out[2])
    # LayerNorm output: zero mean, unit variance per row.
    torch.testing.assert_close(out.mean(-1), torch.zeros(len(TEXTS)), atol=1e-5, rtol=0)
    with pytest.raises(ValueError, match="list of str"):
        enc("not a list")
    with pytest.raises(ValueError, match="at least one"):
        enc([])
