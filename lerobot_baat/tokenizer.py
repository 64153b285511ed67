"""BAATTokenizer: the behaviour-aligned action tokenizer as one self-contained, shareable artifact.

It composes the chunk encoder and projection (eq. 1), FSQ, the alignment loss on Soft-DTW pairs (eq. 3)
and the history-conditioned decoder (eqs. 4-5) into the joint objective of eq. (6). It owns the action
normalization it was trained with: every public method takes and returns raw action units, so a saved
tokenizer can be used on its own or inside the BAAT policy without any other normalization of actions.

Saved layout (`save_pretrained(dir)`): `config.json` (every hyperparameter), `model.safetensors`
(weights and normalization buffers), `normalization.json` (the same statistics, readable),
`metrics.json` (held-out metrics, when computed) and `README.md` (a model card).
"""

from __future__ import annotations

import hashlib
import json
import logging
import shutil
import tempfile
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file
from torch import Tensor, nn

from lerobot_baat.alignment import alignment_loss, select_alignment_pairs
from lerobot_baat.decoder import make_decoder
from lerobot_baat.encoder import ENCODER_BACKBONES
from lerobot_baat.fsq import FSQ
from lerobot_baat.tokenizer_config import BAATTokenizerConfig

logger = logging.getLogger(__name__)

CONFIG_NAME = "config.json"
WEIGHTS_NAME = "model.safetensors"
NORMALIZATION_NAME = "normalization.json"
METRICS_NAME = "metrics.json"
CARD_NAME = "README.md"
ARTIFACT_TYPE = "baat_tokenizer"
FORMAT_VERSION = 1


def normalization_from_actions(actions: np.ndarray, mode: str, eps: float) -> tuple[Tensor, Tensor]:
    """Per-dim (loc, scale) so that (a - loc) / scale is z-scored ("mean_std") or in [-1, 1] ("min_max")."""
    a = np.asarray(actions, dtype=np.float64)
    if mode == "mean_std":
        loc, scale = a.mean(axis=0), a.std(axis=0)
    else:
        lo, hi = a.min(axis=0), a.max(axis=0)
        loc, scale = (hi + lo) / 2, (hi - lo) / 2
    scale = np.maximum(scale, eps)
    return torch.tensor(loc, dtype=torch.float32), torch.tensor(scale, dtype=torch.float32)


def drop_history(history_mask: Tensor, p: float) -> Tensor:
    """History dropout: each present history is flagged absent with probability p (B,) bool."""
    if p <= 0.0:
        return history_mask
    return history_mask & (torch.rand(history_mask.shape, device=history_mask.device) >= p)


def read_tokenizer_config(path_or_repo: str) -> BAATTokenizerConfig | None:
    """The config of a saved tokenizer (local dir or hub id), or None when it cannot be read."""
    path = Path(path_or_repo) / CONFIG_NAME
    if not path.is_file():
        try:
            from huggingface_hub import hf_hub_download

            path = Path(hf_hub_download(str(path_or_repo), CONFIG_NAME))
        except Exception:  # offline, unknown repo, malformed id: the caller decides
            return None
    meta = json.loads(path.read_text())
    if meta.get("type") != ARTIFACT_TYPE:
        raise ValueError(f"{path} is not a BAAT tokenizer config: expected type {ARTIFACT_TYPE!r}, got {meta.get('type')!r}")
    return BAATTokenizerConfig.from_dict(meta["config"])


class BAATTokenizer(nn.Module):
    """Action chunk (B, H, D) in raw units <-> FSQ labels (B, L, M)."""

    def __init__(self, config: BAATTokenizerConfig, action_loc: Tensor | None = None, action_scale: Tensor | None = None):
        super().__init__()
        if config.action_dim is None:
            raise ValueError("BAATTokenizer needs config.action_dim to be set (it comes from the dataset)")
        self.config = config
        d = config.action_dim
        self.fsq = FSQ(config.fsq_levels)
        self.encoder = ENCODER_BACKBONES[config.backbone](
            action_dim=d,
            horizon=config.horizon,
            num_slots=config.num_slots,
            code_dim=config.num_factors,
            d_model=config.d_model,
            n_layers=config.encoder_layers,
            n_heads=config.n_heads,
            dim_feedforward=config.ffn_dim,
            dropout=config.dropout,
        )
        self.decoder = make_decoder(
            kind=config.decoder,
            action_dim=d,
            horizon=config.horizon,
            num_slots=config.num_slots,
            code_dim=config.num_factors,
            d_model=config.d_model,
            n_layers=config.decoder_layers,
            n_heads=config.n_heads,
            dim_feedforward=config.ffn_dim,
            dropout=config.dropout,
            residual_dims=config.resolved_residual_dims(),
            use_history=config.use_history,
            num_train_timesteps=config.num_train_timesteps,
            num_inference_steps=config.num_inference_steps,
            smooth_l1_beta=config.smooth_l1_beta,
            code_only_fraction=config.code_only_fraction,
            backbone=config.backbone,
        )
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
        self._fingerprint: str | None = None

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
        """Normalized chunk (B, H, D) -> (z_q (B, L, M) straight-through coordinates, labels (B, L, M))."""
        return self.fsq(self.encoder(actions_norm))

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
        """Labels (B, L, M) -> FSQ coordinates Z_q (B, L, M); out-of-range labels raise."""
        expected = (self.config.num_slots, self.config.num_factors)
        if labels.ndim != 3 or tuple(labels.shape[1:]) != expected:
            raise ValueError(f"labels must have shape (B, L, M)=(B, {expected[0]}, {expected[1]}), got {tuple(labels.shape)}")
        return self.fsq.labels_to_coords(labels)

    def history_inputs(self, history: Tensor | None, batch: int, device) -> tuple[Tensor, Tensor]:
        """Raw history (B, D) or None -> (normalized history (B, D), presence mask (B,))."""
        if history is None:
            return torch.zeros(batch, self.config.action_dim, device=device), torch.zeros(batch, dtype=torch.bool, device=device)
        return self.normalize(history.float()), torch.ones(batch, dtype=torch.bool, device=device)

    @torch.no_grad()
    def decode_coords(
        self,
        z_q: Tensor,
        history: Tensor | None = None,
        history_mask: Tensor | None = None,
        num_steps: int | None = None,
        generator: torch.Generator | None = None,
    ) -> Tensor:
        """Coordinates (B, L, M) and raw history (B, D) -> raw chunk (B, H, D), deterministic by default."""
        b = z_q.shape[0]
        self.check_history(history, b)
        hist, mask = self.history_inputs(history, b, z_q.device)
        if history_mask is not None and history is not None:
            mask = history_mask.to(torch.bool)
        was_training = self.training
        self.eval()
        try:
            out = self.decoder.sample(z_q.float(), hist, mask, num_steps=num_steps, generator=generator)
        finally:
            self.train(was_training)
        return self.unnormalize(out)

    def decode(
        self,
        labels: Tensor,
        history: Tensor | None = None,
        history_mask: Tensor | None = None,
        num_steps: int | None = None,
        generator: torch.Generator | None = None,
    ) -> Tensor:
        """Labels (B, L, M) and the raw action executed before the chunk (B, D), or None when there is
        none (an episode's first chunk) -> raw chunk (B, H, D). `history_mask` (B,) marks per-row absence."""
        return self.decode_coords(self.labels_to_coords(labels), history, history_mask, num_steps, generator)

    # ------------------------------------------------------------------ training objective
    def compute_loss(
        self,
        actions: Tensor,
        history: Tensor,
        history_mask: Tensor,
        valid: Tensor | None = None,
        groups: Tensor | None = None,
        task_index: Tensor | None = None,
        next_actions: Tensor | None = None,
        next_valid: Tensor | None = None,
    ) -> tuple[Tensor, dict[str, float]]:
        """Joint objective, eq. (6): L_rec + lambda_align * L_align (+ optional continuity losses).

        Args (raw units):
            actions: (B, H, D) chunks; valid: (B, H) bool, False on padded steps.
            history: (B, D) the action before each chunk; history_mask: (B,) bool, False when absent.
            groups: (B,) pair-exclusion keys (episode or task index); task_index: (B,) for logging the
                fraction of selected pairs that cross tasks.
            next_actions / next_valid: the chunk `overlap_shift` steps later, for the overlap loss.
        """
        cfg = self.config
        self.check_actions(actions)
        a = self.normalize(actions.float())  # (B, H, D)
        hist = self.normalize(history.float())  # (B, D)
        hmask = drop_history(history_mask.to(torch.bool), cfg.history_dropout)
        z_q, labels = self.quantize(a)  # (B, L, M) each
        pred, rec = self.decoder.training_prediction(a, z_q, hist, hmask, valid)  # (B, H, D), scalar
        loss = rec
        stats: dict[str, float] = {"rec_loss": rec.item()}
        if cfg.alignment_enabled:
            pairs = select_alignment_pairs(a, valid, groups, cfg)  # (K, 2)
            align = alignment_loss(z_q, pairs)
            loss = loss + cfg.align_weight * align
            stats["align_loss"] = align.item()
            stats["num_pairs"] = float(pairs.shape[0])
            if task_index is not None and pairs.numel():
                stats["cross_task_pair_frac"] = (task_index[pairs[:, 0]] != task_index[pairs[:, 1]]).float().mean().item()
        if cfg.boundary_weight > 0:
            boundary = self._boundary_loss(pred, a, hist, hmask)
            loss = loss + cfg.boundary_weight * boundary
            stats["boundary_loss"] = boundary.item()
        if cfg.overlap_weight > 0 and next_actions is not None:
            overlap = self._overlap_loss(pred, a, next_actions, next_valid)
            loss = loss + cfg.overlap_weight * overlap
            stats["overlap_loss"] = overlap.item()
        stats["loss"] = loss.item()
        with torch.no_grad():
            for m, k in enumerate(cfg.fsq_levels):
                stats[f"usage_f{m}"] = labels[..., m].unique().numel() / k
        return loss, stats

    def _boundary_loss(self, pred: Tensor, a: Tensor, hist: Tensor, hmask: Tensor) -> Tensor:
        """Smooth-L1 between the predicted and the true first increment a_t - a_{t-1} (history present)."""
        if not hmask.any():
            return pred.sum() * 0.0
        pred_step = pred[hmask, 0] - hist[hmask]  # (B', D)
        true_step = a[hmask, 0] - hist[hmask]
        return nn.functional.smooth_l1_loss(pred_step, true_step, beta=self.config.smooth_l1_beta)

    def _overlap_loss(self, pred: Tensor, a: Tensor, next_actions: Tensor, next_valid: Tensor | None) -> Tensor:
        """Reconstructions of chunk t and chunk t+S agree on their H - S overlapping steps."""
        s = self.config.overlap_shift
        nxt = self.normalize(next_actions.float())  # (B, H, D)
        z_next, _ = self.quantize(nxt)
        hist_next = a[:, s - 1]  # the action before chunk t+S lies inside chunk t
        ones = torch.ones(a.shape[0], dtype=torch.bool, device=a.device)
        pred_next, _ = self.decoder.training_prediction(nxt, z_next, hist_next, ones, next_valid)
        overlap_valid = None if next_valid is None else next_valid[:, : a.shape[1] - s]
        diff = nn.functional.smooth_l1_loss(
            pred[:, s:], pred_next[:, : a.shape[1] - s], beta=self.config.smooth_l1_beta, reduction="none"
        )  # (B, H - S, D)
        if overlap_valid is None:
            return diff.mean()
        w = overlap_valid.unsqueeze(-1).expand_as(diff).float()
        return (diff * w).sum() / w.sum().clamp_min(1.0)

    # ------------------------------------------------------------------ identity
    def fingerprint(self) -> str:
        """sha256 of the config and every tensor of the state dict: the cache key of offline labels."""
        h = hashlib.sha256()
        h.update(json.dumps(self.config.to_dict(), sort_keys=True, default=list).encode())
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
        (directory / NORMALIZATION_NAME).write_text(
            json.dumps(
                {
                    "mode": self.config.normalization,
                    "formula": "normalized = (action - loc) / scale",
                    "loc": self.action_loc.tolist(),
                    "scale": self.action_scale.tolist(),
                },
                indent=2,
            )
        )
        (directory / METRICS_NAME).write_text(json.dumps(self.metrics, indent=2))
        (directory / CARD_NAME).write_text(self.model_card())

    def model_card(self) -> str:
        c = self.config
        lines = [
            "---",
            "library_name: lerobot",
            "tags: [lerobot, robotics, action-tokenizer, baat]",
            "---",
            "# BAAT action tokenizer",
            "",
            "Behavior-Aligned Action Tokenization: an FSQ action tokenizer trained jointly with Soft-DTW",
            "behavioural alignment and a history-conditioned decoder. Load it with",
            "`lerobot_baat.BAATTokenizer.from_pretrained(<this repo or dir>)`, or train a BAAT policy on it",
            "with `lerobot-train --policy.type=baat --policy.tokenizer_path=<this repo or dir>`.",
            "",
            f"- chunk: H={c.horizon} steps x D={c.action_dim} dims -> L={c.num_slots} slots x M={c.num_factors} factors",
            f"- FSQ levels {list(c.fsq_levels)}; decoder `{c.decoder}` with history={c.use_history}",
            f"- alignment: pairing `{c.pairing}`, weight {c.align_weight}, K={c.num_pairs}, gamma={c.soft_dtw_gamma}",
            f"- width {c.d_model}, encoder/decoder layers {c.encoder_layers}/{c.decoder_layers}",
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
    ) -> BAATTokenizer:
        """Load from a directory written by `save_pretrained`, or from a hub repo id."""
        path = Path(pretrained_name_or_path)
        if not path.is_dir():
            path = cls._download(str(pretrained_name_or_path), revision)
        config_file = path / CONFIG_NAME
        weights_file = path / WEIGHTS_NAME
        for f in (config_file, weights_file):
            if not f.is_file():
                raise FileNotFoundError(f"Not a BAAT tokenizer directory: {path} has no {f.name}")
        meta = json.loads(config_file.read_text())
        if meta.get("type") != ARTIFACT_TYPE:
            raise ValueError(
                f"{config_file} is not a BAAT tokenizer config: expected type {ARTIFACT_TYPE!r}, "
                f"got {meta.get('type')!r}"
            )
        config = BAATTokenizerConfig.from_dict(meta["config"])
        tokenizer = cls(config)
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
                commit_message=commit_message or "Upload BAAT tokenizer",
            )
