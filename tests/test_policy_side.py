"""lerobot_baat.benchmark.policy_side (scripts/policy_side_metaworld.py): per-task token accuracy of a tiny BAAT
checkpoint on a two-task MetaWorld recording, beside a lerobot-eval output's success."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

pytest.importorskip("metaworld")

from baat_testing import tiny_tokenizer_config  # noqa: E402

from lerobot_baat.benchmark import policy_side  # noqa: E402

TASKS = "reach-v3,button-press-v3"
REPO = "local/policy_side"


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    """Two scripted demos of each task (short episodes: a few seconds to record)."""
    from lerobot_baat.benchmark.record_metaworld import parse_args, record_metaworld

    root = tmp_path_factory.mktemp("policy_side") / "demos"
    record_metaworld(parse_args([f"--tasks={TASKS}", "--episodes_per_task=2", f"--root={root}", "--seed=2000",
                                 f"--repo_id={REPO}"]))
    return root


@pytest.fixture(scope="module")
def checkpoint(demos, tmp_path_factory):
    """A tiny BAAT (30 tokenizer steps, then 20 policy steps on its labels), saved with its processors."""
    from policy_testing import batches, build, make_optim, tiny_policy_config, train_steps

    torch.manual_seed(0)
    policy, pre, post, ds = build((REPO, demos), tiny_policy_config(tokenizer=tiny_tokenizer_config(action_dim=4)))
    optimizer, scheduler = make_optim(policy, 50)
    train_steps(policy, pre, optimizer, scheduler, batches(ds, 16), 50)
    assert not policy.in_tokenizer_stage
    model = tmp_path_factory.mktemp("policy_side") / "pretrained_model"
    for obj in (policy, pre, post):
        obj.save_pretrained(model)
    return model


def test_episodes_by_task_reads_the_recorders_tasks(demos):
    assert policy_side.episodes_by_task(demos) == {"button-press-v3": [2, 3], "reach-v3": [0, 1]}
    assert policy_side.episodes_by_task(demos, 1) == {"button-press-v3": [2], "reach-v3": [0]}
    with pytest.raises(ValueError, match="max_episodes_per_task: expected an integer >= 1 or None, got 0"):
        policy_side.episodes_by_task(demos, 0)


def test_accuracies_are_the_tokenizers_labels_scored_per_task(demos, checkpoint):
    """Per task, over every frame: the teacher-forced accuracy is forward's on the token cache's labels (what
    training used), the open-loop one predict_labels' against them, the same whatever the batch size (batches
    weighted by their slots); a stride keeps every k-th frame."""
    from lerobot.datasets import LeRobotDataset, LeRobotDatasetMetadata
    from lerobot.datasets.factory import resolve_delta_timestamps

    from lerobot_baat.benchmark.closed_loop import load_policy
    from lerobot_baat.policy.token_cache import LABELS_KEY, OfflineTokenCache

    policy, pre = load_policy(checkpoint)
    by_task = policy_side.episodes_by_task(demos)
    got = policy_side.label_accuracy(policy, pre, REPO, demos, by_task, batch_size=7)
    assert sorted(got) == ["button-press-v3", "reach-v3"]
    cache = OfflineTokenCache.build(policy.tokenizer, REPO, str(demos))
    meta = LeRobotDatasetMetadata(REPO, root=demos)
    ds = LeRobotDataset(REPO, root=demos, delta_timestamps=resolve_delta_timestamps(policy.config, meta))
    episode = np.asarray(ds.hf_dataset["episode_index"])
    for task, eps in by_task.items():
        rows = np.flatnonzero(np.isin(episode, eps)).tolist()
        batch = pre(next(iter(torch.utils.data.DataLoader(torch.utils.data.Subset(ds, rows), batch_size=len(rows)))))
        labels = cache.lookup(batch["index"])
        with torch.no_grad():
            _, stats = policy.forward({**batch, LABELS_KEY: labels})
        open_loop = (policy.predict_labels(batch) == labels).float().mean(dim=(0, 1))
        r = got[task]
        assert r["frames"] == len(rows) and r["slots"] == len(rows) * policy.tokenizer.config.num_slots
        np.testing.assert_allclose(r["teacher_forced_acc"], [stats[f"acc_f{m}"] for m in range(4)], atol=1e-6)
        np.testing.assert_allclose(r["open_loop_acc"], open_loop.numpy(), atol=1e-6)
        assert r["nll"] == pytest.approx(stats["ar_loss"], rel=1e-5)
    strided = policy_side.label_accuracy(policy, pre, REPO, demos, {"reach-v3": [0]}, frame_stride=3)
    assert strided["reach-v3"]["frames"] == len(range(0, int((episode == 0).sum()), 3))


def test_labels_are_the_raw_chunk_and_open_loop_scores_the_policys_own_decoding(demos, checkpoint, monkeypatch):
    """The tokenizer encodes each frame's raw chunk (the window after its history step, as training labelled it), and
    the open-loop accuracy scores predict_labels: a decoding that gets factor 0 of every second slot wrong and the
    rest right scores 50% on f0 and 100% on the others, whatever the teacher-forced accuracy is."""
    from lerobot.datasets import LeRobotDataset

    from lerobot_baat.benchmark.closed_loop import load_policy

    policy, pre = load_policy(checkpoint)
    encode, seen = policy.tokenizer.encode, []
    monkeypatch.setattr(policy.tokenizer, "encode", lambda chunk: seen.append(chunk) or encode(chunk))

    def half_wrong(batch, generator=None):
        labels = encode(seen[-1]).long().clone()
        labels[:, ::2, 0] = (labels[:, ::2, 0] + 1) % policy.tokenizer.config.levels[0]
        return labels

    monkeypatch.setattr(policy, "predict_labels", half_wrong)
    got = policy_side.label_accuracy(policy, pre, REPO, demos, {"reach-v3": [0]}, batch_size=16)["reach-v3"]
    np.testing.assert_allclose(got["open_loop_acc"], [0.5, 1.0, 1.0, 1.0])
    h = policy.tokenizer.config.horizon
    ds = LeRobotDataset(REPO, root=demos, delta_timestamps={"action": [i / 80 for i in range(-1, h)]})
    torch.testing.assert_close(torch.cat(seen)[:5], torch.stack([ds[i]["action"][1:] for i in range(5)]))


def test_correlation_and_constant_sides():
    from scipy.stats import pearsonr, spearmanr

    x, y = [0.5, 0.6, 0.7, 0.9], [0.1, 0.4, 0.3, 0.8]
    c = policy_side.correlation(x, y)
    assert c["pearson_r"] == pytest.approx(pearsonr(x, y)[0]) and c["spearman_rho"] == pytest.approx(spearmanr(x, y)[0])
    assert c["pearson_p"] == pytest.approx(pearsonr(x, y)[1]) and c["n"] == 4
    assert policy_side.correlation(x, [0.5] * 4)["pearson_r"] is None  # constant success: undefined, not nan
    assert policy_side.correlation(x[:2], y[:2])["spearman_rho"] is None


def eval_output(folder, successes: dict[str, list[bool]]):
    """An eval_info.json as lerobot-eval writes it for --env.task=TASKS."""
    from lerobot_baat.benchmark.embodiments import get_embodiment

    per_task = [{"task_group": suite, "task_id": i, "metrics": {"successes": successes[name]}}
                for suite, names in get_embodiment("metaworld").resolve_tasks(TASKS) for i, name in enumerate(names)]
    folder.mkdir(parents=True)
    (folder / "eval_info.json").write_text(json.dumps({"per_task": per_task, "overall": {}}))
    return folder


def test_cli_puts_success_beside_accuracy(demos, checkpoint, tmp_path):
    greedy = eval_output(tmp_path / "greedy", {"reach-v3": [True, True], "button-press-v3": [False, True]})
    sampled = eval_output(tmp_path / "sampled", {"reach-v3": [False, False], "button-press-v3": [True, True]})
    out = tmp_path / "out"
    assert policy_side.main([f"--policy_path={checkpoint}", f"--dataset_root={demos}", f"--tasks={TASKS}",
                             f"--eval=greedy={greedy}", f"--eval=sampled={sampled}", "--max_episodes_per_task=1",
                             f"--out={out}"]) == 0
    doc = json.loads((out / "policy_side.json").read_text())
    assert doc["tasks"]["reach-v3"]["success"] == {"greedy": 1.0, "sampled": 0.0}
    assert doc["tasks"]["button-press-v3"]["success"] == {"greedy": 0.5, "sampled": 1.0}
    assert doc["correlation"]["greedy"]["teacher_forced"]["n"] == 2  # two tasks: too few for a correlation
    md = (out / "policy_side.md").read_text()
    assert "| reach-v3 |" in md and "success `sampled` (%)" in md and "--max_episodes_per_task=1" in md
    with pytest.raises(ValueError, match="--eval: expected NAME=DIR with a name of its own, got 'greedy'"):
        policy_side.main([f"--policy_path={checkpoint}", f"--dataset_root={demos}", "--eval=greedy",
                          f"--out={tmp_path / 'bad'}"])
    assert not (tmp_path / "bad").exists()
