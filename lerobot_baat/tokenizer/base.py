"""ActionTokenizer: what every tokenizer kind shares (`BAATTokenizer`, tokenizer.py; `BinTokenizer`, bin_tokenizer.py;
`FastTokenizer`, fast_tokenizer.py).

A tokenizer maps a raw action chunk (B, H, D) to integer labels (B, L, M), label m of a slot in
[0, K_m) for the levels K = `config.fsq_levels`, and labels back to a raw chunk. This base owns what does
not depend on the kind: the per-dim action normalization buffers (`action_loc`, `action_scale`; every
public method takes and returns raw units), the input checks, `encode` / `decode` around the kind's
`quantize` / `labels_to_coords` / `decode_coords`, the fingerprint, and the artifact on disk or on the hub.

Saved layout (`save_pretrained(dir)`): `config.json` (every hyperparameter, `kind` among them),
`model.safetensors` (weights and normalization buffers), `normalization.json` (the same statistics,
readable), `metrics.json` (held-out metrics, when computed) and `README.md` (a model card).
`ActionTokenizer.from_pretrained` loads any kind (a config.json without `kind` is a "baat" tokenizer).
"""

from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file
from torch import Tensor, nn

from lerobot_baat.tokenizer.config import BAATTokenizerConfig
from lerobot_baat.tokenizer.decoder.functional import blend_prefix

CONFIG_NAME = "config.json"
WEIGHTS_NAME = "model.safetensors"
NORMALIZATION_NAME = "normalization.json"
METRICS_NAME = "metrics.json"
CARD_NAME = "README.md"
ARTIFACT_TYPE = "baat_tokenizer"
FORMAT_VERSION = 1

# kind -> tokenizer class, filled by `class X(ActionTokenizer, kind=...)` (lerobot_baat imports every kind).
TOKENIZER_CLASSES: dict[str, type[ActionTokenizer]] = {}


# The per-dim statistics each normalization reads, named as LeRobot's dataset stats name them.
NORMALIZATION_STATS = {"mean_std": ("mean", "std"), "min_max": ("min", "max"), "q01_q99": ("q01", "q99")}


def normalization_from_stats(stats: dict, mode: str, eps: float) -> tuple[Tensor, Tensor]:
    """Per-dim (loc, scale) so that (a - loc) / scale is z-scored ("mean_std") or maps the per-dim
    [min, max] ("min_max") or [1st, 99th] percentiles ("q01_q99") onto [-1, 1]; scale >= eps.
    `stats` maps the names of NORMALIZATION_STATS[mode] to per-dim values (LeRobot's stats of `action`)."""
    a, b = (torch.as_tensor(np.asarray(stats[k]), dtype=torch.float64).reshape(-1) for k in NORMALIZATION_STATS[mode])
    loc, scale = (a, b) if mode == "mean_std" else ((b + a) / 2, (b - a) / 2)
    return loc.float(), scale.clamp_min(eps).float()


def normalization_from_actions(actions: np.ndarray, mode: str, eps: float) -> tuple[Tensor, Tensor]:
    """`normalization_from_stats` of these actions (N, D)."""
    a = np.asarray(actions, dtype=np.float64)
    if mode == "mean_std":
        stats = {"mean": a.mean(axis=0), "std": a.std(axis=0)}
    elif mode == "min_max":
        stats = {"min": a.min(axis=0), "max": a.max(axis=0)}
    else:
        stats = dict(zip(NORMALIZATION_STATS[mode], np.quantile(a, [0.01, 0.99], axis=0), strict=True))
    return normalization_from_stats(stats, mode, eps)


def read_tokenizer_config(path_or_repo: str) -> BAATTokenizerConfig | None:
    """The config of a saved tokenizer (local dir or hub id), or None when it cannot be read."""
    path = Path(path_or_repo) / CONFIG_NAME
    if not path.is_file():
        try:
            from huggingface_hub import hf_hub_download

            path = Path(hf_hub_download(str(path_or_repo), CONFIG_NAME))
        except Exception:  # offline, unknown repo, malformed id: the caller decides
            return None
    return _parse_config(path)


def _parse_config(path: Path) -> BAATTokenizerConfig:
    meta = json.loads(path.read_text())
    if meta.get("type") != ARTIFACT_TYPE:
        raise ValueError(f"{path} is not a BAAT tokenizer config: expected type {ARTIFACT_TYPE!r}, got {meta.get('type')!r}")
    return BAATTokenizerConfig.from_dict(meta["config"])


def tokenizer_class(kind: str) -> type[ActionTokenizer]:
    if kind not in TOKENIZER_CLASSES:
        raise ValueError(f"BAATTokenizerConfig.kind={kind!r} has no tokenizer class; known kinds: {sorted(TOKENIZER_CLASSES)}")
    return TOKENIZER_CLASSES[kind]


def make_tokenizer(config: BAATTokenizerConfig, action_loc: Tensor | None = None, action_scale: Tensor | None = None) -> ActionTokenizer:
    """A fresh tokenizer of `config.kind` with these normalization statistics."""
    return tokenizer_class(config.kind)(config, action_loc, action_scale)


class ActionTokenizer(nn.Module):
    """Action chunk (B, H, D) in raw units <-> labels (B, L, M). Subclasses set `kind` and implement
    `quantize`, `coords_from_labels` and `decode_coords`."""

    kind: str = ""
    # The model card's title, tag and prose under it.
    card_title: str = ""
    # Whether `decode_coords` takes `prefix` / `prefix_weights` (real-time chunking: the decoded chunk's
    # first steps follow a given prefix, raw units). A kind that leaves it False cannot be steered, and the
    # policy's `supports_rtc()` says so.
    supports_prefix: bool = False
    # Whether each factor's labels index ordered values (FSQ levels, bin centres), so that a mean of their
    # coordinates under a label distribution is a coordinate too (`expected_coords`); False for BPE ids.
    ordinal_labels: bool = False

    def __init_subclass__(cls, kind: str | None = None, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        if kind is not None:
            cls.kind = kind
            TOKENIZER_CLASSES[kind] = cls

    def __init__(self, config: BAATTokenizerConfig, action_loc: Tensor | None = None, action_scale: Tensor | None = None):
        super().__init__()
        if config.action_dim is None:
            raise ValueError(f"{type(self).__name__} needs config.action_dim to be set (it comes from the dataset)")
        if config.kind != self.kind:
            raise ValueError(f"{type(self).__name__} is kind {self.kind!r}, got a config of kind {config.kind!r}")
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

    def decode_coords_differentiable(self, z_q: Tensor, history: Tensor | None = None,
                                     history_mask: Tensor | None = None) -> Tensor:
        """`decode_coords` with autograd in `z_q` (BAATConfig.action_loss_weight backpropagates through it);
        a kind whose decoding is not a differentiable function of its coordinates raises."""
        raise ValueError(f"tokenizer kind {self.kind!r} does not decode its coordinates differentiably "
                         "(BAATConfig.action_loss_weight > 0 needs a kind that does: 'baat', 'oat', 'bin')")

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

    def expected_coords(self, probs: Tensor) -> Tensor:
        """E_p[r(c)]: per-factor label distributions (B, L, M, K) (K >= every K_m, zero beyond K_m) -> the
        probability-weighted mean coordinates (B, L, M), instead of the coordinates r(argmax c) of the most
        likely labels. Only for `ordinal_labels` kinds."""
        if not self.ordinal_labels:
            raise ValueError(f"tokenizer kind {self.kind!r}: its labels are not ordered values, so they have no mean "
                             "coordinate (decoding='expected' needs a kind with ordinal labels: 'baat', 'oat', 'bin')")
        levels = torch.tensor(self.config.fsq_levels, device=probs.device)  # (M,) K_m
        _, n_slots, m, k = probs.shape
        if (n_slots, m) != (self.config.num_slots, len(levels)) or k < int(levels.max()):
            raise ValueError(f"probs must have shape (B, L={self.config.num_slots}, M={len(levels)}, K>={int(levels.max())}), "
                             f"got {tuple(probs.shape)}")
        grid = torch.arange(k, device=probs.device)[:, None, None].minimum(levels - 1)  # (K, 1, M)
        table = self.coords_from_labels(grid.expand(k, n_slots, m).contiguous())  # (K, L, M): r(label k)
        return torch.einsum("blmk,klm->blm", probs.float(), table.float())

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
        """sha256 of the fields the kind reads and every tensor of the state dict: the cache key of offline labels."""
        h = hashlib.sha256()
        h.update(json.dumps(self.config.identity_dict(), sort_keys=True, default=list).encode())
        for name, tensor in sorted(self.state_dict().items()):
            h.update(name.encode())
            h.update(tensor.detach().cpu().contiguous().numpy().tobytes())
        return h.hexdigest()[:16]

    # ------------------------------------------------------------------ persistence
    def save_pretrained(self, save_directory: str | Path, metrics: dict | None = None) -> Path:
        """Write the artifact atomically: a temp dir next to the target, renamed at the end."""
        target = Path(save_directory)
        target.parent.mkdir(parents=True, exist_ok=True)
        if metrics is not None:
            self.metrics = dict(metrics)
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
        try:
            self._write_files(tmp)
            if target.exists():
                shutil.rmtree(target)
            tmp.rename(target)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        return target

    def _write_files(self, directory: Path) -> None:
        cfg = self.config.to_dict()
        (directory / CONFIG_NAME).write_text(
            json.dumps({"type": ARTIFACT_TYPE, "format_version": FORMAT_VERSION, "config": cfg}, indent=2)
        )
        state = {k: v.detach().cpu().contiguous() for k, v in self.state_dict().items()}
        save_file(state, str(directory / WEIGHTS_NAME))
        norm = {
            "mode": self.config.normalization,
            "formula": "normalized = (action - loc) / scale",
            "loc": self.action_loc.tolist(),
            "scale": self.action_scale.tolist(),
        }
        if self.config.normalization != "mean_std":  # a range mapped onto [-1, 1]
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
        cls, pretrained_name_or_path: str | Path, revision: str | None = None, map_location: str = "cpu"
    ) -> ActionTokenizer:
        """Load from a directory written by `save_pretrained`, or from a hub repo id. On `ActionTokenizer`
        it returns the artifact's kind; on a kind's class, an artifact of another kind is an error."""
        path = Path(pretrained_name_or_path)
        if not path.is_dir():
            path = cls._download(str(pretrained_name_or_path), revision)
        config_file = path / CONFIG_NAME
        weights_file = path / WEIGHTS_NAME
        for f in (config_file, weights_file):
            if not f.is_file():
                raise FileNotFoundError(f"Not a BAAT tokenizer directory: {path} has no {f.name}")
        config = _parse_config(config_file)
        klass = tokenizer_class(config.kind)
        if not issubclass(klass, cls):
            raise ValueError(
                f"{path} holds a tokenizer of kind {config.kind!r}, not one {cls.__name__} loads ({cls.kind!r}); "
                "load any kind with lerobot_baat.tokenizer.base.ActionTokenizer.from_pretrained"
            )
        tokenizer = klass(config)
        state = load_file(str(weights_file), device=map_location)
        tokenizer.load_state_dict(state, strict=True)
        metrics_file = path / METRICS_NAME
        if metrics_file.is_file():
            tokenizer.metrics = json.loads(metrics_file.read_text())
        return tokenizer.eval()

    @staticmethod
    def _download(repo_id: str, revision: str | None) -> Path:
        from huggingface_hub import snapshot_download

        try:
            return Path(snapshot_download(repo_id, revision=revision, allow_patterns=["*.json", "*.safetensors", "*.md"]))
        except Exception as err:  # offline, unknown repo, malformed id
            raise FileNotFoundError(
                f"Cannot read a BAAT tokenizer from {repo_id!r}: it is not a local directory and the hub "
                f"download failed ({type(err).__name__}: {err})"
            ) from err

    def push_to_hub(self, repo_id: str, private: bool | None = None, token: str | None = None, commit_message: str | None = None) -> str:
        """Upload the artifact (config, weights, normalization, metrics, model card) to a hub model repo."""
        from huggingface_hub import HfApi

        api = HfApi(token=token)
        repo_id = api.create_repo(repo_id=repo_id, private=private, exist_ok=True).repo_id
        with tempfile.TemporaryDirectory() as tmp:
            self._write_files(Path(tmp))
            return api.upload_folder(
                repo_id=repo_id, folder_path=tmp, repo_type="model",
                commit_message=commit_message or f"Upload {self.card_title}",
            )
