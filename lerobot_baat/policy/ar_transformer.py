"""Factorized autoregressive transformer over FSQ latent slots (BAAT paper, Sec. III-D, eq. 8).

A decoder-only transformer reads a sequence [prefix tokens, slot tokens]:

- prefix tokens: P observation/task conditioning embeddings (B, P, d_model), plus a learned prefix
  position embedding. They attend to each other freely and never to slot tokens.
- slot tokens: L tokens. The input of slot l is a learned BOS embedding for l = 0 and, for l > 0, the
  sum of the M per-factor label embeddings of slot l - 1 (teacher forcing in training, the model's own
  samples at generation), plus a learned slot position embedding. Slot token l attends to the whole
  prefix and to slot tokens <= l.

The output at slot token l predicts the M FSQ factors of slot l in parallel with one K_m-class linear
head per factor, i.e. p(c_l^(m) | C^{<l}, o, g) of eq. (8). Training uses the factorized NLL averaged
over the L * M factor labels, or over the slots a `mask` keeps (variable-length labels such as FAST's,
whose slots after the end token are padding).

Generation uses a key/value cache: the first pass processes the prefix and BOS, then one slot token per
step. The cached and uncached paths run the same blocks with the same attention code; only the rows of
the boolean mask and the source of the keys/values differ (a step's single new slot token, whose mask row is
all True, runs without one). Generation applies the M heads as one stacked matmul (`_stacked_heads`). An optional `constraint` (a tokenizer's
`decoding_constraint`, e.g. `FastDecodingConstraint`) restricts the labels each slot may take
(`allowed(slot)` -> M (B, K_m) bool masks or None), is told the labels picked (`update(labels)`), and ends
generation early once `done`, filling the remaining slots with its `pad_label`.
"""

from __future__ import annotations

import logging
import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

logger = logging.getLogger(__name__)


def ordinal_soft_targets(labels: Tensor, num_levels: int, std: float) -> Tensor:
    """HL-Gauss targets over ordered levels (Imani & White 2018; Farebrother et al. 2024, "Stop Regressing").

    The target of label c is the mass that N(c, std^2) (in level units) puts on each level's unit-wide bin
    [j - 1/2, j + 1/2], renormalized over the K levels (the tails beyond the end bins are dropped), so that a
    prediction one level off costs less than one three levels off.

    Args:
        labels: (...) integer labels in [0, K).
        num_levels: K.
        std: > 0, in levels.
    Returns:
        (..., K) float32 probabilities.
    """
    edges = torch.arange(num_levels + 1, device=labels.device, dtype=torch.float32) - 0.5  # (K + 1,)
    cdf = 0.5 * (1.0 + torch.erf((edges - labels[..., None].float()) / (std * math.sqrt(2.0))))  # (..., K + 1)
    mass = cdf[..., 1:] - cdf[..., :-1]  # (..., K)
    return mass / mass.sum(-1, keepdim=True)


class KVCache:
    """Per-layer key/value buffers of the tokens processed so far (one generation call).

    Buffers are allocated on the first `update` of each layer with the dtype/device of its keys, sized
    for `max_len` tokens; `length` counts the tokens already written by all layers.
    """

    def __init__(self, n_layers: int, max_len: int):
        self.max_len = max_len
        self.length = 0
        self._k: list[Tensor | None] = [None] * n_layers
        self._v: list[Tensor | None] = [None] * n_layers

    def update(self, layer: int, k: Tensor, v: Tensor) -> tuple[Tensor, Tensor]:
        """Append k, v (B, h, T, dh) of `layer` at position `length`; return all keys/values so far.

        Returns:
            k_all, v_all: (B, h, length + T, dh).
        """
        t = k.shape[2]
        end = self.length + t
        if end > self.max_len:
            raise ValueError(f"KVCache overflow: expected at most max_len={self.max_len} tokens, got {end}")
        if self._k[layer] is None:
            b, h, _, dh = k.shape
            self._k[layer] = k.new_empty(b, h, self.max_len, dh)
            self._v[layer] = v.new_empty(b, h, self.max_len, dh)
        k_buf, v_buf = self._k[layer], self._v[layer]
        k_buf[:, :, self.length : end] = k
        v_buf[:, :, self.length : end] = v
        return k_buf[:, :, :end], v_buf[:, :, :end]

    def advance(self, t: int) -> None:
        """Mark t more tokens as processed (call once after all layers have been updated)."""
        self.length += t


class SelfAttention(nn.Module):
    """Multi-head self-attention with an explicit boolean mask and an optional KV cache."""

    def __init__(self, d_model: int, n_heads: int, dropout: float):
        super().__init__()
        self.n_heads = n_heads
        self.head_dim = d_model // n_heads
        self.dropout = dropout
        self.qkv = nn.Linear(d_model, 3 * d_model)
        self.proj = nn.Linear(d_model, d_model)

    def forward(self, x: Tensor, mask: Tensor, cache: KVCache | None = None, layer: int = 0) -> Tensor:
        """
        Args:
            x: (B, T, d) the tokens being processed.
            mask: (T, S) bool, True where query row t may attend to key column s; S = T without a cache,
                S = cache.length + T with one.
            cache: keys/values of earlier tokens; this call's keys/values are appended to it.
        Returns:
            (B, T, d)
        """
        b, t, d = x.shape
        q, k, v = self.qkv(x).view(b, t, 3, self.n_heads, self.head_dim).permute(2, 0, 3, 1, 4)
        # q, k, v: (B, h, T, dh)
        if cache is not None:
            k, v = cache.update(layer, k, v)  # (B, h, S, dh)
        y = F.scaled_dot_product_attention(
            q, k, v, attn_mask=mask, dropout_p=self.dropout if self.training else 0.0
        )  # (B, h, T, dh)
        y = y.transpose(1, 2).reshape(b, t, d)  # (B, T, d)
        return self.proj(y)


class TransformerBlock(nn.Module):
    """Pre-LN block: x + Attn(LN(x)), then x + FFN(LN(x)) with a GELU feed-forward."""

    def __init__(self, d_model: int, n_heads: int, dim_feedforward: int, dropout: float):
        super().__init__()
        self.ln1 = nn.LayerNorm(d_model)
        self.attn = SelfAttention(d_model, n_heads, dropout)
        self.ln2 = nn.LayerNorm(d_model)
        self.ff = nn.Sequential(
            nn.Linear(d_model, dim_feedforward),
            nn.GELU(),
            nn.Linear(dim_feedforward, d_model),
        )
        self.drop1 = nn.Dropout(dropout)
        self.drop2 = nn.Dropout(dropout)

    def forward(self, x: Tensor, mask: Tensor, cache: KVCache | None = None, layer: int = 0) -> Tensor:
        x = x + self.drop1(self.attn(self.ln1(x), mask, cache, layer))
        return x + self.drop2(self.ff(self.ln2(x)))


class FactorizedARTransformer(nn.Module):
    """Decoder-only transformer predicting L slots of M FSQ labels, factors of a slot in parallel.

    Args:
        levels: K_m of each FSQ factor, e.g. (8, 5, 5, 5); M = len(levels).
        num_slots: L, the number of latent slots per action chunk.
        d_model, n_layers, n_heads, dim_feedforward, dropout: transformer size (pre-LN, GELU).
        max_prefix_len: the largest number P of prefix (conditioning) tokens; sizes the learned
            prefix position embedding.
    """

    def __init__(
        self,
        levels: tuple[int, ...],
        num_slots: int,
        d_model: int,
        n_layers: int,
        n_heads: int,
        dim_feedforward: int,
        dropout: float,
        max_prefix_len: int = 64,
    ):
        super().__init__()
        levels = tuple(int(k) for k in levels)
        if len(levels) == 0 or any(k < 2 for k in levels):
            raise ValueError(f"levels must be a non-empty sequence of integers >= 2, got levels={levels}")
        if num_slots < 1:
            raise ValueError(f"num_slots must be >= 1, got num_slots={num_slots}")
        if n_layers < 1:
            raise ValueError(f"n_layers must be >= 1, got n_layers={n_layers}")
        if n_heads < 1 or d_model % n_heads != 0:
            raise ValueError(f"d_model must be divisible by n_heads, got d_model={d_model} n_heads={n_heads}")
        if max_prefix_len < 0:
            raise ValueError(f"max_prefix_len must be >= 0, got max_prefix_len={max_prefix_len}")
        self.levels = levels
        self.num_slots = num_slots
        self.d_model = d_model
        self.n_layers = n_layers
        self.max_prefix_len = max_prefix_len

        # One table for all factors; factor m's labels are shifted by offsets[m] = sum(K_<m). Summing
        # the M looked-up rows equals summing M separate per-factor embeddings.
        self.register_buffer(
            "_label_offsets",
            torch.tensor([0, *levels[:-1]], dtype=torch.long).cumsum(0),
            persistent=False,
        )
        self.label_embedding = nn.Embedding(sum(levels), d_model)
        self.bos = nn.Parameter(torch.zeros(d_model))
        self.slot_pos = nn.Parameter(torch.zeros(num_slots, d_model))
        self.prefix_pos = nn.Parameter(torch.zeros(max_prefix_len, d_model))
        self.emb_drop = nn.Dropout(dropout)
        self.blocks = nn.ModuleList(
            TransformerBlock(d_model, n_heads, dim_feedforward, dropout) for _ in range(n_layers)
        )
        self.ln_f = nn.LayerNorm(d_model)
        self.heads = nn.ModuleList(nn.Linear(d_model, k) for k in levels)
        self._init_weights()

    @property
    def num_factors(self) -> int:
        """M, the number of FSQ factors per slot."""
        return len(self.levels)

    def _init_weights(self) -> None:
        for module in self.modules():
            if isinstance(module, nn.Linear):
                nn.init.normal_(module.weight, std=0.02)
                nn.init.zeros_(module.bias)
            elif isinstance(module, nn.Embedding):
                nn.init.normal_(module.weight, std=0.02)
        for p in (self.bos, self.slot_pos, self.prefix_pos):
            nn.init.normal_(p, std=0.02)

    # ----------------------------------------------------------------------------------------- checks
    def _check_prefix(self, prefix: Tensor) -> None:
        if prefix.dim() != 3 or prefix.shape[-1] != self.d_model:
            raise ValueError(
                f"prefix must have shape (B, P, d_model={self.d_model}), got shape {tuple(prefix.shape)}"
            )
        if prefix.shape[1] > self.max_prefix_len:
            raise ValueError(
                f"prefix length P must be <= max_prefix_len={self.max_prefix_len}, got P={prefix.shape[1]}"
            )

    def _check_labels(self, labels: Tensor, batch_size: int) -> None:
        if labels.dtype.is_floating_point or labels.dtype == torch.bool:
            raise ValueError(f"labels must be an integer tensor, got dtype {labels.dtype}")
        if (
            labels.dim() != 3
            or labels.shape[0] != batch_size
            or not 1 <= labels.shape[1] <= self.num_slots
            or labels.shape[2] != self.num_factors
        ):
            raise ValueError(
                f"labels must have shape (B={batch_size}, L<={self.num_slots}, M={self.num_factors}), "
                f"got shape {tuple(labels.shape)}"
            )
        upper = torch.tensor(self.levels, device=labels.device)
        if labels.numel() and not bool(((labels >= 0) & (labels < upper)).all()):
            lo = labels.flatten(0, 1).min(0).values.tolist()
            hi = labels.flatten(0, 1).max(0).values.tolist()
            raise ValueError(
                f"labels out of range: expected labels[..., m] in [0, K_m) with levels={self.levels}, "
                f"got per-factor min={lo} max={hi}"
            )

    # ------------------------------------------------------------------------------------------- core
    def _embed_labels(self, labels: Tensor) -> Tensor:
        """(..., M) labels -> (..., d) sum of the per-factor embeddings."""
        return self.label_embedding(labels.long() + self._label_offsets).sum(-2)

    @staticmethod
    def _mask(prefix_len: int, start: int, t: int, device: torch.device) -> Tensor:
        """Boolean (T, start + T) mask for the tokens at positions [start, start + T).

        Key j is visible to query i iff j is a prefix token or j <= i: the prefix is fully visible,
        slots are causal, and prefix queries (i < P) never see slot keys (j >= P > i).
        """
        rows = torch.arange(start, start + t, device=device)  # (T,)
        cols = torch.arange(start + t, device=device)  # (S,)
        return (cols < prefix_len)[None, :] | (cols[None, :] <= rows[:, None])  # (T, S)

    def _run(self, x: Tensor, start: int, prefix_len: int, cache: KVCache | None) -> Tensor:
        """Run the blocks on tokens at positions [start, start + T); (B, T, d) -> (B, T, d)."""
        # One new slot token with a cache sees every key so far (its mask row is all True): no mask, which
        # spares building it and SDPA's conversion of it at each generation step.
        one_new_slot = cache is not None and x.shape[1] == 1 and start >= prefix_len
        mask = None if one_new_slot else self._mask(prefix_len, start, x.shape[1], x.device)
        x = self.emb_drop(x)
        for i, block in enumerate(self.blocks):
            x = block(x, mask, cache, i)
        if cache is not None:
            cache.advance(x.shape[1])
        return self.ln_f(x)

    def _logits(self, h: Tensor) -> list[Tensor]:
        """(..., d) -> M tensors (..., K_m)."""
        return [head(h) for head in self.heads]

    def _stacked_heads(self) -> tuple[Tensor, Tensor]:
        """The M heads as one (M * K_max, d) linear map for generation, factor m's rows padded from K_m to
        K_max with zero weights and a -inf bias: one matmul per step, and the padded labels never win."""
        k_max = max(self.levels)
        weight = self.heads[0].weight.new_zeros(self.num_factors, k_max, self.d_model)
        bias = self.heads[0].bias.new_full((self.num_factors, k_max), float("-inf"))
        for m, head in enumerate(self.heads):
            weight[m, : head.out_features] = head.weight
            bias[m, : head.out_features] = head.bias
        return weight.flatten(0, 1), bias.flatten()

    def _stacked_logits(self, h: Tensor, stacked: tuple[Tensor, Tensor]) -> Tensor:
        """(B, d) -> (B, M, K_max) float logits; -inf beyond K_m (the same numbers as `_logits`)."""
        return F.linear(h, *stacked).view(h.shape[0], self.num_factors, -1).float()

    def _teacher_forced_tokens(self, prefix: Tensor, labels: Tensor) -> Tensor:
        """(B, P, d), (B, L, M) -> (B, P + L, d) input tokens."""
        b, p, _ = prefix.shape
        n = labels.shape[1]
        prefix_tok = prefix + self.prefix_pos[:p]  # (B, P, d)
        bos = self.bos.to(prefix.dtype).expand(b, 1, self.d_model)  # (B, 1, d)
        prev = self._embed_labels(labels[:, : n - 1])  # (B, L-1, d)
        slot_tok = torch.cat([bos, prev.to(prefix.dtype)], dim=1) + self.slot_pos[:n]  # (B, L, d)
        return torch.cat([prefix_tok, slot_tok], dim=1)

    def hidden_states(self, prefix: Tensor, labels: Tensor) -> Tensor:
        """Final-LayerNorm hidden states of all tokens under teacher forcing.

        Args:
            prefix: (B, P, d_model) conditioning tokens, P <= max_prefix_len.
            labels: (B, L, M) integer labels of the first L <= num_slots slots.
        Returns:
            (B, P + L, d_model); rows P + l are the slot outputs that predict slot l.
        """
        self._check_prefix(prefix)
        self._check_labels(labels, prefix.shape[0])
        x = self._teacher_forced_tokens(prefix, labels)  # (B, P + L, d)
        return self._run(x, start=0, prefix_len=prefix.shape[1], cache=None)

    def forward(self, prefix: Tensor, labels: Tensor) -> list[Tensor]:
        """Teacher-forced logits.

        Args:
            prefix: (B, P, d_model) conditioning tokens, P <= max_prefix_len.
            labels: (B, L, M) integer labels, labels[..., m] in [0, K_m); L <= num_slots (normally
                L = num_slots). Slot l's logits depend on labels of slots < l only.
        Returns:
            M tensors of logits, the m-th of shape (B, L, K_m).
        """
        h = self.hidden_states(prefix, labels)[:, prefix.shape[1] :]  # (B, L, d)
        return self._logits(h)

    def loss(
        self, logits: list[Tensor], labels: Tensor, reduction: str = "mean", mask: Tensor | None = None,
        target_std: float = 0.0,
    ) -> tuple[Tensor, list[float]]:
        """Factorized NLL of eq. (8): mean over the L * M factor labels of -log p(c_l^(m)).

        Args:
            logits: M tensors (B, L, K_m) from `forward`.
            labels: (B, L, M) integer targets.
            reduction: "mean" gives a scalar (also averaged over B); "none" gives (B,) per-sample losses.
            mask: (B, L) bool, the slots that are targets (None = all): each sample's loss is the mean over
                its kept slots' factors, and the accuracy counts kept slots only.
            target_std: 0 = one-hot targets (eq. 8); > 0 = the cross-entropy against `ordinal_soft_targets`
                of that std in levels (for labels that index ordered values, e.g. FSQ levels or bins).
        Returns:
            loss: scalar or (B,).
            per_factor_accuracy: M floats, the argmax accuracy of each factor over B * L.
        """
        if reduction not in ("mean", "none"):
            raise ValueError(f"reduction must be 'mean' or 'none', got reduction={reduction!r}")
        if len(logits) != self.num_factors:
            raise ValueError(f"expected M={self.num_factors} logits tensors, got {len(logits)}")
        for m, (lg, k) in enumerate(zip(logits, self.levels, strict=True)):
            if lg.dim() != 3 or lg.shape[-1] != k or lg.shape[:2] != labels.shape[:2]:
                raise ValueError(
                    f"logits[{m}] must have shape (B, L, K_{m}={k}) matching labels {tuple(labels.shape)}, "
                    f"got shape {tuple(lg.shape)}"
                )
        self._check_labels(labels, labels.shape[0])
        if not target_std >= 0.0:
            raise ValueError(f"target_std must be >= 0 (0 = one-hot targets), got {target_std}")

        def target(m: int, k: int) -> Tensor:  # (B, L) class indices, or (B, K_m, L) probabilities
            if target_std == 0.0:
                return labels[..., m]
            return ordinal_soft_targets(labels[..., m], k, target_std).transpose(1, 2)

        nll = torch.stack(
            [
                F.cross_entropy(lg.float().transpose(1, 2), target(m, k), reduction="none")  # (B, L)
                for m, (lg, k) in enumerate(zip(logits, self.levels, strict=True))
            ],
            dim=-1,
        )  # (B, L, M)
        if mask is None:
            per_sample = nll.mean(dim=(1, 2))  # (B,)
            with torch.no_grad():
                acc = torch.stack(
                    [(lg.argmax(-1) == labels[..., m]).float().mean() for m, lg in enumerate(logits)]
                ).tolist()
            return (per_sample.mean() if reduction == "mean" else per_sample), acc
        if mask.shape != labels.shape[:2] or mask.dtype != torch.bool:
            raise ValueError(f"mask must be a bool tensor of shape (B, L)={tuple(labels.shape[:2])}, got "
                             f"{mask.dtype} {tuple(mask.shape)}")
        w = mask.to(nll.dtype)  # (B, L)
        per_sample = (nll * w[..., None]).sum(dim=(1, 2)) / (w.sum(dim=1) * nll.shape[-1]).clamp_min(1)  # (B,)
        with torch.no_grad():
            kept = w.sum().clamp_min(1)
            acc = torch.stack(
                [((lg.argmax(-1) == labels[..., m]).float() * w).sum() / kept for m, lg in enumerate(logits)]
            ).tolist()
        return (per_sample.mean() if reduction == "mean" else per_sample), acc

    # ------------------------------------------------------------------------------------- generation
    def _pick(
        self, h: Tensor, stacked: tuple[Tensor, Tensor], temperature: float, top_k: int | None,
        generator: torch.Generator | None, allowed: list[Tensor] | None = None,
    ) -> tuple[Tensor, Tensor]:
        """(B, d) slot output -> ((B, M) labels, (B, M, K_max) logits), each factor chosen independently from
        its head (among the `allowed` (B, K_m) labels of each factor when given; the logits are -inf outside
        them and beyond K_m); `stacked` is `_stacked_heads()`."""
        logits = self._stacked_logits(h, stacked)  # (B, M, K_max)
        if allowed is not None:
            keep = torch.zeros_like(logits, dtype=torch.bool)
            for m, a in enumerate(allowed):
                keep[:, m, : a.shape[-1]] = a
            logits = logits.masked_fill(~keep, float("-inf"))
        if temperature == 0.0:
            return logits.argmax(-1), logits
        lg = logits / temperature
        if top_k is not None and top_k < lg.shape[-1]:
            # The k-th largest of factor m is -inf when top_k >= K_m (padding): nothing of it is dropped.
            kth = lg.topk(top_k, dim=-1).values[..., -1:]  # (B, M, 1)
            lg = lg.masked_fill(lg < kth, float("-inf"))
        probs = lg.softmax(-1).flatten(0, 1)  # (B * M, K_max)
        return torch.multinomial(probs, 1, generator=generator).view(h.shape[0], self.num_factors), logits

    @torch.no_grad()
    def generate(
        self,
        prefix: Tensor,
        temperature: float = 0.0,
        top_k: int | None = None,
        generator: torch.Generator | None = None,
        constraint=None,
        return_probs: bool = False,
    ) -> Tensor | tuple[Tensor, Tensor]:
        """Autoregressively generate all L slots with a KV cache.

        The first pass processes the prefix and BOS; each later step processes one slot token (the
        embedding of the labels just chosen). Call in eval mode for deterministic greedy output
        (dropout is otherwise active, as in any forward pass).

        Args:
            prefix: (B, P, d_model) conditioning tokens.
            temperature: 0 = greedy argmax per factor; > 0 = sample from softmax(logits / temperature).
            top_k: when sampling, keep only the top_k logits of each factor (ties with the k-th kept).
            generator: torch.Generator (on prefix's device) for reproducible sampling.
            constraint: None, or a tokenizer's `decoding_constraint` for this batch (module docstring).
            return_probs: also return each slot's label distributions p(c_l^(m) | chosen c^{<l}, o)
                (softmax of the logits at temperature 1, over the allowed labels).
        Returns:
            labels: (B, L, M) int64 with labels[..., m] in [0, K_m); with `return_probs`, also
            probs: (B, L, M, K_max) float32, summing to 1 over the first K_m entries of factor m, 0 beyond
            (and 0 for the slots after a constraint's early end).
        """
        self._check_prefix(prefix)
        if not temperature >= 0.0:
            raise ValueError(f"temperature must be >= 0, got temperature={temperature}")
        if top_k is not None and top_k < 1:
            raise ValueError(f"top_k must be None or >= 1, got top_k={top_k}")
        b, p, d = prefix.shape
        cache = KVCache(self.n_layers, p + self.num_slots)
        labels = torch.empty(b, self.num_slots, self.num_factors, dtype=torch.long, device=prefix.device)
        probs = prefix.new_zeros(b, self.num_slots, self.num_factors, max(self.levels), dtype=torch.float32) \
            if return_probs else None
        bos = (self.bos.to(prefix.dtype) + self.slot_pos[0]).expand(b, 1, d)  # (B, 1, d)
        x = torch.cat([prefix + self.prefix_pos[:p], bos], dim=1)  # (B, P + 1, d)
        h = self._run(x, start=0, prefix_len=p, cache=cache)[:, -1]  # (B, d)
        stacked = self._stacked_heads()
        for slot in range(self.num_slots):
            allowed = constraint.allowed(slot) if constraint is not None else None
            labels[:, slot], logits = self._pick(h, stacked, temperature, top_k, generator, allowed)  # (B, M)
            if probs is not None:
                probs[:, slot] = logits.softmax(-1)
            if constraint is not None:
                constraint.update(labels[:, slot])
                if constraint.done:  # every row has ended: the rest is padding
                    labels[:, slot + 1 :] = constraint.pad_label
                    break
            if slot + 1 < self.num_slots:
                x = (self._embed_labels(labels[:, slot]).to(prefix.dtype) + self.slot_pos[slot + 1])[:, None]
                # x: (B, 1, d), the token at position P + slot + 1
                h = self._run(x, start=p + slot + 1, prefix_len=p, cache=cache)[:, -1]  # (B, d)
        return (labels, probs) if return_probs else labels
