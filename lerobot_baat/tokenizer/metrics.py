"""Held-out tokenizer metrics (paper Tables IV and VIII).

- `reconstruction_mse`: MSE between chunks and their reconstructions in the tokenizer's normalized space
  (Table IV), decoding with the ground-truth previous action as history.
- `boundary_jumps`: eq. (7). Per episode, windows start at frame S (so every window has history) every S
  steps; J_k = ||A^_{k+1}[0, I] - A^_k[S-1, I]||_2 over the dims I (the residual/arm dims by default),
  pooled over episodes, reported as p50/p95/p99 in raw units, next to the ground-truth reference and the
  per-dim-group MAE of the same windows.
- `code_usage`: per-factor fraction of levels used and perplexity exp(H(labels)).
- `prefix_mse_normalized` (tokenizers trained with nested dropout, kind "oat"): the same MSE decoded from
  the first k slots only, k = 1, 2, 4, ... and L.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

from lerobot_baat.tokenizer.chunks import ChunkSampler, EpisodeActions


def _batched(n: int, batch_size: int):
    for s in range(0, n, batch_size):
        yield slice(s, min(n, s + batch_size))


@torch.no_grad()
def reconstruction_mse(
    tokenizer, sampler: ChunkSampler, max_chunks: int = 2048, batch_size: int = 256, num_present: int | None = None
) -> tuple[float, Tensor]:
    """Mean squared reconstruction error in normalized units over up to `max_chunks` chunks, and their labels.
    `num_present`: decode from the first k slots only (`decode_prefix`); None = every slot."""
    n = min(len(sampler), max_chunks)
    ids = torch.linspace(0, len(sampler) - 1, n).round().long()
    device = tokenizer.action_loc.device
    sq, count, all_labels = 0.0, 0, []
    for sl in _batched(n, batch_size):
        w = sampler.windows(ids[sl])
        actions = w["actions"].to(device)
        labels = tokenizer.encode(actions)
        hist = w["history"].to(device)
        if num_present is None:
            recon = tokenizer.decode(labels, hist, history_mask=w["history_mask"].to(device))
        else:
            recon = tokenizer.decode_prefix(labels, num_present, hist)
        err = tokenizer.normalize(recon) - tokenizer.normalize(actions)  # (b, H, D)
        sq += float(err.pow(2).sum())
        count += err.numel()
        all_labels.append(labels.cpu())
    return sq / max(count, 1), torch.cat(all_labels)


def code_usage(labels: Tensor, levels: tuple[int, ...]) -> dict[str, list[float]]:
    """labels: (N, L, M). Usage = distinct levels used / K_m; perplexity = exp(entropy) per factor."""
    usage, perplexity = [], []
    for m, k in enumerate(levels):
        counts = torch.bincount(labels[..., m].reshape(-1), minlength=k).double()
        p = counts / counts.sum().clamp_min(1)
        ent = -(p[p > 0] * p[p > 0].log()).sum().item()
        usage.append(float((counts > 0).sum().item() / k))
        perplexity.append(float(math.exp(ent)))
    return {"usage": usage, "perplexity": perplexity}


@torch.no_grad()
def boundary_jumps(
    tokenizer, data: EpisodeActions, episodes: list[int], stride: int, dims: list[int], max_windows: int = 4096
) -> dict[str, float]:
    """Eq. (7) boundary-jump quantiles and per-dim-group MAE (raw units) over consecutive windows."""
    h = tokenizer.config.horizon
    device = tokenizer.action_loc.device
    keep = set(episodes)
    jumps, gt_jumps, abs_err = [], [], []
    n_windows = 0
    for ep, s, e in data.episode_bounds():
        if ep not in keep or n_windows >= max_windows:
            continue
        starts = list(range(s + stride, e - h + 1, stride))  # window k starts at frame S + kS: history exists
        if not starts:
            continue
        acts = torch.from_numpy(data.actions[s:e])
        idx = torch.tensor(starts) - s
        chunks = torch.stack([acts[t : t + h] for t in idx]).to(device)  # (K, H, D)
        hist = acts[idx - 1].to(device)  # (K, D)
        recon = tokenizer.decode(tokenizer.encode(chunks), hist)  # (K, H, D)
        abs_err.append((recon - chunks).abs().reshape(-1, chunks.shape[-1]).cpu())
        n_windows += len(starts)
        if len(starts) > 1:
            jumps.append((recon[1:, 0][:, dims] - recon[:-1, stride - 1][:, dims]).norm(dim=-1).cpu())
            gt_jumps.append((chunks[1:, 0][:, dims] - chunks[:-1, stride - 1][:, dims]).norm(dim=-1).cpu())
    out: dict[str, float] = {"num_windows": float(n_windows)}
    if jumps:
        j, g = torch.cat(jumps).numpy(), torch.cat(gt_jumps).numpy()
        out["num_boundaries"] = float(len(j))
        for q in (50, 95, 99):
            out[f"boundary_jump_p{q}"] = float(np.percentile(j, q))
            out[f"boundary_jump_gt_p{q}"] = float(np.percentile(g, q))
    if abs_err:
        err = torch.cat(abs_err)  # (N, D)
        other = [d for d in range(err.shape[1]) if d not in dims]
        out["mae_residual_dims"] = float(err[:, dims].mean()) if dims else float("nan")
        out["mae_other_dims"] = float(err[:, other].mean()) if other else float("nan")
        out["mae_per_dim"] = [float(x) for x in err.mean(dim=0)]
    return out


def evaluate_tokenizer(
    tokenizer, data: EpisodeActions, episodes: list[int], stride: int = 16, max_chunks: int = 2048
) -> dict:
    """All held-out metrics for `metrics.json`."""
    sampler = ChunkSampler(data, tokenizer.config.horizon, episodes=episodes)
    mse, labels = reconstruction_mse(tokenizer, sampler, max_chunks=max_chunks)
    dims = tokenizer.config.boundary_dims()
    stride = min(stride, tokenizer.config.horizon)
    metrics = {
        "num_eval_episodes": len(sampler.episodes),
        "num_eval_chunks": int(labels.shape[0]),
        "recon_mse_normalized": mse,
        "boundary": boundary_jumps(tokenizer, data, sampler.episodes, stride, dims),
        "boundary_dims": dims,
        "code_usage": code_usage(labels, tokenizer.config.levels),
    }
    if getattr(tokenizer, "slots_can_be_absent", False):
        num_slots = tokenizer.config.num_slots
        ks = sorted({*(2**i for i in range(num_slots.bit_length()) if 2**i <= num_slots), num_slots})
        metrics["prefix_mse_normalized"] = {
            str(k): reconstruction_mse(tokenizer, sampler, max_chunks=max_chunks, num_present=k)[0] for k in ks
        }
    metrics.update(tokenizer.kind_metrics(labels))  # e.g. "fast": tokens per chunk, malformed decodes
    return metrics
