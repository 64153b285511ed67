"""BAATTokenizer: the behaviour-aligned action tokenizer as one self-contained, shareable artifact.

It composes the chunk encoder and projection (eq. 1), FSQ, the alignment loss on Soft-DTW pairs (eq. 3)
and the history-conditioned decoder (eqs. 4-5) into the joint objective of eq. (6). It owns the action
normalization it was trained with: every public method takes and returns raw action units, so a saved
tokenizer can be used on its own or inside the BAAT policy without any other normalization of actions.
Normalization buffers, checks, encode/decode, fingerprint and the saved artifact are the shared
`ActionTokenizer`'s (base.py, which documents the layout on disk).
"""

from __future__ import annotations

import logging

import torch
from torch import Tensor, nn

from lerobot_baat.tokenizer.alignment import alignment_loss, select_alignment_pairs
from lerobot_baat.tokenizer.base import ActionTokenizer, normalization_from_actions, read_tokenizer_config
from lerobot_baat.tokenizer.config import BAATTokenizerConfig
from lerobot_baat.tokenizer.decoder import make_decoder
from lerobot_baat.tokenizer.encoder import ENCODER_BACKBONES
from lerobot_baat.tokenizer.fsq import FSQ

__all__ = ["BAATTokenizer", "drop_history", "normalization_from_actions", "read_tokenizer_config"]

logger = logging.getLogger(__name__)


def nested_keep(batch: int, num_slots: int, mode: str, device) -> Tensor:
    """Nested dropout's prefix lengths k (B,) int64 in [1, L]: "uniform" k ~ U{1..L}, "pow2" k uniform over
    the powers of two <= L, "none" k = L (every slot kept)."""
    if mode == "none":
        return torch.full((batch,), num_slots, dtype=torch.long, device=device)
    if mode == "uniform":
        return torch.randint(1, num_slots + 1, (batch,), device=device)
    if mode == "pow2":
        powers = 2 ** torch.arange(num_slots.bit_length(), device=device)
        return powers[torch.randint(len(powers), (batch,), device=device)]
    raise ValueError(f"nested_keep expects mode in ['none', 'uniform', 'pow2'], got {mode!r}")


def drop_history(history_mask: Tensor, p: float) -> Tensor:
    """History dropout: each present history is flagged absent with probability p (B,) bool."""
    if p <= 0.0:
        return history_mask
    return history_mask & (torch.rand(history_mask.shape, device=history_mask.device) >= p)


class BAATTokenizer(ActionTokenizer, config_class=BAATTokenizerConfig):
    """Action chunk (B, H, D) in raw units <-> FSQ labels (B, L, M).

    With `config.nested_dropout` other than "none" the decoder reads each slot as its coordinates and a
    presence flag, (B, L, M + 1) (`decoder_codes`): training keeps a random prefix of slots per chunk,
    decoding keeps all L or the first `num_present` (`decode_coords`)."""

    card_title = "BAAT action tokenizer"
    supports_prefix = True  # the decoder's sampler inpaints the prefix (ChunkDecoder.sample)

    def __init__(self, config: BAATTokenizerConfig, action_loc: Tensor | None = None, action_scale: Tensor | None = None):
        super().__init__(config, action_loc, action_scale)
        d = config.action_dim
        self.fsq = FSQ(config.fsq_levels)
        self.encoder = ENCODER_BACKBONES[config.backbone](
            action_dim=d,
            horizon=config.horizon,
            num_slots=config.num_slots,
            code_dim=config.num_factors,
            d_model=config.dim_model,
            n_layers=config.n_encoder_layers,
            n_heads=config.n_heads,
            dim_feedforward=config.ffn_dim,
            dropout=config.dropout,
            register_attention=config.register_attention,
        )
        self.decoder = make_decoder(
            kind=config.decoder,
            action_dim=d,
            horizon=config.horizon,
            num_slots=config.num_slots,
            code_dim=config.num_factors + int(self.slots_can_be_absent),
            d_model=config.dim_model,
            n_layers=config.n_decoder_layers,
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
            rec_loss=config.rec_loss,
        )

    # ------------------------------------------------------------------ encode / decode
    def quantize(self, actions_norm: Tensor) -> tuple[Tensor, Tensor]:
        """Normalized chunk (B, H, D) -> (z_q (B, L, M) straight-through coordinates, labels (B, L, M))."""
        return self.fsq(self.encoder(actions_norm))

    @property
    def slots_can_be_absent(self) -> bool:
        """Whether the decoder reads a presence flag per slot (trained with nested dropout)."""
        return self.config.nested_dropout != "none"

    def decoder_codes(self, z_q: Tensor, num_present: Tensor | int | None = None) -> Tensor:
        """What the decoder reads: z_q (B, L, M) with slots past `num_present` (B,) or int (None = all L)
        absent. Absent slots are zeros; with nested dropout a presence flag is appended, (B, L, M + 1), so
        that the decoder tells an absent slot from a code (the flag's weights act as OAT's mask token)."""
        if num_present is None and not self.slots_can_be_absent:
            return z_q
        b, L = z_q.shape[:2]
        k = torch.as_tensor(L if num_present is None else num_present, device=z_q.device).expand(b)
        if bool(((k < 1) | (k > L)).any()):
            raise ValueError(f"num_present must be in [1, L={L}], got {k.tolist()}")
        present = torch.arange(L, device=z_q.device)[None, :] < k[:, None]  # (B, L)
        codes = torch.where(present[..., None], z_q, torch.zeros_like(z_q))
        if self.slots_can_be_absent:
            codes = torch.cat([codes, present[..., None].to(z_q.dtype)], dim=-1)
        return codes

    def coords_from_labels(self, labels: Tensor) -> Tensor:
        """Labels (B, L, M) -> FSQ coordinates Z_q (B, L, M); out-of-range labels raise."""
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
        num_present: Tensor | int | None = None,
        prefix: Tensor | None = None,
        prefix_weights: Tensor | None = None,
    ) -> Tensor:
        """Coordinates (B, L, M) and raw history (B, D) -> raw chunk (B, H, D), deterministic by default.
        `num_present` (int or (B,)): decode from the first k slots only, the rest absent (a prefix of an
        ordered code; meaningful for a tokenizer trained with nested dropout). None = every slot.

        `prefix` (B, H, D) raw and `prefix_weights` (B, H) or (H,) in [0, 1]: real-time chunking, the
        decoder inpaints the prefix where its weight is > 0 (`ChunkDecoder.sample`), in normalized units."""
        b = z_q.shape[0]
        self.check_history(history, b)
        self.check_prefix(prefix, prefix_weights, b)
        hist, mask = self.history_inputs(history, b, z_q.device)
        if history_mask is not None and history is not None:
            mask = history_mask.to(torch.bool)
        prefix_norm = self.normalize_prefix(prefix, prefix_weights)
        weights = None if prefix_weights is None else prefix_weights.to(z_q.device).float()
        was_training = self.training
        if was_training:  # switching modes walks every module: a real cost at every control step
            self.eval()
        try:
            codes = self.decoder_codes(z_q.float(), num_present)
            out = self.decoder.sample(codes, hist, mask, num_steps=num_steps, generator=generator,
                                      prefix=prefix_norm, prefix_weights=weights)
        finally:
            if was_training:
                self.train(True)
        return self.unnormalize(out)

    def decode_prefix(self, labels: Tensor, num_present: Tensor | int, history: Tensor | None = None) -> Tensor:
        """Labels (B, L, M) -> raw chunk (B, H, D) decoded from the first `num_present` slots only."""
        return self.decode_coords(self.labels_to_coords(labels), history, num_present=num_present)

    # ------------------------------------------------------------------ training objective
    @torch.no_grad()
    def alignment_pairs(self, actions: Tensor, valid: Tensor | None = None, groups: Tensor | None = None) -> Tensor:
        """The alignment set P (K, 2) of a batch of raw chunks (B, H, D), as `compute_loss` selects it.

        It needs no gradient and reads only the batch and the fixed normalization, so a training loop may
        select it ahead of the gradient step, off the main thread, and pass it to `compute_loss(pairs=...)`.
        """
        return select_alignment_pairs(self.normalize(actions.float()), valid, groups, self.config)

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
        pairs: Tensor | None = None,
    ) -> tuple[Tensor, dict[str, float]]:
        """Joint objective, eq. (6): L_rec + lambda_align * L_align (+ optional continuity losses).

        Args (raw units):
            actions: (B, H, D) chunks; valid: (B, H) bool, False on padded steps.
            history: (B, D) the action before each chunk; history_mask: (B,) bool, False when absent.
            groups: (B,) pair-exclusion keys (episode or task index); task_index: (B,) for logging the
                fraction of selected pairs that cross tasks.
            next_actions / next_valid: (B, H, D) / (B, H) the chunk `overlap_shift` steps later (padded past the
                episode's end like LeRobot pads, next_valid False there), for the overlap loss: required when
                `overlap_weight` > 0.
            pairs: (K, 2) this batch's alignment set from `alignment_pairs(actions, valid, groups)`, when
                the caller selected it ahead (train.py does, on a worker thread); None selects it here.
        """
        cfg = self.config
        self.check_actions(actions)
        if cfg.overlap_weight > 0:
            if next_actions is None:
                raise ValueError(
                    f"BAATTokenizerConfig.overlap_weight={cfg.overlap_weight} needs next_actions (the chunk "
                    f"overlap_shift={cfg.overlap_shift} steps later) in compute_loss, got None"
                )
            self.check_actions(next_actions, "next_actions")
        a = self.normalize(actions.float())  # (B, H, D)
        hist = self.normalize(history.float())  # (B, D)
        hmask = drop_history(history_mask.to(torch.bool), cfg.history_dropout)
        z_q, labels = self.quantize(a)  # (B, L, M) each
        keep = nested_keep(a.shape[0], cfg.num_slots, cfg.nested_dropout, a.device) if self.slots_can_be_absent else None
        codes = self.decoder_codes(z_q, keep)  # (B, L, M) or, with nested dropout, (B, L, M + 1)
        pred, rec = self.decoder.training_prediction(a, codes, hist, hmask, valid)  # (B, H, D), scalar
        loss = rec
        stats: dict[str, float] = {"rec_loss": rec.item()}
        if cfg.alignment_enabled:
            if pairs is None:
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
        if cfg.overlap_weight > 0:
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
        pred_next, _ = self.decoder.training_prediction(nxt, self.decoder_codes(z_next), hist_next, ones, next_valid)
        overlap_valid = None if next_valid is None else next_valid[:, : a.shape[1] - s]
        diff = nn.functional.smooth_l1_loss(
            pred[:, s:], pred_next[:, : a.shape[1] - s], beta=self.config.smooth_l1_beta, reduction="none"
        )  # (B, H - S, D)
        if overlap_valid is None:
            return diff.mean()
        w = overlap_valid.unsqueeze(-1).expand_as(diff).float()
        return (diff * w).sum() / w.sum().clamp_min(1.0)

    # ------------------------------------------------------------------ model card
    def card_lines(self) -> list[str]:
        c = self.config
        return [
            "Behavior-Aligned Action Tokenization: an FSQ action tokenizer trained jointly with Soft-DTW",
            "behavioural alignment and a history-conditioned decoder. Load it with",
            "`lerobot_baat.BAATTokenizer.from_pretrained(<this repo or dir>)`, or train a BAAT policy on it",
            "with `lerobot-train --policy.type=baat --policy.tokenizer_path=<this repo or dir>`.",
            "",
            *super().card_lines(),
            f"- FSQ levels {list(c.fsq_levels)}; decoder `{c.decoder}` with history={c.use_history}",
            (f"- alignment: pairing `{c.pairing}`, weight {c.align_weight}, K={c.num_pairs}, gamma={c.soft_dtw_gamma}"
             if c.alignment_enabled else "- no behavioural alignment"),
            f"- width {c.dim_model}, encoder/decoder layers {c.n_encoder_layers}/{c.n_decoder_layers}",
        ]
