"""The pixel benchmark beyond the recorder: BAAT's CPU-sized camera trunk, the comparison harness on a pixel
dataset (LeRobot's metaworld env, the peers' crop and resize) and the resize step added to a peer's checkpoint."""

from __future__ import annotations

import dataclasses
import importlib
import os
import shlex
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

os.environ["HF_HUB_OFFLINE"] = "1"

import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature

from lerobot_baat.policy.configuration_baat import BAATConfig
from lerobot_baat.policy.observation_encoder import ObservationEncoder

CAM = "observation.image"
SIZE = 32  # px of the test recording: small, and not the presets' 64, so a size taken from a preset shows


# ---------------------------------------------------------------------------------------------- the trunk


def test_conv4_trunk_is_small_and_gives_one_token_per_cell():
    enc = ObservationEncoder(16, state_dim=4, env_state_dim=None, camera_keys=[CAM], use_task=False,
                             image_backbone="conv4")
    trunk_params = sum(p.numel() for p in enc.backbone.parameters())
    assert trunk_params < 50_000  # four 32-channel convolutions, not a ResNet (11M)
    assert all(isinstance(m, torch.nn.GroupNorm) for m in enc.backbone.modules()
               if isinstance(m, torch.nn.modules.batchnorm._NormBase | torch.nn.GroupNorm))
    for side, cells in ((64, 16), (96, 36), (33, 9)):  # 1/16 of the side, rounded up: 4x4, 6x6, 3x3
        assert enc.num_tokens({CAM: (3, side, side)}) == 1 + cells
        out = enc(state=torch.zeros(2, 4), images={CAM: torch.rand(2, 3, side, side)})
        assert out.shape == (2, 1 + cells, 16)


def test_policy_builds_the_configured_trunk():
    from lerobot_baat.policy.modeling_baat import BAATModel

    cfg = BAATConfig(device="cpu", push_to_hub=False, vision_backbone="conv4", dim_model=32, n_heads=4,
                     dim_feedforward=64, n_layers=1)
    cfg.input_features = {CAM: PolicyFeature(type=FeatureType.VISUAL, shape=(3, 64, 64)),
                          "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(4,))}
    cfg.output_features = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(4,))}
    cfg.validate_features()
    backbone = BAATModel(cfg).obs_encoder.backbone
    assert sum(p.numel() for p in backbone.parameters()) < 50_000


def test_vision_backbone_is_validated():
    with pytest.raises(ValueError, match=r"vision_backbone must be one of \['conv4', 'resnet18'.*got 'vgg11'"):
        BAATConfig(vision_backbone="vgg11")
    with pytest.raises(ValueError, match="pretrained_backbone_weights must be None with vision_backbone='conv4'"):
        BAATConfig(vision_backbone="conv4", pretrained_backbone_weights="ResNet18_Weights.IMAGENET1K_V1")
    with pytest.raises(ValueError, match="image_backbone must be one of"):
        ObservationEncoder(16, None, None, [CAM], False, image_backbone="conv5")


# ---------------------------------------------------------------------------------------------- the harness


@pytest.fixture(scope="module")
def pixel_demos(tmp_path_factory):
    """A 2-step reach-v3 pixel recording at SIZE px (every attempt kept: 2 steps never succeed)."""
    from lerobot_baat.benchmark.record_metaworld import MetaworldRecorder, parse_args

    class KeepAll(MetaworldRecorder):
        @contextmanager
        def episodes(self, task):
            with super().episodes(task) as run:
                yield lambda seed: dataclasses.replace(run(seed), kept=True)

    root = tmp_path_factory.mktemp("pixel_peers") / "demos"
    KeepAll(parse_args(["--tasks=reach-v3", "--episodes_per_task=1", "--episode_length=2", "--seed=2000",
                        "--obs_type=pixels_agent_pos", f"--image_size={SIZE}", f"--root={root}",
                        "--repo_id=local/px"])).record()
    return root


def _dry_run(root, out, *extra):
    compare = importlib.import_module("lerobot_baat.benchmark.compare")
    assert compare.main(["--dataset-root", str(root), "--repo-id", "local/px", "--out", str(out), "--preset", "smoke",
                         "--dry-run", *extra]) == 0
    cmds = [shlex.split(ln) for ln in (out / "commands.txt").read_text().splitlines() if ln and not ln.startswith("#")]
    return cmds


def _flag(cmd, name):
    (value,) = [a.split("=", 1)[1] for a in cmd if a.startswith(f"{name}=")]
    return value


def test_pixel_dataset_runs_the_peers_on_lerobot_metaworld_env(pixel_demos, tmp_path):
    """The dataset's camera feature makes it a pixel run: BAAT, ACT and Diffusion Policy by default, trained at the
    recording's size, DP's random crop as BAAT's shift, every peer checkpoint given the resize step, and every
    evaluation on LeRobot's own metaworld env with the task names it takes."""
    cmds = _dry_run(pixel_demos, tmp_path / "out")
    trains = {_flag(c, "--job_name").rsplit("_s", 1)[0]: c for c in cmds if c[0].endswith("lerobot-train")}
    assert set(trains) == {"baat", "act", "diffusion"}
    assert any(a.endswith("configs/baat_metaworld_pixels_smoke.yaml") for a in trains["baat"])
    assert _flag(trains["baat"], "--policy.image_size") == str(SIZE)
    shift = 4  # the pixel smoke preset's image_random_shift
    assert _flag(trains["diffusion"], "--policy.crop_shape") == f"[{SIZE - 2 * shift},{SIZE - 2 * shift}]"
    for peer in ("act", "diffusion"):
        assert _flag(trains[peer], "--policy.pretrained_backbone_weights") == "null"  # nothing downloads
    resizes = [c for c in cmds if "lerobot_baat.benchmark.resize_checkpoint" in c]
    assert sorted(_flag(c, "--policy_path").split("/runs/")[1].split("/")[0] for c in resizes) == ["act", "diffusion"]
    assert all(_flag(c, "--image_size") == str(SIZE) for c in resizes)
    evals = [c for c in cmds if c[0].endswith("lerobot-eval")]
    assert len(evals) == 3
    for c in evals:
        assert _flag(c, "--env.type") == "metaworld" and _flag(c, "--env.task") == "reach-v3"
        assert not any(a.startswith("--env.episode_length") for a in c)  # LeRobot's env would not read it
    # A peer's resize runs after its training and before its evaluation.
    order = [(_flag(c, "--job_name") if c[0].endswith("lerobot-train") else c[0] if c[0].endswith("lerobot-eval")
              else "resize") for c in cmds if c[0].endswith(("lerobot-train", "lerobot-eval")) or c in resizes]
    act = order.index("act_s1000")
    assert order[act + 1] == "resize" and order[act + 2].endswith("lerobot-eval")


def test_pixel_cpu_preset_evaluates_one_env_at_a_time(pixel_demos, tmp_path):
    """A batch of LeRobot's synchronous envs renders every env until its slowest episode ends (500 steps for a
    failure), so the pixel cpu preset runs its 5 episodes a task one at a time: the same seeds, fewer frames."""
    from lerobot_baat.benchmark.compare.settings import build_parser, resolve_settings

    base = ["--dataset-root", str(pixel_demos), "--repo-id", "local/px", "--out", str(tmp_path / "o"), "--preset", "cpu"]
    s = resolve_settings(build_parser().parse_args(base))
    assert (s.eval_episodes, s.eval_batch_size) == (5, 1)
    assert s.eval_seeds == [1000, 1001, 1002, 1003, 1004]
    assert resolve_settings(build_parser().parse_args([*base, "--eval-batch-size", "5"])).eval_batch_size == 5


def test_pixel_dataset_refuses_what_lerobot_metaworld_env_cannot_do(pixel_demos, tmp_path):
    compare = importlib.import_module("lerobot_baat.benchmark.compare")
    base = ["--dataset-root", str(pixel_demos), "--repo-id", "local/px", "--preset", "smoke", "--dry-run"]
    with pytest.raises(ValueError, match=r"--episode-length: the metaworld env .* always runs 500 steps.*got 100"):
        compare.main([*base, "--out", str(tmp_path / "a"), "--episode-length", "100"])
    with pytest.raises(ValueError, match="--embodiment: expected 'metaworld_pixels'"):
        compare.main([*base, "--out", str(tmp_path / "b"), "--embodiment", "metaworld"])


def test_named_methods_on_a_pixel_dataset_and_group_names(pixel_demos, tmp_path):
    """--methods still names any row; --tasks mt10 reaches LeRobot's env as its ten task names."""
    cmds = _dry_run(pixel_demos, tmp_path / "out", "--methods", "act,act_te", "--tasks", "mt10")
    evals = [c for c in cmds if c[0].endswith("lerobot-eval")]
    assert len(evals) == 2
    tasks = _flag(evals[0], "--env.task").split(",")
    assert len(tasks) == 10 and "reach-v3" in tasks and "mt10" not in tasks


# ---------------------------------------------------------------------------------------------- peer checkpoints


def _act_checkpoint(path, size):
    """A random-weight ACT checkpoint trained (as far as its files go) on size x size frames, with its processors."""
    from lerobot.policies.act.configuration_act import ACTConfig
    from lerobot.policies.act.modeling_act import ACTPolicy
    from lerobot.policies.factory import make_pre_post_processors

    cfg = ACTConfig(device="cpu", push_to_hub=False, pretrained_backbone_weights=None, dim_model=32, n_heads=2,
                    dim_feedforward=64, n_encoder_layers=1, n_vae_encoder_layers=1, chunk_size=4, n_action_steps=4,
                    use_vae=False)
    cfg.input_features = {CAM: PolicyFeature(type=FeatureType.VISUAL, shape=(3, size, size)),
                          "observation.state": PolicyFeature(type=FeatureType.STATE, shape=(4,))}
    cfg.output_features = {"action": PolicyFeature(type=FeatureType.ACTION, shape=(4,))}
    stats = {CAM: {"mean": torch.full((3, 1, 1), 0.5), "std": torch.full((3, 1, 1), 0.25)},
             "observation.state": {"mean": torch.zeros(4), "std": torch.ones(4)},
             "action": {"mean": torch.zeros(4), "std": torch.ones(4)}}
    ACTPolicy(cfg).save_pretrained(path)
    pre, post = make_pre_post_processors(cfg, dataset_stats=stats)
    pre.save_pretrained(path)
    post.save_pretrained(path)
    return stats


def _as_lerobot_eval_loads_it(path):
    """The policy and pre-processor the way lerobot-eval builds them from --policy.path."""
    import lerobot_baat  # noqa: F401  (lerobot-eval imports the plugin: baat_image_resize is registered)
    from lerobot.configs import PreTrainedConfig
    from lerobot.policies.factory import get_policy_class, make_pre_post_processors

    cfg = PreTrainedConfig.from_pretrained(path)
    cfg.pretrained_path = path
    policy = get_policy_class(cfg.type).from_pretrained(path, config=cfg)
    pre, _ = make_pre_post_processors(cfg, pretrained_path=str(path),
                                      preprocessor_overrides={"device_processor": {"device": "cpu"}})
    return policy, pre


def test_resize_checkpoint_makes_a_peer_see_env_frames_at_its_training_size(tmp_path):
    """`python -m lerobot_baat.benchmark.resize_checkpoint` (the harness's resize stage): the peer's saved
    pre-processor then resizes lerobot-eval's 480 px frames to the size it was trained at, before its own
    normalizer, and the policy acts on them; adding it again with the same size changes nothing, another size fails."""
    from lerobot_baat.benchmark.resize_checkpoint import add_image_resize_step
    from lerobot_baat.policy.image_transforms import resize_images

    ckpt = tmp_path / "pretrained_model"
    stats = _act_checkpoint(ckpt, SIZE)
    frame = torch.rand(1, 3, 480, 480)
    obs = {CAM: frame, "observation.state": torch.zeros(1, 4)}
    _, plain = _as_lerobot_eval_loads_it(ckpt)
    assert plain(dict(obs))[CAM].shape[-1] == 480  # LeRobot's own ACT pipeline does not resize

    done = subprocess.run([sys.executable, "-m", "lerobot_baat.benchmark.resize_checkpoint", f"--policy_path={ckpt}",
                           f"--image_size={SIZE}"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    policy, pre = _as_lerobot_eval_loads_it(ckpt)
    out = pre(dict(obs))
    expected = (resize_images(frame, SIZE) - stats[CAM]["mean"]) / stats[CAM]["std"]
    torch.testing.assert_close(out[CAM], expected, atol=1e-5, rtol=1e-5)  # resized, then normalized
    policy.eval()
    assert policy.select_action(out).shape == (1, 4)
    saved = {p.name: p.read_bytes() for p in ckpt.glob("policy_preprocessor*")}
    assert not add_image_resize_step(ckpt, SIZE)
    assert {p.name: p.read_bytes() for p in ckpt.glob("policy_preprocessor*")} == saved
    with pytest.raises(ValueError, match=f"already resizes to {SIZE} px, got {SIZE + 16}"):
        add_image_resize_step(ckpt, SIZE + 16)
    with pytest.raises(ValueError, match="image_size: expected an integer >= 16"):
        add_image_resize_step(ckpt, 8)


def test_resize_checkpoint_leaves_the_checkpoint_as_it_was_when_the_swap_fails(tmp_path, monkeypatch):
    """A failure while the new pre-processor files move in puts the old ones back: no half-written checkpoint."""
    import shutil

    from lerobot_baat.benchmark import resize_checkpoint

    ckpt = tmp_path / "pretrained_model"
    _act_checkpoint(ckpt, SIZE)
    before = {p.name: p.read_bytes() for p in ckpt.iterdir()}
    real_move, calls = shutil.move, []

    def failing_move(src, dst):  # the last file (the config) fails, after the state files moved in
        calls.append(dst)
        if Path(dst).name == "policy_preprocessor.json":
            raise OSError("disk full")
        return real_move(src, dst)

    monkeypatch.setattr(resize_checkpoint.shutil, "move", failing_move)
    with pytest.raises(OSError, match="disk full"):
        resize_checkpoint.add_image_resize_step(ckpt, SIZE)
    assert len(calls) >= 2 and Path(calls[-1]).name == "policy_preprocessor.json"
    assert {p.name: p.read_bytes() for p in ckpt.iterdir()} == before
