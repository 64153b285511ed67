"""Processor pipelines of the `baat` policy: LeRobot's default steps, nothing of BAAT's own.

Pre-processor (order matters):
    rename_observations_processor -> to_batch_processor -> device_processor [-> baat_image_resize]
    -> normalizer_processor
Post-processor:
    unnormalizer_processor -> device_processor (cpu)

The steps keep LeRobot's registry names, which `lerobot-train` (resume/finetune), `lerobot-eval`,
`lerobot-rollout` and the async server address by name. `normalization_mapping` keeps ACTION at
IDENTITY, so the normalizer/unnormalizer only touch observations: the tokenizer alone normalizes actions
(docs/design.md). The action window (B, 1 + H, A) -- the executed history then the chunk, as
`action_delta_indices` asks -- reaches the policy raw; its labels come from the policy's own token cache
(token_cache.py says why that is not a processor step).

`baat_image_resize` (only with `image_size` set) resizes every camera image to image_size x image_size
(`image_transforms.resize_images`), before the normalizer (the resize is linear with weights summing to one, so
the order does not change the result beyond rounding, and the per-channel image statistics do not depend on the
size). It runs at evaluation as at training: `lerobot-eval --env.type=metaworld` gives 480x480 frames and the
policy sees them at the size it was trained at.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import torch
from lerobot.configs import FeatureType, PipelineFeatureType, PolicyFeature
from lerobot.processor import (
    ObservationProcessorStep,
    PolicyAction,
    PolicyProcessorPipeline,
    ProcessorStepRegistry,
    make_default_policy_processor_steps,
    make_policy_processor_pipelines,
)
from lerobot.utils.constants import OBS_IMAGE, OBS_IMAGES

from lerobot_baat.policy.configuration_baat import BAATConfig
from lerobot_baat.policy.image_transforms import resize_images


def _is_camera_key(key: str) -> bool:
    return key == OBS_IMAGE or key.startswith(f"{OBS_IMAGES}.")


@ProcessorStepRegistry.register(name="baat_image_resize")
@dataclass
class BAATImageResizeProcessorStep(ObservationProcessorStep):
    """Every camera image (`observation.image`, `observation.images.*`: (B, C, H, W) or (C, H, W) float) ->
    image_size x image_size (`resize_images`)."""

    # Side of the resized (square) images, in px.
    image_size: int

    def observation(self, observation: dict[str, Any]) -> dict[str, Any]:
        out = dict(observation)
        for key, value in observation.items():
            if _is_camera_key(key) and isinstance(value, torch.Tensor):
                resized = resize_images(value if value.dim() == 4 else value[None], self.image_size)
                out[key] = resized if value.dim() == 4 else resized[0]
        return out

    def get_config(self) -> dict[str, Any]:
        return {"image_size": self.image_size}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        obs = features.get(PipelineFeatureType.OBSERVATION, {})
        for key, feat in list(obs.items()):
            if feat.type is FeatureType.VISUAL and len(feat.shape) == 3:
                obs[key] = replace(feat, shape=(feat.shape[0], self.image_size, self.image_size))
        return features


def make_baat_pre_post_processors(
    config: BAATConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
    dataset_meta=None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """The `baat` pipelines (LeRobot resolves this factory by the policy's type name)."""
    config.check_action_normalization()
    config.apply_image_size()
    steps = make_default_policy_processor_steps(config, dataset_stats)
    resize = [] if config.image_size is None else [BAATImageResizeProcessorStep(image_size=config.image_size)]
    return make_policy_processor_pipelines(
        input_steps=[steps.rename_observations, steps.add_batch_dim, steps.to_device, *resize, steps.normalize],
        output_steps=[steps.unnormalize, steps.to_cpu],
    )
