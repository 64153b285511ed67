"""Compare BAAT with LeRobot's ACT and Diffusion Policy, a plain MLP floor and BAAT's alignment ablation on
MetaWorld-state, MetaWorld from pixels or ALOHA-state, in one harness: same dataset, same step budget and batch
size, same evaluation seeds.

    python scripts/compare_metaworld.py --dataset-root DIR --repo-id ID --tasks mt50 --out OUT \
        --preset cpu [--seeds 1000,1001,1002] [--methods baat,baat_noalign,act,diffusion,mlp_bc] \
        [--steps N] [--batch-size B] [--eval-episodes 10] [--eval-seed 1000] [--jobs 2]
    python scripts/compare_metaworld.py --dataset-root DIR --repo-id ID --out OUT --preset cpu  # an ALOHA dataset

The dataset comes from ``lerobot-baat-record-metaworld`` or ``lerobot-baat-record-aloha``; the recorder
named in its ``meta/baat_record_seeds.json`` picks the embodiment (``lerobot_baat.benchmark.embodiments``), and
``--embodiment metaworld|aloha``, when given, must agree with it. The embodiment sets the env
(``--env.type=metaworld_state`` / ``aloha_state``), the valid ``--tasks`` (default ``mt50`` /
``transfer_cube``), the BAAT tokenizer preset (``configs/tokenizer_<preset>.yaml`` /
``configs/tokenizer_aloha_<preset>.yaml``; a missing file is an error), the preset's steps, batch,
episodes and data workers (``PRESETS``) and the default learning rates (``DEFAULT_LRS``). For every
method and training seed the script runs LeRobot's own command-line tools as subprocesses (each with
``OMP_NUM_THREADS=1``), ``--jobs`` pipelines at a time. Each method is one record of ``compare.settings.METHODS``
(``Method``: its kind of pipeline, tokenizer overrides, policy flags, base method, default or opt-in):

* ``baat``: ``lerobot-baat-train-tokenizer`` (the embodiment's tokenizer preset,
  ``--tokenizer.align_weight=0.1``), then ``lerobot-train --config_path=configs/baat_<metaworld|aloha>_<preset>.yaml
  --policy.tokenizer_path=...``: the policy preset as it is, its schedule (``n_action_steps``) included (the
  MetaWorld ``cpu`` preset replans every step, the others execute 16 of 20); the harness sets steps, batch and lr.
  ``baat_noalign``: the same with ``--tokenizer.align_weight=0`` (its own tokenizer and its own policy).
* ``act``: ``lerobot-train --policy.type=act`` at width 128 (2 encoder layers, 1 decoder layer, a
  2-layer VAE encoder; ~1.1M parameters), chunk 20, 16 executed steps, no camera backbone.
* ``diffusion``: ``lerobot-train --policy.type=diffusion`` with a 2-level U-Net, ``down_dims=(96, 192)``
  (~2.6M parameters; LeRobot's default is 252M), 2 observation steps, horizon 16, 8 executed steps,
  DDIM with 10 inference steps.
* ``mlp_bc``: ``lerobot-train --policy.type=mlp_bc`` (3 x 256 GELU MLP, single step; ~0.14M parameters).
  ``mlp_bc_chunk`` (opt-in): the same network, loss and recipe (``mlp_bc``'s lr and warm-up: ``Method.recipe_of``)
  predicting 20 actions per observation (``--policy.chunk_size=20``, BAAT's horizon) and executing the first at
  every step (``--policy.n_action_steps=1``): the chunking control, without tokens.
* schedule rows, named by what they evaluate: ``baat``'s / ``act``'s own checkpoint of the same seed evaluated
  again with other lerobot-eval flags, no training of their own (the schedule is read by ``select_action`` only),
  run right after their base in its job, and refused without their base in ``--methods``: ``baat_exec16`` (the
  paper's 16 of 20), ``baat_exec8`` / ``act_exec8`` (``--policy.n_action_steps=8``), ``baat_exec1`` (every step:
  each chunk decoded from the action just executed), ``act_te`` (every step with ACT's temporal ensembling,
  ``--policy.temporal_ensemble_coeff=0.01``) and, opt-in, ``act_exec1`` (every step without it), ``baat_sampled`` /
  ``baat_sampled_t0p5`` (``--policy.decoding=sample`` at temperature 1.0 / 0.5 instead of greedy). A schedule row
  that would evaluate its base's own schedule (``baat_exec1`` on the MetaWorld ``cpu`` preset, ``baat_exec16`` on
  the others) is left out of the default ``--methods`` and refused when named.
* policy-side rows (opt-in): BAAT's policy with one policy field changed, trained on ``baat``'s tokenizer of the
  same seed (``Method.tokenizer_of``: no tokenizer or replay stage of their own, run right after ``baat`` in its
  job, refused without it in ``--methods``): ``baat_ss`` (``--policy.scheduled_sampling=0.5``: half the slots the
  policy is conditioned on in training are its own argmax), and the schedule row ``baat_ss_sampled`` on its
  checkpoint (decoded as ``baat_sampled`` decodes ``baat``'s).
* ``baat_bin`` (opt-in: not in the default ``--methods``): BAAT's AR policy recipe on the Bin
  tokenizer (``lerobot-baat-train-tokenizer --tokenizer.type=bin``: 256 uniform bins per dim over the
  dataset's 1st..99th percentiles, H=20 slots x D factors, fitted without a gradient step).
* ``baat_fast`` (opt-in): the same on the FAST tokenizer (``--tokenizer.type=fast``: a per-dim DCT
  over the chunk, scale 10 and round, BPE with 1024 tokens over the coefficient stream, fitted without a
  gradient step; variable length, decoded under the constraint that the sequence decodes). Its held-out
  tokens per chunk and malformed decodes (metrics.json "fast") are reported beside the tokenizer's MSE.
* ``baat_oat`` (opt-in): the same on an OAT tokenizer, trained (``--tokenizer.type=oat``: causal
  register tokens, nested dropout, single-pass decoder, MSE; no history, no alignment) from
  ``configs/tokenizer_oat_<preset>.yaml``, BAAT's tokenizer preset with the attention backbone;
  ``--tokenizer-steps`` and ``--lr-tokenizer`` apply to it as to baat's.
* ``bin``, ``fast``, ``oat`` in ``--methods`` name ``baat_bin``, ``baat_fast``, ``baat_oat`` (the paper's row names).
* the ablation rows of the paper's Tables V-VIII (opt-in; ``lerobot_baat.benchmark.ablations`` runs them):
  ``baat`` with one tokenizer field changed each.

BAAT's CPU preset has ~3.6M parameters (2.7M frozen tokenizer + 1.0M policy, 0.4M of it the 2 AR layers). Both baselines would
leave ``observation.environment_state`` unnormalized (their ``normalization_mapping`` has no ``ENV``
entry), so the script adds ``ENV`` with the mode each uses for the robot state (ACT: MEAN_STD,
Diffusion: MIN_MAX); everything else is the policies' own recipe (ACT: AdamW, constant LR;
Diffusion: Adam, cosine with warm-up; both with their own loss). Each policy then runs
``lerobot-eval --policy.path=<run>/checkpoints/last/pretrained_model --env.type=<metaworld_state|aloha_state>
--env.render_mode=null --seed=<eval seed>``: lerobot-eval seeds episode ``i`` of every task with
``seed + i`` (``eval_policy``: batch ``b`` of ``n`` envs gets ``seed + b*n ... seed + b*n + n-1``), and
the script refuses to start when any of those seeds was used by the recorder (kept or dropped;
``load_recorded_seeds``). ``--env.render_mode=null``: lerobot-eval renders the first 10 episodes of
every task for videos, and software GL renders only a few frames per second here (430 s instead of 6 s
for 4 short episodes); without a render mode the env returns no frame, so no video is written (each
task's video thread logs a harmless ``AttributeError`` traceback) and the success flags are unchanged.
``--eval.recording=true`` (quickstart.sh) also avoids rendering but writes every rollout frame to a
dataset, which cost ~25% more evaluation time here.

A pixel dataset (``lerobot-baat-record-metaworld --obs_type=pixels_agent_pos``; its camera feature in
``meta/info.json`` is what makes it one: embodiment ``metaworld_pixels``) is evaluated on LeRobot's own
``--env.type=metaworld`` with the task names it takes, by default on the dataset's tasks with ``baat,act,diffusion``
(``Method.on_pixels``). BAAT trains on ``configs/baat_metaworld_pixels_<preset>.yaml`` at the recording's size;
Diffusion Policy's random crop is the recording's side less twice that preset's ``image_random_shift``
(``Method.crop_field``); and a ``resize`` stage adds BAAT's resize step to each LeRobot policy's saved pre-processor
(``lerobot_baat.benchmark.resize_checkpoint``), so that every policy meets the env's 480 px frames at that size.

Warm-up: each method's scheduler warm-up is ``min(its default, steps // 10)`` (BAAT 200, Diffusion 500,
MLP 100; ACT has no scheduler), so a short budget is not spent warming up.

Learning rates (``--lr-<method>``): ``DEFAULT_LRS`` in ``compare.settings``. MetaWorld's were tuned for the
``cpu`` preset with ``scripts/sweep_lr_metaworld.py`` (tuning episodes on lerobot-eval seeds that neither the demos
nor the comparison's seeds use; BAAT's policy stage on one tokenizer); ALOHA's are those of the measured
transfer-cube runs, not swept. BAAT's tokenizer keeps its preset's learning rate (each sweep point would cost a
tokenizer training). The sweep's tables and the measured values are in docs/benchmarks.md.

After its evaluation, every pipeline times its checkpoint (``latency``), and every tokenizer method replays
its tokenizer on ``--replay-episodes-per-task`` recorded demos per task (``replay``, last: it needs only the
tokenizer, so ``--resume`` adds it to an older output without repeating the policy's stages).

Outputs in ``--out`` (which must not exist): ``comparison.md`` (the table: method, mean success over
tasks with the binomial SE of all its episodes, per seed, parameters, train and eval wall time, steps, batch,
LR; then each method paired with ``baat`` and with ``baat_exec16`` / ``baat_exec1`` on the same episodes, pooled and
across training seeds; then the tokenizer table: kind, held-out MSE and raw MAE, replay SR, tokens and labels per chunk,
malformed decodes; then the costs), ``comparison.json``,
``comparison.png`` (bar chart), ``results.md/json/png`` (per-task success by method, via
``lerobot_baat.benchmark.report``), ``commands.txt`` (every command run, with its environment),
``logs/`` (one log per command) and ``runs/<method>/seed<S>/`` (tokenizer, policy checkpoints, eval).

Modules: `settings` (methods, presets, arguments), `commands` (each pipeline's commands), `running`,
`report`; `main` is here. `scripts/compare_metaworld.py` runs it.
"""

from __future__ import annotations

import datetime as dt
import json
import logging
import os
import sys
import time

from lerobot_baat.benchmark.compare.commands import Pipeline, build_pipelines
from lerobot_baat.benchmark.compare.report import (
    fmt_s,
    machine_info,
    machine_line,
    summarize,
    write_markdown,
    write_plot,
)
from lerobot_baat.benchmark.compare.running import exit_status, run_pipelines, start_output
from lerobot_baat.benchmark.compare.settings import (
    ACT_FLAGS,
    LR_METHODS,
    PRESETS,
    REPO_ROOT,
    RUN_ORDER,
    Settings,
    build_parser,
    check_eval_seeds,
    resolve_settings,
)

logger = logging.getLogger("compare_metaworld")

def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    args = build_parser().parse_args(argv)
    s = resolve_settings(args)
    dataset = check_eval_seeds(s)
    env, commands = start_output(s.out, s.resume)
    pipelines = build_pipelines(s)
    logger.info(
        "%d pipeline(s) (%s x seeds %s), %d steps at batch %d, eval %s x %d episodes from seed %d, %d at a time -> %s",
        len(pipelines), ",".join(s.methods), s.seeds, s.steps, s.batch_size, s.tasks, s.eval_episodes,
        s.eval_seed, s.jobs, s.out,
    )
    started = dt.datetime.now().isoformat(timespec="seconds")
    load_start = [round(x, 2) for x in os.getloadavg()]
    t0 = time.perf_counter()
    run_pipelines([(s, p) for p in pipelines], s.jobs, env, commands, "comparison", dry_run=s.dry_run)
    if s.dry_run:
        return 0
    doc = {
        "settings": {
            "embodiment": s.embodiment.name, "preset": s.preset, "repo_id": s.repo_id, "dataset_root": str(s.dataset_root), "tasks": s.tasks,
            "task_names": s.task_names, "seeds": s.seeds, "steps": s.steps, "batch_size": s.batch_size,
            "tokenizer_steps": s.tokenizer_steps, "tokenizer_config": str(s.tokenizer_config) if s.tokenizer_config else None,
            "type_tokenizer_configs": {k: str(v) for k, v in s.type_tokenizer_configs.items()},
            "baat_config": str(s.baat_config) if s.baat_config else None,
            "reused_tokenizers": {m: str(t) for m, t in s.tokenizers.items()}, "eval_episodes": s.eval_episodes,
            "eval_batch_size": s.eval_batch_size, "eval_seed": s.eval_seed, "eval_seeds": s.eval_seeds,
            "episode_length": s.episode_length, "num_workers": s.num_workers, "jobs": s.jobs, "lrs": s.lrs,
            "dataset": dataset, "machine": machine_info(), "started": started, "load_start": load_start,
            "load_end": [round(x, 2) for x in os.getloadavg()], "total_wall_s": time.perf_counter() - t0,
            "reused_stages": sum(len(p.reused) for p in pipelines), "num_stages": sum(len(p.stages) for p in pipelines),
        },
        "methods": summarize(s, pipelines),
    }
    (s.out / "comparison.json").write_text(json.dumps(doc, indent=2))
    write_markdown(s, doc, s.out / "comparison.md")
    title = f"{s.embodiment.title} {s.tasks}: {s.steps} steps x batch {s.batch_size}, {s.eval_episodes} episodes/task"
    if any("mean_success" in e for e in doc["methods"].values()):
        write_plot(doc, s.out / "comparison.png", title)
        from lerobot_baat.benchmark.report import write_report

        per_task = {}
        for m, e in doc["methods"].items():
            if "per_task_mean" in e:
                per_task[m] = {
                    t: {"success_rate": v, "n_episodes": sum(r["per_task"][t]["n_episodes"] for r in e["per_seed"].values())}
                    for t, v in e["per_task_mean"].items()
                }
        write_report(per_task, s.out, f"Per-task success, mean over seeds {s.seeds}", [title])
    print((s.out / "comparison.md").read_text())
    return exit_status(pipelines)


if __name__ == "__main__":
    sys.exit(main())


__all__ = [  # what scripts/sweep_lr_metaworld.py and the tests use
    "ACT_FLAGS", "LR_METHODS", "PRESETS", "REPO_ROOT", "RUN_ORDER", "Pipeline", "Settings", "build_parser",
    "build_pipelines", "check_eval_seeds", "exit_status", "fmt_s", "machine_info", "machine_line", "main", "resolve_settings", "run_pipelines",
    "start_output", "summarize",
]
