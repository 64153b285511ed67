"""Configuration of the action tokenizer (paper Sections III-A to III-C, and the Bin baseline).

The same dataclass is used by `lerobot-baat-train-tokenizer` (`--tokenizer.*`) and nested in the policy
config (`--policy.tokenizer.*`). `kind` chooses the tokenizer: "baat" (the paper's, learned), "bin"
(per-dimension uniform bins, fitted from the dataset's actions), "fast" (FAST: DCT + BPE, fitted from
the dataset's chunks; fast_tokenizer.py) or "oat" (OAT's recipe on BAAT's machinery, learned;
oat_tokenizer.py documents its defaults and their sources). Defaults are the paper's sizes;
`configs/tokenizer_cpu.yaml` holds the sizes we use on a 2-core CPU (`tokenizer_config_from_yaml` reads a
preset file; docs/benchmarks.md for the measured step times).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

TOKENIZER_KINDS = ("baat", "bin", "fast", "oat")
DECODER_KINDS = ("diffusion", "flow", "transformer")
BACKBONES = ("attention", "mlp")
PAIRINGS = ("soft_dtw", "l2", "none")
PAIR_COSTS = ("raw", "divergence")
PAIR_EXCLUSIONS = ("episode", "task", "none")
MATCHING_NORMALIZATIONS = ("chunk_rms", "none")
ACTION_NORMALIZATIONS = ("mean_std", "min_max", "q01_q99")
# Normalizations that map a per-dim range onto [-1, 1]: the bin range of kind "bin".
RANGE_NORMALIZATIONS = ("q01_q99", "min_max")
DEFAULT_NUM_SLOTS = 16
DEFAULT_FSQ_LEVELS = (8, 5, 5, 5)
DEFAULT_NORMALIZATION = {"baat": "mean_std", "bin": "q01_q99", "fast": "q01_q99", "oat": "min_max"}
REGISTER_ATTENTIONS = ("bidirectional", "causal")
NESTED_DROPOUTS = ("none", "uniform", "pow2")
REC_LOSSES = ("smooth_l1", "mse")
# The options OAT's recipe sets, None = the kind's: (BAAT's, OAT's) value (oat_tokenizer.py for the sources).
KIND_OPTIONS = {
    "register_attention": ("bidirectional", "causal"),
    "nested_dropout": ("none", "uniform"),
    "rec_loss": ("smooth_l1", "mse"),
}
# Fields OAT's recipe fixes for kind "oat": BAAT's default is replaced by OAT's value, any other value is
# refused (OAT has no diffusion decoder, no history conditioning and no alignment).
OAT_FIXED = {"decoder": ("diffusion", "transformer"), "use_history": (True, False), "pairing": ("soft_dtw", "none"),
             "align_weight": (0.1, 0.0)}


def _check_choice(name: str, value: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ValueError(f"BAATTokenizerConfig.{name} must be one of {list(choices)}, got {value!r}")


def _check_positive(name: str, value: float, allow_zero: bool = False) -> None:
    if value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"BAATTokenizerConfig.{name} must be {bound}, got {value!r}")


@dataclass
class BAATTokenizerConfig:
    # ---- kind ----
    # "baat": the learned tokenizer of the paper (encoder, FSQ, alignment, history-conditioned decoder; every
    # field below). "bin": per-dim uniform quantization of every action of the chunk (RT-2, the paper's Bin
    # baseline): L = horizon slots (one per step) x M = action_dim factors (one per dim), `num_bins`
    # levels each, over the per-dim `normalization` range fitted on the dataset's actions; decoding gives
    # the bin centres and ignores history. It reads only horizon, action_dim, num_bins, normalization and
    # normalization_eps; nothing is trained. "fast": FAST (Pertsch et al. 2025): a per-dim DCT over the chunk,
    # scaled by `fast_scale` and rounded, then BPE over the coefficient stream (`fast_vocab_size` tokens),
    # fitted on the dataset's chunks by lerobot-baat-train-tokenizer: L = fast_max_tokens + 1 slots (BPE
    # tokens, then an end token) x M = 1 factor of fast_vocab_size + 1 levels (the last is the end token).
    # "oat": OAT (Liu et al. 2026, Ordered Action Tokenization): BAAT's encoder, FSQ and single-pass decoder
    # with causal attention among the slot (register) tokens, nested dropout over the slots and an MSE loss,
    # no history and no alignment (register_attention, nested_dropout, rec_loss default to OAT's values;
    # decoder, use_history, pairing and align_weight are fixed, see OAT_FIXED); min-max normalization.
    kind: str = "baat"

    # ---- chunking (eq. 1) ----
    # H: number of consecutive actions in one chunk. The paper uses 20 and executes 16 of them.
    horizon: int = 20
    # D_a: action dimension. None = taken from the dataset the tokenizer is trained on; a saved
    # tokenizer always has it set, and data of another dimension is refused.
    action_dim: int | None = None

    # ---- encoder E_phi and projection P_omega ----
    # L: number of latent slots per chunk (the policy autoregresses over them). None = the kind's: 16 for
    # "baat"; for "bin" it is the horizon (one slot per step), and any other value is refused.
    num_slots: int | None = None
    # D: hidden width of the encoder and decoder transformers.
    d_model: int = 512
    # Transformer layers of the encoder (over H action tokens + L slot tokens).
    encoder_layers: int = 4
    # Attention heads in the encoder and decoder; must divide d_model.
    n_heads: int = 8
    # Width of the feed-forward layers; None = 4 * d_model.
    dim_feedforward: int | None = None
    # Network of the encoder and of the decoder: "attention" (paper: transformers over the H step tokens
    # and the L slot tokens) or "mlp" (residual MLP blocks over the flattened chunk, one token per chunk:
    # ~10x cheaper per step on a CPU). Same L x M FSQ code and the same decoder kinds either way.
    backbone: str = "attention"
    # Dropout inside the encoder and decoder transformers.
    dropout: float = 0.1
    # K_m: levels of the M factors of each slot. None = the kind's: (8,5,5,5) for "baat" (FSQ, 1000 codes
    # per slot); for "bin" it is (num_bins,) * action_dim, derived once action_dim is known.
    fsq_levels: tuple[int, ...] | None = None

    # ---- history-conditioned decoder (Section III-C) ----
    # "diffusion" (paper default, x0-prediction, deterministic DDIM at inference), "flow" (flow
    # matching, Euler from zeros) or "transformer" (deterministic single pass): the decoder ablation.
    decoder: str = "diffusion"
    # Transformer layers of the decoder.
    decoder_layers: int = 4
    # Training noise levels of the diffusion schedule.
    num_train_timesteps: int = 100
    # Denoising steps at inference (diffusion: DDIM steps; flow: Euler steps). Unused by "transformer".
    num_inference_steps: int = 10
    # Condition the decoder on the action executed just before the chunk (FiLM + residual anchor).
    # False = the "without history" configuration of Table VIII.
    use_history: bool = True
    # Action dims predicted as offsets from the previous action, r + m * a_{t-1} (the paper's arm joints).
    # None = every dim but the last (the last is usually a gripper, predicted absolutely); [] = none.
    residual_dims: list[int] | None = None
    # Smooth-L1 transition point (in normalized action units) of the reconstruction loss, eq. (5).
    smooth_l1_beta: float = 0.1
    # Share of each training batch ("diffusion", "flow") trained at the sampler's deterministic start
    # (x = 0 at the pure-noise level), where decoding must rely on Z_q and a_{t-1} alone; the rest keep
    # uniformly sampled noise levels. 0 = the plain uniform schedule.
    code_only_fraction: float = 0.0
    # Probability that a training chunk's history is dropped (decoded as an episode's first chunk), so
    # the no-history path that every first chunk takes is trained on more than ~1.5 percent of the chunks.
    history_dropout: float = 0.0

    # ---- behavioural alignment (Section III-B) ----
    # Pair construction: "soft_dtw" (paper), "l2" (pointwise ablation) or "none" (no alignment).
    pairing: str = "soft_dtw"
    # lambda_align of eq. (6). 0 disables the alignment term (the lambda=0 ablation).
    align_weight: float = 0.1
    # K_pair: lowest-cost pairs selected per mini-batch.
    num_pairs: int = 64
    # Soft-DTW smoothing temperature gamma.
    soft_dtw_gamma: float = 0.1
    # Selection cost: "raw" Soft-DTW (paper) or the Soft-DTW "divergence" (self-similarity removed).
    pair_cost: str = "raw"
    # Pairs whose chunks share this key are never selected: "episode" (default: overlapping chunks of one
    # demo would otherwise win every selection), "task" (only cross-task pairs) or "none".
    pair_exclusion: str = "episode"
    # Action dims that enter the matching space. None = every dim but the last (gripper excluded).
    matching_dims: list[int] | None = None
    # Match on motion increments a_{h+1} - a_h (joint/pose-target robots). False = the (normalized)
    # actions themselves, right for delta/velocity actions such as MetaWorld's.
    matching_increments: bool = True
    # Scale of each matching sequence: "chunk_rms" divides by max(RMS, matching_eps) so that the same
    # motion at another amplitude matches; "none" keeps the normalized units.
    matching_normalization: str = "chunk_rms"
    # Floor of the RMS normalizer, so near-still chunks are not divided by ~0 (normalized units).
    matching_eps: float = 0.05

    # ---- action normalization (owned by the tokenizer; see docs/design.md) ----
    # "mean_std" (z-score per dim), "min_max" (the per-dim [min, max] to [-1, 1]) or "q01_q99" (the per-dim
    # [1st, 99th] percentiles to [-1, 1]). None = the kind's: "mean_std" for "baat", "q01_q99" for "bin",
    # where it is the bin range ("q01_q99" or "min_max" only).
    normalization: str | None = None
    # Lower bound on the per-dim scale so constant dims do not divide by ~0.
    normalization_eps: float = 1e-3

    # ---- optional continuity losses (Section III-C, real-robot configuration) ----
    # Weight of the boundary loss: Smooth-L1 between the predicted and true first increment
    # (a_t - a_{t-1}) when history is present. 0 = off (paper's simulation setting).
    boundary_weight: float = 0.0
    # Weight of the overlap loss: consistency of the reconstructions of a chunk and of the chunk
    # `overlap_shift` steps later on their overlapping steps. 0 = off.
    overlap_weight: float = 0.0
    # Shift between the two chunks of the overlap loss (the number of executed steps, 16 in the paper).
    overlap_shift: int = 16

    # ---- kind "bin" only ----
    # Uniform bins per action dim over the normalization range; values outside it fall into the end bins.
    # 256 = RT-2 (the token cache stores labels as uint8 up to 256 bins, int32 above).
    num_bins: int = 256

    # ---- kind "fast" only (fast_tokenizer.py; docs/tokenizer.md) ----
    # DCT coefficients (normalized units, orthonormal DCT-II over the H steps of each dim) are multiplied by
    # this and rounded to integers: a coefficient is kept to within 0.5 / fast_scale, so a chunk decodes
    # with an MSE of at most 0.25 / fast_scale^2 in normalized units. 10 = FAST's default.
    fast_scale: float = 10.0
    # BPE vocabulary size, single-coefficient tokens (one per rounded value seen at fit time) included.
    # Token id fast_vocab_size is the end token, so the AR policy has fast_vocab_size + 1 levels.
    fast_vocab_size: int = 1024
    # Most BPE tokens per chunk (the AR policy's L is this + 1, for the end token). Longer chunks are
    # truncated when encoded (their labels decode with the missing high-frequency coefficients at zero; the
    # fit counts them). None = fitted: the fast_max_tokens_quantile quantile of the training chunks' counts.
    fast_max_tokens: int | None = None
    # Quantile of the training chunks' token counts that sets fast_max_tokens when it is None (1.0 = the
    # longest training chunk: nothing truncated).
    fast_max_tokens_quantile: float = 0.995

    # ---- ordered-tokenization options (kind "oat" turns them on; usable by "baat" too) ----
    # Attention among the L slot ("register") tokens of the attention encoder: "bidirectional" (BAAT: every
    # token attends to every token) or "causal" (OAT: slot l attends to the H step tokens and to slots <= l;
    # step tokens attend to step tokens only), so the code of slot l depends on no later slot.
    # None = the kind's: "causal" for "oat", "bidirectional" for "baat". "causal" needs backbone="attention".
    register_attention: str | None = None
    # Nested dropout over the slots in training (Rippel et al. 2014; OAT): each training chunk keeps a
    # random prefix of k slots and the decoder sees slots k+1..L as absent (zeroed, with a presence flag
    # appended to each slot's coordinates so that absent differs from any code). "uniform": k ~ U{1..L}
    # (every prefix is trained, so every prefix reconstructs); "pow2": k uniform over the powers of two
    # <= L (OAT's public config, `token_dropout_mode: pow2`; needs L a power of two); "none": every slot
    # always present (BAAT). None = the kind's: "uniform" for "oat", "none" for "baat".
    nested_dropout: str | None = None
    # Reconstruction loss of the decoder over the valid elements: "smooth_l1" (eq. 5, `smooth_l1_beta`) or
    # "mse" (OAT). None = the kind's: "mse" for "oat", "smooth_l1" for "baat".
    rec_loss: str | None = None

    def __post_init__(self) -> None:
        _check_choice("kind", self.kind, TOKENIZER_KINDS)
        if self.kind == "bin":
            self._resolve_bin_fields()
        elif self.kind == "fast":
            self._resolve_fast_fields()
        else:
            if self.kind == "oat":
                self._resolve_oat_fields()
            self.num_slots = DEFAULT_NUM_SLOTS if self.num_slots is None else self.num_slots
            self.fsq_levels = DEFAULT_FSQ_LEVELS if self.fsq_levels is None else self.fsq_levels
        if self.normalization is None:
            self.normalization = DEFAULT_NORMALIZATION[self.kind]
        for name, (baat_value, oat_value) in KIND_OPTIONS.items():
            if getattr(self, name) is None:
                setattr(self, name, oat_value if self.kind == "oat" else baat_value)
        if self.fsq_levels is not None:
            self.fsq_levels = tuple(int(k) for k in self.fsq_levels)
        for name in ("horizon", "num_slots", "d_model", "encoder_layers", "decoder_layers", "n_heads",
                     "num_train_timesteps", "num_inference_steps", "num_pairs", "overlap_shift"):
            value = getattr(self, name)
            if name == "num_slots" and value is None and self.kind == "fast":
                continue  # not fitted yet: L = fast_max_tokens + 1
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"BAATTokenizerConfig.{name} must be an integer >= 1, got {value!r}")
        if self.horizon < 2:
            raise ValueError(f"BAATTokenizerConfig.horizon must be >= 2, got {self.horizon}")
        if self.action_dim is not None and self.action_dim < 1:
            raise ValueError(f"BAATTokenizerConfig.action_dim must be >= 1 or None, got {self.action_dim}")
        if self.d_model % self.n_heads != 0:
            raise ValueError(
                f"BAATTokenizerConfig.n_heads must divide d_model, got d_model={self.d_model} "
                f"n_heads={self.n_heads}"
            )
        if self.dim_feedforward is not None and self.dim_feedforward < 1:
            raise ValueError(f"BAATTokenizerConfig.dim_feedforward must be >= 1, got {self.dim_feedforward}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"BAATTokenizerConfig.dropout must be in [0, 1), got {self.dropout}")
        for name in ("code_only_fraction", "history_dropout"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"BAATTokenizerConfig.{name} must be in [0, 1], got {getattr(self, name)}")
        if self.fsq_levels is not None and (len(self.fsq_levels) == 0 or any(k < 2 for k in self.fsq_levels)):
            raise ValueError(f"BAATTokenizerConfig.fsq_levels must be integers >= 2, got {self.fsq_levels}")
        _check_choice("decoder", self.decoder, DECODER_KINDS)
        _check_choice("backbone", self.backbone, BACKBONES)
        _check_choice("pairing", self.pairing, PAIRINGS)
        _check_choice("pair_cost", self.pair_cost, PAIR_COSTS)
        _check_choice("pair_exclusion", self.pair_exclusion, PAIR_EXCLUSIONS)
        _check_choice("matching_normalization", self.matching_normalization, MATCHING_NORMALIZATIONS)
        _check_choice("normalization", self.normalization, ACTION_NORMALIZATIONS)
        _check_choice("register_attention", self.register_attention, REGISTER_ATTENTIONS)
        _check_choice("nested_dropout", self.nested_dropout, NESTED_DROPOUTS)
        _check_choice("rec_loss", self.rec_loss, REC_LOSSES)
        if self.register_attention == "causal" and self.backbone != "attention":
            raise ValueError(
                f"BAATTokenizerConfig.register_attention='causal' needs backbone='attention' (an MLP encoder has no "
                f"register tokens), got backbone={self.backbone!r}"
            )
        if self.nested_dropout == "pow2" and self.num_slots is not None and self.num_slots & (self.num_slots - 1):
            raise ValueError(
                f"BAATTokenizerConfig.nested_dropout='pow2' needs num_slots to be a power of two, got {self.num_slots}"
            )
        for name in ("align_weight", "boundary_weight", "overlap_weight"):
            _check_positive(name, getattr(self, name), allow_zero=True)
        for name in ("soft_dtw_gamma", "smooth_l1_beta", "matching_eps", "normalization_eps"):
            _check_positive(name, getattr(self, name))
        if self.overlap_weight > 0 and self.overlap_shift >= self.horizon:
            raise ValueError(
                f"BAATTokenizerConfig.overlap_shift must be < horizon={self.horizon} for the overlap loss, "
                f"got {self.overlap_shift}"
            )
        if self.action_dim is not None:
            self.resolved_residual_dims()
            self.resolved_matching_dims()

    def _resolve_bin_fields(self) -> None:
        """kind "bin": L = horizon, levels = (num_bins,) * action_dim, a range normalization."""
        if not isinstance(self.num_bins, int) or self.num_bins < 2:
            raise ValueError(f"BAATTokenizerConfig.num_bins must be an integer >= 2 for kind='bin', got {self.num_bins!r}")
        if self.num_slots is None:
            self.num_slots = self.horizon
        if self.num_slots != self.horizon:
            raise ValueError(
                f"BAATTokenizerConfig.num_slots must equal horizon={self.horizon} for kind='bin' (one slot per "
                f"step; leave it unset), got {self.num_slots}"
            )
        levels = None if self.action_dim is None else (self.num_bins,) * self.action_dim
        if self.fsq_levels is not None and tuple(int(k) for k in self.fsq_levels) != levels:
            raise ValueError(
                f"BAATTokenizerConfig.fsq_levels is derived for kind='bin' as (num_bins,) * action_dim = {levels} "
                f"(set num_bins instead), got {tuple(self.fsq_levels)}"
            )
        self.fsq_levels = levels
        if self.normalization is not None and self.normalization not in RANGE_NORMALIZATIONS:
            raise ValueError(
                f"BAATTokenizerConfig.normalization is the bin range for kind='bin' and must be one of "
                f"{list(RANGE_NORMALIZATIONS)}, got {self.normalization!r}"
            )

    def _resolve_oat_fields(self) -> None:
        """kind "oat": the fields of OAT_FIXED at BAAT's default take OAT's value; any other value is refused."""
        for name, (baat_value, oat_value) in OAT_FIXED.items():
            value = getattr(self, name)
            if value == baat_value:
                setattr(self, name, oat_value)
            elif value != oat_value:
                raise ValueError(
                    f"BAATTokenizerConfig.{name} is fixed to {oat_value!r} for kind='oat' (OAT's recipe), got {value!r}"
                )

    def _resolve_fast_fields(self) -> None:
        """kind "fast": L = fast_max_tokens + 1 (None until fitted), levels = (fast_vocab_size + 1,)."""
        scale = self.fast_scale
        if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not (math.isfinite(scale) and scale > 0):
            raise ValueError(f"BAATTokenizerConfig.fast_scale must be a finite number > 0 for kind='fast', got {scale!r}")
        self.fast_scale = float(scale)
        if isinstance(self.fast_vocab_size, bool) or not isinstance(self.fast_vocab_size, int) or self.fast_vocab_size < 2:
            raise ValueError(
                f"BAATTokenizerConfig.fast_vocab_size must be an integer >= 2 for kind='fast', got {self.fast_vocab_size!r}"
            )
        cap = self.fast_max_tokens
        if cap is not None and (isinstance(cap, bool) or not isinstance(cap, int) or cap < 1):
            raise ValueError(
                f"BAATTokenizerConfig.fast_max_tokens must be an integer >= 1 or None (fitted) for kind='fast', got {cap!r}"
            )
        q = self.fast_max_tokens_quantile
        if isinstance(q, bool) or not isinstance(q, (int, float)) or not 0.0 < q <= 1.0:
            raise ValueError(f"BAATTokenizerConfig.fast_max_tokens_quantile must be in (0, 1] for kind='fast', got {q!r}")
        slots = None if cap is None else cap + 1
        if self.num_slots is not None and self.num_slots != slots:
            raise ValueError(
                f"BAATTokenizerConfig.num_slots is derived for kind='fast' as fast_max_tokens + 1 = {slots} (one slot "
                f"per BPE token, then the end token; set fast_max_tokens instead), got {self.num_slots}"
            )
        self.num_slots = slots
        levels = (self.fast_vocab_size + 1,)
        if self.fsq_levels is not None and tuple(int(k) for k in self.fsq_levels) != levels:
            raise ValueError(
                f"BAATTokenizerConfig.fsq_levels is derived for kind='fast' as (fast_vocab_size + 1,) = {levels} "
                f"(set fast_vocab_size instead), got {tuple(self.fsq_levels)}"
            )
        self.fsq_levels = levels

    # ---- derived values ----
    @property
    def ffn_dim(self) -> int:
        return self.dim_feedforward if self.dim_feedforward is not None else 4 * self.d_model

    @property
    def num_factors(self) -> int:
        """M, the factors per slot (FSQ factors for "baat", action dims for "bin", 1 for "fast")."""
        if self.fsq_levels is None:
            raise ValueError("BAATTokenizerConfig.fsq_levels of kind='bin' is derived from action_dim, which is not set yet")
        return len(self.fsq_levels)

    @property
    def trainable(self) -> bool:
        """Whether the kind is trained by gradient steps ("baat", "oat"), not fitted from the actions ("bin", "fast")."""
        return self.kind in ("baat", "oat")

    @property
    def alignment_enabled(self) -> bool:
        return self.trainable and self.pairing != "none" and self.align_weight > 0

    def _resolve_dims(self, name: str, dims: list[int] | None) -> list[int]:
        if self.action_dim is None:
            raise ValueError(f"BAATTokenizerConfig.{name} cannot be resolved before action_dim is set")
        if dims is None:
            return list(range(max(self.action_dim - 1, 1)))
        dims = [int(d) for d in dims]
        bad = [d for d in dims if not 0 <= d < self.action_dim]
        if bad or len(set(dims)) != len(dims):
            raise ValueError(
                f"BAATTokenizerConfig.{name} must be distinct indices in [0, {self.action_dim}), got {dims}"
            )
        return dims

    def resolved_residual_dims(self) -> list[int]:
        return self._resolve_dims("residual_dims", self.residual_dims)

    def resolved_matching_dims(self) -> list[int]:
        dims = self._resolve_dims("matching_dims", self.matching_dims)
        if not dims:
            raise ValueError("BAATTokenizerConfig.matching_dims must name at least one dim, got []")
        return dims

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> BAATTokenizerConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"Unknown BAATTokenizerConfig fields {unknown}; known fields are {sorted(known)}")
        return cls(**data)


def reconcile_tokenizer_config(nested: BAATTokenizerConfig, saved: BAATTokenizerConfig, source: str) -> BAATTokenizerConfig:
    """The saved tokenizer's config wins; a nested field set away from its default (the nested kind's, for the
    fields a kind resolves: num_slots, fsq_levels, normalization) to another value is a conflict."""
    default = BAATTokenizerConfig(kind=nested.kind)
    conflicts = []
    for f in dataclasses.fields(BAATTokenizerConfig):
        mine, theirs = getattr(nested, f.name), getattr(saved, f.name)
        unset = BAATTokenizerConfig.kind if f.name == "kind" else getattr(default, f.name)
        if mine != unset and mine != theirs:
            conflicts.append(f"tokenizer.{f.name}: given {mine!r}, tokenizer has {theirs!r}")
    if conflicts:
        raise ValueError(f"--policy.tokenizer.* conflicts with the tokenizer at {source}: " + "; ".join(conflicts))
    return saved


def tokenizer_config_from_yaml(path, **overrides) -> BAATTokenizerConfig:
    """The `tokenizer:` section of a preset file (configs/tokenizer_*.yaml, the one source of each preset)."""
    import yaml

    with open(path) as f:
        section = (yaml.safe_load(f) or {}).get("tokenizer") or {}
    return BAATTokenizerConfig.from_dict({**section, **overrides})
