"""BAATConfig: the `baat` policy type (`--policy.type=baat`).

One config for the tokenizer and the policy: the tokenizer's own dataclass is nested as
`--policy.tokenizer.*` (the same one `lerobot-baat-train-tokenizer` uses), beside the policy's fields.

Two ways to the frozen tokenizer, both through `lerobot-train`:
- `--policy.tokenizer_path=DIR_OR_HUB_ID`: a tokenizer trained by `lerobot-baat-train-tokenizer`; its
  config replaces the nested one (explicitly set conflicting fields are an error) when it is first needed
  (`resolve_tokenizer`: `action_delta_indices`, which lerobot-train reads before the policy exists, or the
  policy), never at construction: building a config reads no file and no hub.
- none: the first `--policy.tokenizer_steps` steps train the tokenizer (stage 1, eq. 6), then it is
  frozen and the autoregressive policy trains for the remaining steps (stage 2, eq. 8). With
  `--policy.tokenizer.type=bin` nothing is trained: the bins are fitted from the dataset's action
  statistics and every step trains the policy (tokenizer_steps is unused).

Normalization: the tokenizer owns action normalization (it is a self-contained artifact with its own
statistics), so ACTION must stay IDENTITY in `normalization_mapping`; LeRobot's normalizer handles the
observations only. See docs/design.md.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.optim import AdamWConfig

from lerobot_baat.policy.observation_encoder import CONV_TRUNK, VISION_BACKBONES
from lerobot_baat.policy.schedulers import BAATTwoStageSchedulerConfig
from lerobot_baat.tokenizer.config import BAATTokenizerConfig, TokenizerConfig, reconcile_tokenizer_config

DECODING_MODES = ("greedy", "sample")
RTC_HISTORY_MODES = ("first_leftover", "junction", "none")
MIN_IMAGE_SIZE = 16  # px: below it a ResNet's layer4 map is a single cell of mostly padding


@PreTrainedConfig.register_subclass("baat")
@dataclass
class BAATConfig(PreTrainedConfig):
    # ---- tokenizer (Sections III-A to III-C) ----
    # Nested tokenizer hyperparameters (`--policy.tokenizer.type=baat|oat|bin|fast`, then that type's
    # `--policy.tokenizer.*`), used when the tokenizer is trained in stage 1; with `tokenizer_path` they are replaced by the saved tokenizer's config where it is first
    # needed (`resolve_tokenizer`). With `overlap_weight` > 0 stage 1's action window also holds the chunk
    # `overlap_shift` steps later (`next_chunk_shift`).
    tokenizer: TokenizerConfig = field(default_factory=BAATTokenizerConfig)
    # A tokenizer directory or hub id written by `lerobot-baat-train-tokenizer`. None = train it in stage 1.
    tokenizer_path: str | None = None
    # Stage-1 steps (tokenizer training inside lerobot-train) when no tokenizer_path is given. Must be
    # below lerobot-train's --steps; the remaining steps train the policy. Unused by kind "bin".
    tokenizer_steps: int = 20_000
    # Directory of the offline label cache (labels of every chunk of a dataset, per tokenizer).
    # None = $HF_LEROBOT_HOME/baat_token_cache.
    token_cache_dir: str | None = None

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
    # Camera trunk: a torchvision ResNet ("resnet18", as LeRobot's ACT; "resnet34", "resnet50", ...; 1/32 of the
    # image side, GroupNorm from scratch) or "conv4", a small from-scratch trunk for CPU budgets (four 3x3
    # stride-2 convolutions of 32 channels with GroupNorm: 1/16 of the side, 4 x 4 tokens at 64 px, ~28K
    # parameters, so that a CPU trains a pixel policy in minutes, which ResNet-18 does not).
    vision_backbone: str = "resnet18"
    # torchvision weights name, e.g. "ResNet18_Weights.IMAGENET1K_V1" (needs a download); None = random init.
    pretrained_backbone_weights: str | None = None
    # Side in px that every camera image is resized to (square, antialiased bilinear) by the pre-processor, at
    # training and at evaluation alike, so 480x480 env frames and smaller dataset frames reach the trunk at one
    # size; the cameras' input_features take this shape. None = images as the dataset stores them.
    image_size: int | None = None
    # Training-time random shift of camera images (DrQ's edge-pad and random crop), up to this many px; 0 = off.
    # The observation encoder applies it in training mode only, never at evaluation.
    image_random_shift: int = 0

    # ---- autoregressive transformer (eq. 8) ----
    # Width of the AR transformer and of the observation tokens it is conditioned on.
    dim_model: int = 512
    # Transformer blocks of the AR model.
    n_layers: int = 4
    # Attention heads per block; must divide dim_model.
    n_heads: int = 8
    # Feed-forward width; 4 * dim_model is common.
    dim_feedforward: int = 2048
    # Dropout in the AR transformer and the observation encoder.
    dropout: float = 0.1
    # Parallel scheduled sampling in stage 2: the share of slots whose label the next slot is conditioned on is
    # the policy's own argmax (from a teacher-forced pass without gradients) instead of the true one, so that
    # training sees the mistakes of earlier slots that generation makes; targets stay the true labels. Costs
    # one more forward pass of the AR transformer per step. 0 = plain teacher forcing.
    scheduled_sampling: float = 0.0

    # ---- decoding at inference ----
    # "greedy" (argmax per factor) or "sample" (temperature / top-k per factor).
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
    # Peak learning rate of the AR policy and the observation encoder (stage 2).
    optimizer_lr: float = 3e-4
    # Peak learning rate of the tokenizer (stage 1).
    optimizer_tokenizer_lr: float = 3e-4
    # Peak learning rate of the camera backbone (its own optimizer group, as in LeRobot's ACT).
    optimizer_lr_backbone: float = 1e-4
    # AdamW weight decay of every group (parameters without gradients, e.g. the frozen tokenizer, are skipped).
    optimizer_weight_decay: float = 1e-4
    # Gradient-norm clip of each optimizer step.
    optimizer_grad_clip_norm: float = 1.0
    # Warm-up steps at the start of each stage (cosine decay to 10% after it, per stage).
    scheduler_warmup_steps: int = 500

    def __post_init__(self) -> None:
        super().__post_init__()
        # Whether `tokenizer` is final; with tokenizer_path it is completed at first use (`resolve_tokenizer`).
        self._tokenizer_resolved = self.tokenizer_path is None
        if self._tokenizer_resolved:
            self._check_horizon()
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
        if self.vision_backbone not in VISION_BACKBONES:
            raise ValueError(f"BAATConfig.vision_backbone must be one of {list(VISION_BACKBONES)}, got "
                             f"{self.vision_backbone!r}")
        if self.vision_backbone == CONV_TRUNK and self.pretrained_backbone_weights is not None:
            raise ValueError(f"BAATConfig.pretrained_backbone_weights must be None with vision_backbone="
                             f"{CONV_TRUNK!r} (trained from scratch), got {self.pretrained_backbone_weights!r}")
        if self.image_size is not None and (isinstance(self.image_size, bool) or self.image_size < MIN_IMAGE_SIZE):
            raise ValueError(f"BAATConfig.image_size must be None or an integer >= {MIN_IMAGE_SIZE} (px), "
                             f"got {self.image_size!r}")
        shift_limit = math.inf if self.image_size is None else self.image_size / 2
        if isinstance(self.image_random_shift, bool) or not 0 <= self.image_random_shift < shift_limit:
            raise ValueError(f"BAATConfig.image_random_shift must be an integer in [0, image_size / 2) px, got "
                             f"image_random_shift={self.image_random_shift!r} (image_size={self.image_size})")
        if isinstance(self.scheduled_sampling, bool) or not 0.0 <= self.scheduled_sampling <= 1.0:
            raise ValueError(f"BAATConfig.scheduled_sampling must be a share in [0, 1], got "
                             f"{self.scheduled_sampling!r}")
        if self.n_obs_steps != 1:
            raise ValueError(f"BAATConfig.n_obs_steps must be 1 (single-frame observations), got {self.n_obs_steps}")
        self.check_action_normalization()

    def _check_horizon(self) -> None:
        if self.n_action_steps < 1 or self.n_action_steps > self.tokenizer.horizon:
            raise ValueError(
                f"BAATConfig.n_action_steps must be in [1, tokenizer.horizon={self.tokenizer.horizon}], "
                f"got {self.n_action_steps}"
            )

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

    def resolve_tokenizer(self) -> TokenizerConfig:
        """`tokenizer`, final. Without tokenizer_path it already is. With one, the first call (never the
        construction) reads the saved tokenizer's config.json and puts it in `tokenizer` (nested fields set
        explicitly must agree), so that config.json and train_config.json record the tokenizer the policy
        is built with. A checkpoint's config (`pretrained_path` set: LeRobot's --policy.path and --resume,
        `BAATPolicy.from_pretrained`) recorded it when it was trained, so tokenizer_path is not read."""
        if not self._tokenizer_resolved and self.pretrained_path is None:
            from lerobot_baat.tokenizer.base import read_tokenizer_config

            saved = read_tokenizer_config(self.tokenizer_path, "BAATConfig.tokenizer_path")
            self.tokenizer = reconcile_tokenizer_config(self.tokenizer, saved, f"tokenizer_path={self.tokenizer_path}")
        if not self._tokenizer_resolved:
            self._check_horizon()
            self._tokenizer_resolved = True
        return self.tokenizer

    # ---- LeRobot contracts ----
    @property
    def chunk_size(self) -> int:
        """H, read by LeRobot's utilities (e.g. sample weighting) by convention."""
        return self.resolve_tokenizer().horizon

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> list[int]:
        # -1 is the executed history a_{t-1} (padded and flagged at an episode's first frame), 0..H-1 the
        # chunk to tokenize, and with the overlap loss in stage 1 also up to S + H - 1: the chunk S steps later.
        return list(range(-1, self.resolve_tokenizer().horizon + self.next_chunk_shift))

    @property
    def next_chunk_shift(self) -> int:
        """S = tokenizer.overlap_shift when stage 1 trains the overlap loss (`tokenizer.overlap_weight` > 0),
        whose second chunk, S steps later, the action window then carries; else 0."""
        return self.tokenizer.next_chunk_shift if self.trains_tokenizer else 0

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

    def apply_image_size(self) -> None:
        """Camera input_features reshaped to (C, image_size, image_size), what the pre-processor's resize gives."""
        if self.image_size is None:
            return
        for key, feat in self.image_features.items():
            shape = (feat.shape[0], self.image_size, self.image_size)
            if tuple(feat.shape) != shape:
                self.input_features[key] = dataclasses.replace(feat, shape=shape)

    def validate_features(self) -> None:
        self.check_action_normalization()
        self.apply_image_size()
        self.resolve_tokenizer()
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
