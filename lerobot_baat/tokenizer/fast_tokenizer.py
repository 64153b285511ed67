"""FastTokenizer: FAST action tokens (Pertsch et al. 2025, arXiv 2501.09747) under BAAT's AR policy (`type="fast"`).

Encoding a chunk (B, H, D), normalized per dim onto [-1, 1] by its 1st..99th percentiles (`QUANTILES`, the
shared normalization buffers; `normalization` may choose another):
1. an orthonormal DCT-II over the H steps of every dim (`scipy.fft.dct(axis=1, norm="ortho")`);
2. the coefficients times `scale` (default 10), rounded to integers, clipped to the range seen at fit
   time, and flattened row-major, frequency-major: the D lowest-frequency coefficients first;
3. BPE over that stream: each rounded value is one character, and merged tokens are runs of values. The
   BPE is `tokenizers`' trainer (`vocab_size` tokens, single values included), fitted offline by
   `lerobot-baat-train-tokenizer --tokenizer.type=fast` on every training chunk (no gradient step).

Labels for the factorized AR policy: L = `max_tokens` + 1 slots x M = 1 factor of `vocab_size` + 1
levels. A chunk's labels are its BPE ids, then the end token `END = vocab_size`, then END again up to
L ("end then pad", one id for both). Training ignores the slots after the first END (`label_mask`: the
first END is trained, so the policy learns where to stop; what follows it is not a target). A chunk of
more than `max_tokens` tokens (the fit counts them: `fit.share_above_cap`) keeps its first
`max_tokens` tokens: the highest-frequency coefficients are the ones cut.

Decoding labels: the BPE ids before the first END (all L when there is none) -> the coefficient stream ->
(H, D) -> divide by `scale` -> inverse DCT -> unnormalize. History is unused (checked, then ignored).
A sequence that does not give exactly H * D coefficients (too short or too long, or holding an id the BPE
never learned) is *malformed*: it is counted (`num_malformed` of `num_decoded`; `last_malformed` is the
(B,) mask of the latest decode) and decoded by the documented fallback: unknown ids are skipped and the
stream is truncated, or padded with zero coefficients, to H * D. The missing values are therefore the
highest frequencies, so a sequence cut short decodes to a low-pass version of the chunk, not to noise
(LeRobot's pi0-FAST returns a zero chunk instead). At run time the policy decodes under a constraint
(`decoding_constraint`, used by `FactorizedARTransformer.generate`): a token is allowed only when the
coefficient stream can still be completed to exactly H * D values within the remaining slots, and END only
when the stream is complete, so sampled sequences always decode (`BAATConfig.constrained_decoding`,
default True; False = free decoding, with the malformed sequences counted).

Error bound: rounding moves each scaled coefficient by at most 0.5, i.e. each coefficient by at most
0.5 / scale; the inverse DCT is orthonormal, so a chunk that is neither clipped nor truncated decodes
with a mean squared error of at most 0.25 / scale^2 in normalized units (2.5e-3 at 10), and about
1 / (12 scale^2) (8e-4) when the rounding errors are uniform (tests/test_fast_tokenizer.py).

Artifact: the BPE is a `tokenizers` JSON (`Tokenizer.to_str()`). It is kept as the bytes of the uint8
buffer `bpe_json` in model.safetensors (so the policy checkpoint, whose weights hold the tokenizer's, and
the fingerprint carry it), and written beside them as `fast_bpe.json`, the same bytes
(`tokenizers.Tokenizer.from_file` reads it). No pickle anywhere. `coeff_range` holds the rounded
coefficient range of the fit, which maps values to characters.

Why not LeRobot's `UniversalActionProcessor` (lerobot/policies/molmoact2/molmoact2_hf_model/action_tokenizer.py,
the same algorithm): importing it imports `lerobot.policies` and `transformers` (`PreTrainedTokenizerFast`,
`ProcessorMixin`) and the molmoact2 model module with its hub helpers. Here `transformers` is not even
installed, and importing `lerobot.policies` alone took 5.8 s (`python -X importtime`, 2-core
machine under load) against 0.4 s for `tokenizers` + `scipy.fft`. Its decode also asserts and returns a
zero chunk on any malformed sequence, it clips only below the fitted range, and it pickles nothing but
saves through `transformers`. So this module implements the same steps on `tokenizers` (imported only
when a FAST tokenizer is fitted or used) and `scipy.fft`.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from lerobot_baat.tokenizer.base import ActionTokenizer
from lerobot_baat.tokenizer.config import FastTokenizerConfig

logger = logging.getLogger(__name__)

BPE_NAME = "fast_bpe.json"
# Rounded coefficient value v is the character chr(CHAR_BASE + v - coeff_min): the CJK Unified Ideographs
# block, ordinary non-space characters that no tokenizer component treats specially.
CHAR_BASE = 0x4E00
MAX_ALPHABET = 0x9FFF - CHAR_BASE + 1


def _require_tokenizers():
    try:
        import tokenizers
    except ImportError as err:  # pragma: no cover - a packaging error
        raise ImportError("BAAT's kind 'fast' needs the `tokenizers` package: pip install 'tokenizers>=0.20'") from err
    return tokenizers


def values_to_text(values: np.ndarray, coeff_min: int) -> str:
    """Rounded coefficients (n,) int -> the BPE's input string, one character per value."""
    return (np.asarray(values, dtype=np.int64) - coeff_min + CHAR_BASE).astype("<u4").tobytes().decode("utf-32-le")


def text_to_values(text: str, coeff_min: int) -> np.ndarray:
    """Inverse of `values_to_text`."""
    return np.frombuffer(text.encode("utf-32-le"), dtype="<u4").astype(np.int64) + (coeff_min - CHAR_BASE)


def dct_coefficients(actions_norm: np.ndarray, scale: float) -> np.ndarray:
    """Normalized chunks (B, H, D) -> rounded, scaled DCT coefficients (B, H, D) int64 (row k = frequency k)."""
    from scipy.fft import dct

    return np.rint(dct(np.asarray(actions_norm, dtype=np.float64), axis=1, norm="ortho") * scale).astype(np.int64)


def feasibility_table(lengths: np.ndarray, num_slots: int, num_values: int) -> np.ndarray:
    """G (num_slots + 1, num_values + 1) bool: G[s, r] = r more coefficients can be emitted exactly, followed
    by the end token, within s more slots, with tokens of these lengths (>= 1)."""
    g = np.zeros((num_slots + 1, num_values + 1), dtype=bool)
    g[1:, 0] = True  # nothing left to emit: the end token needs one slot
    lengths = sorted({int(n) for n in lengths if 1 <= n <= num_values})
    for s in range(1, num_slots + 1):
        for n in lengths:
            g[s, n:] |= g[s - 1, : num_values + 1 - n]
    return g


class FastDecodingConstraint:
    """The state of one `FactorizedARTransformer.generate` call over FAST labels (M = 1).

    `allowed(slot)` gives, per row, the labels the sampler may pick at this slot: with `constrained`, a
    token only if the coefficients emitted so far plus its own can still be completed to exactly H * D
    within the slots left, END only once they are complete, and END again after an END. Without it,
    every label is allowed (free decoding; malformed sequences are counted when decoded). `update`
    records the picked labels; `done` is True once every row has emitted END, and the remaining slots
    are then filled with `pad_label` (generation stops early in both modes).
    """

    def __init__(self, token_len: Tensor, end_id: int, feasible: Tensor, num_values: int, batch: int,
                 constrained: bool):
        self.token_len = token_len  # (K,) long: coefficients per label, -1 for END and unknown ids
        self.end_id = end_id
        self.pad_label = end_id
        self.feasible = feasible  # (L + 1, N + 1) bool
        self.num_values = num_values
        self.num_slots = feasible.shape[0] - 1
        self.constrained = constrained
        device = token_len.device
        self.remaining = torch.full((batch,), num_values, dtype=torch.long, device=device)
        self.ended = torch.zeros(batch, dtype=torch.bool, device=device)

    def allowed(self, slot: int) -> list[Tensor] | None:
        """(B, K) bool of the labels allowed at `slot`, in a list of M = 1 tensors; None = any."""
        if not self.constrained:
            return None
        left = self.num_slots - slot - 1  # slots after this one
        after = self.remaining[:, None] - self.token_len[None, :]  # (B, K) coefficients still due after a token
        ok = (self.token_len[None, :] >= 1) & (after >= 0)
        ok &= self.feasible[left][after.clamp(0, self.num_values)] if left >= 0 else torch.zeros_like(ok)
        ok[:, self.end_id] = self.remaining == 0
        ok[self.ended] = False
        ok[self.ended, self.end_id] = True
        return [ok]

    def update(self, labels: Tensor) -> None:
        """labels: (B, M = 1), the labels just picked."""
        lab = labels[:, 0]
        is_end = lab == self.end_id
        emitted = self.token_len[lab].clamp(min=0)
        self.remaining = torch.where(self.ended | is_end, self.remaining, self.remaining - emitted)
        self.ended = self.ended | is_end

    @property
    def done(self) -> bool:
        return bool(self.ended.all())


class FastTokenizer(ActionTokenizer, config_class=FastTokenizerConfig):
    """Action chunk (B, H, D) in raw units <-> FAST labels (B, max_tokens + 1, 1): BPE ids, then END."""

    card_title = "FAST action tokenizer"
    supports_prefix = True  # the inverse DCT's chunk is blended with the prefix (real-time chunking)

    def __init__(self, config: FastTokenizerConfig, action_loc: Tensor | None = None, action_scale: Tensor | None = None):
        super().__init__(config, action_loc, action_scale)
        self.scale = config.scale
        self.vocab_size = config.vocab_size
        self.end_id = config.vocab_size  # also the padding after it
        self.num_values = config.horizon * config.action_dim  # H * D coefficients per chunk
        # The fitted BPE (tokenizers JSON, utf-8) and the rounded coefficient range [min, max] of the fit.
        self.register_buffer("bpe_json", torch.zeros(0, dtype=torch.uint8))
        self.register_buffer("coeff_range", torch.zeros(2, dtype=torch.long))
        self._bpe = None  # tokenizers.Tokenizer, rebuilt from bpe_json
        self._token_values: list[np.ndarray] = []  # id -> its coefficient values
        self._token_len = np.zeros(0, dtype=np.int64)  # (vocab_size + 1,) values per id; -1: END / unknown
        self._feasible: Tensor | None = None
        self.fit_stats: dict = {}
        # Counters (not state): decodes and malformed decodes, encodes truncated at the cap, clipped values.
        self.num_decoded = 0
        self.num_malformed = 0
        self.last_malformed: Tensor | None = None
        self.num_encoded = 0
        self.num_truncated = 0
        self.num_clipped = 0
        self._warned_malformed = False

    # ------------------------------------------------------------------ the BPE
    @property
    def is_fitted(self) -> bool:
        return self._bpe is not None

    @property
    def coeff_min(self) -> int:
        return int(self.coeff_range[0])

    @property
    def coeff_max(self) -> int:
        return int(self.coeff_range[1])

    def set_bpe(self, bpe_json: str, coeff_min: int, coeff_max: int) -> None:
        """Install a fitted BPE (tokenizers JSON) and the coefficient range it was fitted on."""
        data = torch.frombuffer(bytearray(bpe_json.encode("utf-8")), dtype=torch.uint8)
        self.bpe_json = data.to(self.bpe_json.device)
        self.coeff_range = torch.tensor([coeff_min, coeff_max], dtype=torch.long, device=self.coeff_range.device)
        self._rebuild()

    def _rebuild(self) -> None:
        """Parse `bpe_json` into the BPE and the id -> values table (no-op while unfitted)."""
        self._feasible = None
        if self.bpe_json.numel() == 0:
            self._bpe, self._token_values, self._token_len = None, [], np.zeros(0, dtype=np.int64)
            return
        tokenizers = _require_tokenizers()
        bpe = tokenizers.Tokenizer.from_str(bytes(self.bpe_json.cpu().numpy()).decode("utf-8"))
        vocab = bpe.get_vocab()
        if max(vocab.values()) >= self.vocab_size:
            raise ValueError(
                f"The fitted BPE has ids up to {max(vocab.values())}, beyond vocab_size={self.vocab_size}"
            )
        lo = self.coeff_min
        values: list[np.ndarray] = [np.zeros(0, dtype=np.int64)] * (self.vocab_size + 1)
        length = np.full(self.vocab_size + 1, -1, dtype=np.int64)
        for text, i in vocab.items():
            values[i] = text_to_values(text, lo)
            length[i] = len(values[i])
        self._bpe, self._token_values, self._token_len = bpe, values, length

    def _require_fitted(self) -> None:
        if self._bpe is None:
            raise ValueError(
                "This FAST tokenizer has no BPE yet: fit it with `lerobot-baat-train-tokenizer --tokenizer.type=fast` "
                "(or FastTokenizer.fit) and load the artifact (ActionTokenizer.from_pretrained, --policy.tokenizer_path)"
            )

    def _load_from_state_dict(self, state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys, error_msgs):
        # bpe_json's length is the fitted BPE's: take the stored one's shape, then parse it.
        key = prefix + "bpe_json"
        if key in state_dict:
            self.bpe_json = torch.zeros_like(state_dict[key], dtype=torch.uint8, device=self.bpe_json.device)
        super()._load_from_state_dict(state_dict, prefix, local_metadata, strict, missing_keys, unexpected_keys, error_msgs)
        if key in state_dict:
            self._rebuild()

    @classmethod
    def fit(cls, config: FastTokenizerConfig, chunks: np.ndarray, action_loc: Tensor, action_scale: Tensor) -> FastTokenizer:
        """Fit the BPE (and, when `max_tokens` is None, the cap) on raw training chunks (N, H, D).

        The coefficient alphabet is every rounded value between the fit's min and max; `fit_stats` records
        the token counts of the training chunks and the share above the cap."""
        tokenizers = _require_tokenizers()
        from tokenizers import models, trainers

        t0 = time.perf_counter()
        chunks = np.asarray(chunks, dtype=np.float32)
        h, d = config.horizon, config.action_dim
        if chunks.ndim != 3 or chunks.shape[1:] != (h, d) or len(chunks) == 0:
            raise ValueError(f"FAST fit chunks must have shape (N>=1, H={h}, D={d}), got {chunks.shape}")
        loc, scale = (torch.as_tensor(x, dtype=torch.float32).numpy() for x in (action_loc, action_scale))
        coeffs = dct_coefficients((chunks - loc) / scale, config.scale).reshape(len(chunks), -1)  # (N, H*D)
        lo, hi = int(coeffs.min()), int(coeffs.max())
        alphabet = hi - lo + 1
        if alphabet > min(config.vocab_size, MAX_ALPHABET):
            raise ValueError(
                f"FastTokenizerConfig.vocab_size must cover every rounded DCT coefficient of the training chunks: "
                f"expected >= {alphabet} (values {lo}..{hi} at scale={config.scale}; at most {MAX_ALPHABET}), "
                f"got {config.vocab_size}; raise vocab_size or lower scale"
            )
        texts = [values_to_text(row, lo) for row in coeffs]
        bpe = tokenizers.Tokenizer(models.BPE())
        trainer = trainers.BpeTrainer(
            vocab_size=config.vocab_size, min_frequency=2, special_tokens=[], show_progress=False,
            initial_alphabet=[chr(CHAR_BASE + i) for i in range(alphabet)],
        )
        bpe.train_from_iterator(texts, trainer=trainer, length=len(texts))
        counts = np.array([len(e.ids) for e in bpe.encode_batch(texts)], dtype=np.int64)
        cap = config.max_tokens
        if cap is None:
            cap = max(1, math.ceil(np.quantile(counts, config.max_tokens_quantile)))
        fitted = dataclasses.replace(config, max_tokens=cap)
        tok = cls(fitted, action_loc, action_scale)
        tok.set_bpe(bpe.to_str(), lo, hi)
        if not bool(tok._feasibility()[fitted.num_slots, tok.num_values]):
            raise ValueError(
                f"FastTokenizerConfig.max_tokens={cap} is too small: no sequence of at most {cap} tokens of this BPE "
                f"holds H*D={tok.num_values} coefficients"
            )
        tok.fit_stats = {
            "num_chunks": len(chunks),
            "coeff_min": lo, "coeff_max": hi, "alphabet_size": alphabet,
            "vocab_learned": int(bpe.get_vocab_size()),
            "max_tokens": cap,
            "max_tokens_source": "max_tokens" if config.max_tokens is not None
            else f"quantile {config.max_tokens_quantile:g} of the training chunks",
            "tokens_per_chunk": token_count_summary(counts),
            "share_above_cap": float((counts > cap).mean()),
            "num_above_cap": int((counts > cap).sum()),
            "coefficients_per_chunk": tok.num_values,
            "fit_seconds": time.perf_counter() - t0,
        }
        logger.info("FAST fit: %s", tok.fit_stats)
        return tok

    # ------------------------------------------------------------------ encode
    def quantize(self, actions_norm: Tensor) -> tuple[Tensor, Tensor]:
        """Normalized chunk (B, H, D) -> (rounded scaled DCT coefficients (B, H, D) float, after clipping to the
        fitted range; labels (B, L, 1) int64: BPE ids, END, END...)."""
        self._require_fitted()
        coeffs = dct_coefficients(actions_norm.detach().cpu().double().numpy(), self.scale)  # (B, H, D)
        clipped = np.clip(coeffs, self.coeff_min, self.coeff_max)
        self.num_clipped += int((clipped != coeffs).sum())
        encodings = self._bpe.encode_batch([values_to_text(row.reshape(-1), self.coeff_min) for row in clipped])
        cap = self.config.max_tokens
        labels = torch.full((len(clipped), cap + 1, 1), self.end_id, dtype=torch.long)
        for b, enc in enumerate(encodings):
            ids = enc.ids[:cap]
            self.num_truncated += len(enc.ids) > cap
            labels[b, : len(ids), 0] = torch.tensor(ids, dtype=torch.long)
        self.num_encoded += len(clipped)
        device = actions_norm.device
        return torch.from_numpy(clipped).to(device=device, dtype=torch.float32), labels.to(device)

    # ------------------------------------------------------------------ decode
    def check_labels(self, labels: Tensor) -> None:
        if labels.dtype.is_floating_point or labels.dtype == torch.bool:
            raise ValueError(f"FAST labels must be an integer tensor, got dtype {labels.dtype}")
        if labels.numel() and (int(labels.min()) < 0 or int(labels.max()) > self.end_id):
            raise ValueError(
                f"FAST label out of range: expected values in [0, vocab_size={self.vocab_size}] "
                f"({self.end_id} = end token), got min={int(labels.min())} max={int(labels.max())}"
            )

    def values_from_labels(self, labels: Tensor) -> tuple[np.ndarray, np.ndarray]:
        """Labels (B, L, 1) -> (rounded scaled coefficients (B, H, D) int64, malformed (B,) bool), by the fallback:
        ids before the first END, unknown ids skipped, the stream truncated or zero-padded to H * D."""
        self._require_fitted()
        self.check_labels(labels)
        rows = labels[..., 0].detach().cpu().numpy()
        n = self.num_values
        out = np.zeros((len(rows), n), dtype=np.int64)
        malformed = np.zeros(len(rows), dtype=bool)
        for b, row in enumerate(rows):
            end = np.flatnonzero(row == self.end_id)
            ids = row[: end[0]] if len(end) else row
            unknown = self._token_len[ids] < 0
            parts = [self._token_values[i] for i in ids[~unknown]]
            stream = np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)
            malformed[b] = bool(unknown.any()) or len(stream) != n
            out[b, : min(n, len(stream))] = stream[:n]
        return out.reshape(len(rows), self.config.horizon, self.config.action_dim), malformed

    def coords_from_labels(self, labels: Tensor) -> Tensor:
        """Labels (B, L, 1) -> rounded scaled DCT coefficients (B, H, D); malformed sequences are counted
        (`num_malformed`, `last_malformed`) and decoded by the fallback (module docstring)."""
        values, malformed = self.values_from_labels(labels)
        self.num_decoded += len(malformed)
        self.num_malformed += int(malformed.sum())
        self.last_malformed = torch.from_numpy(malformed)
        if malformed.any() and not self._warned_malformed:
            logger.warning(
                "FAST: %d of %d label sequences do not decode to H*D=%d coefficients; decoded with the missing "
                "coefficients at zero (extra ones dropped). Further ones are counted in tokenizer.num_malformed",
                int(malformed.sum()), len(malformed), self.num_values,
            )
            self._warned_malformed = True
        return torch.from_numpy(values).to(device=self.action_loc.device, dtype=torch.float32)

    @torch.no_grad()
    def decode_coords(self, z_q: Tensor, history: Tensor | None = None, history_mask: Tensor | None = None,
                      num_steps: int | None = None, generator: torch.Generator | None = None,
                      prefix: Tensor | None = None, prefix_weights: Tensor | None = None) -> Tensor:
        """Rounded scaled DCT coefficients (B, H, D) -> raw chunk (B, H, D). History, num_steps and generator
        are unused. `prefix` / `prefix_weights` (real-time chunking): the inverse DCT is one deterministic
        pass, so its chunk is blended with the prefix per step (`blend_prefix_once`), as for `bin`."""
        from scipy.fft import idct

        self.check_history(history, z_q.shape[0])
        self.check_prefix(prefix, prefix_weights, z_q.shape[0])
        x = idct(z_q.detach().cpu().double().numpy() / self.scale, axis=1, norm="ortho")
        out = torch.from_numpy(x).to(device=self.action_loc.device, dtype=torch.float32)
        return self.unnormalize(self.blend_prefix_once(out, prefix, prefix_weights))

    def decode_with_mask(self, labels: Tensor, history: Tensor | None = None) -> tuple[Tensor, Tensor]:
        """Labels -> (raw chunk (B, H, D), malformed (B,) bool)."""
        chunk = self.decode(labels, history)
        return chunk, self.last_malformed

    # ------------------------------------------------------------------ what the AR policy asks of a kind
    def label_mask(self, labels: Tensor) -> Tensor:
        """(B, L, 1) labels -> (B, L) bool, the slots the AR loss trains: up to and including the first END."""
        is_end = labels[..., 0] == self.end_id
        return (is_end.long().cumsum(dim=1) - is_end.long()) == 0

    def token_counts(self, labels: Tensor) -> Tensor:
        """(B, L, 1) labels -> (B,) BPE tokens before the first END."""
        return (self.label_mask(labels).long().sum(dim=1) - (labels[..., 0] == self.end_id).any(dim=1).long())

    def _feasibility(self) -> Tensor:
        if self._feasible is None:
            self._require_fitted()
            g = feasibility_table(self._token_len[self._token_len > 0], self.config.num_slots, self.num_values)
            self._feasible = torch.from_numpy(g)
        return self._feasible

    def decoding_constraint(self, batch: int, device: torch.device | str, constrained: bool = True) -> FastDecodingConstraint:
        """The state of one AR generation of `batch` sequences (see `FastDecodingConstraint`)."""
        return FastDecodingConstraint(
            torch.from_numpy(self._token_len).to(device), self.end_id, self._feasibility().to(device),
            self.num_values, batch, constrained,
        )

    def kind_metrics(self, labels: Tensor) -> dict:
        """Held-out token counts and malformed decodes of these labels (metrics.json "fast"), with the fit's."""
        counts = self.token_counts(labels).numpy()
        _, malformed = self.values_from_labels(labels)
        return {"fast": {
            "tokens_per_chunk": token_count_summary(counts),
            "slots": self.config.num_slots,
            "share_at_cap": float((counts >= self.config.max_tokens).mean()) if len(counts) else 0.0,
            "malformed_decodes": int(malformed.sum()),
            "malformed_rate": float(malformed.mean()) if len(malformed) else 0.0,
            "fit": self.fit_stats or self.metrics.get("fast", {}).get("fit", {}),
        }}

    # ------------------------------------------------------------------ artifact
    def _write_files(self, directory: Path) -> None:
        super()._write_files(directory)
        if self.is_fitted:
            (directory / BPE_NAME).write_bytes(bytes(self.bpe_json.cpu().numpy()))

    def card_lines(self) -> list[str]:
        c = self.config
        fit = self.fit_stats or self.metrics.get("fast", {}).get("fit", {})
        tpc = fit.get("tokens_per_chunk", {})
        lines = [
            "FAST (Pertsch et al. 2025): a per-dim DCT over the chunk, scaled and rounded, then BPE over the",
            "coefficient stream; the AR policy predicts the BPE ids, then an end token. Load it with",
            "`lerobot_baat.tokenizer.base.ActionTokenizer.from_pretrained(<this repo or dir>)`, or train a",
            "BAAT policy on it with `lerobot-train --policy.type=baat --policy.tokenizer_path=<this repo or dir>`.",
            "",
            *super().card_lines(),
            (f"- DCT scale {c.scale:g}, BPE vocabulary {c.vocab_size} (+ the end token {self.end_id}), at most "
             f"{c.max_tokens} tokens per chunk; the BPE is `{BPE_NAME}` (tokenizers JSON)"),
            f"- `{c.normalization.value}` normalization (normalization.json)",
        ]
        if tpc:
            lines.append(
                f"- training chunks: {tpc['mean']:.1f} tokens on average (p99 {tpc['p99']:g}, max {tpc['max']:g}); "
                f"{100 * fit['share_above_cap']:.2f} percent above the cap"
            )
        return lines


def token_count_summary(counts: np.ndarray) -> dict:
    counts = np.asarray(counts, dtype=np.float64)
    if len(counts) == 0:
        return {"mean": 0.0, "p50": 0.0, "p99": 0.0, "max": 0.0}
    return {"mean": float(counts.mean()), "p50": float(np.percentile(counts, 50)),
            "p99": float(np.percentile(counts, 99)), "max": float(counts.max())}
