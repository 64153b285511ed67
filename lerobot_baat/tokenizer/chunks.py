"""Action chunks of a LeRobotDataset for tokenizer training and evaluation.

A chunk is H consecutive actions of one episode; chunks never cross an episode boundary. Its history is
the action just before it, flagged absent at an episode's first frame (the same rule the policy uses at
an episode's first chunk, where no action has been executed yet). Episodes shorter than H are skipped
with a count; NaN/inf actions are refused with the episode and frame named.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

logger = logging.getLogger(__name__)


@dataclass
class EpisodeActions:
    """All actions of a dataset, grouped by episode."""

    actions: np.ndarray  # (N, D) float32, episodes back to back
    episode_index: np.ndarray  # (N,) int64
    task_index: np.ndarray  # (N,) int64
    frame_index: np.ndarray  # (N,) int64
    global_index: np.ndarray  # (N,) int64, the dataset's `index` column

    @property
    def action_dim(self) -> int:
        return int(self.actions.shape[1])

    def episode_bounds(self) -> list[tuple[int, int, int]]:
        """(episode_index, start row, end row) for each episode, in row order."""
        if len(self.episode_index) == 0:
            return []
        change = np.flatnonzero(np.diff(self.episode_index)) + 1
        starts = np.concatenate([[0], change])
        ends = np.concatenate([change, [len(self.episode_index)]])
        return [(int(self.episode_index[s]), int(s), int(e)) for s, e in zip(starts, ends, strict=True)]


def validate_actions(actions: np.ndarray, episode_index: np.ndarray, frame_index: np.ndarray) -> None:
    """Raise a ValueError naming the first episode and frame with a NaN or inf action."""
    bad = ~np.isfinite(actions).all(axis=1)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"Non-finite action (NaN or inf) in episode {int(episode_index[row])} at frame "
            f"{int(frame_index[row])}: {actions[row].tolist()}; expected finite values "
            f"({int(bad.sum())} bad frames in total)"
        )


def load_episode_actions(repo_id: str, root: str | None = None, episodes: list[int] | None = None) -> EpisodeActions:
    """Read every action of a LeRobotDataset (local root, or the hub cache) without decoding any video."""
    from lerobot.datasets import LeRobotDataset

    ds = LeRobotDataset(repo_id, root=root, episodes=episodes, download_videos=False)
    if "action" not in ds.features:
        raise ValueError(f"Dataset {repo_id!r} has no 'action' feature; features are {sorted(ds.features)}")
    cols = ["action", "episode_index", "frame_index", "index", "task_index"]
    table = ds.hf_dataset.select_columns(cols).with_format("numpy")[:]
    actions = np.asarray(np.stack(table["action"]) if table["action"].dtype == object else table["action"])
    actions = actions.astype(np.float32).reshape(len(actions), -1)
    data = EpisodeActions(
        actions=actions,
        episode_index=np.asarray(table["episode_index"], dtype=np.int64),
        task_index=np.asarray(table["task_index"], dtype=np.int64),
        frame_index=np.asarray(table["frame_index"], dtype=np.int64),
        global_index=np.asarray(table["index"], dtype=np.int64),
    )
    order = np.lexsort((data.frame_index, data.episode_index))
    if not np.array_equal(order, np.arange(len(order))):
        data = EpisodeActions(*(getattr(data, f)[order] for f in EpisodeActions.__dataclass_fields__))
    validate_actions(data.actions, data.episode_index, data.frame_index)
    return data


class ChunkSampler:
    """Samples training windows: the history action, the H-step chunk and, optionally, the chunk `shift`
    steps later (for the overlap loss). Uniform over every valid chunk start of the kept episodes."""

    def __init__(self, data: EpisodeActions, horizon: int, episodes: list[int] | None = None, shift: int = 0):
        self.horizon = horizon
        self.shift = shift
        self.actions = torch.from_numpy(data.actions)  # (N, D)
        self.episode_index = torch.from_numpy(data.episode_index)
        self.task_index = torch.from_numpy(data.task_index)
        keep = None if episodes is None else set(episodes)
        starts, ep_first, ep_end = [], [], []
        self.num_short_episodes = 0
        self.episodes: list[int] = []
        for ep, s, e in data.episode_bounds():
            if keep is not None and ep not in keep:
                continue
            if e - s < horizon:
                self.num_short_episodes += 1
                continue
            self.episodes.append(ep)
            n = e - s - horizon + 1
            starts.append(torch.arange(s, s + n))
            ep_first.append(torch.full((n,), s))
            ep_end.append(torch.full((n,), e))
        if self.num_short_episodes:
            logger.warning(
                "Skipped %d episode(s) shorter than horizon H=%d", self.num_short_episodes, horizon
            )
        if not starts:
            raise ValueError(
                f"No episode has at least horizon={horizon} actions "
                f"({self.num_short_episodes} episodes were too short): nothing to train on"
            )
        self.starts = torch.cat(starts)  # (C,) row of each chunk's first action
        self.first_row = torch.cat(ep_first)  # (C,) first row of the chunk's episode
        self.end_row = torch.cat(ep_end)  # (C,) one past the last row of the chunk's episode

    def __len__(self) -> int:
        return len(self.starts)

    def windows(self, chunk_ids: Tensor) -> dict[str, Tensor]:
        """Tensors for the chunks `chunk_ids` (indices into this sampler), in raw action units."""
        t = self.starts[chunk_ids]  # (B,)
        steps = torch.arange(self.horizon)
        out = {
            "actions": self.actions[t[:, None] + steps],  # (B, H, D)
            "history": self.actions[(t - 1).clamp_min(0)],  # (B, D)
            "history_mask": t > self.first_row[chunk_ids],  # (B,) False at an episode's first frame
            "episode_index": self.episode_index[t],
            "task_index": self.task_index[t],
        }
        if self.shift > 0:
            nt = t + self.shift
            end = self.end_row[chunk_ids]
            rows = (nt[:, None] + steps).clamp(max=end[:, None] - 1)  # padded like LeRobot: repeat last
            out["next_actions"] = self.actions[rows]  # (B, H, D)
            out["next_valid"] = (nt[:, None] + steps) < end[:, None]  # (B, H)
        return out

    def sample(self, batch_size: int, generator: torch.Generator) -> dict[str, Tensor]:
        ids = torch.randint(len(self.starts), (batch_size,), generator=generator)
        return self.windows(ids)


def padded_chunk_rows(data: EpisodeActions, horizon: int) -> np.ndarray:
    """(N, H) row indices of the chunk starting at every frame, clamped to its episode's last frame."""
    rows = np.empty((len(data.actions), horizon), dtype=np.int64)
    steps = np.arange(horizon)
    for _, s, e in data.episode_bounds():
        t = np.arange(s, e)[:, None] + steps  # (T, H)
        rows[s:e] = np.minimum(t, e - 1)
    return rows


def split_episodes(episodes: list[int], eval_fraction: float, seed: int) -> tuple[list[int], list[int]]:
    """Hold out a seeded fraction of episodes (at least one when there are two or more)."""
    if not 0.0 <= eval_fraction < 1.0:
        raise ValueError(f"eval_fraction must be in [0, 1), got {eval_fraction}")
    eps = sorted(episodes)
    if len(eps) < 2 or eval_fraction == 0:
        return eps, []
    n_eval = max(1, int(round(eval_fraction * len(eps))))
    rng = np.random.default_rng(seed)
    held = set(rng.choice(eps, size=n_eval, replace=False).tolist())
    return [e for e in eps if e not in held], sorted(held)
