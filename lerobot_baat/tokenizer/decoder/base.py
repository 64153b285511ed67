"""`ChunkDecoder`: what the three decoder variants share (validation, history handling, the residual
anchor, the eq. 5 loss, the code-only share of training)."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import Tensor, nn

from lerobot_baat.tokenizer.config import REC_LOSSES
from lerobot_baat.tokenizer.decoder.backbones import DECODER_BACKBONES
from lerobot_baat.tokenizer.decoder.functional import (
    REDUCTIONS,
    _rand,
    _randn,
    _shape,
    masked_reconstruction_loss,
    without_onednn,
)


class ChunkDecoder(nn.Module):
    """Base class: validation, history handling, the residual anchor and the eq. 5 loss.

    Subclasses define the corruption used in training (`corrupt`) and the sampler (`_sample`).
    `history` is the normalized previous executed action a_{t-1} (B, D); `history_mask` (B,) bool says
    where it is present (False at an episode's first frame). `history=None` means absent for all;
    `history_mask=None` with a history means present for all. Absent rows are never read (they may hold
    anything, NaN included) and count as zeros in the anchor.
    """

    kind: str = ""
    noisy_input: bool = True
    timestep_conditioned: bool = True

    def __init__(
        self,
        *,
        action_dim: int,
        horizon: int,
        num_slots: int,
        code_dim: int,
        d_model: int,
        n_layers: int,
        n_heads: int,
        dim_feedforward: int,
        dropout: float,
        residual_dims: Sequence[int],
        use_history: bool,
        num_inference_steps: int,
        smooth_l1_beta: float,
        code_only_fraction: float = 0.0,
        backbone: str = "attention",
        rec_loss: str = "smooth_l1",
    ):
        # Defaults and argument docs live in `make_decoder`, the one public constructor.
        super().__init__()
        for name, value in (
            ("action_dim", action_dim),
            ("horizon", horizon),
            ("num_slots", num_slots),
            ("code_dim", code_dim),
            ("d_model", d_model),
            ("n_layers", n_layers),
            ("n_heads", n_heads),
            ("dim_feedforward", dim_feedforward),
            ("num_inference_steps", num_inference_steps),
        ):
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"ChunkDecoder expects {name} to be an integer >= 1, got {name}={value!r}")
        if d_model % n_heads:
            raise ValueError(
                f"ChunkDecoder expects d_model divisible by n_heads, got d_model={d_model} n_heads={n_heads}"
            )
        if not 0.0 <= dropout < 1.0:
            raise ValueError(f"ChunkDecoder expects dropout in [0, 1), got dropout={dropout}")
        if not smooth_l1_beta > 0:
            raise ValueError(f"ChunkDecoder expects smooth_l1_beta > 0, got smooth_l1_beta={smooth_l1_beta}")
        if rec_loss not in REC_LOSSES:
            raise ValueError(f"ChunkDecoder expects rec_loss in {list(REC_LOSSES)}, got rec_loss={rec_loss!r}")
        if backbone not in DECODER_BACKBONES:
            raise ValueError(f"ChunkDecoder expects backbone in {list(DECODER_BACKBONES)}, got backbone={backbone!r}")
        if not 0.0 <= code_only_fraction <= 1.0:
            raise ValueError(
                f"ChunkDecoder expects code_only_fraction in [0, 1], got code_only_fraction={code_only_fraction}"
            )
        residual_dims = [int(d) for d in residual_dims]
        if len(set(residual_dims)) != len(residual_dims) or any(
            not 0 <= d < action_dim for d in residual_dims
        ):
            raise ValueError(
                f"ChunkDecoder expects residual_dims to be distinct indices in [0, action_dim={action_dim}), "
                f"got residual_dims={residual_dims}"
            )
        self.action_dim = action_dim
        self.horizon = horizon
        self.num_slots = num_slots
        self.code_dim = code_dim
        self.use_history = use_history
        self.residual_dims = residual_dims
        self.num_inference_steps = num_inference_steps
        self.smooth_l1_beta = smooth_l1_beta
        self.rec_loss = rec_loss
        self.code_only_fraction = float(code_only_fraction)
        mask = torch.zeros(action_dim)
        mask[residual_dims] = 1.0
        # Derived from `residual_dims` (a constructor argument), so not saved in checkpoints.
        self.register_buffer("residual_mask", mask, persistent=False)  # (D,)
        self.backbone = DECODER_BACKBONES[backbone](
            action_dim,
            horizon,
            num_slots,
            code_dim,
            d_model,
            n_layers,
            n_heads,
            dim_feedforward,
            dropout,
            use_history=use_history,
            noisy_input=self.noisy_input,
            timestep_conditioned=self.timestep_conditioned,
        )

    # ----- the single network call ---------------------------------------------------------------------

    def predict_clean(
        self,
        x_t: Tensor | None,
        t: Tensor | None,
        z_q: Tensor,
        history: Tensor | None = None,
        history_mask: Tensor | None = None,
    ) -> Tensor:
        """One network call: the clean-chunk prediction A^ = r + m * a_{t-1}, (B, H, D).

        Args:
            x_t: (B, H, D) the current noisy chunk (ignored by "transformer", may be None there).
            t: (B,) noise index in the variant's own units: the integer diffusion step in [0, T) for
                "diffusion", s in [0, 1] (1 = clean) for "flow"; ignored by "transformer".
            z_q, history, history_mask: as in `compute_loss`. Inputs are not validated here; the public
                `compute_loss` and `sample` do that once per call.
        """
        history, history_mask = self._resolve_history(history, history_mask, z_q)
        level = self._noise_level(t) if self.timestep_conditioned else None
        r = self.backbone(x_t if self.noisy_input else None, level, z_q, history, history_mask)  # (B, H, D)
        if history is None or not self.residual_dims:  # the anchor is zero
            return r
        return r + self.residual_mask * history[:, None, :]  # anchor broadcast over H

    def _resolve_history(
        self, history: Tensor | None, history_mask: Tensor | None, z_q: Tensor
    ) -> tuple[Tensor | None, Tensor | None]:
        """-> (history (B, D) with zeros where absent, history_mask (B,) bool), or (None, None) when it is
        absent everywhere or unused (the backbone then conditions on its "no history" embedding alone)."""
        b = z_q.shape[0]
        if not self.use_history or history is None:
            return None, None
        if history_mask is None:
            history_mask = torch.ones(b, dtype=torch.bool, device=z_q.device)
        history = torch.where(history_mask[:, None], history, torch.zeros_like(history))
        return history.to(z_q.dtype), history_mask

    def _noise_level(self, t: Tensor) -> Tensor:
        """Variant units -> (B,) level in [0, 1], 1 = pure noise, for the timestep embedding."""
        raise NotImplementedError

    # ----- training ------------------------------------------------------------------------------------

    def compute_loss(
        self,
        actions: Tensor,
        z_q: Tensor,
        history: Tensor | None = None,
        history_mask: Tensor | None = None,
        valid_mask: Tensor | None = None,
        reduction: str = "mean",
        generator: torch.Generator | None = None,
    ) -> Tensor:
        """Eq. 5 at one uniformly sampled noise level per sample.

        Args:
            actions: (B, H, D) normalized clean chunk A.
            z_q: (B, L, M) quantized coordinates (gradients flow back to the encoder through them).
            history: (B, D) normalized a_{t-1} or None; history_mask: (B,) bool or None (see class doc).
            valid_mask: (B, H) or (B, H, D) bool, True = valid (e.g. ~action_is_pad), or None. Invalid
                elements are replaced by 0 before corruption, so they influence neither the noisy input
                nor the loss.
            reduction: "mean" -> scalar; "none" -> (B,) per-sample losses.
            generator: optional torch.Generator for the noise level and the noise.
        """
        return self.training_prediction(
            actions, z_q, history, history_mask, valid_mask, reduction=reduction, generator=generator
        )[1]

    def training_prediction(
        self,
        actions: Tensor,
        z_q: Tensor,
        history: Tensor | None = None,
        history_mask: Tensor | None = None,
        valid_mask: Tensor | None = None,
        reduction: str = "mean",
        generator: torch.Generator | None = None,
    ) -> tuple[Tensor, Tensor]:
        """`compute_loss` that also returns the clean-chunk prediction (B, H, D) it was computed on, for
        auxiliary losses on the same prediction (the tokenizer's boundary and overlap losses)."""
        valid = self._validate(z_q, history, history_mask, actions=actions, valid_mask=valid_mask)
        if reduction not in REDUCTIONS:
            raise ValueError(f"compute_loss expects reduction in {REDUCTIONS}, got reduction={reduction!r}")
        clean = actions if valid is None else torch.where(valid, actions, torch.zeros_like(actions))
        x_t, t = self.corrupt(clean, generator)
        pred = self.predict_clean(x_t, t, z_q, history, history_mask)  # (B, H, D)
        return pred, masked_reconstruction_loss(pred, clean, valid, self.rec_loss, self.smooth_l1_beta, reduction)

    def corrupt(
        self, clean: Tensor, generator: torch.Generator | None = None
    ) -> tuple[Tensor | None, Tensor | None]:
        """The forward process at a uniformly sampled noise level: (B, H, D) clean chunk -> (x_t, t).

        x_t is (B, H, D) and t (B,) in the units `predict_clean` takes; (None, None) for "transformer".
        A `code_only_fraction` of the rows is put at the sampler's deterministic start instead
        (`code_only_start`): the input deterministic decoding sees first, where the chunk must come
        from z_q and a_{t-1} alone.
        """
        x_t, t = self._corrupt_uniform(clean, generator)
        if self.code_only_fraction <= 0.0:
            return x_t, t
        start_x, start_t = self.code_only_start(clean.shape[0], clean)
        pick = _rand(clean.shape[0], generator, clean) < self.code_only_fraction  # (B,)
        x_t = torch.where(pick[:, None, None], start_x, x_t)
        return x_t, torch.where(pick, start_t.to(t.dtype), t)

    def _corrupt_uniform(self, clean: Tensor, generator: torch.Generator | None) -> tuple[Tensor, Tensor]:
        raise NotImplementedError

    def code_only_start(self, batch: int, like: Tensor) -> tuple[Tensor, Tensor]:
        """(x, t) where deterministic sampling starts: x = 0 (B, H, D) at the pure-noise level (B,)."""
        raise NotImplementedError

    # ----- inference -----------------------------------------------------------------------------------

    @torch.no_grad()
    def sample(
        self,
        z_q: Tensor,
        history: Tensor | None = None,
        history_mask: Tensor | None = None,
        num_steps: int | None = None,
        generator: torch.Generator | None = None,
        prefix: Tensor | None = None,
        prefix_weights: Tensor | None = None,
    ) -> Tensor:
        """Decode (B, L, M) coordinates to a (B, H, D) normalized chunk (inference; no autograd).

        Deterministic: starts from x = 0 unless a `generator` is given, in which case from Gaussian noise
        drawn with it (same seed, same output). `num_steps` overrides `num_inference_steps`. Runs in the
        module's current mode: call `.eval()` first when dropout > 0.

        Real-time chunking (inpainting): `prefix` (B, H, D), normalized, with `prefix_weights` (B, H) or
        (H,) in [0, 1] (both or neither). At every sampler step the clean-chunk estimate is replaced by
        w * prefix + (1 - w) * estimate (`blend_prefix`) before the sampler's update, so the next noisy
        input carries the prefix noised to the next level with the sampler's own noise, and the network
        sees it; the returned chunk is the last blended estimate (weight-1 rows are the prefix exactly,
        weight-0 rows are decoded, and they may still differ from the un-steered chunk because the
        network saw the prefix). The single-pass decoder has no sampler: its one prediction is blended.
        All weights 0, or prefix None, is the un-steered decoding bit for bit.
        """
        self._validate(z_q, history, history_mask)
        weights = self._validate_prefix(z_q, prefix, prefix_weights)
        num_steps = self.num_inference_steps if num_steps is None else num_steps
        self._check_num_steps(num_steps)
        if history_mask is not None and not bool(history_mask.any()):
            # No row has a history (an episode's first chunk): skip the history network, whose output would
            # be discarded. Validation above synchronizes already, so the check costs no extra wait.
            history, history_mask = None, None
        if weights is not None:  # rows of weight 0 are never read: zero them (lerp of NaN by 0 is NaN)
            prefix = torch.where(weights[:, :, None] > 0, prefix, torch.zeros_like(prefix)).to(z_q.dtype)
        with without_onednn(z_q.device):
            return self._sample(z_q, history, history_mask, num_steps, generator, prefix, weights)

    def _sample(self, z_q, history, history_mask, num_steps, generator, prefix=None, weights=None) -> Tensor:
        """The sampler; `prefix` (B, H, D) and `weights` (B, H) are both None or both given (validated)."""
        raise NotImplementedError

    def _validate_prefix(self, z_q: Tensor, prefix: Tensor | None, weights: Tensor | None) -> Tensor | None:
        """-> weights (B, H) float, or None when there is no prefix; ValueError naming the argument."""
        if prefix is None and weights is None:
            return None
        if prefix is None or weights is None:
            raise ValueError("ChunkDecoder.sample expects prefix and prefix_weights together (both or neither)")
        b, hd = z_q.shape[0], (self.horizon, self.action_dim)
        if not isinstance(prefix, Tensor) or tuple(prefix.shape) != (b, *hd):
            raise ValueError(
                f"ChunkDecoder expects prefix of shape (B={b}, H={hd[0]}, D={hd[1]}), got {_shape(prefix)}"
            )
        if not isinstance(weights, Tensor) or tuple(weights.shape) not in ((hd[0],), (b, hd[0])):
            raise ValueError(
                f"ChunkDecoder expects prefix_weights of shape (H={hd[0]},) or (B={b}, H={hd[0]}), "
                f"got {_shape(weights)}"
            )
        if not weights.is_floating_point() or not bool(((weights >= 0) & (weights <= 1)).all()):
            raise ValueError("ChunkDecoder expects prefix_weights to be floats in [0, 1]")
        weights = weights.to(z_q.device).expand(b, hd[0])
        read = prefix[weights > 0]
        if not prefix.is_floating_point() or not torch.isfinite(read).all():
            raise ValueError("ChunkDecoder expects prefix to be finite floats where its weight is > 0")
        return weights.to(z_q.dtype)

    def _check_num_steps(self, num_steps: int) -> None:
        if not isinstance(num_steps, int) or isinstance(num_steps, bool) or num_steps < 1:
            raise ValueError(f"sample expects num_steps to be an integer >= 1, got num_steps={num_steps!r}")

    def _initial_sample(self, z_q: Tensor, generator: torch.Generator | None) -> Tensor:
        """x at the noise end: zeros (deterministic decoding) or seeded N(0, I) noise, (B, H, D)."""
        shape = (z_q.shape[0], self.horizon, self.action_dim)
        if generator is None:
            return z_q.new_zeros(shape)
        return _randn(shape, generator, z_q)

    # ----- validation ----------------------------------------------------------------------------------

    def _validate(
        self,
        z_q: Tensor,
        history: Tensor | None,
        history_mask: Tensor | None,
        actions: Tensor | None = None,
        valid_mask: Tensor | None = None,
    ) -> Tensor | None:
        """Raise ValueError naming the argument on bad shapes, dtypes or non-finite values.

        Returns valid_mask broadcast to (B, H, D), or None.
        """
        lm = (self.num_slots, self.code_dim)
        if not isinstance(z_q, Tensor) or z_q.dim() != 3 or tuple(z_q.shape[1:]) != lm:
            raise ValueError(
                f"ChunkDecoder expects z_q of shape (B, L={lm[0]}, M={lm[1]}), got {_shape(z_q)}"
            )
        if not z_q.is_floating_point() or not torch.isfinite(z_q).all():
            raise ValueError(
                f"ChunkDecoder expects z_q to be finite floats, got dtype {z_q.dtype} with NaN/inf"
            )
        b = z_q.shape[0]
        if history_mask is not None:
            if not isinstance(history_mask, Tensor) or tuple(history_mask.shape) != (b,):
                raise ValueError(
                    f"ChunkDecoder expects history_mask of shape (B={b},), got {_shape(history_mask)}"
                )
            if history_mask.dtype != torch.bool:
                raise ValueError(f"ChunkDecoder expects history_mask of dtype bool, got {history_mask.dtype}")
            if history is None and bool(history_mask.any()):
                raise ValueError("ChunkDecoder got history_mask with True entries but history=None")
        if history is not None:
            if not isinstance(history, Tensor) or tuple(history.shape) != (b, self.action_dim):
                raise ValueError(
                    f"ChunkDecoder expects history of shape (B={b}, D={self.action_dim}), "
                    f"got {_shape(history)}"
                )
            finite = torch.isfinite(history).all(-1)  # (B,)
            present_finite = finite if history_mask is None else finite | ~history_mask
            if not history.is_floating_point() or not present_finite.all():
                raise ValueError(
                    f"ChunkDecoder expects history to be finite floats where present, "
                    f"got dtype {history.dtype} with NaN/inf"
                )
        if actions is None:
            return None
        hd = (self.horizon, self.action_dim)
        if not isinstance(actions, Tensor) or actions.dim() != 3 or tuple(actions.shape) != (b, *hd):
            raise ValueError(
                f"ChunkDecoder expects actions of shape (B={b}, H={hd[0]}, D={hd[1]}), got {_shape(actions)}"
            )
        valid = None
        if valid_mask is not None:
            if not isinstance(valid_mask, Tensor) or tuple(valid_mask.shape) not in ((b, hd[0]), (b, *hd)):
                raise ValueError(
                    f"ChunkDecoder expects valid_mask of shape (B={b}, H={hd[0]}) or (B={b}, H={hd[0]}, "
                    f"D={hd[1]}), got {_shape(valid_mask)}"
                )
            if valid_mask.dtype != torch.bool:
                raise ValueError(f"ChunkDecoder expects valid_mask of dtype bool, got {valid_mask.dtype}")
            valid = valid_mask if valid_mask.dim() == 3 else valid_mask[:, :, None].expand(-1, -1, hd[1])
        checked = actions if valid is None else actions[valid]
        if not actions.is_floating_point() or not torch.isfinite(checked).all():
            raise ValueError(
                f"ChunkDecoder expects actions to be finite floats where valid, got dtype {actions.dtype} "
                "with NaN/inf"
            )
        return valid

