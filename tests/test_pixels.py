"""The pixel path: the recorder's LeRobot-format frames, the policy's resize and its training-only random shift."""

from __future__ import annotations

import dataclasses
import os
from contextlib import contextmanager

os.environ["HF_HUB_OFFLINE"] = "1"

import numpy as np
import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature

from lerobot_baat.policy.configuration_baat import BAATConfig
from lerobot_baat.policy.image_transforms import random_shift, resize_frame, resize_images
from lerobot_baat.policy.observation_encoder import ObservationEncoder
from lerobot_baat.policy.processor_baat import BAATImageResizeProcessorStep, make_baat_pre_post_processors

CAM = "observation.image"


# ---------------------------------------------------------------------------------------------- recorder


def _keep_every_attempt(recorder_class):
    """The recorder with every attempt kept, so a 2-step episode (which never succeeds) is written."""

    class KeepAll(recorder_class):
        @contextmanager
        def episodes(self, task):
            with super().episodes(task) as run:
                yield lambda seed: dataclasses.replace(run(seed), kept=True)

    return KeepAll


def test_recorded_frames_equal_lerobot_metaworld_env(tmp_path):
    """Frame t, state t and the task of a pixel recording are what LeRobot's own MetaworldEnv returns at step t
    of the same seed and actions, resized as the policy resizes them."""
    from lerobot.datasets import LeRobotDataset

    from lerobot_baat.benchmark.record_metaworld import MetaworldRecorder, load_recorded_seeds, parse_args

    size, steps, task = 48, 2, "reach-v3"
    cfg = parse_args([f"--tasks={task}", "--episodes_per_task=1", f"--episode_length={steps}",
                      "--obs_type=pixels_agent_pos", f"--image_size={size}", f"--root={tmp_path / 'ds'}"])
    _keep_every_attempt(MetaworldRecorder)(cfg).record()
    ds = LeRobotDataset(cfg.repo_id, root=cfg.root)
    assert set(ds.meta.features) >= {CAM, "observation.state", "action"}
    assert "observation.environment_state" not in ds.meta.features  # LeRobot's env has none
    assert ds.meta.features[CAM]["dtype"] == "image" and tuple(ds.meta.features[CAM]["shape"]) == (size, size, 3)
    (seed,) = load_recorded_seeds(cfg.root)[task]

    from lerobot.envs.metaworld import TASK_DESCRIPTIONS, MetaworldEnv

    env = MetaworldEnv(task, obs_type="pixels_agent_pos")  # what lerobot-eval --env.type=metaworld steps
    obs, _ = env.reset(seed=seed)
    try:
        assert len(ds) == steps
        for t in range(steps):
            item = ds[t]
            frame = (item[CAM] * 255).round().to(torch.uint8).permute(1, 2, 0).numpy()
            np.testing.assert_array_equal(frame, resize_frame(obs["pixels"], size), err_msg=f"frame {t}")
            np.testing.assert_array_equal(item["observation.state"].numpy(), obs["agent_pos"].astype(np.float32))
            assert item["task"] == TASK_DESCRIPTIONS[task]
            obs, *_ = env.step(item["action"].numpy())
    finally:
        env.close()


def test_pixel_recorder_options_are_validated(tmp_path):
    from lerobot_baat.benchmark.record_metaworld import parse_args

    with pytest.raises(ValueError, match="obs_type: expected one of"):
        parse_args(["--tasks=reach-v3", "--obs_type=pixels", f"--root={tmp_path / 'a'}"])
    with pytest.raises(ValueError, match=r"image_size: expected an integer in \[16, 480\].*got 8"):
        parse_args(["--tasks=reach-v3", "--obs_type=pixels_agent_pos", "--image_size=8", f"--root={tmp_path / 'b'}"])


# ---------------------------------------------------------------------------------------------- transforms


def test_resize_frame_is_resize_images_on_uint8():
    frame = np.random.default_rng(0).integers(0, 256, (60, 60, 3), dtype=np.uint8)
    as_float = torch.from_numpy(frame).permute(2, 0, 1)[None].float() / 255
    expected = resize_images(as_float, 20)[0].permute(1, 2, 0).numpy() * 255
    assert np.abs(resize_frame(frame, 20).astype(np.float64) - expected).max() <= 0.5 + 1e-4
    assert resize_frame(frame, 60) is frame


def test_random_shift_is_a_per_sample_translation_within_pad():
    pad, h = 3, 12
    ramp = torch.arange(h * h, dtype=torch.float32).reshape(1, 1, h, h).repeat(8, 2, 1, 1)
    out = random_shift(ramp, pad, generator=torch.Generator().manual_seed(0))
    assert out.shape == ramp.shape
    shifts = set()
    for b in range(out.shape[0]):
        # The interior is the input moved by (dy, dx): value at (i, j) is the input's at (i + dy, j + dx).
        dy = int(out[b, 0, pad, pad] // h) - pad
        dx = int(out[b, 0, pad, pad] % h) - pad
        assert -pad <= dy <= pad and -pad <= dx <= pad
        inner = slice(pad, h - pad)
        torch.testing.assert_close(out[b, :, inner, inner],
                                   ramp[b, :, pad + dy: h - pad + dy, pad + dx: h - pad + dx])
        shifts.add((dy, dx))
    assert len(shifts) > 1 and any(dy != dx for dy, dx in shifts)  # own shift per sample, y and x drawn apart
    assert random_shift(ramp, 0) is ramp


def test_random_shift_is_on_in_training_and_off_at_eval():
    torch.manual_seed(0)
    enc = ObservationEncoder(16, state_dim=None, env_state_dim=None, camera_keys=[CAM], use_task=False,
                             random_shift=4)
    plain = ObservationEncoder(16, state_dim=None, env_state_dim=None, camera_keys=[CAM], use_task=False)
    plain.load_state_dict(enc.state_dict())
    img = {CAM: torch.rand(2, 3, 32, 32)}
    enc.eval(), plain.eval()
    torch.testing.assert_close(enc(images=img), plain(images=img))  # eval: no shift at all
    enc.train(), plain.train()
    torch.testing.assert_close(plain(images=img), plain(images=img))  # the trunk alone is deterministic here
    assert not torch.allclose(enc(images=img), plain(images=img))  # training: shifted
    with pytest.raises(ValueError, match="random_shift must be an integer >= 0"):
        ObservationEncoder(16, None, None, [CAM], False, random_shift=-1)


# ---------------------------------------------------------------------------------------------- policy


def _pixel_config(**kw) -> BAATConfig:
    cfg = BAATConfig(device="cpu", push_to_hub=False, **kw)
    cfg.input_features = {CAM: PolicyFeature(type=FeatureType.VISUAL, shape=(3, 64, 64)),
                          "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(4,))}
    cfg.output_features = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(4,))}
    return cfg


def test_preprocessor_resizes_env_frames_to_image_size(tmp_path):
    """480x480 env frames and the dataset's 64 px frames both leave the pre-processor at image_size, the shape the
    camera input_features take; the step survives save/load by its registry name."""
    from lerobot.processor import PolicyProcessorPipeline
    from lerobot.processor.converters import batch_to_transition, transition_to_batch

    cfg = _pixel_config(image_size=32)
    stats = {CAM: {"mean": torch.zeros(3, 1, 1), "std": torch.ones(3, 1, 1)},
             "observation.state": {"mean": torch.zeros(4), "std": torch.ones(4)}}
    pre, _ = make_baat_pre_post_processors(cfg, dataset_stats=stats)
    assert cfg.image_features[CAM].shape == (3, 32, 32)
    assert any(isinstance(s, BAATImageResizeProcessorStep) for s in pre.steps)
    for side in (480, 64):
        out = pre({CAM: torch.rand(2, 3, side, side), "observation.state": torch.zeros(2, 4)})
        assert out[CAM].shape == (2, 3, 32, 32)
    pre.save_pretrained(tmp_path)
    loaded = PolicyProcessorPipeline.from_pretrained(tmp_path, config_filename="policy_preprocessor.json",
                                                     to_transition=batch_to_transition, to_output=transition_to_batch)
    frame = torch.rand(1, 3, 480, 480)
    batch = {CAM: frame, "observation.state": torch.zeros(1, 4)}
    torch.testing.assert_close(loaded(dict(batch))[CAM], pre(dict(batch))[CAM])
    # Without image_size there is no resize step (state-only pipelines are unchanged).
    plain, _ = make_baat_pre_post_processors(_pixel_config(), dataset_stats=stats)
    assert not any(isinstance(s, BAATImageResizeProcessorStep) for s in plain.steps)


def test_policy_shifts_images_in_training_only():
    """`--policy.image_random_shift` reaches the policy's encoder: a training forward differs from the same
    policy's with the shift off, an eval forward does not."""
    from lerobot_baat.policy.modeling_baat import BAATModel

    torch.manual_seed(0)
    shifted = BAATModel(_pixel_config(image_random_shift=4, dropout=0.0)).obs_encoder
    plain = BAATModel(_pixel_config(dropout=0.0)).obs_encoder
    plain.load_state_dict(shifted.state_dict())
    obs = {"images": {CAM: torch.rand(2, 3, 64, 64)}, "state": torch.zeros(2, 4), "task": ["t", "t"]}
    assert not torch.allclose(shifted.train()(**obs), plain.train()(**obs))
    torch.testing.assert_close(shifted.eval()(**obs), plain.eval()(**obs))


def test_image_options_are_validated():
    with pytest.raises(ValueError, match="image_size must be None or an integer >= 16"):
        BAATConfig(image_size=8)
    with pytest.raises(ValueError, match=r"image_random_shift must be an integer in \[0, image_size / 2\)"):
        BAATConfig(image_size=32, image_random_shift=16)
    with pytest.raises(ValueError, match="image_random_shift"):
        BAATConfig(image_random_shift=-1)


def test_pixels_smoke_script_starts_and_names_a_bad_argument():
    import subprocess
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "scripts" / "pixels_smoke.sh"
    ok = subprocess.run(["bash", str(script), "--help"], capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0 and "lerobot-eval --env.type=metaworld" in ok.stdout, ok.stderr
    bad = subprocess.run(["bash", str(script), "--bogus"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "unknown argument '--bogus' (expected [--out DIR])" in bad.stderr
