"""Processor pipelines of the `baat` policy.

Pre-processor (order matters):
    rename_observations_processor -> to_batch_processor -> device_processor -> normalizer_processor
    -> baat_action_tokenizer
Post-processor:
    unnormalizer_processor -> device_processor (cpu)

The standard steps keep LeRobot's registry names, which `lerobot-train` (resume/finetune),
`lerobot-eval`, `lerobot-rollout` and the async server address by name. `normalization_mapping` keeps
ACTION at IDENTITY, so the normalizer/unnormalizer only touch observations: the tokenizer alone
normalizes actions (docs/design.md). `baat_action_tokenizer` turns each training sample's action
window (B, 1 + H, A) -- the executed history then the chunk, as `action_delta_indices` asks -- into BAAT
labels (B, L, M) under `action.baat_labels`, through the policy's `TokenLabeler` (offline table lookup by
the sample's `index`). It does nothing without actions (inference) or before the tokenizer is frozen
(stage 1 trains on the raw chunk).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from lerobot.configs.types import PipelineFeatureType, PolicyFeature
from lerobot.lerobot_types import EnvTransition, TransitionKey
from lerobot.processor import (
    PolicyAction,
    PolicyProcessorPipeline,
    ProcessorStep,
    ProcessorStepRegistry,
    make_default_policy_processor_steps,
    make_policy_processor_pipelines,
)

from lerobot_baat.policy.configuration_baat import BAATConfig
from lerobot_baat.policy.token_cache import LABELS_KEY, get_labeler


@ProcessorStepRegistry.register(name="baat_action_tokenizer")
@dataclass
class BAATActionTokenizerStep(ProcessorStep):
    # The policy run whose frozen tokenizer labels the chunks (BAATConfig.label_key).
    label_key: str = ""
    # H, the chunk length; the action window is H + 1 long (history first).
    horizon: int = 20

    def __call__(self, transition: EnvTransition) -> EnvTransition:
        action = transition.get(TransitionKey.ACTION)
        if not isinstance(action, torch.Tensor) or action.ndim != 3 or action.shape[1] != self.horizon + 1:
            return transition  # inference, or a single action: nothing to tokenize
        labeler = get_labeler(self.label_key)
        if labeler is None or not labeler.active:
            return transition
        comp = dict(transition.get(TransitionKey.COMPLEMENTARY_DATA) or {})
        index = comp.get("index")
        index = torch.as_tensor(index) if index is not None else None
        comp[LABELS_KEY] = labeler.labels(action[:, 1:], index)  # (B, L, M)
        new = transition.copy()
        new[TransitionKey.COMPLEMENTARY_DATA] = comp
        return new

    def get_config(self) -> dict[str, Any]:
        return {"label_key": self.label_key, "horizon": self.horizon}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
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
    steps = make_default_policy_processor_steps(config, dataset_stats)
    tokenize = BAATActionTokenizerStep(label_key=config.label_key, horizon=config.tokenizer.horizon)
    return make_policy_processor_pipelines(
        input_steps=[steps.rename_observations, steps.add_batch_dim, steps.to_device, steps.normalize, tokenize],
        output_steps=[steps.unnormalize, steps.to_cpu],
    )
