"""The policy's tokenizer: built or loaded in one place (`load_tokenizer`), checked against the tokenizer a
checkpoint names (`check_named_tokenizer`), and given its action statistics when it was built without them
(`fill_action_statistics`).

The tokenizer normalizes actions with its own (loc, scale) buffers. A policy built without dataset
statistics (e.g. `BAATPolicy(config)`, as LeRobot's generic policy tests do) constructs, saves and reloads
with those buffers at NaN, meaning "not known yet" (`has_action_statistics`); stage 1 fills them when it
starts, from the dataset metadata, else from the valid actions of its first batch.
"""

from __future__ import annotations

import logging
from pathlib import Path

import torch
from lerobot.utils.constants import ACTION
from torch import Tensor

from lerobot_baat.policy.configuration_baat import BAATConfig
from lerobot_baat.tokenizer.base import ActionTokenizer, make_tokenizer, normalization_from_actions, normalization_from_stats
from lerobot_baat.tokenizer.decoder.functional import reuse_while_unchanged

logger = logging.getLogger(__name__)


def stats_normalization(stats: dict | None, config: BAATConfig) -> tuple[Tensor, Tensor] | None:
    """Tokenizer (loc, scale) from LeRobot's dataset stats of `action`; None when they lack what it needs."""
    tcfg = config.tokenizer
    if not stats or ACTION not in stats:
        return None
    try:
        return normalization_from_stats(stats[ACTION], tcfg.normalization, tcfg.normalization_eps)
    except KeyError as missing:
        logger.warning("The dataset's action stats have no %s for normalization=%r", missing, tcfg.normalization)
        return None


def load_tokenizer(config: BAATConfig, dataset_stats: dict | None) -> ActionTokenizer:
    """The artifact at `tokenizer_path`, or a fresh tokenizer of `config.tokenizer` normalizing with the
    dataset's action statistics (NaN without them). A checkpoint (`config.pretrained_path`) gets the fresh
    one, which its weights then overwrite, statistics included: tokenizer_path is not read."""
    tcfg = config.resolve_tokenizer()
    if config.tokenizer_path is not None and config.pretrained_path is None:
        return ActionTokenizer.from_pretrained(config.tokenizer_path)
    norm = stats_normalization(dataset_stats, config)
    if norm is None:
        norm = torch.full((tcfg.action_dim,), float("nan")), torch.full((tcfg.action_dim,), float("nan"))
    tokenizer = make_tokenizer(tcfg, *norm)
    if config.pretrained_path is None and not tokenizer.is_fitted:
        raise ValueError(
            f"BAATConfig.tokenizer_path is required for tokenizer.type={tcfg.type!r} (fitted offline on the dataset's "
            f"chunks: lerobot-baat-train-tokenizer --tokenizer.type={tcfg.type}), got None"
        )
    return tokenizer


def check_named_tokenizer(config: BAATConfig, tokenizer: ActionTokenizer) -> None:
    """A checkpoint whose tokenizer differs from the readable `tokenizer_path` it names is an error (a path
    that is gone is not: the checkpoint carries its tokenizer)."""
    path = config.tokenizer_path
    if path is None or not Path(path).is_dir():
        return
    named = ActionTokenizer.from_pretrained(path)
    if named.fingerprint() != tokenizer.fingerprint():
        raise ValueError(
            f"The checkpoint's tokenizer (fingerprint {tokenizer.fingerprint()}) differs from the one named by "
            f"tokenizer_path={path} (fingerprint {named.fingerprint()})"
        )


def has_action_statistics(tokenizer: ActionTokenizer) -> bool:
    """Whether the tokenizer knows the actions' (loc, scale)."""
    return bool(torch.isfinite(tokenizer.action_loc).all() and torch.isfinite(tokenizer.action_scale).all())


def require_action_statistics(tokenizer: ActionTokenizer, use: str, cache: dict | None = None) -> None:
    """ValueError naming `use` when the tokenizer has no action statistics. With a `cache` (a policy's, asked
    at every control step) the answer is kept while the statistics buffers are unchanged: the check is two
    reductions and two host syncs."""
    known = (has_action_statistics(tokenizer) if cache is None else reuse_while_unchanged(
        cache, "action_statistics", (tokenizer.action_loc, tokenizer.action_scale),
        lambda: has_action_statistics(tokenizer)))
    if not known:
        raise ValueError(
            f"BAAT cannot {use}: the policy has no action statistics yet (it was built without dataset "
            "statistics and has not started training). Build it with dataset_stats "
            "(make_policy(cfg, ds_meta=...) or BAATPolicy(cfg, dataset_stats=meta.stats)), train it "
            "(stage 1 takes them from the dataset), or load a trained checkpoint or tokenizer_path"
        )


def fill_action_statistics(tokenizer: ActionTokenizer, config: BAATConfig, dataset_meta, actions: Tensor) -> None:
    """Give a tokenizer without statistics those of the dataset metadata, else those of `actions` (N, A),
    the valid actions of the first batch; a tokenizer with statistics keeps its own."""
    if has_action_statistics(tokenizer):
        return
    norm = stats_normalization(getattr(dataset_meta, "stats", None), config)
    if norm is None:
        tcfg = config.tokenizer
        norm = normalization_from_actions(actions.detach().cpu().double().numpy(), tcfg.normalization, tcfg.normalization_eps)
        logger.warning("BAAT has no dataset statistics: action normalization estimated from the first batch "
                       "(%d actions); pass dataset_stats or dataset_meta for the dataset's own", len(actions))
    tokenizer.set_normalization(*(t.to(tokenizer.action_loc) for t in norm))
