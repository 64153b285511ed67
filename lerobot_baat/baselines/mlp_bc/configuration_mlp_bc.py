"""MLPBCConfig: the ``mlp_bc`` policy type (``--policy.type=mlp_bc``).

A behaviour-cloning floor: an MLP maps the current low-dimensional observation (``observation.state`` and
``observation.environment_state``, concatenated) to the current action, or with ``chunk_size`` H > 1 to the
next H actions (the chunking control: the same network and loss as the one-step floor, the output H times
wider, executed ``n_action_steps`` at a time as LeRobot's ACT executes its chunks). No observation history,
no language, no cameras (camera inputs are ignored).

Defaults are sized for short CPU runs (a few thousand steps): 3 x 256 GELU layers, MSE on MIN_MAX
normalized actions, AdamW at 1e-3 with a short linear warm-up and cosine annealing to 0 over the
run's ``--steps`` (LeRobot's ``cosine_annealing_with_warmup``), so the same preset fits any budget.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from lerobot.configs import FeatureType, NormalizationMode, PreTrainedConfig
from lerobot.optim import AdamWConfig
from lerobot.optim.schedulers import CosineAnnealingWithWarmupSchedulerConfig

ACTIVATIONS = ("relu", "gelu")
LOSSES = ("mse", "l1")


@PreTrainedConfig.register_subclass("mlp_bc")
@dataclass
class MLPBCConfig(PreTrainedConfig):
    # Widths of the hidden layers (one Linear + activation each); the output layer is linear.
    hidden_dims: tuple[int, ...] = (256, 256, 256)
    # "relu" or "gelu".
    activation: str = "gelu"
    # Dropout after each hidden activation; 0 = none.
    dropout: float = 0.0
    # Regression loss on the normalized action: "mse" or "l1" (over every step of the chunk that
    # action_is_pad keeps).
    loss: str = "mse"
    # Actions predicted per observation (H): 1 = the one-step floor; H > 1 predicts the next H actions at once.
    chunk_size: int = 1
    # Actions of each predicted chunk executed before predicting again (1 <= n_action_steps <= chunk_size).
    n_action_steps: int = 1

    # STATE/ENV standardized; ACTION min-max scaled to [-1, 1] (MetaWorld actions are bounded).
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.MEAN_STD,
            "ENV": NormalizationMode.MEAN_STD,
            "ACTION": NormalizationMode.MIN_MAX,
        }
    )

    # AdamW peak learning rate (tuned on MetaWorld MT50 state for short runs; see
    # scripts/compare_metaworld.py), reached after `scheduler_warmup_steps`, then cosine to 0.
    optimizer_lr: float = 1e-3
    # AdamW weight decay.
    optimizer_weight_decay: float = 1e-4
    # Gradient-norm clip of each optimizer step.
    optimizer_grad_clip_norm: float = 1.0
    # Linear warm-up steps before the cosine annealing.
    scheduler_warmup_steps: int = 100

    def __post_init__(self) -> None:
        super().__post_init__()
        self.hidden_dims = tuple(int(d) for d in self.hidden_dims)
        if not self.hidden_dims or any(d < 1 for d in self.hidden_dims):
            raise ValueError(f"hidden_dims: expected one or more positive widths, got {self.hidden_dims!r}")
        if self.activation not in ACTIVATIONS:
            raise ValueError(f"activation: expected one of {list(ACTIVATIONS)}, got {self.activation!r}")
        if self.loss not in LOSSES:
            raise ValueError(f"loss: expected one of {list(LOSSES)}, got {self.loss!r}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout: expected a value in [0, 1), got {self.dropout}")
        if self.optimizer_lr <= 0:
            raise ValueError(f"optimizer_lr: expected a value > 0, got {self.optimizer_lr}")
        if self.scheduler_warmup_steps < 0:
            raise ValueError(f"scheduler_warmup_steps: expected an integer >= 0, got {self.scheduler_warmup_steps}")
        if self.chunk_size < 1:
            raise ValueError(f"chunk_size: expected an integer >= 1, got {self.chunk_size}")
        if not 1 <= self.n_action_steps <= self.chunk_size:
            raise ValueError(f"n_action_steps: expected an integer in [1, chunk_size={self.chunk_size}], "
                             f"got {self.n_action_steps}")
        if self.n_obs_steps != 1:
            raise ValueError(f"n_obs_steps: expected 1 (single-step observations), got {self.n_obs_steps}")

    # ---- LeRobot contracts ----
    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> list[int]:
        return list(range(self.chunk_size))

    @property
    def reward_delta_indices(self) -> None:
        return None

    @property
    def state_input_keys(self) -> list[str]:
        """Low-dimensional inputs (STATE and ENV features) in the order they are concatenated."""
        return sorted(
            key
            for key, ft in (self.input_features or {}).items()
            if ft.type in (FeatureType.STATE, FeatureType.ENV)
        )

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(
            lr=self.optimizer_lr,
            weight_decay=self.optimizer_weight_decay,
            grad_clip_norm=self.optimizer_grad_clip_norm,
        )

    def get_scheduler_preset(self) -> CosineAnnealingWithWarmupSchedulerConfig:
        return CosineAnnealingWithWarmupSchedulerConfig(num_warmup_steps=self.scheduler_warmup_steps)

    def validate_features(self) -> None:
        if self.action_feature is None:
            raise ValueError(
                f"output_features: mlp_bc needs an 'action' feature, got {sorted(self.output_features or {})}"
            )
        if len(self.action_feature.shape) != 1:
            raise ValueError(f"action: expected a 1-D feature, got shape {tuple(self.action_feature.shape)}")
        keys = self.state_input_keys
        if not keys:
            raise ValueError(
                "input_features: mlp_bc needs at least one STATE or ENV input (observation.state, "
                f"observation.environment_state), got {sorted(self.input_features or {})}"
            )
        for key in keys:
            shape = tuple(self.input_features[key].shape)
            if len(shape) != 1:
                raise ValueError(f"{key}: expected a 1-D feature, got shape {shape}")
