"""Cross-task retrieval in Z_q (lerobot_baat.benchmark.retrieval, scripts/figure_retrieval.py; the paper's Fig. 3):
neighbours come from other tasks and are the true nearest in Z_q, the summary tells an aligned code from a
shuffled one, the figure and tables are written."""

import json

import numpy as np
import pytest
import torch
from baat_testing import tiny_tokenizer_config

from lerobot_baat.benchmark import retrieval
from lerobot_baat.tokenizer.base import make_tokenizer

H, D = 8, 4


def synthetic_chunks(n_per_task=30, tasks=("a", "b", "c"), seed=0):
    """Chunks whose hand moves along a straight line in one of 4 directions; every task has every direction.
    Returns the ChunkSet and each chunk's direction index (what an aligned code encodes)."""
    rng = np.random.default_rng(seed)
    dirs = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [-1, -1, 0]], dtype=np.float64) * 0.05
    kinds, pos, names, eps = [], [], [], []
    for ti, task in enumerate(tasks):
        for i in range(n_per_task):
            k = i % len(dirs)
            speed = rng.uniform(0.7, 1.3)
            traj = np.linspace(0, 1, H)[:, None] * dirs[k] * speed + rng.normal(0, 0.002, (H, 3))
            pos.append(traj + rng.normal(0, 0.3, 3))  # somewhere in the workspace
            kinds.append(k)
            names.append(task)
            eps.append(ti * 100 + i // 4)
    pos = np.asarray(pos, dtype=np.float32)
    actions = np.concatenate([np.diff(pos, axis=1, prepend=pos[:, :1]), np.zeros((len(pos), H, 1))], -1)
    chunks = retrieval.ChunkSet(actions.astype(np.float32), pos, np.asarray(names), np.asarray(eps),
                                np.zeros(len(pos), dtype=np.int64))
    return chunks, np.asarray(kinds)


@pytest.fixture(scope="module")
def tokenizer():
    torch.manual_seed(0)
    tok = make_tokenizer(tiny_tokenizer_config(horizon=H, action_dim=D, backbone="mlp")).eval()
    last = [m for m in tok.encoder.modules() if isinstance(m, torch.nn.Linear)][-1]
    with torch.no_grad():  # an untrained encoder maps every chunk near 0: spread its outputs over the FSQ levels
        last.weight.mul_(30.0)
    return tok


def test_chunk_set_cuts_windows_inside_episodes():
    episode = np.array([0] * 10 + [1] * 5 + [2] * 12)
    frame = np.concatenate([np.arange(10), np.arange(5), np.arange(12)])
    acts = np.arange(len(episode), dtype=np.float32)[:, None].repeat(D, 1)
    c = retrieval.chunk_set(acts, acts[:, :3], episode, frame, {0: "a", 1: "b", 2: "c"}, horizon=H, stride=2)
    # episode 0: starts 0, 2; episode 1: too short; episode 2: starts 15, 17, 19
    assert c.frames.tolist() == [0, 2, 0, 2, 4] and c.tasks.tolist() == ["a", "a", "c", "c", "c"]
    assert c.actions[2, :, 0].tolist() == list(range(15, 15 + H))


def test_neighbours_are_the_true_nearest_in_zq_from_other_tasks(tokenizer):
    chunks, _ = synthetic_chunks()
    flat = torch.from_numpy(chunks.actions.reshape(-1, D))
    tokenizer.set_normalization(flat.mean(0), flat.std(0) + 1e-3)  # the data's scale: codes that vary
    codes = retrieval.zq_codes(tokenizer, chunks.actions)
    with torch.no_grad():  # brute force: the tokenizer's own quantized coordinates, all pairwise distances
        z_q, _ = tokenizer.quantize(tokenizer.normalize(torch.from_numpy(chunks.actions)))
        full = torch.cdist(z_q.reshape(len(chunks), -1).double(), z_q.reshape(len(chunks), -1).double()).numpy()
    assert np.allclose(codes, z_q.reshape(len(chunks), -1).numpy())
    queries = [0, 31, 77]
    for distinct in (False, True):
        for res in retrieval.retrieve(codes, chunks, queries, k=2, distinct_tasks=distinct):
            q = res["query"]["index"]
            other = np.flatnonzero(chunks.tasks != chunks.tasks[q])
            assert len(np.unique(full[q, other].round(6))) > 10  # not a degenerate code: the check means something
            got = [nb["index"] for nb in res["neighbours"]]
            assert all(chunks.tasks[i] != chunks.tasks[q] for i in got)  # never the query's own task
            if distinct:  # the nearest chunk of each other task, nearest task first
                best = sorted((full[q, other[chunks.tasks[other] == t]].min(), t) for t in set(chunks.tasks[other]))
                assert [chunks.tasks[i] for i in got] == [t for _, t in best]
                assert np.allclose([nb["zq_distance"] for nb in res["neighbours"]], [d for d, _ in best])
            else:
                want = np.sort(full[q, other])[:2]
                assert np.allclose([nb["zq_distance"] for nb in res["neighbours"]], want)
                assert np.allclose(full[q, got], want)


def test_summary_tells_an_aligned_code_from_a_shuffled_one():
    chunks, kinds = synthetic_chunks()
    rng = np.random.default_rng(1)
    aligned = np.eye(4)[kinds] + rng.normal(0, 0.05, (len(kinds), 4))  # nearby codes = the same motion
    shuffled = aligned[rng.permutation(len(aligned))]
    queries = np.arange(len(chunks))
    a = retrieval.summary(aligned, chunks, queries, 20, np.random.default_rng(0))
    s = retrieval.summary(shuffled, chunks, queries, 20, np.random.default_rng(0))
    assert a["dtw_ratio"] < 0.3 and s["dtw_ratio"] > 0.7, (a, s)
    assert a["nn_traj_dtw"] < s["nn_traj_dtw"] and a["l2_ratio"] < s["l2_ratio"]


def test_ties_at_the_nearest_distance_count_as_their_mean():
    chunks, _ = synthetic_chunks(n_per_task=8, tasks=("a", "b"))  # task a: episodes 0 and 1, task b: 100, 101
    codes = np.zeros((len(chunks), 2))  # every chunk ties: the share is the other-task share of other episodes
    s = retrieval.summary(codes, chunks, np.array([0]), 5, np.random.default_rng(0))
    others = chunks.episodes != chunks.episodes[0]
    assert s["cross_task_nn_share"] == pytest.approx((chunks.tasks[others] != "a").mean()) == pytest.approx(8 / 12)


def test_dtw_is_zero_for_a_time_shifted_copy_and_l2_is_not():
    t = np.linspace(0, 1, 20)
    a = np.stack([np.clip(t * 2, 0, 1), 0 * t, 0 * t], -1)[None]
    b = np.stack([np.clip(t * 2 - 0.3, 0, 1), 0 * t, 0 * t], -1)[None]
    assert retrieval.dtw_distance(a, a)[0] == 0
    assert retrieval.dtw_distance(a, b)[0] < 0.5 * retrieval.l2_distance(a, b)[0]


def test_figure_and_tables_are_written(tokenizer, tmp_path):
    chunks, _ = synthetic_chunks()
    queries = retrieval.pick_queries(chunks, ["a", "b"], np.random.default_rng(0))
    assert [chunks.tasks[q] for q in queries] == ["a", "b"]
    res = retrieval.analyse(tokenizer, chunks, queries, 3, np.arange(10), 5, 0)
    retrieval.write_figure(chunks, res["queries"], tmp_path / "r.png", "test")
    assert (tmp_path / "r.png").stat().st_size > 5000
    doc = {"settings": {"tokenizer": "t", "align_weight": 0.1, "baseline_tokenizer": None, "dataset_root": "d",
                        "repo_id": "r", "horizon": H, "stride": 1, "num_chunks": len(chunks), "num_tasks": 3, "k": 3,
                        "distinct_tasks": True, "command": "python scripts/figure_retrieval.py ..."},
           "tokenizer": res}
    md = retrieval.render_markdown(doc)
    assert "no baseline tokenizer given" in md and md.count("| a ep ") == 2  # k=3, but only 2 other tasks
    json.dumps(doc)  # serializable
    with pytest.raises(ValueError, match="--query-tasks"):
        retrieval.pick_queries(chunks, ["zzz"], np.random.default_rng(0))
