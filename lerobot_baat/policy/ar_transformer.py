"""Factorized autoregressive transformer over FSQ latent slots (BAAT paper, Sec. III-D, eq. 8).

A decoder-only transformer reads a sequence [prefix tokens, slot tokens]:

- prefix tokens: P observation/task conditioning embeddings (B, P, d_model), plus a learned prefix
  position embedding. They attend to each other freely and never to slot tokens.
- slot tokens: L tokens. The input of slot l is a learned BOS embedding for l = 0 and, for l > 0, the
  sum of the M per-factor label embeddings of slot l - 1 (teacher forcing in training, the model's own
  choices at generation), plus a learned slot position embedding. Slot token l attends to the whole
  prefix and to slot tokens <= l.

The output at slot token l predicts the M FSQ factors of slot l in parallel, p(c_l^(m) | C^{<l}, o, g) of
eq. (8): one Linear `head` of sum(K_m) outputs, factor m's K_m logits at rows offsets[m] = sum(K_<m).
Training uses the factorized NLL averaged over the L * M factor labels, or over the slots a `mask` keeps
(variable-length labels such as FAST's, whose slots after the end token are padding).

Generation (`generate`) preallocates a key/value cache for all P + L tokens (`KVCache`). A first pass runs
the prefix alone through the blocks (it never sees a slot token, so it needs no mask), then each step runs
one slot token, BOS first, which sees every key so far (no mask either). Generation is L sequential steps
of a few dozen tiny ops, so its cost is per-op overhead and weight reads, not arithmetic. In eval mode a step
is `_slot_step`: the blocks written out on the cache's views, built once (`KVCache.step_rows` ...), a single
environment's token a vector whose products are matrix-vector ones; greedy decoding runs every slot in one
function (`_greedy_slots`), both as TorchScript (`_scripted`: the same kernels without the interpreter between
them); the heads are applied as one matmul padded to (M, K_max), built once while the weights are unchanged
(`_padded_head`), oneDNN is off on the CPU (`without_onednn`), and nothing in the loop syncs with the host. In
training mode (dropout active) a step runs the blocks' own forward. An optional `constraint` (a tokenizer's `decoding_constraint`,
e.g. `FastDecodingConstraint`) restricts the labels each slot may take (`allowed(slot)` -> M (B, K_m) bool
masks or None), is told the labels picked (`update(labels)`), and ends generation early once `done`,
filling the remaining slots with its `pad_label`.
"""

from __future__ import annotations

import functools
import threading
import warnings
from typing import List, Optional  # TorchScript reads these, not PEP 604 unions

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from lerobot_baat.tokenizer.decoder.functional import reuse_while_unchanged, without_onednn

_REUSED_CACHES = threading.local()  # `KVCache.for_generation`'s caches, per thread


class KVCache:
    """The queries, keys and values of one `generate` call, allocated up front for all max_len tokens.

    Layer i keeps one (max_len, B, 3 * d) buffer, token t in row t, laid out as the qkv projection emits it:
    a generation step writes its projection straight into its row, and attention reads (B, h, S, dh) views
    of the buffer, so that nothing is concatenated or copied per step. `length` counts the tokens already
    written by every layer. `step_rows` / `step_q` / `step_k` / `step_v` hold the views of each position from
    `first_step` on, where tokens come one at a time, built once: building them at every step costs about as
    much as the step's matrix products. A single environment's cache is reused across calls
    (`for_generation`), which spares building them per call too."""

    def __init__(self, n_layers: int, batch: int, n_heads: int, max_len: int, d_model: int, like: Tensor,
                 first_step: int = 0):
        self.max_len = max_len
        self.length = 0
        buffers = [like.new_empty(max_len, batch, 3 * d_model) for _ in range(n_layers)]
        self._buffers = buffers
        # Per layer (q, k, v), each (B, h, max_len, dh).
        self.qkv = [
            buf.view(max_len, batch, 3, n_heads, d_model // n_heads).permute(2, 1, 3, 0, 4).unbind(0)
            for buf in buffers
        ]
        # The views of each position t >= first_step where tokens come one at a time, flat over (layer, t):
        # entry layer * steps + (t - first_step) (`steps` = max_len - first_step) is row t ((3 * d,) for a
        # single environment, else (B, 3 * d)), the query at t (B, h, 1, dh) and the keys and the values up
        # to t (B, h, t + 1, dh), in the lists `_slot_step` reads.
        self.steps = max_len - first_step
        self.step_rows, self.step_q, self.step_k, self.step_v = [], [], [], []
        for buf, (q, k, v) in zip(buffers, self.qkv, strict=True):
            rows = buf[:, 0] if batch == 1 else buf
            for t in range(first_step, max_len):
                self.step_rows.append(rows[t])
                self.step_q.append(q.narrow(2, t, 1))
                self.step_k.append(k.narrow(2, 0, t + 1))
                self.step_v.append(v.narrow(2, 0, t + 1))

    @classmethod
    def for_generation(cls, n_layers: int, batch: int, n_heads: int, max_len: int, d_model: int, like: Tensor,
                       first_step: int) -> KVCache:
        """An empty cache for one `generate` call. A single environment's (the latency-bound case, a
        decision per control step) is the same object at every call of this size on this thread, which
        runs one `generate` at a time; larger batches get a fresh one (larger buffers, heavier steps)."""
        if batch != 1:
            return cls(n_layers, batch, n_heads, max_len, d_model, like, first_step)
        pool = _REUSED_CACHES.__dict__.setdefault("pool", {})
        key = (n_layers, n_heads, max_len, d_model, like.dtype, like.device, first_step)
        cache = pool.get(key)
        if cache is None:
            if len(pool) >= 8:  # sizes rarely vary within a run: keep a few
                pool.clear()
            cache = pool[key] = cls(n_layers, batch, n_heads, max_len, d_model, like, first_step)
        cache.length = 0
        return cache

    def update(self, layer: int, qkv: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """Write the projections qkv (B, T, 3 * d) of `layer` at position `length`; return this call's
        queries (B, h, T, dh) and all keys and values so far (B, h, length + T, dh)."""
        end = self.length + qkv.shape[1]
        if end > self.max_len:
            raise ValueError(f"KVCache overflow: expected at most max_len={self.max_len} tokens, got {end}")
        self._buffers[layer][self.length : end] = qkv.transpose(0, 1)
        q, k, v = self.qkv[layer]
        return q[:, :, self.length : end], k[:, :, :end], v[:, :, :end]

    def advance(self, t: int) -> None:
        """Mark t more tokens as processed (call once after all layers have been updated)."""
        self.length += t


def _layer_norm(x: Tensor, ln: nn.LayerNorm) -> Tensor:
    return torch.layer_norm(x, ln.normalized_shape, ln.weight, ln.bias, ln.eps)


def _linear(x: Tensor, weight: Tensor, bias: Tensor) -> Tensor:
    """F.linear; a single row (a generation step of one environment) through addmv, the matrix-vector
    product F.linear reaches through more dispatch: the same numbers, in half the time at this size."""
    if x.numel() == x.shape[-1]:
        return torch.addmv(bias, weight, x.reshape(-1)).view(*x.shape[:-1], -1)
    return F.linear(x, weight, bias)


def _step_linear(x: Tensor, weight: Tensor, bias: Tensor, out: Optional[Tensor] = None) -> Tensor:
    """F.linear of a generation step's (B, d) rows, or addmv of one environment's (d,) vector (`_linear`),
    into `out` when given."""
    if x.dim() == 1:
        if out is None:
            return torch.addmv(bias, weight, x)
        return torch.addmv(bias, weight, x, out=out)
    if out is None:
        return torch.addmm(bias, x, weight.t())
    return torch.addmm(bias, x, weight.t(), out=out)


# A generation step in eval mode, and the greedy loop over the slots, are plain functions of tensors and
# lists (TorchScript's subset of Python, hence `typing`'s List / Optional): `_scripted` runs them as
# TorchScript, which executes the same ATen kernels in the same order (the same numbers) without the
# Python interpreter between them, about a third of a step's time at batch 1. TorchScript is deprecated in
# favour of torch.compile, which on a CPU needs a C++ toolchain and compiles per shape at first use; where
# a torch has no torch.jit.script the functions run as they are.
def _slot_step(x: Tensor, weights: List[Tensor], eps: List[float], rows: List[Tensor], qs: List[Tensor],
               ks: List[Tensor], vs: List[Tensor], at: int, stride: int) -> Tensor:
    """One slot token x (B, d), or (d,) for a single environment, through the blocks at cache position
    `first_step + at` -> the last block's output, same shape.

    `TransformerBlock.forward` written out on the cache's views (`KVCache.step_rows` ...; layer i's at
    index i * stride + at): the qkv product lands in the cache row, attention reads the cache in place,
    every key so far (its own included), so no mask. `weights`: per block its 12 tensors in the order
    read below (`_step_weights`), `eps`: per block its two LayerNorm eps. Same numbers as the blocks'
    forward, to float rounding."""
    d = x.shape[-1]
    shape = [d]
    heads = [d] if x.dim() == 1 else [x.shape[0], d]  # (B, h, 1, dh) -> (B, d): the heads in order
    for layer in range(len(eps) // 2):
        w, i = 12 * layer, layer * stride + at
        _step_linear(torch.layer_norm(x, shape, weights[w], weights[w + 1], eps[2 * layer]), weights[w + 2],
                     weights[w + 3], rows[i])
        y = F.scaled_dot_product_attention(qs[i], ks[i], vs[i])
        x = x + _step_linear(y.view(heads), weights[w + 4], weights[w + 5])
        f = _step_linear(torch.layer_norm(x, shape, weights[w + 6], weights[w + 7], eps[2 * layer + 1]),
                         weights[w + 8], weights[w + 9])
        x = x + _step_linear(F.gelu(f), weights[w + 10], weights[w + 11])
    return x


def _greedy_slots(x: Tensor, weights: List[Tensor], eps: List[float], rows: List[Tensor], qs: List[Tensor],
                  ks: List[Tensor], vs: List[Tensor], stride: int, ln_f: List[Tensor], ln_f_eps: float,
                  head_weight: Tensor, head_bias: Tensor, table: Tensor, offsets: Tensor, slot_pos: Tensor,
                  n_factors: int) -> Tensor:
    """Greedy labels of every slot, from the BOS token x ((B, d) or (d,)): per slot `_slot_step`, the final
    norm `ln_f` (weight, bias), the padded head (`_padded_head`), the argmax of each factor, and the next
    slot's token, the sum of the chosen labels' embeddings (rows `offsets` + label of `table`) plus its
    position `slot_pos` (L, d). -> (B, L, M) or (L, M). The same labels as `generate`'s step-by-step
    loop, to the float rounding of a sum of M rows."""
    n_slots, d = slot_pos.shape[0], x.shape[-1]
    factors = [n_factors, -1] if x.dim() == 1 else [x.shape[0], n_factors, -1]
    chosen_slots: List[Tensor] = []
    for slot in range(n_slots):
        h = torch.layer_norm(_slot_step(x, weights, eps, rows, qs, ks, vs, slot, stride), [d], ln_f[0], ln_f[1],
                             ln_f_eps)
        logits = _step_linear(h, head_weight, head_bias).view(factors)  # (B, M, K_max) or (M, K_max)
        chosen = logits.argmax(-1)
        chosen_slots.append(chosen)
        if slot + 1 < n_slots:
            x = torch.embedding(table, chosen + offsets).sum(-2) + slot_pos[slot + 1]  # (B, d) or (d,)
    return torch.stack(chosen_slots, dim=-2)


@functools.cache
def _scripted(name: str):
    """The TorchScript of `_slot_step` or `_greedy_slots` (module comment above), made at first use."""
    fn = globals()[name]
    script = getattr(torch.jit, "script", None)
    if script is None:
        return fn
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=DeprecationWarning)  # the comment above says why
        return script(fn)


class SelfAttention(nn.Module):
    """Multi-head self-attention with an explicit boolean mask and an optional KV cache."""

    def __init__(self, d_model: int, n_heads: int, dropout: float):
        super().__init__()
        self.n_heads = n_heads
        self.head_dim = d_model // n_heads
        self.dropout = dropout
        self.qkv = nn.Linear(d_model, 3 * d_model)
        self.proj = nn.Linear(d_model, d_model)

    def forward(self, x: Tensor, mask: Tensor | None, cache: KVCache | None = None, layer: int = 0) -> Tensor:
        """
        Args:
            x: (B, T, d) the tokens being processed.
            mask: (T, S) bool, True where query row t may attend to key column s (None: every key); S = T
                without a cache, S = cache.length + T with one.
            cache: keys/values of earlier tokens; this call's keys/values are appended to it.
        Returns:
            (B, T, d)
        """
        b, t, d = x.shape
        qkv = _linear(x, self.qkv.weight, self.qkv.bias)  # (B, T, 3 * d)
        if cache is None:
            q, k, v = qkv.view(b, t, 3, self.n_heads, self.head_dim).permute(2, 0, 3, 1, 4).unbind(0)
            # q, k, v: (B, h, T, dh)
        else:
            q, k, v = cache.update(layer, qkv)  # (B, h, T, dh), (B, h, S, dh), (B, h, S, dh)
        y = F.scaled_dot_product_attention(
            q, k, v, attn_mask=mask, dropout_p=self.dropout if self.training else 0.0
        )  # (B, h, T, dh)
        return _linear(y.transpose(1, 2).reshape(b, t, d), self.proj.weight, self.proj.bias)  # (B, T, d)


class TransformerBlock(nn.Module):
    """Pre-LN block: x + Attn(LN(x)), then x + FFN(LN(x)) with a GELU feed-forward."""

    def __init__(self, d_model: int, n_heads: int, dim_feedforward: int, dropout: float):
        super().__init__()
        self.ln1 = nn.LayerNorm(d_model)
        self.attn = SelfAttention(d_model, n_heads, dropout)
        self.ln2 = nn.LayerNorm(d_model)
        self.ff_in = nn.Linear(d_model, dim_feedforward)
        self.ff_out = nn.Linear(dim_feedforward, d_model)
        self.drop1 = nn.Dropout(dropout)
        self.drop2 = nn.Dropout(dropout)

    def forward(self, x: Tensor, mask: Tensor | None, cache: KVCache | None = None, layer: int = 0) -> Tensor:
        # The layers' own functions on their parameters (module docstring: a generation step is all overhead).
        a = self.attn.forward(_layer_norm(x, self.ln1), mask, cache, layer)
        x = x + (self.drop1(a) if self.training else a)
        f = _linear(_layer_norm(x, self.ln2), self.ff_in.weight, self.ff_in.bias)
        f = _linear(F.gelu(f), self.ff_out.weight, self.ff_out.bias)
        return x + (self.drop2(f) if self.training else f)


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
        self.n_heads = n_heads
        self.max_prefix_len = max_prefix_len

        # One table and one head for all factors; factor m's labels are shifted by offsets[m] = sum(K_<m).
        # Summing the M looked-up rows equals summing M separate per-factor embeddings.
        offsets = torch.tensor([0, *levels[:-1]], dtype=torch.long).cumsum(0)
        self.register_buffer("_label_offsets", offsets, persistent=False)
        # Row of each head output in the (M, K_max) layout of `_padded_head`.
        k_max = max(levels)
        rows = torch.cat([m * k_max + torch.arange(k) for m, k in enumerate(levels)])
        self.register_buffer("_padded_rows", rows, persistent=False)
        self._derived: dict = {}  # values made from the weights, reused while they are unchanged
        self.label_embedding = nn.Embedding(sum(levels), d_model)
        self.bos = nn.Parameter(torch.zeros(d_model))
        self.slot_pos = nn.Parameter(torch.zeros(num_slots, d_model))
        self.prefix_pos = nn.Parameter(torch.zeros(max_prefix_len, d_model))
        self.emb_drop = nn.Dropout(dropout)
        self.blocks = nn.ModuleList(
            TransformerBlock(d_model, n_heads, dim_feedforward, dropout) for _ in range(n_layers)
        )
        self.ln_f = nn.LayerNorm(d_model)
        self.head = nn.Linear(d_model, sum(levels))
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
        """(..., M) int64 labels -> (..., d) sum of the per-factor embeddings."""
        return torch.embedding(self.label_embedding.weight, labels + self._label_offsets).sum(-2)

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
        if self.training:
            x = self.emb_drop(x)
        for i, block in enumerate(self.blocks):
            x = block.forward(x, mask, cache, i)
        if cache is not None:
            cache.advance(x.shape[1])
        return _layer_norm(x, self.ln_f)

    def _logits(self, h: Tensor) -> list[Tensor]:
        """(..., d) -> M tensors (..., K_m)."""
        return list(self.head(h).split(self.levels, dim=-1))

    def _padded_head(self) -> tuple[Tensor, Tensor]:
        """`head` as a (M * K_max, d) linear map, factor m's rows padded from K_m to K_max with zero weights
        and a -inf bias: generation applies it as one matmul per step, and the padded labels never win."""
        n = self.num_factors * max(self.levels)
        weight = self.head.weight.new_zeros(n, self.d_model).index_copy_(0, self._padded_rows, self.head.weight)
        bias = self.head.bias.new_full((n,), float("-inf")).index_copy_(0, self._padded_rows, self.head.bias)
        return weight, bias

    def _teacher_forced_tokens(self, prefix: Tensor, labels: Tensor) -> Tensor:
        """(B, P, d), (B, L, M) -> (B, P + L, d) input tokens."""
        b, p, _ = prefix.shape
        n = labels.shape[1]
        prefix_tok = prefix + self.prefix_pos[:p]  # (B, P, d)
        bos = self.bos.to(prefix.dtype).expand(b, 1, self.d_model)  # (B, 1, d)
        prev = self._embed_labels(labels[:, : n - 1].long())  # (B, L-1, d)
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

    @torch.no_grad()
    def scheduled_sampling_inputs(self, prefix: Tensor, labels: Tensor, rate: float) -> Tensor:
        """Parallel scheduled sampling (Duckworth et al., 2019): the input labels of a teacher-forced pass in
        which each slot, with probability `rate`, is the model's own argmax from a first teacher-forced pass
        without gradients instead of the true one, so that training sees the earlier-slot mistakes generation
        makes (the targets stay the true labels).

        Args:
            prefix: (B, P, d_model) conditioning tokens.
            labels: (B, L, M) true integer labels.
            rate: in [0, 1], the share of slots replaced, drawn per (sample, slot) from torch's global RNG.
        Returns:
            (B, L, M) int64: slot l is the model's own labels where replaced, else labels[:, l]; slot l is
            the input of slot l + 1 (`_teacher_forced_tokens`).
        """
        own = torch.stack([lg.argmax(-1) for lg in self(prefix, labels)], dim=-1)  # (B, L, M)
        replaced = torch.rand(labels.shape[:2], device=labels.device) < rate  # (B, L)
        return torch.where(replaced[..., None], own, labels.long())

    def loss(
        self, logits: list[Tensor], labels: Tensor, reduction: str = "mean", mask: Tensor | None = None
    ) -> tuple[Tensor, list[float]]:
        """Factorized NLL of eq. (8): mean over the L * M factor labels of -log p(c_l^(m)).

        Args:
            logits: M tensors (B, L, K_m) from `forward`.
            labels: (B, L, M) integer targets.
            reduction: "mean" gives a scalar (also averaged over B); "none" gives (B,) per-sample losses.
            mask: (B, L) bool, the slots that are targets (None = all): each sample's loss is the mean over
                its kept slots' factors, and the accuracy counts kept slots only.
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
        labels = labels.long()
        nll = torch.stack(
            [F.cross_entropy(lg.float().transpose(1, 2), labels[..., m], reduction="none") for m, lg in enumerate(logits)],
            dim=-1,
        )  # (B, L, M)
        if mask is None:
            mask = torch.ones(labels.shape[:2], dtype=torch.bool, device=labels.device)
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
        self, logits: Tensor, temperature: float, top_k: int | None, generator: torch.Generator | None,
        allowed: list[Tensor] | None,
    ) -> Tensor:
        """(B, M, K_max) logits (-inf beyond K_m) -> (B, M) labels, each factor chosen independently (among
        the `allowed` (B, K_m) labels of each factor when given)."""
        if allowed is not None:
            keep = torch.zeros_like(logits, dtype=torch.bool)
            for m, a in enumerate(allowed):
                keep[:, m, : a.shape[-1]] = a
            logits = logits.masked_fill(~keep, float("-inf"))
        if temperature == 0.0:
            return logits.argmax(-1)
        lg = logits / temperature
        if top_k is not None and top_k < lg.shape[-1]:
            # The k-th largest of factor m is -inf when top_k >= K_m (padding): nothing of it is dropped.
            kth = lg.topk(top_k, dim=-1).values[..., -1:]  # (B, M, 1)
            lg = lg.masked_fill(lg < kth, float("-inf"))
        probs = lg.softmax(-1).flatten(0, 1)  # (B * M, K_max)
        return torch.multinomial(probs, 1, generator=generator).view(logits.shape[:2])

    def generate(
        self,
        prefix: Tensor,
        temperature: float = 0.0,
        top_k: int | None = None,
        generator: torch.Generator | None = None,
        constraint=None,
    ) -> Tensor:
        """Autoregressively generate all L slots with a KV cache.

        The first pass processes the prefix; each step then processes one slot token (BOS, then the
        embedding of the labels just chosen). Call in eval mode for deterministic greedy output
        (dropout is otherwise active, as in any forward pass).

        Args:
            prefix: (B, P, d_model) conditioning tokens.
            temperature: 0 = greedy argmax per factor; > 0 = sample from softmax(logits / temperature).
            top_k: when sampling, keep only the top_k logits of each factor (ties with the k-th kept).
            generator: torch.Generator (on prefix's device) for reproducible sampling.
            constraint: None, or a tokenizer's `decoding_constraint` for this batch (module docstring).
        Returns:
            labels: (B, L, M) int64 with labels[..., m] in [0, K_m).
        """
        self._check_prefix(prefix)
        if not temperature >= 0.0:
            raise ValueError(f"temperature must be >= 0, got temperature={temperature}")
        if top_k is not None and top_k < 1:
            raise ValueError(f"top_k must be None or >= 1, got top_k={top_k}")
        # Inference mode spares the loop's small ops autograd's bookkeeping; the clone returns an ordinary tensor.
        # oneDNN's GELU is the slow kernel of a step (without_onednn).
        with torch.inference_mode(), without_onednn(prefix.device):
            labels = self._generate(prefix, temperature, top_k, generator, constraint)
        return labels.clone()

    def _step_weights(self) -> tuple[list[Tensor], list[float]]:
        """Each block's 12 tensors in the order `_slot_step` reads them, and its two LayerNorm eps."""
        weights, eps = [], []
        for blk in self.blocks:
            weights += [blk.ln1.weight, blk.ln1.bias, blk.attn.qkv.weight, blk.attn.qkv.bias, blk.attn.proj.weight,
                        blk.attn.proj.bias, blk.ln2.weight, blk.ln2.bias, blk.ff_in.weight, blk.ff_in.bias,
                        blk.ff_out.weight, blk.ff_out.bias]
            eps += [blk.ln1.eps, blk.ln2.eps]
        return weights, eps

    def _prefill(self, prefix: Tensor, cache: KVCache) -> None:
        """Write the keys and values of the P prefix tokens (B, P, d) into the cache.

        The prefix never sees a slot token, so it runs alone and without a mask; the last block's outputs at
        prefix positions are never read, so that block only projects its keys and values."""
        x = prefix + self.prefix_pos[: prefix.shape[1]]
        if self.training:
            x = self.emb_drop(x)
        last = len(self.blocks) - 1
        for i, block in enumerate(self.blocks):
            if i < last:
                x = block.forward(x, None, cache, i)
            else:
                qkv = block.attn.qkv
                cache.update(i, _linear(_layer_norm(x, block.ln1), qkv.weight, qkv.bias))
        cache.advance(prefix.shape[1])

    def _generate(self, prefix: Tensor, temperature: float, top_k: int | None, generator: torch.Generator | None,
                  constraint) -> Tensor:
        b, p, d = prefix.shape
        n_slots, n_factors = self.num_slots, self.num_factors
        cache = KVCache.for_generation(self.n_layers, b, self.n_heads, p + n_slots, d, prefix, first_step=p)
        if p:
            self._prefill(prefix, cache)
        slot_pos = self.slot_pos.to(prefix.dtype)  # (L, d)
        # Slot tokens are (B, d) rows, or the (d,) vector of a single environment, whose products are then
        # matrix-vector ones (`_step_linear`). The first is BOS.
        x = self.bos.to(prefix.dtype) + slot_pos[0]
        x = x if b == 1 else x.expand(b, d)
        lead = x.shape[:-1]  # () or (B,)
        weight, bias = reuse_while_unchanged(self._derived, "padded_head", (self.head.weight, self.head.bias),
                                             self._padded_head)  # (M * K_max, d), (M * K_max,)
        table, offsets = self.label_embedding.weight, self._label_offsets
        steps = (*self._step_weights(), cache.step_rows, cache.step_q, cache.step_k, cache.step_v)
        if not self.training and temperature == 0.0 and constraint is None:
            return _scripted("_greedy_slots")(x, *steps, cache.steps, [self.ln_f.weight, self.ln_f.bias],
                                              self.ln_f.eps, weight, bias, table, offsets,
                                              slot_pos, n_factors).view(b, n_slots, n_factors)
        ln_f = (self.ln_f.normalized_shape, self.ln_f.weight, self.ln_f.bias, self.ln_f.eps)
        slot_step = _scripted("_slot_step")
        chosen_slots = []  # slot l: (B, M) or (M,)
        for slot in range(n_slots):
            # x: the token at position P + slot
            if self.training:  # dropout active: the blocks' own forward
                h = self._run(x.reshape(b, 1, d), start=cache.length, prefix_len=p, cache=cache).view(x.shape)
            else:
                h = torch.layer_norm(slot_step(x, *steps, slot, cache.steps), *ln_f)
                cache.advance(1)
            logits = _step_linear(h, weight, bias).view(*lead, n_factors, -1)  # (B, M, K_max) or (M, K_max)
            logits = logits if logits.dtype == torch.float32 else logits.float()
            allowed = constraint.allowed(slot) if constraint is not None else None
            picked = self._pick(logits.view(b, n_factors, -1), temperature, top_k, generator, allowed)
            chosen = picked.view(logits.shape[:-1])  # picked: (B, M)
            if constraint is not None:
                constraint.update(picked)
                if constraint.done:  # every row has ended: the rest is padding
                    pad = torch.full_like(chosen, constraint.pad_label)
                    chosen_slots += [chosen] + [pad] * (n_slots - slot - 1)
                    break
            chosen_slots.append(chosen)
            if slot + 1 < n_slots:
                emb = torch.embedding(table, chosen + offsets).sum(-2)  # (B, d) or (d,)
                x = (emb if emb.dtype == prefix.dtype else emb.to(prefix.dtype)) + slot_pos[slot + 1]
        return torch.stack(chosen_slots, dim=-2).view(b, n_slots, n_factors)  # (B, L, M)
