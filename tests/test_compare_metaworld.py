"""The comparison harness and its learning-rate sweep (`lerobot_baat.benchmark.compare` / `.sweep_lr`, behind
scripts/compare_metaworld.py and scripts/sweep_lr_metaworld.py): input checks and the
commands they would run (the full runs are documented commands, see docs/harness.md; the smoke preset takes
~5 minutes)."""

import importlib
import json
import os
import shlex
from pathlib import Path

import pytest
from baat_testing import record_reach_demos


@pytest.fixture(scope="module")
def compare():
    return importlib.import_module("lerobot_baat.benchmark.compare")


@pytest.fixture(scope="module")
def sweep():
    return importlib.import_module("lerobot_baat.benchmark.sweep_lr")


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    return record_reach_demos(tmp_path_factory.mktemp("compare") / "demos", "local/cmp")


def args_for(demos, out, *extra):
    return ["--dataset-root", str(demos), "--repo-id", "local/cmp", "--tasks", "reach-v3", "--out", str(out),
            "--preset", "smoke", *extra]


def test_refuses_eval_seeds_used_by_the_demonstrations(compare, demos, tmp_path):
    out = tmp_path / "out"
    with pytest.raises(ValueError, match="--eval-seed"):
        compare.main(args_for(demos, out, "--eval-seed", "1999", "--eval-episodes", "2"))  # 1999, 2000
    assert not out.exists()


def test_refuses_existing_output_and_bad_choices(compare, demos, tmp_path):
    with pytest.raises(FileExistsError, match="--out"):
        compare.main(args_for(demos, tmp_path))
    with pytest.raises(ValueError, match="--methods"):
        compare.main(args_for(demos, tmp_path / "a", "--methods", "baat,bet"))
    with pytest.raises(ValueError, match="--preset"):
        compare.main(args_for(demos, tmp_path / "b", "--preset", "huge"))


def test_dry_run_writes_the_same_harness_for_every_method(compare, demos, tmp_path):
    out = tmp_path / "dry"
    assert compare.main(args_for(demos, out, "--dry-run", "--steps", "7", "--batch-size", "5", "--seeds", "1,2",
                                 "--eval-episodes", "3", "--eval-seed", "500", "--lr-act", "0.002")) == 0
    lines = [ln for ln in (out / "commands.txt").read_text().splitlines() if ln and not ln.startswith("#")]
    cmds = [shlex.split(ln) for ln in lines]
    trains = [c for c in cmds if c[0].endswith("lerobot-train")]
    evals = [c for c in cmds if c[0].endswith("lerobot-eval")]
    tokenizers = [c for c in cmds if c[0].endswith("lerobot-baat-train-tokenizer")]
    # 5 trained methods x 2 seeds; 2 BAAT tokenizers per seed; 4 evaluation rows per seed on their bases' checkpoints
    assert len(trains) == 10 and len(evals) == 18 and len(tokenizers) == 4
    for c in trains:
        assert {"--steps=7", "--batch_size=5", "--policy.device=cpu", "--policy.push_to_hub=false"} <= set(c)
    # BAAT's trained rows run their policy preset as it is, its schedule included; ACT's recipe executes 16 of 20.
    for method, schedule in (("baat", []), ("baat_noalign", []), ("act", ["--policy.n_action_steps=16"])):
        rows = [c for c in trains if any(a.startswith(f"--job_name={method}_s") for a in c)]
        assert len(rows) == 2 and all([a for a in c if "n_action_steps" in a] == schedule for c in rows)
    for c in evals:
        assert {"--seed=500", "--eval.n_episodes=3", "--env.type=metaworld_state", "--env.task=reach-v3"} <= set(c)
    # After each evaluation, the latency of the very checkpoint it evaluated (batch 1, one thread).
    latencies = [c for c in cmds if "lerobot_baat.benchmark.latency" in c]
    assert [next(a for a in c if a.startswith("--policy_path=")).split("=", 1)[1] for c in latencies] == [
        next(a for a in c if a.startswith("--policy.path=")).split("=", 1)[1] for c in evals]
    assert all("--threads=1" in c for c in latencies)
    assert sorted(c for t in tokenizers for c in t if c.startswith("--tokenizer.align_weight")) == [
        "--tokenizer.align_weight=0.0", "--tokenizer.align_weight=0.0",
        "--tokenizer.align_weight=0.1", "--tokenizer.align_weight=0.1",
    ]
    # The schedule rows evaluate their base's checkpoint of the same seed, after it, with only their flags and
    # their output folder changed, and are timed at that schedule; they train nothing.
    notes = [ln for ln in (out / "commands.txt").read_text().splitlines() if ln.startswith("# ")]
    for method, base, flags in (("baat_exec8", "baat", ["--policy.n_action_steps=8"]),
                                ("act_exec8", "act", ["--policy.n_action_steps=8"]),
                                ("baat_exec1", "baat", ["--policy.n_action_steps=1"]),
                                ("act_te", "act", ["--policy.n_action_steps=1", "--policy.temporal_ensemble_coeff=0.01"])):
        assert not any(f"--job_name={method}_s" in " ".join(c) for c in trains)
        for seed in (1, 2):
            row = next(c for c in evals if f"/runs/{method}/seed{seed}/eval" in " ".join(c))
            ref = next(c for c in evals if f"/runs/{base}/seed{seed}/eval" in " ".join(c))
            assert f"--policy.path={out.resolve()}/runs/{base}/seed{seed}/train/checkpoints/last/pretrained_model" in row
            assert set(row) - set(ref) == set(flags) | {f"--output_dir={out.resolve()}/runs/{method}/seed{seed}/eval"}
            assert set(ref) - set(row) == {f"--output_dir={out.resolve()}/runs/{base}/seed{seed}/eval"}
            lat = next(c for c in cmds if "lerobot_baat.benchmark.latency" in c and f"/runs/{method}/seed{seed}/" in " ".join(c))
            assert set(flags) <= set(lat)
            assert notes.index(f"# {method} seed {seed} eval (dry run)") > notes.index(f"# {base} seed {seed} latency (dry run)")
    # Every tokenizer method replays its own policy's tokenizer, as the last stage of its pipeline (it needs only
    # the tokenizer, so an output from before the stage existed resumes without retraining); no other method does.
    replay_notes = [n for n in notes if n.endswith(" replay (dry run)")]
    assert sorted(n.split(" seed ")[0][2:] for n in replay_notes) == sorted(["baat", "baat_noalign"] * 2)
    for note in replay_notes:
        label = note[2:-len(" replay (dry run)")]
        assert notes[notes.index(note) - 1] == f"# {label} latency (dry run)"
    replays = [c for c in cmds if "lerobot_baat.benchmark.replay_sr" in c]
    for c in replays:
        tok = next(a for a in c if a.startswith("--tokenizer=")).split("=", 1)[1]
        out_json = next(a for a in c if a.startswith("--out=")).split("=", 1)[1]
        train = next(t for t in trains if f"--policy.tokenizer_path={tok}" in t)
        run_dir = next(a for a in train if a.startswith("--output_dir=")).split("=", 1)[1].rsplit("/train", 1)[0]
        assert out_json == f"{run_dir}/replay_sr.json"
        assert {"--max_episodes_per_task=3", "--tail_steps=8"} <= set(c)
    act = next(c for c in trains if "--policy.type=act" in c)
    assert "--policy.optimizer_lr=0.002" in act and any('"ENV": "MEAN_STD"' in a for a in act)
    assert "--policy.pretrained_backbone_weights=null" in act
    mlp = next(c for c in trains if "--policy.type=mlp_bc" in c)
    assert "--policy.optimizer_lr=0.01" in mlp


def test_kind_names_are_the_ar_policy_on_that_kind(compare, demos, tmp_path):
    """`--methods bin,fast,oat,baat` (the paper's row names) runs baat_bin / baat_fast / baat_oat; naming a method
    twice through an alias is refused, naming the flag."""
    def resolve(methods):
        return compare.resolve_settings(compare.build_parser().parse_args(args_for(demos, tmp_path / "o", "--methods", methods)))

    assert resolve("bin,fast,oat,baat,act").methods == ["baat_bin", "baat_fast", "baat_oat", "baat", "act"]
    with pytest.raises(ValueError, match="--methods: a method is named twice"):
        resolve("bin,baat_bin")
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------ scripts/sweep_lr_metaworld.py
def test_grid_parsing_names_the_field(sweep):
    assert sweep.parse_grid(["act=1e-4,3e-4", "mlp_bc=0.001"]) == {"act": [1e-4, 3e-4], "mlp_bc": [1e-3]}
    for bad in (["bet=1e-3"], ["act"], ["act=x"], ["act=0"], ["act=1e-3,1e-3"], ["act=1e-3", "act=1e-4"], []):
        with pytest.raises(ValueError, match="--grid"):
            sweep.parse_grid(bad)


def test_best_lr_prefers_success_then_lower_loss(sweep):
    rows = [{"lr": 1e-4, "mean_success": 0.5, "last_logged_loss": 0.2},
            {"lr": 3e-4, "mean_success": 0.5, "last_logged_loss": 0.1},
            {"lr": 1e-3, "mean_success": 0.3, "last_logged_loss": 0.01},
            {"lr": 3e-3, "mean_success": None}]
    assert sweep.best_lr(rows) == 3e-4
    assert sweep.best_lr([{"lr": 1e-3, "mean_success": None}]) is None


def test_baat_sweep_needs_a_tokenizer_and_writes_nothing(sweep, demos, tmp_path):
    out = tmp_path / "out"
    with pytest.raises(ValueError, match="--baat-tokenizer"):
        sweep.main(args_for(demos, out, "--grid", "baat=1e-3,3e-3"))
    assert not out.exists()


def test_dry_run_runs_each_learning_rate_through_the_comparison_harness(sweep, demos, tmp_path):
    out = tmp_path / "dry"
    assert sweep.main(args_for(demos, out, "--dry-run", "--steps", "9", "--eval-seed", "700",
                               "--grid", "act=1e-4,1e-3", "--grid", "mlp_bc=3e-3")) == 0
    cmds = [shlex.split(ln) for ln in (out / "commands.txt").read_text().splitlines() if ln and not ln.startswith("#")]
    trains = [c for c in cmds if c[0].endswith("lerobot-train")]
    evals = [c for c in cmds if c[0].endswith("lerobot-eval")]
    assert len(trains) == len(evals) == 3
    lrs = sorted((next(a for a in c if a.startswith("--policy.type=")), next(a for a in c if "optimizer_lr" in a))
                 for c in trains)
    assert lrs == [("--policy.type=act", "--policy.optimizer_lr=0.0001"), ("--policy.type=act", "--policy.optimizer_lr=0.001"),
                   ("--policy.type=mlp_bc", "--policy.optimizer_lr=0.003")]
    out_dirs = {next(a for a in c if a.startswith("--output_dir=")) for c in trains}
    assert len(out_dirs) == 3  # every point in its own folder
    assert all("--steps=9" in c for c in trains) and all("--seed=700" in c for c in evals)


def test_sweep_points_skip_the_replay_stage_and_the_flag_is_checked(sweep, compare, demos, tmp_path):
    """A sweep scores policy success only, so its points have no replay stage unless asked for."""
    out = tmp_path / "dry"
    tok = tmp_path / "tok"
    tok.mkdir()
    (tok / "config.json").write_text("{}")
    assert sweep.main(args_for(demos, out, "--dry-run", "--baat-tokenizer", str(tok), "--grid", "baat=1e-3")) == 0
    assert "replay_sr" not in (out / "commands.txt").read_text()
    assert sweep.main(args_for(demos, tmp_path / "dry2", "--dry-run", "--baat-tokenizer", str(tok), "--grid", "baat=1e-3",
                               "--replay-episodes-per-task", "2")) == 0
    assert "--max_episodes_per_task=2" in (tmp_path / "dry2" / "commands.txt").read_text()
    with pytest.raises(ValueError, match="--replay-episodes-per-task: expected an integer >= 0, got -1"):
        compare.main(args_for(demos, tmp_path / "bad", "--replay-episodes-per-task", "-1"))
    assert not (tmp_path / "bad").exists()


def test_schedule_rows_need_their_base_method(compare, demos, tmp_path):
    """A schedule row evaluates its base method's checkpoint: without the base in --methods it is refused, naming
    both, before anything is written."""
    out = tmp_path / "alone"
    with pytest.raises(ValueError, match="--methods: act_te evaluates act's checkpoint .a schedule row., so expected act "
                                         "in --methods too, got 'baat,act_te'"):
        compare.main(args_for(demos, out, "--dry-run", "--methods", "baat,act_te"))
    assert not out.exists()


def test_baat_runs_its_preset_and_the_schedule_rows_name_what_they_evaluate(compare, demos, aloha_demos, tmp_path):
    """`baat` is the policy preset as it is: the MetaWorld cpu preset replans every step (n_action_steps 1), so
    there the paper's 16 of 20 is the baat_exec16 row and baat_exec1 would repeat baat's row: it is left out of the
    default --methods and refused by name; on ALOHA (16 of 20) the other way round."""
    def resolve(args):
        return compare.resolve_settings(compare.build_parser().parse_args(args))

    metaworld = resolve(args_for(demos, tmp_path / "a", "--preset", "cpu"))
    aloha = resolve(aloha_args(aloha_demos, tmp_path / "b", "--preset", "cpu"))
    schedules = ["baat_exec16", "baat_exec8", "baat_exec1", "act_exec8", "act_te"]
    assert [m for m in metaworld.methods if m in schedules] == ["baat_exec16", "baat_exec8", "act_exec8", "act_te"]
    assert [m for m in aloha.methods if m in schedules] == ["baat_exec8", "baat_exec1", "act_exec8", "act_te"]
    with pytest.raises(ValueError, match=r"--methods: baat_exec1 evaluates --policy.n_action_steps=1 on baat's "
                                         r"checkpoint, which is baat's own schedule \(baat_metaworld_cpu.yaml\)"):
        resolve(args_for(demos, tmp_path / "c", "--preset", "cpu", "--methods", "baat,baat_exec1"))
    with pytest.raises(ValueError, match=r"--methods: baat_exec16 evaluates --policy.n_action_steps=16 .*\(baat_aloha_cpu"):
        resolve(aloha_args(aloha_demos, tmp_path / "d", "--preset", "cpu", "--methods", "baat,baat_exec16"))
    # ACT's recipe executes 16 of 20: every step (act_exec1) is another schedule.
    assert resolve(args_for(demos, tmp_path / "e", "--methods", "act,act_exec1")).methods == ["act", "act_exec1"]
    assert not any((tmp_path / x).exists() for x in "abcde")


def test_chunk_control_and_sampled_rows_change_only_their_own_flags(compare, demos, tmp_path):
    """mlp_bc_chunk is mlp_bc's recipe (its lr, --lr-mlp-bc included, and warm-up; no lr flag of its own) with only
    the chunk flags added; baat_sampled evaluates baat's checkpoint with only the decoding flags added."""
    out = tmp_path / "dry"
    assert compare.main(args_for(demos, out, "--dry-run", "--lr-mlp-bc", "0.005",
                                 "--methods", "baat,baat_sampled,mlp_bc,mlp_bc_chunk")) == 0
    cmds = [shlex.split(ln) for ln in (out / "commands.txt").read_text().splitlines() if ln and not ln.startswith("#")]

    def row(tool, method, key):
        return next(c for c in cmds if c[0].endswith(tool) and f"/runs/{method}/seed1000/{key}" in " ".join(c))

    chunk, floor = row("lerobot-train", "mlp_bc_chunk", "train"), row("lerobot-train", "mlp_bc", "train")
    runs = out.resolve() / "runs"
    assert set(chunk) - set(floor) == {"--policy.chunk_size=20", "--policy.n_action_steps=1",
                                       f"--output_dir={runs}/mlp_bc_chunk/seed1000/train", "--job_name=mlp_bc_chunk_s1000"}
    assert {"--policy.optimizer_lr=0.005", "--policy.scheduler_warmup_steps=3"} <= set(chunk)
    sampled, greedy = row("lerobot-eval", "baat_sampled", "eval"), row("lerobot-eval", "baat", "eval")
    assert set(sampled) - set(greedy) == {"--policy.decoding=sample", "--policy.temperature=1.0",
                                          f"--output_dir={runs}/baat_sampled/seed1000/eval"}
    assert "--lr-mlp-bc-chunk" not in compare.build_parser().format_help()


def test_policy_side_rows_train_on_the_same_seeds_tokenizer_of_their_row(compare, demos, tmp_path):
    """baat_ss trains no tokenizer and replays none: its lerobot-train is baat's, with baat's tokenizer of the same
    seed and its own flag, output and label cache; it runs after baat in baat's job, and needs baat in --methods."""
    out = tmp_path / "dry"
    assert compare.main(args_for(demos, out, "--dry-run", "--methods", "baat,baat_ss", "--seeds", "1000,1001")) == 0
    cmds = [shlex.split(ln) for ln in (out / "commands.txt").read_text().splitlines() if ln and not ln.startswith("#")]
    runs = out.resolve() / "runs"
    assert [c for c in cmds if f"{runs}/baat_ss/" in " ".join(c) and not c[0].endswith(("lerobot-train", "lerobot-eval"))
            and "latency" not in " ".join(c)] == []
    for seed in (1000, 1001):
        lever, baat = (next(c for c in cmds if c[0].endswith("lerobot-train") and f"/runs/{m}/seed{seed}/" in " ".join(c))
                       for m in ("baat_ss", "baat"))
        assert f"--policy.tokenizer_path={runs}/baat/seed{seed}/tokenizer/tokenizer" in lever
        assert set(lever) - set(baat) == {"--policy.scheduled_sampling=0.5", f"--output_dir={runs}/baat_ss/seed{seed}/train",
                                          f"--job_name=baat_ss_s{seed}",
                                          f"--policy.token_cache_dir={runs}/baat_ss/seed{seed}/token_cache"}
    s = compare.resolve_settings(compare.build_parser().parse_args(args_for(demos, tmp_path / "r", "--methods",
                                                                            "baat_ss_sampled,baat,baat_ss")))
    jobs = compare.running.groups([(s, p) for p in compare.build_pipelines(s)])
    assert [[p.method for _, p in g] for g in jobs] == [["baat", "baat_ss", "baat_ss_sampled"]]
    with pytest.raises(ValueError, match="--methods: baat_ss trains on baat's tokenizer, so expected baat in --methods "
                                         "too, got 'baat_ss'"):
        compare.main(args_for(demos, tmp_path / "alone", "--dry-run", "--methods", "baat_ss"))
    from lerobot_baat.benchmark.compare.settings import Method

    with pytest.raises(ValueError, match="Method x.tokenizer_of: expected it on a \"baat\" row without tokenizer "
                                         "overrides"):
        Method("x", "baat", tokenizer={"align_weight": 0.0}, tokenizer_of="baat")
    assert not (tmp_path / "alone").exists() and not (tmp_path / "r").exists()


def test_a_row_that_needs_a_policy_side_row_runs_after_it_and_shares_its_fate(compare, monkeypatch):
    """baat_ss_sampled evaluates baat_ss's checkpoint, which trains on baat's tokenizer: one job, in that order;
    each runs anew when what it needs trained anew (baat_ss_sampled of seed 1: baat was reused, baat_ss was not),
    and baat_ss's failure fails the row that needs it, without running it."""
    from types import SimpleNamespace

    running, calls = compare.running, []

    def fake_run(p, s, env, commands, bar, inputs_changed=False):
        calls.append((p.label, inputs_changed))
        p.reused = ["tokenizer", "train"] if (p.method, p.seed) == ("baat", 1) else []
        if (p.method, p.seed) == ("baat_ss", 2):
            p.error = "boom"
        return p

    s, P = SimpleNamespace(), compare.Pipeline
    runs = [(s, P("baat_ss_sampled", 1, None, base="baat_ss")), (s, P("baat_ss", 1, None, base="baat")),
            (s, P("baat", 1, None)), (s, P("baat", 2, None)), (s, P("baat_ss", 2, None, base="baat")),
            (s, P("baat_ss_sampled", 2, None, base="baat_ss"))]
    jobs = running.groups(runs)
    assert [[p.label for _, p in g] for g in jobs] == [["baat seed 1", "baat_ss seed 1", "baat_ss_sampled seed 1"],
                                                       ["baat seed 2", "baat_ss seed 2", "baat_ss_sampled seed 2"]]
    monkeypatch.setattr(running, "run_pipeline", fake_run)
    for g in jobs:
        running.run_group(g, {}, None, SimpleNamespace(update=lambda n: None))
    assert calls == [("baat seed 1", False), ("baat_ss seed 1", False), ("baat_ss_sampled seed 1", True),
                     ("baat seed 2", False), ("baat_ss seed 2", True)]
    assert runs[5][1].error == "needs the checkpoint of baat_ss seed 2, which failed"


def test_recipe_of_must_name_a_lerobot_row_with_its_own_recipe(compare):
    from lerobot_baat.benchmark.compare.settings import Method, _by_name

    floor = Method("mlp_bc", "lerobot", policy={"type": "mlp_bc"})
    with pytest.raises(ValueError, match="Method x.recipe_of: expected a \"lerobot\" row with its own recipe declared "
                                         "before it, got 'act'"):
        _by_name((floor, Method("x", "lerobot", policy={"type": "mlp_bc"}, recipe_of="act")))
    with pytest.raises(ValueError, match="Method y.recipe_of: expected it on a \"lerobot\" row only"):
        Method("y", "schedule", base="mlp_bc", recipe_of="mlp_bc")


def test_removed_methods_are_refused(compare, demos, tmp_path):
    """The rows of experiments that measured no gain are gone (CHANGELOG.md has their numbers)."""
    for method in ("baat_hlgauss", "baat_ema", "baat_actloss", "baat_deep", "baat_nested", "baat_beta1",
                   "baat_beta1_noalign"):
        with pytest.raises(ValueError, match=f"--methods: expected a comma list among .*got 'baat,{method}'"):
            compare.main(args_for(demos, tmp_path / method, "--dry-run", "--methods", f"baat,{method}"))
    assert list(tmp_path.iterdir()) == []


def test_schedule_rows_run_after_their_base_and_share_its_fate(compare, monkeypatch):
    """Each schedule row runs in its base's job, after it (same seed); it fails without running when the base
    failed, runs all its stages anew when the base trained anew (a --resume must not keep an evaluation of the old
    checkpoint), may reuse them when the base's training was reused, and takes the base's parameter counts."""
    from types import SimpleNamespace

    running = compare.running
    calls = []

    def fake_run(p, s, env, commands, bar, inputs_changed=False):
        calls.append((p.label, inputs_changed))
        if p.method == "act":
            p.error = "boom"
        elif p.base is None:
            p.result = {"mean_success": 0.5, "num_total_params": 7}
            p.reused = ["tokenizer", "train"] if p.seed == 2 else ["tokenizer"]
        return p

    monkeypatch.setattr(running, "run_pipeline", fake_run)
    s, P = SimpleNamespace(), compare.Pipeline
    runs = [(s, P("baat_exec1", 1, None, base="baat")), (s, P("baat", 1, None)), (s, P("act", 1, None)),
            (s, P("act_te", 1, None, base="act")), (s, P("baat", 2, None)), (s, P("baat_exec1", 2, None, base="baat"))]
    jobs = running.groups(runs)
    assert [[p.label for _, p in g] for g in jobs] == [["baat seed 1", "baat_exec1 seed 1"], ["act seed 1", "act_te seed 1"],
                                                       ["baat seed 2", "baat_exec1 seed 2"]]
    updates = []
    for g in jobs:
        running.run_group(g, {}, None, SimpleNamespace(update=updates.append))
    assert calls == [("baat seed 1", False), ("baat_exec1 seed 1", True), ("act seed 1", False), ("baat seed 2", False),
                     ("baat_exec1 seed 2", False)]
    assert runs[3][1].error == "needs the checkpoint of act seed 1, which failed" and updates == [0]
    assert runs[0][1].result == {"num_total_params": 7} and runs[0][1].error is None
    with pytest.raises(ValueError, match="baat_exec1 seed 3: needs baat's run of seed 3, which is not run here"):
        running.groups([(s, P("baat", 1, None)), (s, P("baat_exec1", 3, None, base="baat"))])


def test_report_gives_binomial_error_and_each_tokenizer_row(compare, tmp_path):
    """comparison.md: success with the binomial SE of all of a method's episodes, and a tokenizer table with
    the MSE, raw MAE, replay SR, tokens and labels per chunk and malformed decodes of each tokenizer method."""
    from types import SimpleNamespace

    def run(method, seed, successes, **fields):  # 2 tasks x 10 episodes
        per_task = {t: {"success_rate": k / 10, "n_episodes": 10, "successes": [True] * k + [False] * (10 - k)}
                    for t, k in zip("ab", successes)}
        return compare.Pipeline(method, seed, None, result={"mean_success": sum(successes) / 20, "per_task": per_task,
                                                             "train_wall_s": 1.0, "eval_wall_s": 1.0,
                                                             "policy_train_cpu_s": 3.0, **fields})
    baat_fields = {"tokenizer_type": "baat", "tokenizer_recon_mse": 0.02, "tokenizer_mae_raw": 0.04,
                   "replay_success_rate": 0.4, "replay_success_rate_tail": 0.6, "tokenizer_tokens_per_chunk": 16.0,
                   "tokenizer_labels_per_chunk": 64.0}
    fast_fields = {"tokenizer_type": "fast", "tokenizer_recon_mse": 0.001, "tokenizer_mae_raw": 0.002,
                   "tokenizer_tokens_per_chunk": 19.0, "tokenizer_labels_per_chunk": 19.0, "tokenizer_malformed_rate": 0.01}
    pipelines = [run("baat", 1, (5, 7), **baat_fields), run("baat", 2, (7, 9), **{**baat_fields, "replay_success_rate": 0.5}),
                 run("baat_fast", 1, (2, 4), **{**fast_fields, "tokenizer_tokens_per_chunk": 21.0}),
                 run("baat_fast", 2, (3, 3), **fast_fields), run("act", 1, (10, 0))]
    s = SimpleNamespace(methods=["baat", "baat_fast", "act"], lrs={"baat": 0.01, "act": 3e-4}, steps=3, batch_size=2)
    methods = compare.report.summarize(s, pipelines)
    assert methods["baat"]["episodes"] == 40 and methods["baat"]["mean_success"] == pytest.approx(0.7)
    assert methods["baat"]["binomial_se"] == pytest.approx((0.7 * 0.3 / 40) ** 0.5)  # 0.0725, not the seeds' std 0.1
    assert methods["act"]["binomial_se"] == pytest.approx(0.5 / 20 ** 0.5)
    table = compare.report.tokenizer_table(methods)
    assert table[-2] == "| baat | baat | 0.02 | 0.0400 | 45.0 / 60.0 | 16.0 | 64.0 | - |"
    assert table[-1] == "| baat_fast | fast | 0.001 | 0.0020 | - | 20.0 | 19.0 | 1.00 |"
    assert not any(row.startswith("| act ") for row in table)
    # Paired with baat on the seeds both ran: act (10, 0) vs baat (5, 7) at seed 1: 5 episodes only act
    # solved, 7 only baat; baat_fast solved a subset of baat's at both seeds (16 only baat, of 40).
    act_paired = dict(methods["act"]["paired_vs_baat"])
    assert act_paired.pop("seeds") == ["1"] and act_paired.pop("across_seeds")["se"] is None
    assert act_paired == pytest.approx({"episodes": 20, "a_only": 5, "b_only": 7, "difference": -0.1,
                                        "se": ((12 / 20 - 0.01) / 20) ** 0.5, "mcnemar_z": -2 / 12 ** 0.5})
    assert methods["baat_fast"]["paired_vs_baat"]["difference"] == pytest.approx(-0.4)
    assert methods["baat_fast"]["paired_vs_baat"]["mcnemar_z"] == pytest.approx(-4.0)
    assert "paired_vs_baat" not in methods["baat"]
    paired = compare.report.paired_table(methods)
    # across the two seeds of baat_fast: -6 and -10 of 20 episodes, mean -0.4, SE 0.1 (sample SD / sqrt 2); t = 4 with
    # one degree of freedom (a Cauchy law): p = 1 - 2 atan(4) / pi = 0.156
    assert paired[-2:] == ["| baat_fast | -40.0 ± 7.7 (40 episodes) | 0 / 16 | -4.00 | 1, 2 | -40.0 ± 10.0 (0 of 2 > 0, p 0.16) |",
                           "| act | -10.0 ± 17.2 (20 episodes) | 5 / 7 | -0.58 | 1 | - |"]
    # The whole comparison.md, with a bin row beside the fast one (fixed-length kinds have no p99 or malformed).
    bin_fields = {**baat_fields, "tokenizer_type": "bin", "tokenizer_recon_mse": 7.9e-6, "tokenizer_tokens_per_chunk": 20.0,
                  "tokenizer_labels_per_chunk": 80.0}
    pipelines.append(run("baat_bin", 1, (1, 1), **bin_fields))
    pipelines[2].result["tokenizer_tokens_p99"] = 30.0
    s.methods.insert(2, "baat_bin")
    # a schedule row: baat's checkpoint replanning every step (no training of its own: train_wall_s None)
    pipelines += [run("baat_exec1", 1, (8, 9), train_wall_s=None, policy_train_cpu_s=None),
                  run("baat_exec1", 2, (7, 10), train_wall_s=None, policy_train_cpu_s=None)]
    s.methods.append("baat_exec1")
    s.__dict__.update(embodiment=SimpleNamespace(title="MetaWorld-state", episode_length=500), preset="cpu",
                      repo_id="local/x", dataset_root="/d", tasks="a,b", task_names=["a", "b"], eval_episodes=10,
                      eval_seeds=list(range(1000, 1010)), episode_length=None, seeds=[1, 2], num_workers=0, jobs=1,
                      tokenizer_steps=None, lr_tokenizer=None)
    meta = {"dataset": {"episodes_per_task": {"a": 10, "b": 10}, "recorded_seed_range": [0, 9]},
            "machine": {"processor": "x", "cpu_model": "CPU-9", "cpus": 2, "torch": "t", "lerobot": "l", "numpy": "n",
                        "mujoco": "m"}, "load_start": [0], "load_end": [0],
            "started": "now", "total_wall_s": 1.0, "reused_tokenizers": {}, "tokenizer_config": "cfg.yaml"}
    path = tmp_path / "comparison.md"
    compare.report.write_markdown(s, {"settings": meta, "methods": compare.report.summarize(s, pipelines)}, path)
    text = path.read_text()
    assert "| baat | 70.0 ± 7.2 (40 episodes) | 60.0, 80.0 |" in text
    assert "| act | -10.0 ± 17.2 (20 episodes) | 5 / 7 | -0.58 | 1 | - |" in text  # the paired table
    # the schedule row: its base's checkpoint and flags instead of a training cost; paired with baat (+5 of 20 at
    # seed 1, +1 at seed 2) and as the second reference (act at seed 1: 10 + 0 vs 8 + 9 successes, 2 / 9 alone)
    assert "| baat_exec1 | 85.0 ± 5.6 (40 episodes) | 85.0, 85.0 | - | - (baat's checkpoint, --policy.n_action_steps=1) |" in text
    assert "| baat_exec1 | +15.0 ± 5.6 (40 episodes) | 6 / 0 | +2.45 | 1, 2 | +15.0 ± 10.0 (2 of 2 > 0, p 0.37) |" in text
    assert "Paired with baat_exec1" in text and "| act | -35.0 ± 14.6 (20 episodes) | 2 / 9 | -2.11 | 1 | - |" in text
    assert "| baat_exec1 | - | - | - | " in text  # its cost row: no tokenizer or training CPU of its own
    assert "| baat_bin | bin | 7.9e-06 | 0.0400 | 40.0 / 60.0 | 20.0 | 80.0 | - |" in text
    assert "held-out 21.0 tokens per chunk (p99 30), 1.00 percent malformed decodes" in text
    assert "- machine: x (CPU-9), 2 CPUs, torch t, lerobot l, numpy n, mujoco m; load average" in text


def test_every_row_is_also_paired_with_the_one_step_floor(compare):
    """A user choosing a policy reads each row against mlp_bc: its own paired table, baat in it."""
    from types import SimpleNamespace

    def run(method, successes):  # 2 tasks x 10 episodes, seed 1
        per_task = {t: {"success_rate": k / 10, "n_episodes": 10, "successes": [True] * k + [False] * (10 - k)}
                    for t, k in zip("ab", successes)}
        return compare.Pipeline(method, 1, None, result={"mean_success": sum(successes) / 20, "per_task": per_task,
                                                         "train_wall_s": 1.0, "eval_wall_s": 1.0})
    s = SimpleNamespace(methods=["baat", "mlp_bc"], lrs={"baat": 0.01, "mlp_bc": 0.01}, steps=3, batch_size=2)
    methods = compare.report.summarize(s, [run("baat", (5, 7)), run("mlp_bc", (9, 9))])
    assert methods["baat"]["paired_vs_mlp_bc"]["difference"] == pytest.approx(-0.3)
    assert methods["mlp_bc"]["paired_vs_baat"]["difference"] == pytest.approx(0.3)
    paired = compare.report.paired_table(methods)
    assert any(line.startswith("Paired with mlp_bc ") for line in paired)
    assert "| baat | -30.0 ± 10.2 (20 episodes) | 0 / 6 | -2.45 | 1 | - |" in paired


def test_machine_info_names_the_cpu_model_and_the_numeric_packages(compare):
    """Two runs in one venv on different hosts differ: the record names the host's CPU model and
    the versions of torch, numpy and mujoco, read from this machine."""
    from importlib.metadata import version

    import torch

    info = compare.machine_info()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        models = [ln.split(":", 1)[1].strip() for ln in cpuinfo.read_text().splitlines() if ln.startswith("model name")]
        assert info["cpu_model"] == models[0]
    assert (info["torch"], info["numpy"], info["mujoco"]) == (torch.__version__, version("numpy"), version("mujoco"))
    assert f"({info['cpu_model']}), {os.cpu_count()} CPUs, torch {torch.__version__}" in compare.machine_line(info)


# ------------------------------------------------------------------ the ALOHA embodiment
ALOHA_DEMO_SEED = 3000


@pytest.fixture(scope="module")
def aloha_demos(tmp_path_factory):
    """One scripted transfer-cube demonstration recorded from seed 3000."""
    from lerobot_baat.benchmark.record_aloha import main as record_aloha

    root = tmp_path_factory.mktemp("compare_aloha") / "demos"
    record_aloha([f"--root={root}", "--episodes_per_task=1", "--repo_id=local/cmp_aloha", f"--seed={ALOHA_DEMO_SEED}"])
    return root


def aloha_args(demos, out, *extra):
    return ["--dataset-root", str(demos), "--repo-id", "local/cmp_aloha", "--out", str(out), *extra]


def commands(out):
    cmds = [shlex.split(ln) for ln in (out / "commands.txt").read_text().splitlines() if ln and not ln.startswith("#")]
    return {tool: [c for c in cmds if c[0].endswith(tool)]
            for tool in ("lerobot-baat-train-tokenizer", "lerobot-train", "lerobot-eval")}


def test_dry_run_on_an_aloha_dataset_is_the_measured_aloha_recipe(compare, aloha_demos, tmp_path):
    """The dataset's recorder picks aloha_state, the ALOHA tokenizer preset, the cpu preset's 2000 steps at batch
    64 with one data worker, 20 episodes of transfer_cube, and ALOHA's learning rates (docs/benchmarks.md)."""
    for embodiment_flag in ([], ["--embodiment", "aloha"]):
        out = tmp_path / f"dry{len(embodiment_flag)}"
        assert compare.main(aloha_args(aloha_demos, out, "--dry-run", "--preset", "cpu", *embodiment_flag)) == 0
        cmds = commands(out)
        trains, evals = cmds["lerobot-train"], cmds["lerobot-eval"]
        # 5 trained methods, 2 BAAT tokenizers, 4 schedule rows evaluating baat's and act's checkpoints
        assert len(trains) == 5 and len(evals) == 9 and len(cmds["lerobot-baat-train-tokenizer"]) == 2
        for c in cmds["lerobot-baat-train-tokenizer"]:
            assert f"--config_path={compare.REPO_ROOT / 'configs' / 'tokenizer_aloha_cpu.yaml'}" in c
        for c in trains:
            assert {"--steps=2000", "--batch_size=64", "--num_workers=1", "--log_freq=100", "--save_freq=2000"} <= set(c)
        for c in evals:
            assert {"--env.type=aloha_state", "--env.task=transfer_cube", "--env.render_mode=null", "--eval.n_episodes=20",
                    "--eval.batch_size=10", "--eval.use_async_envs=false", "--seed=1000"} <= set(c)
            assert not any(a.startswith("--env.episode_length") for a in c)  # the env's 400 steps
        lr = {m: next(a for a in next(c for c in trains if f"--job_name={m}_s1000" in c) if "optimizer_lr" in a)
              for m in ("baat", "act", "mlp_bc", "diffusion")}
        assert lr == {"baat": "--policy.optimizer_lr=0.001", "act": "--policy.optimizer_lr=0.0003", "mlp_bc": "--policy.optimizer_lr=0.01",
                      "diffusion": "--policy.optimizer_lr=0.0003"}
        baat = next(c for c in trains if "--job_name=baat_s1000" in c)
        assert f"--config_path={compare.REPO_ROOT / 'configs' / 'baat_aloha_cpu.yaml'}" in baat
        assert "--policy.scheduler_warmup_steps=200" in baat
        act = next(c for c in trains if "--job_name=act_s1000" in c)
        assert set(compare.ACT_FLAGS) <= set(act)
    # An explicit --lr wins over the embodiment's default.
    out = tmp_path / "lr"
    assert compare.main(aloha_args(aloha_demos, out, "--dry-run", "--methods", "baat", "--lr-baat", "0.005")) == 0
    assert "--policy.optimizer_lr=0.005" in commands(out)["lerobot-train"][0]


def test_metaworld_keeps_its_own_presets_and_learning_rates(compare, demos, tmp_path):
    out = tmp_path / "dry"
    assert compare.main(args_for(demos, out, "--dry-run", "--methods", "baat,act", "--embodiment", "metaworld")) == 0
    cmds = commands(out)
    (tok,) = cmds["lerobot-baat-train-tokenizer"]
    assert f"--config_path={compare.REPO_ROOT / 'configs' / 'tokenizer_smoke.yaml'}" in tok
    baat, act = sorted(cmds["lerobot-train"], key=lambda c: "--policy.type=act" in c)
    assert {"--steps=30", "--batch_size=32", "--num_workers=0", "--policy.optimizer_lr=0.01"} <= set(baat)
    assert f"--config_path={compare.REPO_ROOT / 'configs' / 'baat_metaworld_smoke.yaml'}" in baat
    assert "--policy.optimizer_lr=0.0003" in act
    assert all("--env.episode_length=200" in c and "--env.type=metaworld_state" in c for c in cmds["lerobot-eval"])


def test_embodiment_flag_must_agree_with_the_dataset(compare, demos, aloha_demos, tmp_path):
    out = tmp_path / "out"
    with pytest.raises(ValueError, match=r"--embodiment: expected 'aloha' .*lerobot-baat-record-aloha.*got 'metaworld'"):
        compare.main(aloha_args(aloha_demos, out, "--embodiment", "metaworld", "--dry-run"))
    with pytest.raises(ValueError, match=r"--embodiment: expected 'metaworld' .*got 'aloha'"):
        compare.main(args_for(demos, out, "--embodiment", "aloha", "--dry-run"))
    with pytest.raises(ValueError, match=r"--embodiment: expected one of \['metaworld', 'metaworld_pixels', 'aloha'\], got 'humanoid'"):
        compare.main(aloha_args(aloha_demos, out, "--embodiment", "humanoid", "--dry-run"))
    with pytest.raises(FileNotFoundError, match="--dataset-root: expected a dataset written by"):
        compare.main(aloha_args(tmp_path, out, "--dry-run"))  # a folder without the recorder's seeds file
    assert not out.exists()


def test_refuses_eval_seeds_the_aloha_recorder_used_or_dropped(compare, aloha_demos, tmp_path):
    import json
    import shutil

    out = tmp_path / "out"
    with pytest.raises(ValueError, match="--eval-seed: evaluation seeds 2999..3000 overlap"):
        compare.main(aloha_args(aloha_demos, out, "--eval-seed", str(ALOHA_DEMO_SEED - 1), "--eval-episodes", "2", "--dry-run"))
    # A seed the recorder tried and dropped (the expert failed on it) is refused too.
    dropped = tmp_path / "dropped"
    shutil.copytree(aloha_demos, dropped)
    seeds_file = dropped / "meta" / "baat_record_seeds.json"
    doc = json.loads(seeds_file.read_text())
    doc["dropped_seeds"] = {"transfer_cube": [4005]}
    seeds_file.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="--eval-seed: evaluation seeds 4000..4009 overlap"):
        compare.main(aloha_args(dropped, out, "--eval-seed", "4000", "--eval-episodes", "10", "--dry-run"))
    assert not out.exists()
    assert compare.main(aloha_args(dropped, out, "--eval-seed", "4006", "--eval-episodes", "10", "--dry-run")) == 0


def test_aloha_tasks_and_presets_are_checked(compare, aloha_demos, tmp_path, monkeypatch):
    out = tmp_path / "out"
    for tasks in ("reach-v3", "mt10", "transfer_cube,insertion"):
        with pytest.raises(ValueError, match="--tasks: expected one ALOHA task of"):
            compare.main(aloha_args(aloha_demos, out, "--tasks", tasks, "--dry-run"))
    with pytest.raises(ValueError, match=r"--preset: expected one of \['cpu', 'smoke'\] for the aloha embodiment"):
        compare.main(aloha_args(aloha_demos, out, "--preset", "paper", "--dry-run"))
    # A harness preset without its tokenizer preset file is refused (no built-in fallback sizes).
    monkeypatch.setitem(compare.PRESETS["aloha"], "tiny", compare.PRESETS["aloha"]["smoke"])
    with pytest.raises(FileNotFoundError, match="no BAAT tokenizer preset tokenizer_aloha_tiny.yaml for the aloha"):
        compare.main(aloha_args(aloha_demos, out, "--preset", "tiny", "--dry-run"))
    assert not out.exists()
    # ... unless no method trains a BAAT tokenizer.
    assert compare.main(aloha_args(aloha_demos, out, "--preset", "tiny", "--methods", "act", "--dry-run")) == 0


def test_a_missing_metaworld_preset_file_is_an_error(compare, demos, tmp_path, monkeypatch):
    configs = tmp_path / "configs"
    configs.mkdir()
    monkeypatch.setattr(compare.settings, "CONFIGS_DIR", configs)
    with pytest.raises(FileNotFoundError, match="no BAAT tokenizer preset tokenizer_smoke.yaml for the metaworld"):
        compare.main(args_for(demos, tmp_path / "a", "--methods", "baat", "--dry-run"))
    (configs / "tokenizer_smoke.yaml").write_text("steps: 1\n")
    with pytest.raises(FileNotFoundError, match="no BAAT policy preset baat_metaworld_smoke.yaml"):
        compare.main(args_for(demos, tmp_path / "b", "--methods", "baat", "--dry-run"))


def _counting_pipeline(tmp_path, b_text="b"):
    """A 3-stage pipeline of tiny python commands: each appends its name to calls.txt (with a * when its output
    was already there) and writes its output."""
    import sys

    from lerobot_baat.benchmark.compare.commands import Pipeline, Stage

    run = tmp_path / "runs" / "m" / "seed1"
    run.mkdir(parents=True, exist_ok=True)
    calls = tmp_path / "calls.txt"

    def stage(name, text):
        out = run / f"{name}.out"
        code = (f"import pathlib; c = pathlib.Path({str(calls)!r}); o = pathlib.Path({str(out)!r}); "
                f"c.write_text((c.read_text() if c.exists() else '') + {name!r} + ('*' if o.exists() else '')); "
                f"o.write_text({text!r})")
        return Stage(name, [sys.executable, "-c", code], tmp_path / f"{name}.log", (out,))

    return Pipeline("m", 1, run, [stage("a", "a"), stage("b", b_text), stage("c", "c")]), calls


def test_resume_reuses_finished_stages_and_repeats_from_the_first_missing_one(tmp_path):
    from lerobot_baat.benchmark.compare.running import CommandLog, run_stages

    log = CommandLog(tmp_path / "commands.txt", {})
    p, calls = _counting_pipeline(tmp_path)
    run_stages(p, {}, log, False, {}, {})
    assert calls.read_text() == "abc"
    walls, cpus = {}, {}
    run_stages(p, {}, log, True, walls, cpus)  # everything finished: nothing runs, the recorded times come back
    assert calls.read_text() == "abc"
    stamp = json.loads((p.run_dir / "stages" / "a.json").read_text())
    assert walls["a"] == stamp["wall_s"] and cpus["a"] == stamp["cpu_s"]
    assert "m seed 1 a (reused" in log.path.read_text() and p.reused == ["a", "b", "c"]
    from lerobot_baat.benchmark.compare.report import resumed_note

    assert resumed_note({"reused_stages": 3, "num_stages": 5}) == (
        " for this invocation (--resume: 3 of 5 stages reused from earlier ones)")
    assert resumed_note({}) == ""
    # b cut off: b and everything after it run again, and c's earlier output is gone before c runs.
    (p.run_dir / "stages" / "b.json").unlink()
    run_stages(p, {}, log, True, {}, {})
    assert calls.read_text() == "abcbc"  # no *: b's and c's earlier outputs were removed before they ran
    assert (p.run_dir / "stages" / "b.json").is_file()
    # without --resume every stage runs, stamps or not (a new --out has no earlier outputs)
    run_stages(p, {}, log, False, {}, {})
    assert calls.read_text() == "abcbca*b*c*"
    # --resume with its inputs made anew (a schedule row whose base retrained): every stage runs, outputs cleared first
    run_stages(p, {}, log, True, {}, {}, inputs_changed=True)
    assert calls.read_text() == "abcbca*b*c*abc"


def test_resume_refuses_a_stage_that_finished_with_another_command(tmp_path):
    from lerobot_baat.benchmark.compare.running import CommandLog, run_stages

    log = CommandLog(tmp_path / "commands.txt", {})
    p, calls = _counting_pipeline(tmp_path)
    run_stages(p, {}, log, False, {}, {})
    changed, _ = _counting_pipeline(tmp_path, b_text="B")
    with pytest.raises(ValueError, match="--resume: m seed 1 b finished .* with another command"):
        run_stages(changed, {}, log, True, {}, {})
    assert calls.read_text() == "abc" and (p.run_dir / "b.out").read_text() == "b"  # nothing ran, nothing removed


def test_resume_needs_an_earlier_harness_output(compare, demos, tmp_path):
    (tmp_path / "other").mkdir()
    with pytest.raises(FileNotFoundError, match="--resume: expected --out to be an earlier harness output"):
        compare.main(args_for(demos, tmp_path / "other", "--resume"))
    with pytest.raises(FileExistsError, match=r"--out: .*\(or --resume\)"):
        compare.main(args_for(demos, tmp_path / "other"))
