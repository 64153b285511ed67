"""ActionTokenizer: what every tokenizer kind shares (`BAATTokenizer`, tokenizer.py; `BinTokenizer`, bin_tokenizer.py;
`FastTokenizer`, fast_tokenizer.py).

A tokenizer maps a raw action chunk (B, H, D) to integer labels (B, L, M), label m of a slot in
[0, K_m) for the levels K = `config.fsq_levels`, and labels back to a raw chunk. This base owns what does
not depend on the kind: the per-dim action normalization buffers (`action_loc`, `action_scale`; every
public method takes and returns raw units), the input checks, `encode` / `decode` around the kind's
`quantize` / `labels_to_coords` / `decode_coords`, the fingerprint, and the artifact on disk or on the hub
(LeRobot's `HubMixin`: `save_pretrained` / `push_to_hub` around `_save_pretrained`).

Saved layout (`save_pretrained(dir)`): `config.json` (the config's `type` and every field),
`model.safetensors` (weights and normalization buffers), `normalization.json` (the same statistics,
readable), `metrics.json` (held-out metrics, when computed) and `README.md` (a model card); a kind may add
its own files (`fast_bpe.json`). `ActionTokenizer.from_pretrained` loads any kind; a config.json whose
fields are not exactly its type's (written by another version) is refused, naming the fields.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil
import tempfile
from pathlib import Path

import numpy as np
import torch
from lerobot.configs import NormalizationMode
from lerobot.utils.hub import HubMixin
from safetensors.torch import load_file, save_file
from torch import Tensor, nn

from lerobot_baat.tokenizer.config import TokenizerConfig
from lerobot_baat.tokenizer.decoder.functional import blend_prefix

CONFIG_NAME = "config.json"
WEIGHTS_NAME = "model.safetensors"
NORMALIZATION_NAME = "normalization.json"
METRICS_NAME = "metrics.json"
CARD_NAME = "README.md"
ARTIFACT_TYPE = "baat_tokenizer"
FORMAT_VERSION = 2

# config type -> tokenizer class, filled by `class X(ActionTokenizer, config_class=...)` (lerobot_baat imports every kind).
TOKENIZER_CLASSES: dict[str, type[ActionTokenizer]] = {}


# The per-dim statistics each normalization reads, named as LeRobot's dataset stats name them.
NORMALIZATION_STATS = {
    NormalizationMode.MEAN_STD: ("mean", "std"),
    NormalizationMode.MIN_MAX: ("min", "max"),
    NormalizationMode.QUANTILES: ("q01", "q99"),
}


def normalization_from_stats(stats: dict, mode: NormalizationMode, eps: float) -> tuple[Tensor, Tensor]:
    """Per-dim (loc, scale) so that (a - loc) / scale is z-scored (MEAN_STD) or maps the per-dim
    [min, max] (MIN_MAX) or [1st, 99th] percentiles (QUANTILES) onto [-1, 1]; scale >= eps.
    `stats` maps the names of NORMALIZATION_STATS[mode] to per-dim values (LeRobot's stats of `action`)."""
    a, b = (torch.as_tensor(np.asarray(stats[k]), dtype=torch.float64).reshape(-1) for k in NORMALIZATION_STATS[mode])
    loc, scale = (a, b) if mode == NormalizationMode.MEAN_STD else ((b + a) / 2, (b - a) / 2)
    return loc.float(), scale.clamp_min(eps).float()


def normalization_from_actions(actions: np.ndarray, mode: NormalizationMode, eps: float) -> tuple[Tensor, Tensor]:
    """`normalization_from_stats` of these actions (N, D)."""
    a = np.asarray(actions, dtype=np.float64)
    if mode == NormalizationMode.MEAN_STD:
        stats = {"mean": a.mean(axis=0), "std": a.std(axis=0)}
    elif mode == NormalizationMode.MIN_MAX:
        stats = {"min": a.min(axis=0), "max": a.max(axis=0)}
    else:
        stats = dict(zip(NORMALIZATION_STATS[mode], np.quantile(a, [0.01, 0.99], axis=0), strict=True))
    return normalization_from_stats(stats, mode, eps)


def read_tokenizer_config(path_or_repo: str, field: str = "tokenizer_path") -> TokenizerConfig:
    """The config of a saved tokenizer (local dir or hub id, weights not fetched); a FileNotFoundError naming
    the `field` that gave the path, the path, and why, when it cannot be read."""
    path = Path(path_or_repo) / CONFIG_NAME
    if not path.is_file():
        try:
            from huggingface_hub import hf_hub_download

            path = Path(hf_hub_download(str(path_or_repo), CONFIG_NAME))
        except Exception as err:  # offline, unknown repo, malformed id: say which, with the cause
            raise FileNotFoundError(
                f"{field}={str(path_or_repo)!r}: no BAAT tokenizer config.json there (expected a directory "
                "written by lerobot-baat-train-tokenizer, or a hub repo id holding one; with HF_HUB_OFFLINE=1 "
                f"only repos already in the cache): {type(err).__name__}: {err}"
            ) from err
    return _parse_config(path)


def _parse_config(path: Path) -> TokenizerConfig:
    meta = json.loads(path.read_text())
    if meta.get("type") != ARTIFACT_TYPE:
        raise ValueError(f"{path} is not a BAAT tokenizer config: expected type {ARTIFACT_TYPE!r}, got {meta.get('type')!r}")
    saved = dict(meta["config"])
    version = meta.get("format_version")
    name = saved.pop("type", None)
    if version != FORMAT_VERSION or name not in TokenizerConfig.get_known_choices():
        raise ValueError(
            f"{path} was written by another version of lerobot-baat: format_version {version!r} (this version "
            f"reads {FORMAT_VERSION}: per-type configs with a 'type' field, LeRobot's NormalizationMode names), "
            f"config type {name!r}. Retrain the tokenizer with this version (lerobot-baat-train-tokenizer)"
        )
    klass = TokenizerConfig.get_choice_class(name)
    known = {f.name for f in dataclasses.fields(klass)}
    unknown, missing = sorted(set(saved) - known), sorted(known - set(saved))
    if unknown or missing:
        raise ValueError(
            f"{path} was written by another version of {klass.__name__}: unknown fields {unknown}, missing "
            f"fields {missing}. This version loads only its own layout; retrain the tokenizer with it "
            "(lerobot-baat-train-tokenizer)"
        )
    return TokenizerConfig.from_dict({"type": name, **saved})


def tokenizer_class(config: TokenizerConfig) -> type[ActionTokenizer]:
    if config.type not in TOKENIZER_CLASSES:
        raise ValueError(f"TokenizerConfig.type={config.type!r} has no tokenizer class; known types: {sorted(TOKENIZER_CLASSES)}")
    return TOKENIZER_CLASSES[config.type]


def make_tokenizer(config: TokenizerConfig, action_loc: Tensor | None = None, action_scale: Tensor | None = None) -> ActionTokenizer:
    """A fresh tokenizer of `config.type` with these normalization statistics."""
    return tokenizer_class(config)(config, action_loc, action_scale)


class ActionTokenizer(nn.Module, HubMixin):
    """Action chunk (B, H, D) in raw units <-> labels (B, L, M). Subclasses name their `config_class` and
    implement `quantize`, `coords_from_labels` and `decode_coords`."""

    config_class: type[TokenizerConfig] = TokenizerConfig
    # The model card's title, tag and prose under it.
    card_title: str = ""
    # Whether `decode_coords` takes `prefix` / `prefix_weights` (real-time chunking: the decoded chunk's
    # first steps follow a given prefix, raw units). A kind that leaves it False cannot be steered, and the
    # policy's `supports_rtc()` says so.
    supports_prefix: bool = False
    def __init_subclass__(cls, config_class: type[TokenizerConfig] | None = None, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        if config_class is not None:
            cls.config_class = config_class
            TOKENIZER_CLASSES[config_class.get_choice_name(config_class)] = cls

    @property
    def kind(self) -> str:
        """The tokenizer's type, `config.type` ("baat", "bin", "fast", "oat")."""
        return self.config.type

    def __init__(self, config: TokenizerConfig, action_loc: Tensor | None = None, action_scale: Tensor | None = None):
        super().__init__()
        if config.action_dim is None:
            raise ValueError(f"{type(self).__name__} needs config.action_dim to be set (it comes from the dataset)")
        if type(config) is not self.config_class:
            raise ValueError(f"{type(self).__name__} takes a {self.config_class.__name__}, got a {type(config).__name__} "
                             f"(type {config.type!r})")
        self.config = config
        d = config.action_dim
        loc = torch.zeros(d) if action_loc is None else torch.as_tensor(action_loc, dtype=torch.float32)
        scale = torch.ones(d) if action_scale is None else torch.as_tensor(action_scale, dtype=torch.float32)
        if loc.shape != (d,) or scale.shape != (d,):
            raise ValueError(
                f"Normalization statistics must have shape ({d},), got loc {tuple(loc.shape)} "
                f"scale {tuple(scale.shape)}"
            )
        self.register_buffer("action_loc", loc)
        self.register_buffer("action_scale", scale)
        self.metrics: dict = {}

    # ------------------------------------------------------------------ normalization
    def normalize(self, actions: Tensor) -> Tensor:
        return (actions - self.action_loc) / self.action_scale

    def unnormalize(self, actions: Tensor) -> Tensor:
        return actions * self.action_scale + self.action_loc

    def set_normalization(self, loc: Tensor, scale: Tensor) -> None:
        self.action_loc.copy_(loc)
        self.action_scale.copy_(scale)

    # ------------------------------------------------------------------ checks
    def check_actions(self, actions: Tensor, name: str = "actions") -> None:
        """(B, H, D) raw chunk of this tokenizer's H and D, all finite."""
        h, d = self.config.horizon, self.config.action_dim
        if actions.ndim != 3 or tuple(actions.shape[1:]) != (h, d):
            raise ValueError(
                f"{name} must have shape (B, H={h}, D={d}) for this tokenizer, got {tuple(actions.shape)}"
            )
        if not torch.isfinite(actions).all():
            raise ValueError(f"{name} contains NaN or inf values")

    def check_history(self, history: Tensor | None, batch: int) -> None:
        d = self.config.action_dim
        if history is None:
            return
        if tuple(history.shape) != (batch, d):
            raise ValueError(f"history must have shape (B={batch}, D={d}), got {tuple(history.shape)}")
        if not torch.isfinite(history).all():
            raise ValueError("history contains NaN or inf values")

    # ------------------------------------------------------------------ encode / decode
    def quantize(self, actions_norm: Tensor) -> tuple[Tensor, Tensor]:
        """Normalized chunk (B, H, D) -> (coordinates (B, L, M), labels (B, L, M))."""
        raise NotImplementedError

    def coords_from_labels(self, labels: Tensor) -> Tensor:
        """Labels (B, L, M) of the right shape -> coordinates (B, L, M); out-of-range labels raise."""
        raise NotImplementedError

    def decode_coords(self, z_q: Tensor, history: Tensor | None = None, history_mask: Tensor | None = None,
                      num_steps: int | None = None, generator: torch.Generator | None = None) -> Tensor:
        """Coordinates (B, L, M) and raw history (B, D) -> raw chunk (B, H, D). A kind with
        `supports_prefix` also takes `prefix` (B, H, D) raw and `prefix_weights` (B, H) or (H,) in [0, 1]."""
        raise NotImplementedError

    def check_prefix(self, prefix: Tensor | None, prefix_weights: Tensor | None, batch: int) -> None:
        """Both or neither; prefix (B, H, D) raw, finite where its weight is > 0; weights (H,) or (B, H)."""
        if prefix is None and prefix_weights is None:
            return
        if prefix is None or prefix_weights is None:
            raise ValueError("prefix and prefix_weights go together (both or neither)")
        h, d = self.config.horizon, self.config.action_dim
        if tuple(prefix.shape) != (batch, h, d):
            raise ValueError(f"prefix must have shape (B={batch}, H={h}, D={d}), got {tuple(prefix.shape)}")
        if tuple(prefix_weights.shape) not in ((h,), (batch, h)):
            raise ValueError(f"prefix_weights must have shape (H={h},) or (B={batch}, H={h}), got {tuple(prefix_weights.shape)}")

    def normalize_prefix(self, prefix: Tensor | None, prefix_weights: Tensor | None) -> Tensor | None:
        """Raw prefix -> normalized, rows of weight 0 set to 0 (never read: they may hold anything)."""
        if prefix is None:
            return None
        w = prefix_weights.to(prefix.device).expand(prefix.shape[0], prefix.shape[1])
        return torch.where(w[:, :, None] > 0, self.normalize(prefix.float()), torch.zeros_like(prefix, dtype=torch.float32))

    def blend_prefix_once(self, out_norm: Tensor, prefix: Tensor | None, prefix_weights: Tensor | None) -> Tensor:
        """Real-time chunking for a kind that decodes in one deterministic pass (no sampler to steer): its
        normalized chunk (B, H, D) blended with the normalized prefix, w * prefix + (1 - w) * chunk per step;
        weight-0 steps are the chunk exactly. No prefix: the chunk unchanged."""
        if prefix is None:
            return out_norm
        w = prefix_weights.to(out_norm.device).float().expand(out_norm.shape[0], out_norm.shape[1])
        return blend_prefix(out_norm, self.normalize_prefix(prefix, prefix_weights), w)

    @torch.no_grad()
    def encode(self, actions: Tensor) -> Tensor:
        """Raw chunk (B, H, D) -> labels (B, L, M) int64 (eval mode: no dropout)."""
        self.check_actions(actions)
        was_training = self.training
        self.eval()
        try:
            _, labels = self.quantize(self.normalize(actions.float()))
        finally:
            self.train(was_training)
        return labels

    def labels_to_coords(self, labels: Tensor) -> Tensor:
        """Labels (B, L, M) -> coordinates (B, L, M); a wrong shape or out-of-range labels raise."""
        expected = (self.config.num_slots, self.config.num_factors)
        if labels.ndim != 3 or tuple(labels.shape[1:]) != expected:
            raise ValueError(f"labels must have shape (B, L, M)=(B, {expected[0]}, {expected[1]}), got {tuple(labels.shape)}")
        return self.coords_from_labels(labels)

    def decode(self, labels: Tensor, history: Tensor | None = None, history_mask: Tensor | None = None,
               num_steps: int | None = None, generator: torch.Generator | None = None) -> Tensor:
        """Labels (B, L, M) and the raw action executed before the chunk (B, D), or None when there is
        none (an episode's first chunk) -> raw chunk (B, H, D). `history_mask` (B,) marks per-row absence."""
        return self.decode_coords(self.labels_to_coords(labels), history, history_mask, num_steps, generator)

    # ------------------------------------------------------------------ what the AR policy asks of a kind
    # Fixed-length kinds ("baat", "bin") keep these defaults; a variable-length kind ("fast") overrides them.
    @property
    def is_fitted(self) -> bool:
        """Whether the tokenizer can encode (a kind fitted on data, like "fast", is not until then)."""
        return True

    def label_mask(self, labels: Tensor) -> Tensor | None:
        """(B, L) bool of the label slots the AR loss trains; None = all of them."""
        return None

    def decoding_constraint(self, batch: int, device, constrained: bool = True):
        """Per-generation state that restricts and ends AR decoding (FactorizedARTransformer.generate); None = none."""
        return

    def kind_metrics(self, labels: Tensor) -> dict:
        """The kind's own held-out metrics of these labels, merged into metrics.json."""
        return {}

    # ------------------------------------------------------------------ identity
    def fingerprint(self) -> str:
        """sha256 of the config (every field) and every tensor of the state dict: the cache key of offline labels."""
        h = hashlib.sha256()
        h.update(json.dumps(self.config.to_dict(), sort_keys=True, default=list).encode())
        for name, tensor in sorted(self.state_dict().items()):
            h.update(name.encode())
            h.update(tensor.detach().cpu().contiguous().numpy().tobytes())
        return h.hexdigest()[:16]

    # ------------------------------------------------------------------ persistence
    def save_pretrained(self, save_directory: str | Path, *, metrics: dict | None = None, **hub_kwargs) -> str | None:
        """`HubMixin.save_pretrained` (`push_to_hub=True, repo_id=...` uploads too), recording `metrics` (the
        held-out metrics: metrics.json and the model card) when given."""
        if metrics is not None:
            self.metrics = dict(metrics)
        return super().save_pretrained(save_directory, **hub_kwargs)

    def _save_pretrained(self, save_directory: Path) -> None:
        """Replace `save_directory` by the artifact atomically: written to a temp dir beside it, then renamed,
        so that a write that fails leaves the previous artifact, and no file of the previous one stays behind."""
        target = Path(save_directory)
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
        try:
            self._write_files(tmp)
            shutil.rmtree(target, ignore_errors=True)
            tmp.rename(target)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise

    def _write_files(self, directory: Path) -> None:
        """The artifact's files, into an empty `directory`; a kind with files of its own extends it."""
        cfg = self.config.to_dict()
        (directory / CONFIG_NAME).write_text(
            json.dumps({"type": ARTIFACT_TYPE, "format_version": FORMAT_VERSION, "config": cfg}, indent=2)
        )
        state = {k: v.detach().cpu().contiguous() for k, v in self.state_dict().items()}
        save_file(state, str(directory / WEIGHTS_NAME))
        norm = {
            "mode": self.config.normalization.value,
            "formula": "normalized = (action - loc) / scale",
            "loc": self.action_loc.tolist(),
            "scale": self.action_scale.tolist(),
        }
        if self.config.normalization != NormalizationMode.MEAN_STD:  # a range mapped onto [-1, 1]
            norm["low"] = (self.action_loc - self.action_scale).tolist()
            norm["high"] = (self.action_loc + self.action_scale).tolist()
        (directory / NORMALIZATION_NAME).write_text(json.dumps(norm, indent=2))
        (directory / METRICS_NAME).write_text(json.dumps(self.metrics, indent=2))
        (directory / CARD_NAME).write_text(self.model_card())

    def card_lines(self) -> list[str]:
        """The model card's bullets; a kind puts its prose before them and its own bullets after."""
        c = self.config
        return [f"- chunk: H={c.horizon} steps x D={c.action_dim} dims -> L={c.num_slots} slots x M={c.num_factors} factors"]

    def model_card(self) -> str:
        lines = [
            "---",
            "library_name: lerobot",
            f"tags: [lerobot, robotics, action-tokenizer, {self.kind}]",
            "---",
            f"# {self.card_title}",
            "",
            *self.card_lines(),
            f"- fingerprint `{self.fingerprint()}`",
            "",
            "## Held-out metrics",
            "",
            "```json",
            json.dumps(self.metrics, indent=2),
            "```",
            "",
        ]
        return "\n".join(lines)

    @classmethod
    def from_pretrained(
        cls,
        pretrained_name_or_path: str | Path,
        *,
        force_download: bool = False,
        token: str | bool | None = None,
        cache_dir: str | Path | None = None,
        local_files_only: bool = False,
        revision: str | None = None,
        map_location: str = "cpu",
    ) -> ActionTokenizer:
        """Load from a directory written by `save_pretrained` (no hub call), or from a hub repo id (the hub
        arguments are those of `HubMixin.from_pretrained` that huggingface_hub's `snapshot_download` takes).
        On `ActionTokenizer` it returns the artifact's kind; on a kind's class, an artifact of another kind
        is an error."""
        path = Path(pretrained_name_or_path)
        if not path.is_dir():
            path = _download(str(pretrained_name_or_path), revision=revision, cache_dir=cache_dir,
                             force_download=force_download, token=token, local_files_only=local_files_only)
        config_file = path / CONFIG_NAME
        weights_file = path / WEIGHTS_NAME
        for f in (config_file, weights_file):
            if not f.is_file():
                raise FileNotFoundError(f"Not a BAAT tokenizer directory: {path} has no {f.name}")
        config = _parse_config(config_file)
        klass = tokenizer_class(config)
        if not issubclass(klass, cls):
            raise ValueError(
                f"{path} holds a tokenizer of type {config.type!r}, not one {cls.__name__} loads "
                f"({cls.config_class.get_choice_name(cls.config_class)!r}); "
                "load any kind with lerobot_baat.tokenizer.base.ActionTokenizer.from_pretrained"
            )
        tokenizer = klass(config)
        state = load_file(str(weights_file), device=map_location)
        tokenizer.load_state_dict(state, strict=True)
        metrics_file = path / METRICS_NAME
        if metrics_file.is_file():
            tokenizer.metrics = json.loads(metrics_file.read_text())
        return tokenizer.eval()


def _download(repo_id: str, **hub_kwargs) -> Path:
    """The artifact's files of hub repo `repo_id` in the local cache (`snapshot_download`)."""
    from huggingface_hub import snapshot_download

    try:
        return Path(snapshot_download(repo_id, allow_patterns=["*.json", "*.safetensors", "*.md"], **hub_kwargs))
    except Exception as err:  # offline, unknown repo, malformed id
        raise FileNotFoundError(
            f"Cannot read a BAAT tokenizer from {repo_id!r}: it is not a local directory and the hub "
            f"download failed ({type(err).__name__}: {err})"
        ) from err
