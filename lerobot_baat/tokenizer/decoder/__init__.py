"""History-conditioned chunk decoder: quantized coordinates (and the previous action) -> action chunk.

BAAT paper, Sec. III-C (eqs. 4-6) and the decoder ablation (Sec. IV, "How does decoder choice affect
downstream control?"). The decoder models p(A_t | Z_q, a_{t-1}) and comes in three variants that share
one backbone (`ChunkDecoderBackbone`):

- "diffusion" (the paper's choice): DDPM forward corruption A~ = alpha_s A + sigma_s eps with the
  squared-cosine alpha-bar schedule (Nichol & Dhariwal 2021, arXiv 2102.09672), x0-prediction, and a
  deterministic DDIM sampler (Song et al. 2021, arXiv 2010.02502, eta = 0) started from x_T = 0.
- "flow": rectified flow / flow matching (Lipman et al. 2023, arXiv 2210.02747; Liu et al. 2023,
  arXiv 2209.03003), x_s = (1 - s) noise + s A with s in [0, 1] (s = 1 is clean), x0-prediction, Euler
  integration of the velocity derived from it.
- "transformer": one deterministic pass, queries are position embeddings only, no noise, no timestep.

Backbone: L condition tokens (z_q projected M -> d_model plus a slot position embedding) are attended to
by H query tokens (the current noisy chunk projected D -> d_model plus a step position embedding). A global
vector c = timestep embedding + history embedding drives FiLM (Perez et al. 2018, arXiv 1709.07871) after
the pre-norms of self-attention and MLP in every block. The output head gives r and the prediction is the
residual parameterisation of Sec. III-C, A^ = r + m * a_{t-1}, with m a fixed binary mask of "residual
dims" (the paper's arm joints); the other dims are absolute targets.

Written from the papers' definitions. The Euler loop is our own rather than
`lerobot.policies.common.flow_matching.euler_integrate`: importing that module imports all of
`lerobot.policies` (about 5 s), and it integrates in the reversed time convention (t = 1 is noise).

Notation: B batch, H horizon (chunk length), D action dim, L latent slots, M FSQ factors per slot.

Modules: `functional` (loss, schedule, embeddings), `backbones`, `base` (`ChunkDecoder`), one per variant
(`diffusion`, `flow`, `single_pass`); `make_decoder` builds one by kind.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

from lerobot_baat.tokenizer.config import DECODER_KINDS, REC_LOSSES
from lerobot_baat.tokenizer.decoder.backbones import (
    DECODER_BACKBONES,
    ChunkDecoderBackbone,
    DecoderBlock,
    GlobalConditioning,
    MLPDecoderBackbone,
)
from lerobot_baat.tokenizer.decoder.base import ChunkDecoder
from lerobot_baat.tokenizer.decoder.diffusion import DiffusionChunkDecoder
from lerobot_baat.tokenizer.decoder.flow import FlowChunkDecoder
from lerobot_baat.tokenizer.decoder.functional import (
    REDUCTIONS,
    cosine_alpha_bar,
    masked_reconstruction_loss,
    masked_smooth_l1,
    sinusoidal_embedding,
)
from lerobot_baat.tokenizer.decoder.single_pass import TransformerChunkDecoder

logger = logging.getLogger(__name__)

_DECODER_CLASSES: dict[str, type[ChunkDecoder]] = {
    cls.kind: cls for cls in (DiffusionChunkDecoder, FlowChunkDecoder, TransformerChunkDecoder)
}


def make_decoder(
    kind: str = "diffusion",
    *,
    action_dim: int,
    horizon: int,
    num_slots: int,
    code_dim: int,
    d_model: int = 256,
    n_layers: int = 4,
    n_heads: int = 8,
    dim_feedforward: int = 1024,
    dropout: float = 0.0,
    residual_dims: Sequence[int] = (),
    use_history: bool = True,
    num_train_timesteps: int = 100,
    num_inference_steps: int = 10,
    smooth_l1_beta: float = 0.1,
    code_only_fraction: float = 0.0,
    backbone: str = "attention",
    rec_loss: str = "smooth_l1",
) -> ChunkDecoder:
    """Build the decoder variant `kind`.

    Args:
        kind: "diffusion" (the paper's), "flow" or "transformer" (see the module docstring).
        action_dim: D. horizon: H, the chunk length. num_slots: L. code_dim: M, FSQ factors per slot.
        d_model, n_layers, n_heads, dim_feedforward, dropout: backbone size; d_model % n_heads == 0.
        residual_dims: action dims predicted as offsets from a_{t-1} (the paper's arm joints); the
            others are absolute. Ignored when use_history is False.
        use_history: condition on a_{t-1}; if False history arguments are accepted and ignored.
        num_train_timesteps: T of the discrete cosine schedule ("diffusion" only).
        num_inference_steps: default sampler steps ("diffusion": DDIM steps <= T; "flow": Euler steps).
        smooth_l1_beta: rho's quadratic-to-linear switch in eq. 5, in normalized action units (the paper
            gives none). On MetaWorld MT50, 1.0 halves the held-out MSE but the AR policy on those tokens
            succeeds less (docs/benchmarks.md): 0.1 stays the default.
        code_only_fraction: share of each training batch ("diffusion", "flow") put at the sampler's
            deterministic start (x = 0 at the pure-noise level) instead of a uniform noise level, so the
            code-only regime where decoding starts gets its share of the gradient. 0 = uniform levels.
        backbone: "attention" (H query tokens cross-attending to L slot tokens) or "mlp" (one token per
            chunk, residual FiLM MLP blocks; ~10x cheaper per step on a CPU).
        rec_loss: the reconstruction loss, "smooth_l1" (eq. 5) or "mse" (OAT's).
    """
    if kind not in _DECODER_CLASSES:
        raise ValueError(f"make_decoder expects kind in {DECODER_KINDS}, got kind={kind!r}")
    kwargs = {
        "action_dim": action_dim,
        "horizon": horizon,
        "num_slots": num_slots,
        "code_dim": code_dim,
        "d_model": d_model,
        "n_layers": n_layers,
        "n_heads": n_heads,
        "dim_feedforward": dim_feedforward,
        "dropout": dropout,
        "residual_dims": residual_dims,
        "use_history": use_history,
        "num_inference_steps": num_inference_steps,
        "smooth_l1_beta": smooth_l1_beta,
        "code_only_fraction": code_only_fraction,
        "backbone": backbone,
        "rec_loss": rec_loss,
    }
    if kind == "diffusion":
        kwargs["num_train_timesteps"] = num_train_timesteps
    decoder = _DECODER_CLASSES[kind](**kwargs)
    logger.debug("built %s decoder with %d parameters", kind, sum(p.numel() for p in decoder.parameters()))
    return decoder


__all__ = [
    "DECODER_BACKBONES",
    "DECODER_KINDS",
    "REC_LOSSES",
    "REDUCTIONS",
    "ChunkDecoder",
    "ChunkDecoderBackbone",
    "DecoderBlock",
    "DiffusionChunkDecoder",
    "FlowChunkDecoder",
    "GlobalConditioning",
    "MLPDecoderBackbone",
    "TransformerChunkDecoder",
    "cosine_alpha_bar",
    "make_decoder",
    "masked_reconstruction_loss",
    "masked_smooth_l1",
    "sinusoidal_embedding",
]
