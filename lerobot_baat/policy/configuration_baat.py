"""BAATConfig: the `baat` policy type (`--policy.type=baat`).

One config for the tokenizer and the policy: the tokenizer's own dataclass is nested as
`--policy.tokenizer.*` (the same one `lerobot-baat-train-tokenizer` uses), beside the policy's fields.

Two ways to the frozen tokenizer, both through `lerobot-train`:
- `--policy.tokenizer_path=DIR_OR_HUB_ID`: a tokenizer trained by `lerobot-baat-train-tokenizer`; its
  config replaces the nested one (explicitly set conflicting fields are an error).
- none: the first `--policy.tokenizer_steps` steps train the tokenizer (stage 1, eq. 6), then it is
  frozen and the autoregressive policy trains for the remaining steps (stage 2, eq. 8). With
  `--policy.tokenizer.kind=bin` nothing is trained: the bins are fitted from the dataset's action
  statistics and every step trains the policy (tokenizer_steps is unused).

Normalization: the tokenizer owns action normalization (it is a self-contained artifact with its own
statistics), so ACTION must stay IDENTITY in `normalization_mapping`; LeRobot's normalizer handles the
observations only. See docs/design.md.
"""

from __future__ import annotations

import dataclasses
import math
import uuid
from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.optim import AdamWConfig

from lerobot_baat.policy.schedulers import BAATTwoStageSchedulerConfig
from lerobot_baat.tokenizer.config import BAATTokenizerConfig, reconcile_tokenizer_config

DECODING_MODES = ("greedy", "sample", "expected")
RTC_HISTORY_MODES = ("first_leftover", "junction", "none")
# Tokenizer kinds whose labels index ordered values (FSQ levels, bins); FAST's BPE ids do not.
ORDERED_LABEL_KINDS = ("baat", "oat", "bin")


@PreTrainedConfig.register_subclass("baat")
@dataclass
class BAATConfig(PreTrainedConfig):
    # ---- tokenizer (Sections III-A to III-C) ----
    # Nested tokenizer hyperparameters (`--policy.tokenizer.*`), used when the tokenizer is trained in
    # stage 1; with `tokenizer_path` they are replaced by the saved tokenizer's config.
    tokenizer: BAATTokenizerConfig = field(default_factory=BAATTokenizerConfig)
    # A tokenizer directory or hub id written by `lerobot-baat-train-tokenizer`. None = train it in stage 1.
    tokenizer_path: str | None = None
    # Stage-1 steps (tokenizer training inside lerobot-train) when no tokenizer_path is given. Must be
    # below lerobot-train's --steps; the remaining steps train the policy. Unused by kind "bin".
    tokenizer_steps: int = 20_000
    # Directory of the offline label cache (labels of every chunk of a dataset, per tokenizer).
    # None = $HF_LEROBOT_HOME/baat_token_cache.
    token_cache_dir: str | None = None
    # Identifies this run's label source to its processor step (set automatically; saved in config.json).
    label_key: str = ""

    # ---- chunking and execution (Section III-D, Fig. 1) ----
    # Steps of each predicted chunk that are executed before replanning (16 of H=20 in the paper).
    n_action_steps: int = 16
    # ACT's temporal ensembling (LeRobot's ACTTemporalEnsembler, Algorithm 2 of the ACT paper): predict a chunk at
    # every step (n_action_steps must be 1) and execute the weighted mean of every prediction made so far for this
    # step, weights exp(-coeff * i) with i = 0 the oldest (0.01 in ACT; 0 = uniform). The mean is what is executed,
    # so it is the next chunk's history. None = off (execute each chunk's own actions).
    temporal_ensemble_coeff: float | None = None

    # ---- observation encoder ----
    # Encode the `task` string (offline hashed n-gram embedding) as a conditioning token.
    use_task: bool = True
    # torchvision backbone for cameras (a ResNet-18 trunk, as LeRobot's ACT).
    vision_backbone: str = "resnet18"
    # torchvision weights name, e.g. "ResNet18_Weights.IMAGENET1K_V1" (needs a download); None = random init.
    pretrained_backbone_weights: str | None = None

    # ---- autoregressive transformer (eq. 8) ----
    dim_model: int = 512
    n_layers: int = 4
    n_heads: int = 8
    # Feed-forward width; 4 * dim_model is common.
    dim_feedforward: int = 2048
    dropout: float = 0.1
    # Training targets of each factor: 0 = one-hot (the cross-entropy of eq. 8); > 0 = HL-Gauss soft targets,
    # a Gaussian of this std in levels around the true level (`ordinal_soft_targets`), so that a near miss
    # costs less than a far one. Kinds with ordered labels only ("baat", "oat", "bin").
    ordinal_target_std: float = 0.0
    # Weight of an auxiliary action-space loss added to eq. (8) in stage 2 (ours, not the paper's; 0 = off):
    # each slot's teacher-forced label distributions give their expected coordinates, the frozen tokenizer
    # decodes them with the executed history, and the mean L1 distance to the demonstrated chunk (the
    # tokenizer's normalized units, valid steps) is added (action_loss.py `action_space_loss`). It charges a
    # wrong label by how far it moves the action; it trains what decoding="expected" executes. Kinds with
    # ordered labels ("baat", "oat", "bin").
    action_loss_weight: float = 0.0

    # ---- decoding at inference ----
    # "greedy" (argmax per factor), "sample" (temperature / top-k per factor) or "expected" (the greedy
    # labels drive the AR chain, and the decoder gets each factor's mean coordinate under its predicted
    # distribution instead of the argmax level's; kinds with ordered labels: "baat", "oat", "bin").
    decoding: str = "greedy"
    # Softmax temperature when decoding="sample".
    temperature: float = 1.0
    # Keep only the k most likely levels per factor when sampling; None = all.
    top_k: int | None = None
    # Decoder denoising steps at inference; None = the tokenizer's num_inference_steps.
    decoder_inference_steps: int | None = None
    # Variable-length tokenizer kinds ("fast"): true = the AR sampler may only emit label sequences that
    # decode to exactly H x D values (and stops at the end token); false = free decoding, where a sequence
    # that does not decode is counted (tokenizer.num_malformed) and decoded by the kind's fallback. Unused
    # by "baat" and "bin".
    constrained_decoding: bool = True

    # ---- real-time chunking (`lerobot-rollout --inference.type=rtc`; docs/deployment.md) ----
    # The decoder history of a chunk steered onto the previous chunk's leftover P, when the caller passes
    # none (LeRobot's RTC engine never does): "first_leftover" = P[0], the action executed at the
    # observation's own step (one step after the a_{t-1} of training); "junction" = P[d-1], the last
    # leftover action executed before the new chunk takes over; "none" = absent. The schedule itself
    # (execution_horizon, prefix_attention_schedule) is LeRobot's `RTCConfig`, which lerobot-rollout puts
    # on `config.rtc_config` at run time (not a field here: importing it costs every CLI start ~2 s).
    rtc_history: str = "first_leftover"

    # ---- normalization ----
    # LeRobot's normalizer: observations only. ACTION must be IDENTITY (the tokenizer normalizes actions).
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.MEAN_STD,
            "STATE": NormalizationMode.MEAN_STD,
            "ENV": NormalizationMode.MEAN_STD,
            "ACTION": NormalizationMode.IDENTITY,
        }
    )

    # ---- optimizer and schedule presets ----
    # Peak learning rate of the AR policy (stage 2) and of the tokenizer (stage 1).
    optimizer_lr: float = 3e-4
    optimizer_tokenizer_lr: float = 3e-4
    optimizer_lr_backbone: float = 1e-4
    optimizer_weight_decay: float = 1e-4
    optimizer_grad_clip_norm: float = 1.0
    # Warm-up steps at the start of each stage (cosine decay to 10% after it, per stage).
    scheduler_warmup_steps: int = 500
    # Exponential moving average of the policy's weights (observation encoder and AR transformer) over the
    # stage-2 optimizer steps: avg <- ema_decay * avg + (1 - ema_decay) * w after each step (`update()`), and
    # acting (select_action, predict_action_chunk) uses the average once it has one step. 0 = off. The
    # checkpoint holds both the raw weights (what training resumes) and the average (`ema.*` keys).
    ema_decay: float = 0.0

    def __post_init__(self) -> None:
        super().__post_init__()
        if not self.label_key:
            self.label_key = uuid.uuid4().hex
        if self.tokenizer_path is not None:
            self._adopt_saved_tokenizer_config()
        if self.n_action_steps < 1 or self.n_action_steps > self.tokenizer.horizon:
            raise ValueError(
                f"BAATConfig.n_action_steps must be in [1, tokenizer.horizon={self.tokenizer.horizon}], "
                f"got {self.n_action_steps}"
            )
        if self.temporal_ensemble_coeff is not None:
            if not math.isfinite(self.temporal_ensemble_coeff):
                raise ValueError(f"BAATConfig.temporal_ensemble_coeff must be a finite number or None (off), "
                                 f"got {self.temporal_ensemble_coeff}")
            if self.n_action_steps != 1:
                raise ValueError(f"BAATConfig.temporal_ensemble_coeff needs n_action_steps=1 (a chunk predicted at every "
                                 f"step), got n_action_steps={self.n_action_steps}")
        if self.trains_tokenizer and self.tokenizer_steps < 1:
            raise ValueError(
                f"BAATConfig.tokenizer_steps must be >= 1 when no tokenizer_path is given, got {self.tokenizer_steps}"
            )
        if self.decoding not in DECODING_MODES:
            raise ValueError(f"BAATConfig.decoding must be one of {list(DECODING_MODES)}, got {self.decoding!r}")
        if self.decoding == "expected":
            self._require_ordered_labels("decoding='expected'", "BPE ids have no mean")
        if not self.ordinal_target_std >= 0.0:
            raise ValueError(f"BAATConfig.ordinal_target_std must be >= 0 (0 = one-hot targets), got {self.ordinal_target_std}")
        if self.ordinal_target_std > 0:
            self._require_ordered_labels("ordinal_target_std > 0", f"ordinal_target_std={self.ordinal_target_std}")
        if not (math.isfinite(self.action_loss_weight) and self.action_loss_weight >= 0.0):
            raise ValueError(f"BAATConfig.action_loss_weight must be a finite number >= 0 (0 = off), got {self.action_loss_weight}")
        if self.action_loss_weight > 0:
            self._require_ordered_labels("action_loss_weight > 0", "its decoding must be differentiable in expected coordinates")
        if self.temperature <= 0:
            raise ValueError(f"BAATConfig.temperature must be > 0, got {self.temperature}")
        if self.top_k is not None and self.top_k < 1:
            raise ValueError(f"BAATConfig.top_k must be >= 1 or None, got {self.top_k}")
        if self.decoder_inference_steps is not None and self.decoder_inference_steps < 1:
            raise ValueError(
                f"BAATConfig.decoder_inference_steps must be >= 1 or None, got {self.decoder_inference_steps}"
            )
        if self.rtc_history not in RTC_HISTORY_MODES:
            raise ValueError(
                f"BAATConfig.rtc_history must be one of {list(RTC_HISTORY_MODES)}, got {self.rtc_history!r}"
            )
        if self.dim_model % self.n_heads != 0:
            raise ValueError(
                f"BAATConfig.n_heads must divide dim_model, got dim_model={self.dim_model} n_heads={self.n_heads}"
            )
        for name in ("dim_model", "n_layers", "n_heads", "dim_feedforward"):
            if getattr(self, name) < 1:
                raise ValueError(f"BAATConfig.{name} must be >= 1, got {getattr(self, name)}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"BAATConfig.dropout must be in [0, 1), got {self.dropout}")
        if not 0.0 <= self.ema_decay < 1.0:
            raise ValueError(f"BAATConfig.ema_decay must be in [0, 1) (0 = off), got {self.ema_decay}")
        if self.n_obs_steps != 1:
            raise ValueError(f"BAATConfig.n_obs_steps must be 1 (single-frame observations), got {self.n_obs_steps}")
        self.check_action_normalization()

    def _require_ordered_labels(self, setting: str, detail: str) -> None:
        """`setting` reads each factor's labels as ordered values (levels, bins): refuse kinds whose are not."""
        if self.tokenizer.kind not in ORDERED_LABEL_KINDS:
            raise ValueError(f"BAATConfig.{setting} needs a tokenizer kind with ordered labels {ORDERED_LABEL_KINDS}, "
                             f"got tokenizer.kind={self.tokenizer.kind!r} ({detail})")

    def check_action_normalization(self) -> None:
        """ACTION must be IDENTITY in `normalization_mapping`: the tokenizer alone normalizes actions.
        Checked at construction, and again by the policy and the processor factory (a mapping edited
        after construction would otherwise normalize actions twice, silently)."""
        action_mode = NormalizationMode(self.normalization_mapping.get("ACTION", NormalizationMode.IDENTITY))
        if action_mode != NormalizationMode.IDENTITY:
            raise ValueError(
                "BAATConfig.normalization_mapping['ACTION'] must be IDENTITY: the BAAT tokenizer owns action "
                f"normalization (its own statistics), got {action_mode.value}"
            )

    def _adopt_saved_tokenizer_config(self) -> None:
        """Take H, action dim, levels... from the named tokenizer now, so that `action_delta_indices`
        (read by lerobot-train before the policy exists) already has the tokenizer's horizon.
        An unreadable path is left to the policy, which raises a clear error when it needs the weights
        (a checkpoint reloaded elsewhere carries its tokenizer and no longer needs the path)."""
        from lerobot_baat.tokenizer.base import read_tokenizer_config

        saved = read_tokenizer_config(self.tokenizer_path)
        if saved is not None:
            self.tokenizer = reconcile_tokenizer_config(self.tokenizer, saved, self.tokenizer_path)

    # ---- LeRobot contracts ----
    @property
    def chunk_size(self) -> int:
        """H, read by LeRobot's utilities (e.g. sample weighting) by convention."""
        return self.tokenizer.horizon

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> list[int]:
        # -1 is the executed history a_{t-1} (padded and flagged at an episode's first frame),
        # 0..H-1 the chunk to tokenize.
        return list(range(-1, self.tokenizer.horizon))

    @property
    def reward_delta_indices(self) -> None:
        return None

    @property
    def trains_tokenizer(self) -> bool:
        """Stage 1 runs: no tokenizer_path, and a kind that is trained ("baat"; "bin" is fitted)."""
        return self.tokenizer_path is None and self.tokenizer.trainable

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(
            lr=self.optimizer_lr,
            weight_decay=self.optimizer_weight_decay,
            grad_clip_norm=self.optimizer_grad_clip_norm,
        )

    def get_scheduler_preset(self) -> BAATTwoStageSchedulerConfig:
        return BAATTwoStageSchedulerConfig(
            num_warmup_steps=self.scheduler_warmup_steps,
            tokenizer_steps=self.tokenizer_steps if self.trains_tokenizer else 0,
        )

    def validate_features(self) -> None:
        self.check_action_normalization()
        if self.action_feature is None:
            raise ValueError("BAAT needs an 'action' output feature; none was found in output_features")
        if not (self.robot_state_feature or self.env_state_feature or self.image_features):
            raise ValueError(
                "BAAT needs at least one observation input among 'observation.state', "
                "'observation.environment_state' and cameras 'observation.images.*'; input_features has "
                f"{sorted(self.input_features or {})}"
            )
        (a_dim,) = self.action_feature.shape
        if self.tokenizer.action_dim is not None and self.tokenizer.action_dim != a_dim:
            raise ValueError(
                f"BAATConfig.tokenizer.action_dim={self.tokenizer.action_dim} does not match the dataset's "
                f"action dim {a_dim}"
            )
        if self.tokenizer.action_dim is None:
            self.tokenizer = dataclasses.replace(self.tokenizer, action_dim=a_dim)
