"""Cross-task retrieval in a tokenizer's quantized space (the paper's Fig. 3, ``fig:behavioral-neighborhood``).

    python scripts/figure_retrieval.py --tokenizer TOK --dataset-root ROOT --repo-id ID --out OUT \
        [--query-tasks reach-v3,door-open-v3,pick-place-v3] [--k 3] [--baseline-tokenizer TOK0]

Every chunk is H consecutive actions of one episode (``tokenizer.chunks.ChunkSampler``), taken every
``--stride`` frames; its code is the tokenizer's quantized coordinates Z_q (``quantize`` of the normalized
chunk: L x M values, flattened), and the distance between two chunks is the Euclidean distance between their
flattened Z_q. For each query chunk the ``--k`` nearest chunks of *other tasks* are retrieved.

Trajectories are the recorded hand positions ``observation.state[:, :3]`` (MetaWorld's hand x, y, z) over the
chunk's H frames, translated to start at the origin (the figure compares motions, not where in the workspace
they happen). Trajectory distances between two chunks: DTW (Euclidean local cost, summed along the optimal
path, divided by H) and L2 (mean pointwise Euclidean distance), both on the start-aligned positions.

Query chunks for the figure: per query task, a chunk of its first episode drawn (seeded) among the chunks
whose net hand displacement is in the top half of that episode's (a still chunk shows nothing). The summary
uses ``--summary-queries`` random chunks over all tasks:

* ``nn_traj_dtw`` / ``nn_traj_l2``: mean trajectory distance from each query to its Z_q-nearest cross-task
  neighbour (a tie at the nearest distance, common with quantized codes, counts as its mean);
  ``random_traj_dtw`` / ``random_traj_l2``: the same to ``--random-per-query`` random cross-task
  chunks; their ratio (< 1: nearby codes are nearby motions across tasks, i.e. behaviour-aligned codes);
* ``cross_task_nn_share``: the share of queries whose nearest neighbour over *all* chunks (other episodes
  only: overlapping windows of one demo are trivially close) comes from another task.

Outputs: ``retrieval.png`` (one row per query: the query and its neighbours, start circles and end
triangles, in the x-y and x-z planes), ``retrieval.json``, ``retrieval.md``; with ``--baseline-tokenizer``
(e.g. lambda_align = 0) the same numbers for it, on the same chunks and queries.
"""

from __future__ import annotations

import argparse
import json
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

logger = logging.getLogger("figure_retrieval")


@dataclass
class ChunkSet:
    """Chunks of a dataset: actions (N, H, D), hand positions (N, H, 3), task names, episodes and start frames."""

    actions: np.ndarray
    positions: np.ndarray
    tasks: np.ndarray  # (N,) str
    episodes: np.ndarray  # (N,) int
    frames: np.ndarray  # (N,) int, frame index of the chunk's first action

    def __len__(self) -> int:
        return len(self.actions)


def load_chunks(repo_id: str, root: str | Path, horizon: int, stride: int) -> ChunkSet:
    """Every chunk starting every ``stride`` frames of every episode, with its recorded hand positions."""
    from lerobot.datasets import LeRobotDataset

    from lerobot_baat.benchmark import embodiments

    ds = LeRobotDataset(repo_id, root=root, download_videos=False)
    cols = ["action", "observation.state", "episode_index", "frame_index"]
    table = ds.hf_dataset.select_columns(cols).with_format("numpy")[:]
    actions = np.asarray(table["action"], dtype=np.float32).reshape(len(table["action"]), -1)
    state = np.asarray(table["observation.state"], dtype=np.float32).reshape(len(actions), -1)
    episode = np.asarray(table["episode_index"], dtype=np.int64)
    frame = np.asarray(table["frame_index"], dtype=np.int64)
    order = np.lexsort((frame, episode))
    actions, state, episode, frame = actions[order], state[order], episode[order], frame[order]
    seeds = embodiments.read_seeds_file(str(root))
    task_of = {int(r["episode_index"]): r["task"] for r in seeds["episodes"]}
    return chunk_set(actions, state[:, :3], episode, frame, task_of, horizon, stride)


def chunk_set(actions: np.ndarray, positions: np.ndarray, episode: np.ndarray, frame: np.ndarray,
              task_of: dict[int, str], horizon: int, stride: int) -> ChunkSet:
    """Rows sorted by (episode, frame) -> the chunks starting every ``stride`` frames (never across episodes)."""
    change = np.flatnonzero(np.diff(episode)) + 1
    bounds = zip(np.concatenate([[0], change]), np.concatenate([change, [len(episode)]]), strict=True)
    starts = [t for s, e in bounds for t in range(s, e - horizon + 1, stride)]
    if not starts:
        raise ValueError(f"no episode has at least horizon={horizon} frames: no chunk to retrieve")
    idx = np.asarray(starts)[:, None] + np.arange(horizon)
    return ChunkSet(actions[idx], positions[idx], np.asarray([task_of[int(episode[t])] for t in starts]),
                    episode[starts], frame[starts])


@torch.no_grad()
def zq_codes(tokenizer, actions: np.ndarray, batch_size: int = 1024) -> np.ndarray:
    """Flattened quantized coordinates Z_q (N, L*M) of raw chunks (N, H, D)."""
    tokenizer.eval()
    out = []
    for s in range(0, len(actions), batch_size):
        a = torch.from_numpy(actions[s : s + batch_size]).to(tokenizer.action_loc.device)
        tokenizer.check_actions(a)
        z_q, _ = tokenizer.quantize(tokenizer.normalize(a.float()))
        out.append(z_q.reshape(len(a), -1).cpu().numpy())
    return np.concatenate(out).astype(np.float64)


def nearest(codes: np.ndarray, query: int, k: int, exclude: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` nearest chunks to chunk ``query`` in Euclidean code distance among those not ``exclude``d
    (a boolean mask), nearest first (ties: lower index first); their indices and distances."""
    d = np.sqrt(((codes - codes[query]) ** 2).sum(axis=1))
    d = np.where(exclude, np.inf, d)
    allowed = int((~exclude).sum())
    if allowed == 0:
        raise ValueError("no candidate chunk left after the exclusion (is there only one task?)")
    order = np.lexsort((np.arange(len(d)), d))[: min(k, allowed)]
    return order, d[order]


def nearest_distinct_tasks(codes: np.ndarray, query: int, k: int, exclude: np.ndarray,
                           tasks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """As `nearest`, each neighbour from a different task: the nearest chunk of each task, the k nearest
    of those (the paper retrieves one neighbour per other suite)."""
    idx, dist = nearest(codes, query, len(codes), exclude)
    seen, keep = set(), []
    for j, i in enumerate(idx):
        if tasks[i] not in seen:
            seen.add(tasks[i])
            keep.append(j)
        if len(keep) == k:
            break
    return idx[keep], dist[keep]


def start_aligned(traj: np.ndarray) -> np.ndarray:
    return traj - traj[..., :1, :]


def dtw_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """DTW between trajectories a (N, T, 3) and b (N, T, 3), pairwise by row: the Euclidean local costs summed
    along the optimal warping path, divided by T. (N,)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    n, t = a.shape[0], a.shape[1]
    cost = np.sqrt(((a[:, :, None, :] - b[:, None, :, :]) ** 2).sum(-1))  # (N, T, T)
    acc = np.full((n, t + 1, t + 1), np.inf)
    acc[:, 0, 0] = 0.0
    for i in range(1, t + 1):
        for j in range(1, t + 1):
            acc[:, i, j] = cost[:, i - 1, j - 1] + np.minimum(np.minimum(acc[:, i - 1, j], acc[:, i, j - 1]),
                                                              acc[:, i - 1, j - 1])
    return acc[:, t, t] / t


def l2_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sqrt(((np.asarray(a, np.float64) - np.asarray(b, np.float64)) ** 2).sum(-1)).mean(-1)


def traj_distances(chunks: ChunkSet, query: int, others: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    q = np.repeat(start_aligned(chunks.positions[query])[None], len(others), axis=0)
    o = start_aligned(chunks.positions[others])
    return dtw_distance(q, o), l2_distance(q, o)


def pick_queries(chunks: ChunkSet, tasks: list[str], rng: np.random.Generator) -> list[int]:
    """Per task: a chunk of its first episode among those with a top-half net hand displacement."""
    queries = []
    for task in tasks:
        ids = np.flatnonzero(chunks.tasks == task)
        if len(ids) == 0:
            raise ValueError(f"--query-tasks: no chunk of task {task!r} in the dataset (tasks: {sorted(set(chunks.tasks))[:8]}...)")
        ids = ids[chunks.episodes[ids] == chunks.episodes[ids].min()]
        disp = np.linalg.norm(chunks.positions[ids, -1] - chunks.positions[ids, 0], axis=-1)
        moving = ids[disp >= np.median(disp)]
        queries.append(int(rng.choice(moving)))
    return queries


def tied_nearest(codes: np.ndarray, query: int, exclude: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """Every allowed chunk at the smallest code distance from the query. Quantized codes tie often, and the
    summary averages over the tie (the expectation under a random tie-break) instead of taking the first."""
    d = np.sqrt(((codes - codes[query]) ** 2).sum(axis=1))
    d = np.where(exclude, np.inf, d)
    if not np.isfinite(d).any():
        raise ValueError("no candidate chunk left after the exclusion (is there only one task?)")
    return np.flatnonzero(d <= d.min() + tol)


def summary(codes: np.ndarray, chunks: ChunkSet, queries: np.ndarray, random_per_query: int,
            rng: np.random.Generator) -> dict:
    """Trajectory distance of each query's code-nearest cross-task chunk vs random cross-task chunks, and the
    share of nearest neighbours (other episodes) that come from another task; a tie at the nearest distance
    counts as its mean."""
    nn_dtw, nn_l2, rnd_dtw, rnd_l2, cross = [], [], [], [], []
    for q in queries:
        other_task = chunks.tasks != chunks.tasks[q]
        nn = tied_nearest(codes, q, exclude=~other_task)
        d, l2 = traj_distances(chunks, q, nn)
        nn_dtw.append(d.mean())
        nn_l2.append(l2.mean())
        rnd = rng.choice(np.flatnonzero(other_task), size=random_per_query, replace=True)
        d, l2 = traj_distances(chunks, q, rnd)
        rnd_dtw.append(d.mean())
        rnd_l2.append(l2.mean())
        any_nn = tied_nearest(codes, q, exclude=chunks.episodes == chunks.episodes[q])
        cross.append(float(other_task[any_nn].mean()))
    out = {
        "num_queries": len(queries), "random_per_query": random_per_query,
        "nn_traj_dtw": float(np.mean(nn_dtw)), "random_traj_dtw": float(np.mean(rnd_dtw)),
        "nn_traj_l2": float(np.mean(nn_l2)), "random_traj_l2": float(np.mean(rnd_l2)),
        "cross_task_nn_share": float(np.mean(cross)),
    }
    out["dtw_ratio"] = out["nn_traj_dtw"] / out["random_traj_dtw"] if out["random_traj_dtw"] > 0 else float("nan")
    out["l2_ratio"] = out["nn_traj_l2"] / out["random_traj_l2"] if out["random_traj_l2"] > 0 else float("nan")
    return out


def retrieve(codes: np.ndarray, chunks: ChunkSet, queries: list[int], k: int, distinct_tasks: bool = True) -> list[dict]:
    """Per query: its k nearest cross-task chunks (each from another task when ``distinct_tasks``) with their
    Z_q and trajectory distances."""
    out = []
    for q in queries:
        exclude = chunks.tasks == chunks.tasks[q]
        if distinct_tasks:
            idx, dist = nearest_distinct_tasks(codes, q, k, exclude, chunks.tasks)
        else:
            idx, dist = nearest(codes, q, k, exclude)
        dtw, l2 = traj_distances(chunks, q, idx)
        out.append({
            "query": {"index": int(q), "task": str(chunks.tasks[q]), "episode": int(chunks.episodes[q]),
                      "frame": int(chunks.frames[q])},
            "neighbours": [
                {"index": int(i), "task": str(chunks.tasks[i]), "episode": int(chunks.episodes[i]),
                 "frame": int(chunks.frames[i]), "zq_distance": float(zd), "traj_dtw": float(a), "traj_l2": float(b)}
                for i, zd, a, b in zip(idx, dist, dtw, l2, strict=True)
            ],
        })
    return out


def analyse(tokenizer, chunks: ChunkSet, queries: list[int], k: int, summary_queries: np.ndarray,
            random_per_query: int, seed: int, distinct_tasks: bool = True, codes: np.ndarray | None = None) -> dict:
    """Retrieval and summary with the tokenizer's Z_q (or the given ``codes``, e.g. the raw actions)."""
    codes = zq_codes(tokenizer, chunks.actions) if codes is None else codes
    return {
        "queries": retrieve(codes, chunks, queries, k, distinct_tasks),
        "summary": summary(codes, chunks, summary_queries, random_per_query, np.random.default_rng(seed)),
    }


def write_figure(chunks: ChunkSet, results: list[dict], path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(results)
    fig, axes = plt.subplots(n, 2, figsize=(9, 3.4 * n), squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for row, res in zip(axes, results, strict=True):
        items = [(f"{nb['task']} (Z_q {nb['zq_distance']:.2f}, DTW {100 * nb['traj_dtw']:.1f} cm)", nb["index"], nb)
                 for nb in res["neighbours"]]
        items.append(("query " + res["query"]["task"], res["query"]["index"], None))  # drawn last: on top
        for c, (label, i, nb) in enumerate(items):
            p = start_aligned(chunks.positions[i]) * 100  # cm
            style = {"color": "black" if nb is None else colors[c % len(colors)], "lw": 2.2 if nb is None else 1.4}
            for ax, (u, v) in zip(row, ((0, 1), (0, 2)), strict=True):
                ax.plot(p[:, u], p[:, v], label=label, **style)
                ax.scatter(p[0, u], p[0, v], marker="o", s=30, color=style["color"], zorder=3)
                ax.scatter(p[-1, u], p[-1, v], marker="^", s=45, color=style["color"], zorder=3)
        for ax, names in zip(row, (("x", "y"), ("x", "z")), strict=True):
            ax.set_xlabel(f"hand {names[0]} - start (cm)")
            ax.set_ylabel(f"hand {names[1]} - start (cm)")
            ax.set_aspect("equal", adjustable="datalim")
            ax.grid(alpha=0.3)
        row[0].legend(fontsize=7, loc="best")
        row[0].set_title(f"query: {res['query']['task']} (episode {res['query']['episode']}, frame "
                         f"{res['query']['frame']}): x-y", fontsize=9)
        row[1].set_title("x-z (circle: start, triangle: end)", fontsize=9)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


TITLES = {"tokenizer": "tokenizer Z_q", "baseline": "baseline tokenizer Z_q",
          "raw_actions": "reference: the normalized action chunk itself (no tokenizer), same queries"}


def render_markdown(doc: dict) -> str:
    m = doc["settings"]
    lines = [
        "# Cross-task retrieval in Z_q (paper Fig. 3)", "",
        f"- tokenizer: `{m['tokenizer']}` (lambda_align {m['align_weight']})"
        + (f"; baseline: `{m['baseline_tokenizer']}` (lambda_align {m['baseline_align_weight']})"
           if m.get("baseline_tokenizer") else "; no baseline tokenizer given"),
        f"- dataset: `{m['repo_id']}` ({m['dataset_root']}): {m['num_chunks']} chunks of H={m['horizon']} every "
        f"{m['stride']} frames, {m['num_tasks']} tasks; each query's {m['k']} neighbours from "
        + ("different tasks" if m["distinct_tasks"] else "any other task"),
        ("- trajectories: recorded hand positions observation.state[:, :3] over the chunk's frames, start-aligned; "
         "distances in metres (DTW: summed Euclidean cost along the path / H; L2: mean pointwise)"),
        f"- command: `{m['command']}`", "",
    ]
    for name in ("tokenizer", "baseline", "raw_actions"):
        if name not in doc:
            continue
        s = doc[name]["summary"]
        lines += [
            f"## {TITLES[name]}: summary over {s['num_queries']} random query chunks", "",
            ("| code-nearest cross-task DTW | random cross-task DTW | ratio | nearest L2 | random L2 | ratio | "
             "nearest neighbour (other episodes) from another task |"),
            "|---:|---:|---:|---:|---:|---:|---:|",
            (f"| {s['nn_traj_dtw']:.4f} | {s['random_traj_dtw']:.4f} | {s['dtw_ratio']:.2f} | {s['nn_traj_l2']:.4f} | "
             f"{s['random_traj_l2']:.4f} | {s['l2_ratio']:.2f} | {100 * s['cross_task_nn_share']:.1f}% |"), "",
            "| query | neighbour task | code distance | traj DTW (m) | traj L2 (m) |", "|---|---|---:|---:|---:|",
        ]
        for res in doc[name]["queries"]:
            q = res["query"]
            for nb in res["neighbours"]:
                lines.append(f"| {q['task']} ep {q['episode']} frame {q['frame']} | {nb['task']} | "
                             f"{nb['zq_distance']:.3f} | {nb['traj_dtw']:.4f} | {nb['traj_l2']:.4f} |")
        lines.append("")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--tokenizer", required=True, help="tokenizer directory (or hub id)")
    p.add_argument("--baseline-tokenizer", help="a second tokenizer (e.g. lambda_align 0) on the same chunks")
    p.add_argument("--dataset-root", required=True, type=Path)
    p.add_argument("--repo-id", required=True)
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--query-tasks", default="reach-v3,door-open-v3,pick-place-v3",
                   help="comma list of tasks, one figure row (one query chunk) each")
    p.add_argument("--k", type=int, default=3, help="cross-task neighbours per query")
    p.add_argument("--stride", type=int, default=4, help="frames between chunk starts")
    p.add_argument("--summary-queries", type=int, default=500, help="random query chunks for the summary")
    p.add_argument("--random-per-query", type=int, default=20, help="random cross-task chunks per summary query")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--same-task-neighbours", action="store_true",
                   help="allow several of a query's k neighbours from one task (default: k different tasks)")
    return p


def main(argv: list[str] | None = None) -> int:
    import shlex
    import sys

    from lerobot_baat.tokenizer.base import ActionTokenizer

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    args = build_parser().parse_args(argv)
    for name in ("k", "stride", "summary_queries", "random_per_query"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')}: expected an integer >= 1, got {getattr(args, name)}")
    tok = ActionTokenizer.from_pretrained(args.tokenizer)
    base = ActionTokenizer.from_pretrained(args.baseline_tokenizer) if args.baseline_tokenizer else None
    if base is not None and base.config.horizon != tok.config.horizon:
        raise ValueError(f"--baseline-tokenizer: horizon {base.config.horizon} differs from --tokenizer's {tok.config.horizon}")
    chunks = load_chunks(args.repo_id, args.dataset_root, tok.config.horizon, args.stride)
    rng = np.random.default_rng(args.seed)
    query_tasks = [t.strip() for t in args.query_tasks.split(",") if t.strip()]
    queries = pick_queries(chunks, query_tasks, rng)
    summary_queries = rng.choice(len(chunks), size=min(args.summary_queries, len(chunks)), replace=False)
    logger.info("%d chunks, %d tasks; queries %s", len(chunks), len(set(chunks.tasks)), queries)
    args.out.mkdir(parents=True, exist_ok=True)
    argv_text = shlex.join(["python", "scripts/figure_retrieval.py", *(sys.argv[1:] if argv is None else argv)])
    doc = {"settings": {
        "tokenizer": str(args.tokenizer), "align_weight": tok.config.align_weight,
        "baseline_tokenizer": args.baseline_tokenizer,
        "baseline_align_weight": None if base is None else base.config.align_weight,
        "dataset_root": str(args.dataset_root), "repo_id": args.repo_id, "horizon": tok.config.horizon,
        "stride": args.stride, "num_chunks": len(chunks), "num_tasks": len(set(chunks.tasks)), "k": args.k,
        "query_tasks": query_tasks, "seed": args.seed, "command": argv_text,
        "distinct_tasks": not args.same_task_neighbours,
    }}
    distinct = not args.same_task_neighbours
    doc["tokenizer"] = analyse(tok, chunks, queries, args.k, summary_queries, args.random_per_query, args.seed, distinct)
    write_figure(chunks, doc["tokenizer"]["queries"], args.out / "retrieval.png",
                 f"Z_q-nearest cross-task chunks (lambda_align {tok.config.align_weight}; hand xyz, start-aligned)")
    if base is not None:
        doc["baseline"] = analyse(base, chunks, queries, args.k, summary_queries, args.random_per_query, args.seed,
                                  distinct)
        write_figure(chunks, doc["baseline"]["queries"], args.out / "retrieval_baseline.png",
                     f"baseline tokenizer (lambda_align {base.config.align_weight})")
    # Reference without a tokenizer: the same retrieval on the normalized actions themselves (flattened).
    raw = tok.normalize(torch.from_numpy(chunks.actions)).reshape(len(chunks), -1).numpy().astype(np.float64)
    doc["raw_actions"] = analyse(None, chunks, queries, args.k, summary_queries, args.random_per_query, args.seed,
                                 distinct, codes=raw)
    (args.out / "retrieval.json").write_text(json.dumps(doc, indent=2))
    (args.out / "retrieval.md").write_text(render_markdown(doc))
    print((args.out / "retrieval.md").read_text())
    return 0
