"""Pieces of scripts/quickstart.sh beyond the LeRobot CLIs: replay SR, the report, argument errors."""

import json
import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
import scipy.stats
import torch
from baat_testing import tiny_tokenizer_config

from lerobot_baat.benchmark.record_metaworld import RecordMetaworldConfig, record_metaworld
from lerobot_baat.benchmark.replay_sr import reconstruct_episode, replay_success_rate
from lerobot_baat.benchmark.report import (
    across_seeds_text,
    combine_seeds,
    load_eval_info,
    paired_difference,
    paired_from_counts,
    paired_lines,
    row_lines,
    side_by_side,
    write_report,
)
from lerobot_baat.tokenizer.baat_tokenizer import BAATTokenizer

QUICKSTART = Path(__file__).resolve().parents[1] / "scripts" / "quickstart.sh"


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    root = tmp_path_factory.mktemp("qs") / "demos"
    record_metaworld(RecordMetaworldConfig(tasks="reach-v3", episodes_per_task=2, root=root, repo_id="local/qs", seed=3))
    return "local/qs", root


def test_replay_sr_of_a_tokenizer(demos):
    tok = BAATTokenizer(tiny_tokenizer_config(action_dim=4))
    result = replay_success_rate(tok, demos[0], str(demos[1]), n_action_steps=6)
    assert result["n_episodes"] == 2
    assert result["ground_truth_replay_success_rate"] == 1.0  # the harness replays demos faithfully
    assert 0.0 <= result["replay_success_rate"] <= 1.0 and result["recon_mse_normalized"] > 0
    with pytest.raises(ValueError, match="n_action_steps must be in"):
        replay_success_rate(tok, demos[0], str(demos[1]), n_action_steps=9)


@pytest.mark.parametrize("history", ["executed", "true", "none"])
def test_reconstruction_executes_n_steps_per_window_with_the_chosen_history(history, monkeypatch):
    """Windows start every n_action_steps; each is decoded with the history the option names."""
    tok = BAATTokenizer(tiny_tokenizer_config(action_dim=4))
    actions = torch.randn(23, 4).numpy()
    calls = []
    decode = tok.decode

    def spy(labels, given=None, *args, **kwargs):
        out = decode(labels, given, *args, **kwargs)
        calls.append((None if given is None else given.clone(), out.clone()))
        return out

    monkeypatch.setattr(tok, "decode", spy)
    recon, mse = reconstruct_episode(tok, actions, n_action_steps=6, history=history)
    assert len(calls) == 4 and recon.shape == (23, 4)  # windows at 0, 6, 12, 18
    for k, (given, out) in enumerate(calls):
        np.testing.assert_array_equal(recon[6 * k : 6 * k + 6], out[0, : len(recon[6 * k : 6 * k + 6])].numpy())
        if history == "none" or k == 0:
            assert given is None
        elif history == "true":
            np.testing.assert_array_equal(given.numpy(), actions[6 * k - 1 : 6 * k])
        else:  # the last action executed from the previous window's reconstruction
            torch.testing.assert_close(given, calls[k - 1][1][0, 5:6], rtol=0, atol=0)
    expected = ((tok.normalize(torch.from_numpy(recon)) - tok.normalize(torch.from_numpy(actions))) ** 2).mean()
    assert mse == pytest.approx(float(expected), rel=1e-5)
    with pytest.raises(ValueError, match="history: expected one of"):
        reconstruct_episode(tok, actions, n_action_steps=6, history="demo")


def test_report_from_eval_info(tmp_path):
    info = {"per_task": [
        {"task_group": "mt10", "task_id": 0, "metrics": {"successes": [True, False]}},
        {"task_group": "mt10", "task_id": 1, "metrics": {"successes": [True, True]}},
    ]}
    (tmp_path / "eval").mkdir()
    (tmp_path / "eval" / "eval_info.json").write_text(json.dumps(info))
    per_task = load_eval_info(tmp_path / "eval", "mt10")
    assert per_task["reach-v3"]["success_rate"] == 0.5 and per_task["push-v3"]["success_rate"] == 1.0
    assert per_task["reach-v3"]["successes"] == [True, False]  # in episode order, for paired comparisons
    paths = write_report({"baat": per_task}, tmp_path / "out", "t", ["note"])
    assert "| **mean** | **75.0** |" in paths["markdown"].read_text()
    assert paths["png"].stat().st_size > 1000
    assert json.loads(paths["json"].read_text())["mean_success"]["baat"] == 0.75


def test_paired_difference_counts_each_episode_once_against_its_twin():
    """a - b over the same episodes: (a_only - b_only) / n, the standard error of the per-episode differences,
    McNemar's z; keyed episodes must match on both sides."""
    a = {("s1", "reach"): [1, 1, 0, 0, 1], ("s1", "push"): [0, 0, 1]}
    b = {("s1", "reach"): [1, 0, 1, 0, 0], ("s1", "push"): [0, 1, 1]}
    p = paired_difference(a, b)
    assert (p["episodes"], p["a_only"], p["b_only"]) == (8, 2, 2)
    assert p["difference"] == 0.0 and p["mcnemar_z"] == 0.0 and p["se"] == pytest.approx((4 / 8) ** 0.5 / 8 ** 0.5)
    rng = np.random.default_rng(0)
    a = {t: list(rng.random(50) < 0.6) for t in "xyz"}
    b = {t: list((rng.random(50) < 0.5) | np.array(a[t]) & (rng.random(50) < 0.8)) for t in "xyz"}
    d = np.concatenate([np.array(a[t], float) - np.array(b[t], float) for t in "xyz"])
    p = paired_difference(a, b)
    assert p["difference"] == pytest.approx(d.mean()) and p["se"] == pytest.approx(d.std() / len(d) ** 0.5)
    assert p["mcnemar_z"] == pytest.approx(d.sum() / np.abs(d).sum() ** 0.5) and p["mcnemar_z"] != 0
    q = paired_difference(b, a)  # the sign follows the order of the arguments
    assert q["difference"] == pytest.approx(-p["difference"]) and (q["a_only"], q["b_only"]) == (p["b_only"], p["a_only"])
    with pytest.raises(ValueError, match=r"expected the same keys on both sides, got \['w'\]"):
        paired_difference({**a, "w": [True]}, b)
    with pytest.raises(ValueError, match="paired episodes of x: expected as many episodes on both sides, got 50 and 49"):
        paired_difference(a, {**b, "x": b["x"][:49]})


def test_side_by_side_pools_episodes_over_seeds_and_pairs_the_same_episodes(tmp_path):
    """Rows pool successes / episodes over their seeds; pairs difference (seed, task) episodes both rows ran, per
    seed and pooled; a missing run leaves its row or seed out."""
    def run(name, seed, *per_task):
        d = tmp_path / name / str(seed)
        d.mkdir(parents=True)
        (d / "eval_info.json").write_text(json.dumps({"per_task": [
            {"task_group": "mt10", "task_id": i, "metrics": {"successes": ep}} for i, ep in enumerate(per_task)]}))
        return d

    none = [0, 0, 0, 0]
    evals = {"a": {1: run("a", 1, [1, 1, 0, 0], [1, 0, 0, 0], [1, 0, 0, 0], [1, 1, 1, 0]),
                   2: run("a", 2, [1, 1, 1, 1], none, none, none)},
             "b": {1: run("b", 1, [1, 0, 0, 0], [1, 1, 0, 0], [1, 0, 0, 0], none), 2: tmp_path / "b" / "not_run"},
             "c": {1: tmp_path / "c" / "not_run"},
             "d": {1: run("d", 1, none, none, none, none), 2: run("d", 2, none, none, none, none)}}
    rows, pairs = side_by_side(evals, [("a", "b"), ("a", "c"), ("b", "a"), ("a", "d")], "mt10")
    assert set(rows) == {"a", "b", "d"} and rows["b"]["seeds"] == [1]
    ad = pairs.pop()  # two paired seeds: the pooled pair counts both, each seed its own
    assert (ad["seeds"], ad["pooled"]["episodes"], ad["pooled"]["a_only"], ad["pooled"]["b_only"]) == ([1, 2], 32, 11, 0)
    assert {s: v["a_only"] for s, v in ad["per_seed"].items()} == {1: 7, 2: 4}
    # across seeds, the seed is the unit: the mean of +7/16 and +4/16, their sample SD / sqrt(2) = 3/32; the t-test's
    # t = 11/3 has one degree of freedom, a Cauchy law: p = 1 - 2 atan(t) / pi
    assert ad["across_seeds"] == {"seeds": 2, "mean": pytest.approx(11 / 32), "se": pytest.approx(3 / 32), "positive": 2,
                                  "p": pytest.approx(1 - 2 * math.atan(11 / 3) / math.pi)}
    assert "| a - d | **+34.4 ± 8.4** | 1: +43.8 ± 12.4, 2: +25.0 ± 10.8 | 11 / 0 | +3.32 | 5 / 0 | +34.4 ± 9.4 (2 of 2 > 0, p 0.17) |" \
        in paired_lines([ad])
    a = rows["a"]
    assert (a["episodes"], a["mean_success"], a["per_seed"]) == (32, 11 / 32, {1: 7 / 16, 2: 0.25})
    assert a["binomial_se"] == pytest.approx((11 / 32 * 21 / 32 / 32) ** 0.5)
    assert [(p["a"], p["b"], p["seeds"]) for p in pairs] == [("a", "b", [1]), ("b", "a", [1])]
    ab, ba = pairs[0], pairs[1]
    # seed 1 only (b has no seed 2): a alone solves 1 reach + 3 episodes of task 3, b alone 1 push; task 2 ties
    assert (ab["pooled"]["episodes"], ab["pooled"]["a_only"], ab["pooled"]["b_only"]) == (16, 4, 1)
    assert ab["pooled"]["difference"] == 3 / 16 and ab["per_seed"][1] == ab["pooled"]
    assert (ab["task_seeds_better"], ab["task_seeds_worse"]) == (2, 1) and (ba["task_seeds_better"], ba["task_seeds_worse"]) == (1, 2)
    se = ((5 / 16 - (3 / 16) ** 2) / 16) ** 0.5
    assert f"| a - b | **+18.8 ± {100 * se:.1f}** | 1: +18.8 ± {100 * se:.1f} | 4 / 1 | +{3 / 5 ** 0.5:.2f} | 2 / 1 | - |" in paired_lines(pairs)
    assert ab["across_seeds"] == {"seeds": 1, "mean": 3 / 16, "se": None, "positive": 1, "p": None}


def test_row_lines_print_pooled_success_seeds_and_their_spread():
    rows = {"a": {"per_seed": {1000: 0.5, 1001: 0.7}, "mean_success": 0.6, "binomial_se": 0.0219, "episodes": 1000},
            "b": {"per_seed": {1000: 0.25}, "mean_success": 0.25, "binomial_se": 0.0194, "episodes": 500}}
    lines = row_lines(rows, {"a": "first", "b": "second"})
    assert lines[2] == f"| a | first | 60.0 ± 2.2 (1000) | 1000: 50.0, 1001: 70.0 | {100 * np.std([0.5, 0.7], ddof=1):.1f} |"
    assert lines[2].endswith("| 14.1 |") and lines[3] == "| b | second | 25.0 ± 1.9 (500) | 1000: 25.0 | - |"
    assert lines[0].startswith("| row | what | MT50 % ± binomial SE")


def test_combine_seeds_pools_counts_and_spreads_over_seeds():
    """Stored per-seed pairs (e.g. an earlier session's summary.json) combine like side_by_side's own: the pooled
    counts sum, the across-seeds SE is the seeds' sample SD / sqrt(seeds), a negative seed is not counted > 0, the p is
    scipy's one-sample t-test of the per-seed differences."""
    per_seed = {1000: paired_from_counts(60, 40, 500), 1001: paired_from_counts(50, 55, 500), "1002": paired_from_counts(80, 30, 500)}
    c = combine_seeds(per_seed)
    assert c["pooled"] == paired_from_counts(190, 125, 1500) and c["pooled"]["difference"] == pytest.approx(65 / 1500)
    d = np.array([20, -5, 50]) / 500
    assert c["across_seeds"]["mean"] == pytest.approx(d.mean()) and c["across_seeds"]["positive"] == 2
    assert c["across_seeds"]["se"] == pytest.approx(d.std(ddof=1) / 3 ** 0.5) and c["across_seeds"]["se"] != pytest.approx(d.std() / 3 ** 0.5)
    assert c["across_seeds"]["p"] == pytest.approx(scipy.stats.ttest_1samp(d, 0.0).pvalue)
    # every seed the same difference: no spread, so the mean is certain (p 0); all ties: p 1
    same = combine_seeds({s: paired_from_counts(30, 10, 500) for s in (1, 2, 3)})["across_seeds"]
    tied = combine_seeds({s: paired_from_counts(10, 10, 500) for s in (1, 2)})["across_seeds"]
    assert (same["se"], same["p"], tied["p"]) == (0.0, 0.0, 1.0)
    # the printed p: two decimals, one significant digit below 0.01
    assert across_seeds_text({"mean": 0.05, "se": 0.001, "seeds": 3, "positive": 3, "p": 4e-4}) == "+5.0 ± 0.1 (3 of 3 > 0, p 0.0004)"
    assert across_seeds_text({"mean": 0.05, "se": 0.03, "seeds": 3, "positive": 2, "p": 0.2371}) == "+5.0 ± 3.0 (2 of 3 > 0, p 0.24)"
    with pytest.raises(ValueError, match="expected at least one seed, got none"):
        combine_seeds({})


def test_quickstart_argument_errors(tmp_path):
    bad = subprocess.run(["bash", str(QUICKSTART), "--preset", "huge"], capture_output=True, text=True)
    assert bad.returncode == 2 and "--preset must be one of smoke, cpu, paper; got 'huge'" in bad.stderr
    (tmp_path / "taken").mkdir()
    taken = subprocess.run(["bash", str(QUICKSTART), "--preset", "smoke", "--out", str(tmp_path / "taken")],
                           capture_output=True, text=True)
    assert taken.returncode == 2 and "already exists" in taken.stderr


def test_report_from_aloha_eval_info(tmp_path):
    """aloha_state's eval_info.json names the task as its group (task_id 0); the MetaWorld names refuse it."""
    info = {"per_task": [{"task_group": "transfer_cube", "task_id": 0, "metrics": {"successes": [True, False, True, True]}}]}
    (tmp_path / "eval").mkdir()
    (tmp_path / "eval" / "eval_info.json").write_text(json.dumps(info))
    per_task = load_eval_info(tmp_path / "eval", "transfer_cube", "aloha")
    assert per_task == {"transfer_cube": {"success_rate": 0.75, "n_episodes": 4, "successes": [True, False, True, True]}}
    with pytest.raises(ValueError, match="unknown MetaWorld task"):
        load_eval_info(tmp_path / "eval", "transfer_cube")  # the default embodiment is MetaWorld
    paths = write_report({"baat": per_task}, tmp_path / "out", "t")
    assert "| transfer_cube | 75 |" in paths["markdown"].read_text() and paths["png"].stat().st_size > 1000


def test_quickstart_embodiment_argument_errors(tmp_path):
    def quickstart(*args):
        return subprocess.run(["bash", str(QUICKSTART), *args], check=False, capture_output=True, text=True, cwd=tmp_path)

    bad = quickstart("--embodiment", "humanoid", "--preset", "smoke")
    assert bad.returncode == 2 and "--embodiment must be one of metaworld, metaworld_pixels, aloha; got 'humanoid'" in bad.stderr
    paper = quickstart("--embodiment=aloha", "--preset", "paper")
    assert paper.returncode == 2 and "--preset for --embodiment aloha must be one of smoke, cpu; got 'paper'" in paper.stderr
    pixels = quickstart("--embodiment", "metaworld_pixels", "--preset", "paper")
    assert pixels.returncode == 2 and ("--preset for --embodiment metaworld_pixels must be one of smoke, cpu; got 'paper'"
                                       in pixels.stderr)
    (tmp_path / "taken").mkdir()
    taken = quickstart("--embodiment", "aloha", "--preset", "smoke", "--out", str(tmp_path / "taken"))
    assert taken.returncode == 2 and "already exists" in taken.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["taken"]  # nothing written, no default outputs/ folder


def test_quickstart_refuses_a_missing_aloha_tokenizer_preset(tmp_path):
    """The ALOHA tokenizer preset comes from lerobot_baat.benchmark.embodiments; without its file nothing runs."""
    import shutil
    import sys

    repo = tmp_path / "repo"
    (repo / "scripts").mkdir(parents=True)
    shutil.copy(QUICKSTART, repo / "scripts" / "quickstart.sh")
    shutil.copytree(QUICKSTART.parents[1] / "configs", repo / "configs")
    (repo / "configs" / "tokenizer_aloha_smoke.yaml").unlink()
    proc = subprocess.run(["bash", str(repo / "scripts" / "quickstart.sh"), "--embodiment", "aloha", "--preset", "smoke",
                           "--out", str(tmp_path / "out")], check=False, capture_output=True, text=True,
                          env={**os.environ, "PYTHON": sys.executable})
    assert proc.returncode == 2, proc.stderr
    assert "no BAAT tokenizer preset tokenizer_aloha_smoke.yaml for the aloha embodiment" in proc.stderr
    assert not (tmp_path / "out").exists()
