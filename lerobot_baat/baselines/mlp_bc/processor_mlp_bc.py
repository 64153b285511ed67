"""Pre/post-processors of ``mlp_bc``: LeRobot's default pipelines (rename, batch, device, normalize;
unnormalize, to cpu), with the registry names lerobot-train/-eval pass overrides to."""

from __future__ import annotations

from typing import Any

import torch
from lerobot.processor import PolicyAction, PolicyProcessorPipeline, make_default_pre_post_processors

from lerobot_baat.baselines.mlp_bc.configuration_mlp_bc import MLPBCConfig


def make_mlp_bc_pre_post_processors(
    config: MLPBCConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
    dataset_meta=None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """Default pipelines normalized with ``dataset_stats`` (``dataset_meta`` is accepted and unused)."""
    return make_default_pre_post_processors(config, dataset_stats)
