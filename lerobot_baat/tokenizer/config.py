"""Configuration of the action tokenizers (paper Sections III-A to III-C, and the Bin / FAST / OAT baselines).

One draccus choice registry, as LeRobot's `PreTrainedConfig`: `TokenizerConfig` holds what every type has,
and each type registers its own dataclass with only its own fields (`--tokenizer.type=baat|bin|fast|oat`,
`--policy.tokenizer.type=...` nested in the policy config; "baat" when no type is given):

- `BAATTokenizerConfig` ("baat"): the paper's learned tokenizer (encoder, FSQ, behavioural alignment,
  history-conditioned decoder). Its defaults are the paper's method and sizes.
- `OATTokenizerConfig` ("oat"): OAT's recipe on BAAT's machinery (causal registers, nested dropout, MSE,
  single-pass decoder without history, no alignment; oat_tokenizer.py documents each value's source).
- `BinTokenizerConfig` ("bin"): per-dim uniform bins (RT-2, the paper's Bin baseline), fitted, not trained.
- `FastTokenizerConfig` ("fast"): FAST (DCT + BPE, fast_tokenizer.py), fitted, not trained.

A field that a type does not have is a parse error naming it (e.g. `--tokenizer.type=oat
--tokenizer.align_weight=0.1`: OAT has no alignment). Action normalization is named with LeRobot's
`NormalizationMode`. Derived sizes every type answers: `num_slots` (L), `levels` (K_m of each of the M
factors), `num_factors` (M). `tokenizer_config_from_yaml` reads a preset's `tokenizer:` section.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import ClassVar

import draccus
from lerobot.configs import NormalizationMode

DECODER_KINDS = ("diffusion", "flow", "transformer")
BACKBONES = ("attention", "mlp")
# Pair selection of the alignment: Soft-DTW (the paper), pointwise L2 (its ablation), or none.
PAIRINGS = ("soft_dtw", "l2", "none")
PAIR_EXCLUSIONS = ("episode", "task", "none")
MATCHING_NORMALIZATIONS = ("chunk_rms", "none")
# The tokenizer's own action normalizations (LeRobot's names; QUANTILES = the 1st..99th percentiles).
TOKENIZER_NORMALIZATIONS = (NormalizationMode.MEAN_STD, NormalizationMode.MIN_MAX, NormalizationMode.QUANTILES)
# Normalizations that map a per-dim range onto [-1, 1]: the bin range of type "bin".
RANGE_NORMALIZATIONS = (NormalizationMode.QUANTILES, NormalizationMode.MIN_MAX)
REGISTER_ATTENTIONS = ("bidirectional", "causal")
NESTED_DROPOUTS = ("none", "uniform", "pow2")
REC_LOSSES = ("smooth_l1", "mse")


def _fail(config, name: str, expected: str, value) -> None:
    raise ValueError(f"{type(config).__name__}.{name} must be {expected}, got {value!r}")


def _check_choice(config, name: str, choices: tuple) -> None:
    value = getattr(config, name)
    if value not in choices:
        _fail(config, name, f"one of {[getattr(c, 'value', c) for c in choices]}", getattr(value, "value", value))


def _check_int(config, name: str, minimum: int = 1) -> None:
    value = getattr(config, name)
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        _fail(config, name, f"an integer >= {minimum}", value)


def _check_number(config, name: str, low: float, high: float = math.inf, low_open: bool = False,
                  high_open: bool = False) -> None:
    value = getattr(config, name)
    ok = not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
    ok = ok and (value > low if low_open else value >= low) and (value < high if high_open else value <= high)
    if not ok:
        bounds = f"{'(' if low_open else '['}{low:g}, {high:g}{')' if high_open or high == math.inf else ']'}"
        _fail(config, name, f"a finite number in {bounds}", value)


@dataclass
class TokenizerConfig(draccus.ChoiceRegistry):
    # H: number of consecutive actions in one chunk. The paper uses 20 and executes 16 of them.
    horizon: int = 20
    # D_a: action dimension. None = taken from the dataset the tokenizer is trained on; a saved
    # tokenizer always has it set, and data of another dimension is refused.
    action_dim: int | None = None
    # The tokenizer's own action normalization (it alone normalizes actions, docs/design.md), in LeRobot's
    # names: MEAN_STD (z-score per dim), MIN_MAX (the per-dim [min, max] to [-1, 1]) or QUANTILES (the
    # per-dim [1st, 99th] percentiles to [-1, 1]).
    normalization: NormalizationMode = NormalizationMode.MEAN_STD
    # Lower bound on the per-dim scale so constant dims do not divide by ~0.
    normalization_eps: float = 1e-3

    # Trained by gradient steps (stage 1 / the tokenizer CLI's loop), not fitted from the actions.
    trainable: ClassVar[bool] = False
    # The normalizations this type accepts.
    normalizations: ClassVar[tuple[NormalizationMode, ...]] = TOKENIZER_NORMALIZATIONS

    @classmethod
    def default_choice_name(cls) -> str:
        return "baat"

    @property
    def type(self) -> str:
        return self.get_choice_name(type(self))

    def __post_init__(self) -> None:
        if isinstance(self.normalization, str) and not isinstance(self.normalization, NormalizationMode):
            try:
                self.normalization = NormalizationMode(self.normalization)
            except ValueError:
                _fail(self, "normalization", f"one of {[m.value for m in self.normalizations]}", self.normalization)
        _check_choice(self, "normalization", self.normalizations)
        _check_int(self, "horizon", 2)
        if self.action_dim is not None:
            _check_int(self, "action_dim")
        _check_number(self, "normalization_eps", 0.0, low_open=True)

    # ---- derived sizes ----
    @property
    def num_slots(self) -> int | None:
        """L, the slots per chunk the AR policy generates."""
        raise NotImplementedError

    @property
    def levels(self) -> tuple[int, ...]:
        """K_m, the label levels of each of the M factors of a slot."""
        raise NotImplementedError

    @property
    def num_factors(self) -> int:
        """M, the factors per slot (FSQ factors for "baat" / "oat", action dims for "bin", 1 for "fast")."""
        return len(self.levels)

    @property
    def alignment_enabled(self) -> bool:
        return False

    def arm_dims(self, name: str = "action_dim") -> list[int]:
        """Every action dim but the last (usually a gripper): the default of the dim lists (`name` says which,
        in the error when action_dim is not set yet)."""
        if self.action_dim is None:
            raise ValueError(f"{type(self).__name__}.{name} cannot be resolved before action_dim is set")
        return list(range(max(self.action_dim - 1, 1)))

    def boundary_dims(self) -> list[int]:
        """The action dims the held-out boundary metrics report: the arm's (`arm_dims`); a learned type's
        residual dims."""
        return self.arm_dims()

    @property
    def next_chunk_shift(self) -> int:
        """S > 0 when training needs, beside each chunk, the chunk S steps later (the overlap loss); else 0."""
        return 0

    # ---- serialization ----
    def to_dict(self) -> dict:
        """JSON-ready: {"type": ..., every field}."""
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        return {"type": self.type, **{k: getattr(v, "value", v) for k, v in fields.items()}}

    @classmethod
    def from_dict(cls, data: dict) -> TokenizerConfig:
        """The config of `data["type"]` ("baat" when absent) from its fields; a field the type lacks is an error."""
        data = dict(data)
        name = data.pop("type", cls.default_choice_name())
        known_types = sorted(TokenizerConfig.get_known_choices())
        if name not in known_types:
            raise ValueError(f"TokenizerConfig.type must be one of {known_types}, got {name!r}")
        klass = TokenizerConfig.get_choice_class(name)
        known = {f.name for f in dataclasses.fields(klass)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"{klass.__name__} (type {name!r}) has no fields {unknown}; its fields are {sorted(known)}")
        return klass(**data)


@dataclass
class LearnedTokenizerConfig(TokenizerConfig):
    """The networks of a learned tokenizer (types "baat" and "oat"): encoder E_phi, projection P_omega, FSQ,
    decoder, and the options of ordered tokenization."""

    # L: number of latent slots per chunk (the policy autoregresses over them).
    num_slots: int = 16
    # K_m: FSQ levels of the M factors of each slot ((8,5,5,5): 1000 codes per slot).
    fsq_levels: tuple[int, ...] = (8, 5, 5, 5)
    # Hidden width of the encoder and decoder.
    dim_model: int = 512
    # Transformer layers of the encoder (over H action tokens + L slot tokens).
    n_encoder_layers: int = 4
    # Transformer layers of the decoder.
    n_decoder_layers: int = 4
    # Attention heads in the encoder and decoder; must divide dim_model.
    n_heads: int = 8
    # Width of the feed-forward layers; None = 4 * dim_model.
    dim_feedforward: int | None = None
    # Network of the encoder and of the decoder: "attention" (paper: transformers over the H step tokens
    # and the L slot tokens) or "mlp" (residual MLP blocks over the flattened chunk, one token per chunk:
    # ~10x cheaper per step on a CPU). Same L x M FSQ code and the same decoder kinds either way.
    backbone: str = "attention"
    # Dropout inside the encoder and decoder.
    dropout: float = 0.1
    # Action dims predicted as offsets from the previous action, r + m * a_{t-1} (the paper's arm joints).
    # None = every dim but the last (the last is usually a gripper, predicted absolutely); [] = none.
    residual_dims: list[int] | None = None
    # Reconstruction loss of the decoder over the valid elements: "smooth_l1" (eq. 5) or "mse" (OAT).
    rec_loss: str = "smooth_l1"
    # Smooth-L1 transition point (in normalized action units) of the reconstruction loss, eq. (5).
    smooth_l1_beta: float = 0.1
    # Attention among the L slot ("register") tokens of the attention encoder: "bidirectional" (BAAT: every
    # token attends to every token) or "causal" (OAT: slot l attends to the H step tokens and to slots <= l;
    # step tokens attend to step tokens only), so the code of slot l depends on no later slot.
    register_attention: str = "bidirectional"
    # Nested dropout over the slots in training (Rippel et al. 2014; OAT): each training chunk keeps a
    # random prefix of k slots and the decoder sees slots k+1..L as absent (zeroed, with a presence flag
    # appended to each slot's coordinates). "uniform": k ~ U{1..L}; "pow2": k uniform over the powers of
    # two <= L (OAT's public config; needs L a power of two); "none": every slot always present (BAAT).
    nested_dropout: str = "none"

    trainable: ClassVar[bool] = True

    def __post_init__(self) -> None:
        super().__post_init__()
        self.fsq_levels = tuple(self.fsq_levels)
        if not self.fsq_levels or any(isinstance(k, bool) or not isinstance(k, int) or k < 2 for k in self.fsq_levels):
            _fail(self, "fsq_levels", "a non-empty tuple of integers >= 2", self.fsq_levels)
        for name in ("num_slots", "dim_model", "n_encoder_layers", "n_decoder_layers", "n_heads"):
            _check_int(self, name)
        if self.dim_model % self.n_heads != 0:
            _fail(self, "n_heads", f"a divisor of dim_model={self.dim_model}", self.n_heads)
        if self.dim_feedforward is not None:
            _check_int(self, "dim_feedforward")
        _check_number(self, "dropout", 0.0, 1.0, high_open=True)
        _check_number(self, "smooth_l1_beta", 0.0, low_open=True)
        _check_choice(self, "backbone", BACKBONES)
        _check_choice(self, "rec_loss", REC_LOSSES)
        _check_choice(self, "register_attention", REGISTER_ATTENTIONS)
        _check_choice(self, "nested_dropout", NESTED_DROPOUTS)
        if self.register_attention == "causal" and self.backbone != "attention":
            _fail(self, "register_attention", "'bidirectional' with backbone='mlp' (an MLP encoder has no register "
                  "tokens)", self.register_attention)
        if self.nested_dropout == "pow2" and self.num_slots & (self.num_slots - 1):
            _fail(self, "num_slots", "a power of two with nested_dropout='pow2'", self.num_slots)
        if self.action_dim is not None:
            self.resolved_residual_dims()

    @property
    def levels(self) -> tuple[int, ...]:
        return self.fsq_levels

    @property
    def ffn_dim(self) -> int:
        return self.dim_feedforward if self.dim_feedforward is not None else 4 * self.dim_model

    def _resolve_dims(self, name: str, dims: list[int] | None) -> list[int]:
        if dims is None or self.action_dim is None:
            return self.arm_dims(name)
        dims = [int(d) for d in dims]
        if any(not 0 <= d < self.action_dim for d in dims) or len(set(dims)) != len(dims):
            _fail(self, name, f"distinct indices in [0, {self.action_dim})", dims)
        return dims

    def resolved_residual_dims(self) -> list[int]:
        return self._resolve_dims("residual_dims", self.residual_dims)

    def boundary_dims(self) -> list[int]:
        return self.resolved_residual_dims() or list(range(self.action_dim))


@TokenizerConfig.register_subclass("baat")
@dataclass
class BAATTokenizerConfig(LearnedTokenizerConfig):
    # ---- history-conditioned decoder (Section III-C) ----
    # "diffusion" (paper default, x0-prediction, deterministic DDIM at inference), "flow" (flow
    # matching, Euler from zeros) or "transformer" (deterministic single pass): the decoder ablation.
    decoder: str = "diffusion"
    # Training noise levels of the diffusion schedule.
    num_train_timesteps: int = 100
    # Denoising steps at inference (diffusion: DDIM steps; flow: Euler steps). Unused by "transformer".
    num_inference_steps: int = 10
    # Condition the decoder on the action executed just before the chunk (FiLM + residual anchor).
    # False = the "without history" configuration of Table VIII.
    use_history: bool = True
    # Share of each training batch ("diffusion", "flow") trained at the sampler's deterministic start
    # (x = 0 at the pure-noise level), where decoding must rely on Z_q and a_{t-1} alone; the rest keep
    # uniformly sampled noise levels. 0 = the plain uniform schedule.
    code_only_fraction: float = 0.0
    # Probability that a training chunk's history is dropped (decoded as an episode's first chunk), so
    # the no-history path that every first chunk takes is trained on more than ~1.5 percent of the chunks.
    history_dropout: float = 0.0

    # ---- behavioural alignment (Section III-B) ----
    # Pair selection: "soft_dtw" (paper), "l2" (pointwise ablation) or "none" (no alignment).
    pairing: str = "soft_dtw"
    # lambda_align of eq. (6). 0 disables the alignment term (the lambda=0 ablation).
    align_weight: float = 0.1
    # K_pair: lowest-cost pairs selected per mini-batch.
    num_pairs: int = 64
    # Soft-DTW smoothing temperature gamma.
    soft_dtw_gamma: float = 0.1
    # Pairs whose chunks share this key are never selected: "episode" (default: overlapping chunks of one
    # demo would otherwise win every selection), "task" (only cross-task pairs) or "none".
    pair_exclusion: str = "episode"
    # Action dims that enter the matching space. None = every dim but the last (gripper excluded).
    matching_dims: list[int] | None = None
    # Match on motion increments a_{h+1} - a_h (joint/pose-target robots, the paper). False = the
    # (normalized) actions themselves, right for delta/velocity actions such as MetaWorld's.
    matching_increments: bool = True
    # Scale of each matching sequence: "chunk_rms" divides by max(RMS, matching_eps) so that the same
    # motion at another amplitude matches; "none" keeps the normalized units.
    matching_normalization: str = "chunk_rms"
    # Floor of the RMS normalizer, so near-still chunks are not divided by ~0 (normalized units).
    matching_eps: float = 0.05

    # ---- continuity losses (Section III-C, the real-robot configuration; 0 = off, the paper's simulation) ----
    # Weight of the boundary loss: Smooth-L1 between the predicted and true first increment
    # (a_t - a_{t-1}) when history is present.
    boundary_weight: float = 0.0
    # Weight of the overlap loss: consistency of the reconstructions of a chunk and of the chunk
    # `overlap_shift` steps later on their overlapping steps (in lerobot-train, stage 1's action window then
    # also holds the later chunk).
    overlap_weight: float = 0.0
    # Shift between the two chunks of the overlap loss (the number of executed steps, 16 in the paper).
    overlap_shift: int = 16

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("num_train_timesteps", "num_inference_steps", "num_pairs", "overlap_shift"):
            _check_int(self, name)
        for name in ("code_only_fraction", "history_dropout"):
            _check_number(self, name, 0.0, 1.0)
        for name in ("align_weight", "boundary_weight", "overlap_weight"):
            _check_number(self, name, 0.0)
        for name in ("soft_dtw_gamma", "matching_eps"):
            _check_number(self, name, 0.0, low_open=True)
        _check_choice(self, "decoder", DECODER_KINDS)
        _check_choice(self, "pairing", PAIRINGS)
        _check_choice(self, "pair_exclusion", PAIR_EXCLUSIONS)
        _check_choice(self, "matching_normalization", MATCHING_NORMALIZATIONS)
        if self.overlap_weight > 0 and self.overlap_shift >= self.horizon:
            _fail(self, "overlap_shift", f"< horizon={self.horizon} for the overlap loss", self.overlap_shift)
        if self.action_dim is not None:
            self.resolved_matching_dims()

    @property
    def alignment_enabled(self) -> bool:
        return self.pairing != "none" and self.align_weight > 0

    @property
    def next_chunk_shift(self) -> int:
        return self.overlap_shift if self.overlap_weight > 0 else 0

    def resolved_matching_dims(self) -> list[int]:
        dims = self._resolve_dims("matching_dims", self.matching_dims)
        if not dims:
            _fail(self, "matching_dims", "at least one dim", dims)
        return dims


@TokenizerConfig.register_subclass("oat")
@dataclass
class OATTokenizerConfig(LearnedTokenizerConfig):
    """OAT's recipe: the learned fields with OAT's values as defaults; no alignment, no history, no sampler."""

    normalization: NormalizationMode = NormalizationMode.MIN_MAX
    rec_loss: str = "mse"
    register_attention: str = "causal"
    nested_dropout: str = "uniform"

    # What BAAT's machinery reads and OAT's recipe fixes (not fields: nothing to set).
    decoder: ClassVar[str] = "transformer"
    use_history: ClassVar[bool] = False
    num_train_timesteps: ClassVar[int] = 1
    num_inference_steps: ClassVar[int] = 1
    code_only_fraction: ClassVar[float] = 0.0
    history_dropout: ClassVar[float] = 0.0
    boundary_weight: ClassVar[float] = 0.0
    overlap_weight: ClassVar[float] = 0.0
    overlap_shift: ClassVar[int] = 1
    pairing: ClassVar[str] = "none"
    align_weight: ClassVar[float] = 0.0
    pair_exclusion: ClassVar[str] = "none"


@TokenizerConfig.register_subclass("bin")
@dataclass
class BinTokenizerConfig(TokenizerConfig):
    """Per-dim uniform quantization of every action of the chunk (RT-2, the paper's Bin baseline): L = horizon
    slots (one per step) x M = action_dim factors (one per dim), `num_bins` levels each, over the per-dim
    `normalization` range fitted on the dataset's actions; decoding gives the bin centres, history unused."""

    # The bin range: QUANTILES (the 1st..99th percentiles) or MIN_MAX.
    normalization: NormalizationMode = NormalizationMode.QUANTILES
    # Uniform bins per action dim over the normalization range; values outside it fall into the end bins.
    # 256 = RT-2 (the token cache stores labels as uint8 up to 256 bins, int32 above).
    num_bins: int = 256

    normalizations: ClassVar[tuple[NormalizationMode, ...]] = RANGE_NORMALIZATIONS

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_int(self, "num_bins", 2)

    @property
    def num_slots(self) -> int:
        return self.horizon

    @property
    def levels(self) -> tuple[int, ...]:
        if self.action_dim is None:
            raise ValueError("BinTokenizerConfig.levels is (num_bins,) * action_dim, and action_dim is not set yet")
        return (self.num_bins,) * self.action_dim


@TokenizerConfig.register_subclass("fast")
@dataclass
class FastTokenizerConfig(TokenizerConfig):
    """FAST (Pertsch et al. 2025): a per-dim DCT over the chunk, scaled and rounded, then BPE over the
    coefficient stream, fitted on the dataset's chunks: L = max_tokens + 1 slots (BPE tokens, then an end
    token) x M = 1 factor of vocab_size + 1 levels (the last is the end token)."""

    # FAST's per-dim normalization onto [-1, 1] before the DCT.
    normalization: NormalizationMode = NormalizationMode.QUANTILES
    # DCT coefficients (normalized units, orthonormal DCT-II over the H steps of each dim) are multiplied by
    # this and rounded to integers: a chunk decodes with an MSE of at most 0.25 / scale^2 in normalized
    # units. 10 = FAST's default.
    scale: float = 10.0
    # BPE vocabulary size, single-coefficient tokens (one per rounded value seen at fit time) included.
    # Token id vocab_size is the end token, so the AR policy has vocab_size + 1 levels.
    vocab_size: int = 1024
    # Most BPE tokens per chunk (the AR policy's L is this + 1, for the end token). Longer chunks are
    # truncated when encoded (their high-frequency coefficients decode as zero; the fit counts them).
    # None = fitted: the max_tokens_quantile quantile of the training chunks' counts.
    max_tokens: int | None = None
    # Quantile of the training chunks' token counts that sets max_tokens when it is None (1.0 = the longest
    # training chunk: nothing truncated).
    max_tokens_quantile: float = 0.995

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_number(self, "scale", 0.0, low_open=True)
        self.scale = float(self.scale)
        _check_int(self, "vocab_size", 2)
        if self.max_tokens is not None:
            _check_int(self, "max_tokens")
        _check_number(self, "max_tokens_quantile", 0.0, 1.0, low_open=True)

    @property
    def num_slots(self) -> int | None:
        """max_tokens + 1; None until the fit sets max_tokens."""
        return None if self.max_tokens is None else self.max_tokens + 1

    @property
    def levels(self) -> tuple[int, ...]:
        return (self.vocab_size + 1,)


def reconcile_tokenizer_config(nested: TokenizerConfig, saved: TokenizerConfig, source: str) -> TokenizerConfig:
    """The saved tokenizer's config wins. A nested type other than the default, or a nested field set away
    from its type's default to another value than the saved one, is a conflict (named)."""
    conflicts = []
    default_type = TokenizerConfig.default_choice_name()
    if nested.type != saved.type and nested.type != default_type:
        conflicts.append(f"tokenizer.type: given {nested.type!r}, tokenizer has {saved.type!r}")
    default = type(nested)()
    saved_fields = {f.name for f in dataclasses.fields(saved)}
    for f in dataclasses.fields(nested):
        mine = getattr(nested, f.name)
        if mine == getattr(default, f.name):
            continue
        if f.name not in saved_fields:
            conflicts.append(f"tokenizer.{f.name}: given {mine!r}, a {saved.type!r} tokenizer has no such field")
        elif mine != getattr(saved, f.name):
            conflicts.append(f"tokenizer.{f.name}: given {mine!r}, tokenizer has {getattr(saved, f.name)!r}")
    if conflicts:
        raise ValueError(f"--policy.tokenizer.* conflicts with the tokenizer at {source}: " + "; ".join(conflicts))
    return saved


def tokenizer_config_from_yaml(path, **overrides) -> TokenizerConfig:
    """The `tokenizer:` section of a preset file (configs/tokenizer_*.yaml, the one source of each preset)."""
    import yaml

    with open(path) as f:
        section = (yaml.safe_load(f) or {}).get("tokenizer") or {}
    return TokenizerConfig.from_dict({**section, **overrides})
