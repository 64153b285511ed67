"""Processor pipelines of the `baat` policy: LeRobot's default steps, nothing of BAAT's own.

Pre-processor (order matters):
    rename_observations_processor -> to_batch_processor -> device_processor -> normalizer_processor
Post-processor:
    unnormalizer_processor -> device_processor (cpu)

The steps keep LeRobot's registry names, which `lerobot-train` (resume/finetune), `lerobot-eval`,
`lerobot-rollout` and the async server address by name. `normalization_mapping` keeps ACTION at
IDENTITY, so the normalizer/unnormalizer only touch observations: the tokenizer alone normalizes actions
(docs/design.md). The action window (B, 1 + H, A) -- the executed history then the chunk, as
`action_delta_indices` asks -- reaches the policy raw; its labels come from the policy's own token cache
(token_cache.py says why that is not a processor step).
"""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import (
    PolicyAction,
    PolicyProcessorPipeline,
    make_default_policy_processor_steps,
    make_policy_processor_pipelines,
)

from lerobot_baat.policy.configuration_baat import BAATConfig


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
    steps = make_default_policy_processor_steps(config, dataset_stats)
    return make_policy_processor_pipelines(
        input_steps=[steps.rename_observations, steps.add_batch_dim, steps.to_device, steps.normalize],
        output_steps=[steps.unnormalize, steps.to_cpu],
    )
