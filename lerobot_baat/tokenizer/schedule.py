"""The warm-up + cosine learning-rate factor: the one schedule of the tokenizer CLI and of both BAAT stages
inside `lerobot-train` (`lerobot_baat.policy.schedulers`)."""

from __future__ import annotations

import math


def warmup_cosine(step: int, start: int, end: int, warmup: int, floor: float = 0.1) -> float:
    """LR factor inside [start, end): linear warm-up over `warmup` steps, cosine decay to `floor`; 0 outside."""
    if step < start or step >= end:
        return 0.0
    local = step - start
    if local < warmup:
        return (local + 1) / max(warmup, 1)
    progress = (local - warmup) / max(end - start - warmup, 1)
    return floor + (1 - floor) * 0.5 * (1 + math.cos(math.pi * min(progress, 1.0)))
