"""Compare BAAT with LeRobot's ACT and Diffusion Policy, a plain MLP floor and BAAT's alignment ablation on
MetaWorld-state or ALOHA-state, in one harness: same dataset, same step budget and batch size, same
evaluation seeds.

    python scripts/compare_metaworld.py --dataset-root DIR --repo-id ID --tasks mt50 --out OUT \
        --preset cpu [--seeds 1000,1001,1002] [--methods baat,baat_noalign,act,diffusion,mlp_bc] \
        [--steps N] [--batch-size B] [--eval-episodes 10] [--eval-seed 1000] [--jobs 2]
    python scripts/compare_metaworld.py --dataset-root DIR --repo-id ID --out OUT --preset cpu  # an ALOHA dataset

The dataset comes from ``lerobot-baat-record-metaworld`` or ``lerobot-baat-record-aloha``; the recorder
named in its ``meta/baat_record_seeds.json`` picks the embodiment (``lerobot_baat.embodiments``), and
``--embodiment metaworld|aloha``, when given, must agree with it. The embodiment sets the env
(``--env.type=metaworld_state`` / ``aloha_state``), the valid ``--tasks`` (default ``mt50`` /
``transfer_cube``), the BAAT tokenizer preset (``configs/tokenizer_<preset>.yaml`` /
``configs/tokenizer_aloha_<preset>.yaml``; a missing file is an error), the preset's steps, batch,
episodes and data workers (``PRESETS``) and the default learning rates (``DEFAULT_LRS``). For every
method and training seed the script runs LeRobot's own command-line tools as subprocesses (each with
``OMP_NUM_THREADS=1``), ``--jobs`` pipelines at a time:

* ``baat``: ``lerobot-baat-train-tokenizer`` (the embodiment's tokenizer preset,
  ``--tokenizer.align_weight=0.1``), then ``lerobot-train --config_path=configs/baat_<metaworld|aloha>_<preset>.yaml
  --policy.tokenizer_path=...`` (each embodiment its own policy preset; the harness sets steps, batch and
  lr). ``baat_noalign``: the same with ``--tokenizer.align_weight=0`` (its own tokenizer and its own policy).
* ``act``: ``lerobot-train --policy.type=act`` at width 128 (2 encoder layers, 1 decoder layer, a
  2-layer VAE encoder; ~1.1M parameters), chunk 20, 16 executed steps, no camera backbone.
* ``diffusion``: ``lerobot-train --policy.type=diffusion`` with a 2-level U-Net, ``down_dims=(96, 192)``
  (~2.6M parameters; LeRobot's default is 252M), 2 observation steps, horizon 16, 8 executed steps,
  DDIM with 10 inference steps.
* ``mlp_bc``: ``lerobot-train --policy.type=mlp_bc`` (3 x 256 GELU MLP, single step; ~0.14M parameters).
* ``baat_exec8`` / ``act_exec8``: ``baat`` / ``act`` with ``--policy.n_action_steps=8`` (replanning twice as
  often); ``baat_exec8`` reuses ``--baat-tokenizer`` when it is given.
* ``baat_bin`` (issue 9, opt-in: not in the default ``--methods``): BAAT's AR policy recipe on the Bin
  tokenizer (``lerobot-baat-train-tokenizer --tokenizer.kind=bin``: 256 uniform bins per dim over the
  dataset's 1st..99th percentiles, H=20 slots x D factors, fitted without a gradient step).
* ``baat_fast`` (issue 9, opt-in): the same on the FAST tokenizer (``--tokenizer.kind=fast``: a per-dim DCT
  over the chunk, scale 10 and round, BPE with 1024 tokens over the coefficient stream, fitted without a
  gradient step; variable length, decoded under the constraint that the sequence decodes). Its held-out
  tokens per chunk and malformed decodes (metrics.json "fast") are reported beside the tokenizer's MSE.

BAAT's CPU preset has ~2.1M parameters (1.1M frozen tokenizer + 1.0M policy). Both baselines would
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

Warm-up: each method's scheduler warm-up is ``min(its default, steps // 10)`` (BAAT 200, Diffusion 500,
MLP 100; ACT has no scheduler), so a short budget is not spent warming up.

Learning rates (``--lr-<method>``; ``DEFAULT_LRS`` says where each embodiment's were measured). MetaWorld:
tuned for the ``cpu`` preset with ``scripts/sweep_lr_metaworld.py``
on 2026-12-13 (MT50 x 10 perturbed demos, 1000 steps at batch 64, training seed 1000, scored on MT50 x 2
episodes with lerobot-eval seeds 2000-2001, which neither the demos nor the comparison's seeds use; BAAT's
policy stage on the quickstart's tokenizer). Mean success per learning rate, best in brackets:
ACT 1e-4: 35, [3e-4: 45], 1e-3: 30 (LeRobot's preset is 1e-5, for ~100k-step runs); Diffusion 1e-4: 22,
[3e-4: 24], 1e-3: 21; MLP 3e-4: 33, 1e-3: 48, 3e-3: 59, [1e-2: 71], 3e-2: 10; BAAT 3e-4: 22, 1e-3: 27,
3e-3: 29, [1e-2: 32], 3e-2: 15. The defaults below are those best values; the tables are in
``docs/results/lr_sweep/``. BAAT's tokenizer keeps its preset's 1e-3 (not swept: each point costs a
tokenizer training). With 100 tuning episodes per point, differences under ~10 points are noise.
ALOHA: the values of the measured transfer-cube runs (``docs/results/aloha/run_*.sh``: 30 demos, 2000
steps at batch 64), not swept.

Outputs in ``--out`` (which must not exist): ``comparison.md`` (the table: method, mean success over
tasks, per seed, parameters, train and eval wall time, steps, batch, LR), ``comparison.json``,
``comparison.png`` (bar chart), ``results.md/json/png`` (per-task success by method, via
``lerobot_baat.metaworld_report``), ``commands.txt`` (every command run, with its environment),
``logs/`` (one log per command) and ``runs/<method>/seed<S>/`` (tokenizer, policy checkpoints, eval).
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import datetime as dt
import json
import logging
import math
import os
import platform
import re
import shlex
import shutil
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from tqdm import tqdm
from tqdm.contrib.logging import logging_redirect_tqdm

from lerobot_baat.embodiments import Embodiment, get_embodiment, recorded_embodiment

logger = logging.getLogger("compare_metaworld")

REPO_ROOT = Path(__file__).resolve().parent.parent
METHODS = ("baat", "baat_noalign", "act", "diffusion", "mlp_bc", "baat_exec8", "act_exec8", "baat_bin", "baat_fast")
# What `--methods` runs when not given (baat_bin and baat_fast are opt-in).
DEFAULT_METHODS = tuple(m for m in METHODS if m not in ("baat_bin", "baat_fast"))
# Longest first, so that `--jobs 2` packs the pipelines well.
RUN_ORDER = ("diffusion", "baat", "baat_noalign", "baat_exec8", "baat_bin", "baat_fast", "act", "act_exec8", "mlp_bc")
ALIGN_WEIGHT = {"baat": 0.1, "baat_noalign": 0.0, "baat_exec8": 0.1}
# BAAT's AR policy on another tokenizer kind: the tokenizer is fitted by that kind (no preset, no steps).
TOKENIZER_KIND = {"baat_bin": "bin", "baat_fast": "fast"}
# Every method that is BAAT's AR policy on a tokenizer of its own (a tokenizer stage, baat's recipe).
AR_METHODS = (*ALIGN_WEIGHT, *TOKENIZER_KIND)
# Our replanning rows: the same policy executing 8 of its 20 steps before replanning (twice as often).
EXEC_STEPS = {"baat_exec8": 8, "act_exec8": 8}
# The methods with a --lr-<method> flag (every other method uses the lr of its recipe(): baat's or act's).
LR_METHODS = ("baat", "act", "diffusion", "mlp_bc")
DEFAULT_LRS = {
    # Tuned by scripts/sweep_lr_metaworld.py on the cpu preset, 2026-12-13 (docstring; docs/results/lr_sweep/).
    "metaworld": {"baat": 1e-2, "act": 3e-4, "diffusion": 3e-4, "mlp_bc": 1e-2},
    # Not swept. baat 1e-3 and act 3e-4: docs/results/aloha/run_baat.sh, run_act.sh (2026-12-15, 30
    # transfer-cube demos, 2000 steps at batch 64); mlp_bc 1e-2: the floor of issue 12's ALOHA measurement;
    # diffusion: MetaWorld's tuned value (never run on ALOHA).
    "aloha": {"baat": 1e-3, "act": 3e-4, "diffusion": 3e-4, "mlp_bc": 1e-2},
}
DEFAULT_WARMUP = {"baat": 200, "diffusion": 500, "mlp_bc": 100}
SUBPROCESS_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1", "TOKENIZERS_PARALLELISM": "false"}

ACT_FLAGS = [
    "--policy.type=act", "--policy.dim_model=128", "--policy.n_heads=4", "--policy.dim_feedforward=512",
    "--policy.n_encoder_layers=2", "--policy.n_decoder_layers=1", "--policy.use_vae=true",
    "--policy.latent_dim=32", "--policy.n_vae_encoder_layers=2", "--policy.chunk_size=20",
    "--policy.n_action_steps=16", "--policy.dropout=0.0", "--policy.pretrained_backbone_weights=null",
    '--policy.normalization_mapping={"VISUAL": "MEAN_STD", "STATE": "MEAN_STD", "ENV": "MEAN_STD", "ACTION": "MEAN_STD"}',
]
DIFFUSION_FLAGS = [
    "--policy.type=diffusion", "--policy.n_obs_steps=2", "--policy.horizon=16", "--policy.n_action_steps=8",
    "--policy.down_dims=[96,192]", "--policy.noise_scheduler_type=DDIM", "--policy.num_inference_steps=10",
    "--policy.pretrained_backbone_weights=null",
    '--policy.normalization_mapping={"VISUAL": "MEAN_STD", "STATE": "MIN_MAX", "ENV": "MIN_MAX", "ACTION": "MIN_MAX"}',
]
MLP_BC_FLAGS = ["--policy.type=mlp_bc"]
CONFIGS_DIR = REPO_ROOT / "configs"  # every BAAT preset lives here (issue 10: one source per preset)
LOG_NOISE = ("torchcodec", "libav", "FFmpeg", "load_library", "ctypes", "_dlopen", "direct cause", "Could not load")


@dataclass(frozen=True)
class Preset:
    steps: int
    batch_size: int
    eval_episodes: int
    episode_length: int | None  # None = the env's default (MetaWorld 500, ALOHA 400)
    num_workers: int = 0  # lerobot-train --num_workers


PRESETS = {  # embodiment -> preset name -> defaults
    "metaworld": {
        # Plumbing only: tens of steps, 2 short evaluation episodes per task.
        "smoke": Preset(steps=30, batch_size=32, eval_episodes=2, episode_length=200),
        # The real CPU run (MT50): see the README for the measured costs behind the step budget.
        "cpu": Preset(steps=3000, batch_size=64, eval_episodes=10, episode_length=None),
    },
    "aloha": {
        "smoke": Preset(steps=30, batch_size=32, eval_episodes=2, episode_length=None),
        # The measured transfer-cube recipe (docs/results/aloha/run_*.sh): 2000 steps at batch 64, one data
        # worker, 20 evaluation episodes (~10 s).
        "cpu": Preset(steps=2000, batch_size=64, eval_episodes=20, episode_length=None, num_workers=1),
    },
}


# --------------------------------------------------------------------------------------------- arguments
def parse_int_list(text: str, name: str) -> list[int]:
    try:
        values = [int(v) for v in str(text).split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"--{name}: expected comma-separated integers, got {text!r}") from None
    if not values:
        raise ValueError(f"--{name}: expected at least one integer, got {text!r}")
    return values


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--dataset-root", required=True, type=Path,
                   help="dataset written by lerobot-baat-record-metaworld or lerobot-baat-record-aloha")
    p.add_argument("--repo-id", required=True, help="the dataset's repo id (any name for a local dataset)")
    p.add_argument("--embodiment", help="metaworld or aloha: must match the dataset's recorder (default: the dataset's)")
    p.add_argument("--tasks", help="evaluation tasks. metaworld: names, comma list, mt10/mt50, ... (default mt50); "
                                   "aloha: one of transfer_cube, insertion (default transfer_cube)")
    p.add_argument("--out", required=True, type=Path, help="output folder (must not exist)")
    p.add_argument("--preset", default="cpu",
                   help=f"default steps, batch, episodes: {({e: sorted(v) for e, v in PRESETS.items()})}")
    p.add_argument("--methods", default=",".join(DEFAULT_METHODS), help=f"comma list among {','.join(METHODS)}")
    p.add_argument("--seeds", default="1000", help="training seeds, comma list (one full run per seed)")
    p.add_argument("--steps", type=int, help="policy training steps for every method (default: preset)")
    p.add_argument("--batch-size", type=int, help="batch size for every policy (default: preset)")
    p.add_argument("--tokenizer-steps", type=int, help="BAAT tokenizer steps (default: tokenizer yaml)")
    p.add_argument("--eval-episodes", type=int, help="episodes per task (default: preset)")
    p.add_argument("--eval-batch-size", type=int, help="parallel envs per task in lerobot-eval (default: episodes, at most 10)")
    p.add_argument("--eval-seed", type=int, default=1000, help="lerobot-eval --seed (episode i gets seed + i)")
    p.add_argument("--episode-length", type=int, help="evaluation step limit per episode (default: preset / env)")
    p.add_argument("--num-workers", type=int, help="lerobot-train --num_workers for every method (default: preset)")
    p.add_argument("--jobs", type=int, default=1, help="method pipelines run at the same time (2 on a 2-core CPU)")
    for method in LR_METHODS:
        defaults = ", ".join(f"{e} {lrs[method]:g}" for e, lrs in DEFAULT_LRS.items())
        p.add_argument(f"--lr-{method.replace('_', '-')}", type=float,
                       help=f"{method} peak learning rate (default: {defaults}; see DEFAULT_LRS)")
    p.add_argument("--lr-tokenizer", type=float, help="BAAT tokenizer learning rate (default: tokenizer yaml)")
    for method in AR_METHODS:
        p.add_argument(f"--{method.replace('_', '-')}-tokenizer", type=Path,
                       help=f"reuse this trained tokenizer for {method} (skips its tokenizer training and its cost)")
    p.add_argument("--dry-run", action="store_true", help="check inputs and write commands.txt without running")
    return p


@dataclass
class Settings:
    dataset_root: Path
    repo_id: str
    embodiment: Embodiment
    tasks: str
    task_names: list[str]
    out: Path
    preset: str
    methods: list[str]
    seeds: list[int]
    steps: int
    batch_size: int
    tokenizer_steps: int | None
    eval_episodes: int
    eval_batch_size: int
    eval_seed: int
    episode_length: int | None
    num_workers: int
    jobs: int
    lrs: dict[str, float]
    lr_tokenizer: float | None
    tokenizer_config: Path | None  # None when no method trains a BAAT tokenizer
    baat_config: Path | None  # None when no method is BAAT's AR policy
    tokenizers: dict[str, Path] = field(default_factory=dict)  # method -> pre-trained tokenizer to reuse
    dry_run: bool = False

    @property
    def eval_seeds(self) -> list[int]:
        """Every seed lerobot-eval resets a task with (whole batches, including unused extra episodes)."""
        n_batches = math.ceil(self.eval_episodes / self.eval_batch_size)
        return list(range(self.eval_seed, self.eval_seed + n_batches * self.eval_batch_size))


def dataset_embodiment(dataset_root: Path, flag: str | None) -> Embodiment:
    """The embodiment whose recorder wrote the dataset; ``--embodiment``, when given, must be that one."""
    if flag is not None:
        get_embodiment(flag, "--embodiment")  # an unknown name is refused before the dataset is read
    if not dataset_root.is_dir():
        raise FileNotFoundError(f"--dataset-root: no dataset folder at {str(dataset_root)!r}")
    recorded = recorded_embodiment(dataset_root, "--dataset-root")
    if flag is not None and flag != recorded.name:
        raise ValueError(
            f"--embodiment: expected {recorded.name!r} (the dataset {str(dataset_root)!r} was recorded by "
            f"{recorded.recorder}), got {flag!r}"
        )
    return recorded


def resolve_settings(args: argparse.Namespace) -> Settings:
    emb = dataset_embodiment(args.dataset_root, args.embodiment)
    if args.preset not in PRESETS[emb.name]:
        raise ValueError(f"--preset: expected one of {sorted(PRESETS[emb.name])} for the {emb.name} embodiment, "
                         f"got {args.preset!r}")
    preset = PRESETS[emb.name][args.preset]
    tasks = args.tasks if args.tasks is not None else emb.default_tasks
    task_names = emb.task_list(tasks, "--tasks")
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        raise ValueError(f"--methods: expected a comma list among {list(METHODS)}, got {args.methods!r}")
    seeds = parse_int_list(args.seeds, "seeds")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds: expected distinct seeds, got {seeds}")
    steps = args.steps if args.steps is not None else preset.steps
    batch = args.batch_size if args.batch_size is not None else preset.batch_size
    episodes = args.eval_episodes if args.eval_episodes is not None else preset.eval_episodes
    eval_batch = args.eval_batch_size if args.eval_batch_size is not None else min(episodes, 10)
    num_workers = args.num_workers if args.num_workers is not None else preset.num_workers
    for name, value in (("steps", steps), ("batch-size", batch), ("eval-episodes", episodes),
                        ("eval-batch-size", eval_batch), ("jobs", args.jobs)):
        if value < 1:
            raise ValueError(f"--{name}: expected an integer >= 1, got {value}")
    if args.tokenizer_steps is not None and args.tokenizer_steps < 1:
        raise ValueError(f"--tokenizer-steps: expected an integer >= 1, got {args.tokenizer_steps}")
    if num_workers < 0:
        raise ValueError(f"--num-workers: expected an integer >= 0, got {num_workers}")
    if args.eval_seed < 0:
        raise ValueError(f"--eval-seed: expected an integer >= 0, got {args.eval_seed}")
    episode_length = args.episode_length if args.episode_length is not None else preset.episode_length
    if episode_length is not None and episode_length < 1:
        raise ValueError(f"--episode-length: expected an integer >= 1, got {episode_length}")
    lrs = {m: DEFAULT_LRS[emb.name][m] if getattr(args, f"lr_{m}") is None else getattr(args, f"lr_{m}")
           for m in LR_METHODS}
    for m, lr in lrs.items():
        if not lr > 0:
            raise ValueError(f"--lr-{m.replace('_', '-')}: expected a value > 0, got {lr}")
    if args.out.exists():
        raise FileExistsError(f"--out: expected a folder that does not exist yet, got existing {str(args.out)!r}")
    tokenizers = {}
    for method in AR_METHODS:
        path = getattr(args, f"{method}_tokenizer")
        if path is not None:
            if not (path / "config.json").is_file():
                raise FileNotFoundError(
                    f"--{method.replace('_', '-')}-tokenizer: expected a tokenizer folder with config.json, got {str(path)!r}"
                )
            tokenizers[method] = path.resolve()
    if "baat" in tokenizers:  # baat_exec8 is baat's policy replanning more often: same tokenizer
        tokenizers.setdefault("baat_exec8", tokenizers["baat"])
    # The presets are files only (configs/): a missing one is an error, not a fallback.
    trains_tokenizer = any(m in ALIGN_WEIGHT and m not in tokenizers for m in methods)
    tok_cfg = emb.tokenizer_config(CONFIGS_DIR, args.preset) if trains_tokenizer else None
    baat_cfg = None
    if any(m in AR_METHODS for m in methods):
        baat_cfg = emb.policy_config(CONFIGS_DIR, args.preset)
    return Settings(
        dataset_root=args.dataset_root.resolve(), repo_id=args.repo_id, embodiment=emb, tasks=tasks,
        task_names=task_names, out=args.out.resolve(), preset=args.preset,
        methods=methods, seeds=seeds, steps=steps, batch_size=batch, tokenizer_steps=args.tokenizer_steps,
        eval_episodes=episodes, eval_batch_size=eval_batch, eval_seed=args.eval_seed,
        episode_length=episode_length, num_workers=num_workers, jobs=args.jobs, lrs=lrs,
        lr_tokenizer=args.lr_tokenizer, tokenizer_config=tok_cfg, baat_config=baat_cfg, tokenizers=tokenizers,
        dry_run=args.dry_run,
    )


def check_eval_seeds(s: Settings) -> dict:
    """Raise if an evaluation seed was used by the recorder; return a summary of the dataset's seeds."""
    kept = s.embodiment.load_recorded_seeds(s.dataset_root)
    used = s.embodiment.load_recorded_seeds(s.dataset_root, include_dropped=True)
    eval_seeds = set(s.eval_seeds)
    clashes = {t: sorted(eval_seeds & set(used.get(t, []))) for t in s.task_names}
    clashes = {t: c for t, c in clashes.items() if c}
    if clashes:
        example = dict(list(clashes.items())[:3])
        raise ValueError(
            f"--eval-seed: evaluation seeds {s.eval_seeds[0]}..{s.eval_seeds[-1]} overlap the seeds the demonstrations "
            f"in {s.dataset_root} were recorded (or attempted) with, for {len(clashes)} task(s), e.g. {example}; "
            "choose another --eval-seed"
        )
    missing = [t for t in s.task_names if not kept.get(t)]
    if missing:
        logger.warning("Evaluated tasks without demonstrations in the dataset: %s", missing)
    all_seeds = [x for v in used.values() for x in v]
    return {
        "episodes_per_task": {t: len(v) for t, v in kept.items()},
        "recorded_seed_range": [min(all_seeds), max(all_seeds)] if all_seeds else None,
    }


# --------------------------------------------------------------------------------------------- commands
def cli(name: str) -> str:
    local = Path(sys.executable).parent / name
    found = str(local) if local.exists() else shutil.which(name)
    if not found:
        raise FileNotFoundError(f"{name}: not found next to {sys.executable} nor on PATH (is lerobot_policy_baat installed?)")
    return found


def mlp_bc_discovery(prefix: str) -> list[str]:
    """The plugin flag for `mlp_bc` while `lerobot_baat` itself does not register it.

    With `--policy.path`, lerobot-eval forwards every `--policy.*` flag to the saved config, including
    `--policy.discover_packages_path`, so eval loads the plugin through `--env.discover_packages_path`.
    """
    from lerobot.configs import PreTrainedConfig

    import lerobot_baat  # noqa: F401  (what LeRobot's plugin discovery imports)

    if "mlp_bc" in PreTrainedConfig.get_known_choices():
        return []
    return [f"--{prefix}.discover_packages_path=lerobot_baat.mlp_bc"]


def recipe(method: str) -> str:
    """The method whose learning rate and warm-up a method uses (every BAAT variant: baat's)."""
    return "baat" if method in AR_METHODS else method.removesuffix("_exec8")


def warmup(method: str, steps: int) -> int:
    return max(1, min(DEFAULT_WARMUP[method], steps // 10))


@dataclass
class Stage:
    name: str  # tokenizer | train | eval
    cmd: list[str]
    log: Path


@dataclass
class Pipeline:
    method: str
    seed: int
    run_dir: Path
    stages: list[Stage] = field(default_factory=list)
    result: dict = field(default_factory=dict)
    error: str | None = None
    label: str = ""  # how logs and commands.txt name this pipeline; default "<method> seed <seed>"

    def __post_init__(self):
        self.label = self.label or f"{self.method} seed {self.seed}"


def dataset_flags(s: Settings) -> list[str]:
    return [f"--dataset.repo_id={s.repo_id}", f"--dataset.root={s.dataset_root}"]


def tokenizer_stage(s: Settings, method: str, seed: int, run_dir: Path, logs: Path) -> Stage:
    cmd = [cli("lerobot-baat-train-tokenizer")]
    run = dataset_flags(s) + [f"--output_dir={run_dir / 'tokenizer'}", f"--seed={seed}", "--device=cpu"]
    if method in TOKENIZER_KIND:  # fitted, not trained: the BAAT preset, steps and lr do not apply
        return Stage("tokenizer", cmd + run + [f"--tokenizer.kind={TOKENIZER_KIND[method]}"],
                     logs / f"{method}_s{seed}_tokenizer.log")
    cmd += [f"--config_path={s.tokenizer_config}", *run, f"--tokenizer.align_weight={ALIGN_WEIGHT[method]}"]
    if s.tokenizer_steps is not None:
        cmd += [f"--steps={s.tokenizer_steps}", f"--save_freq={s.tokenizer_steps}"]
    if s.lr_tokenizer is not None:
        cmd.append(f"--lr={s.lr_tokenizer}")
    return Stage("tokenizer", cmd, logs / f"{method}_s{seed}_tokenizer.log")


def train_stage(s: Settings, method: str, seed: int, run_dir: Path, logs: Path) -> Stage:
    cmd = [cli("lerobot-train")]
    lr_key = recipe(method)
    if method in AR_METHODS:
        cmd.append(f"--config_path={s.baat_config}")
        cmd.append(f"--policy.tokenizer_path={s.tokenizers.get(method, run_dir / 'tokenizer' / 'tokenizer')}")
        # Its own label cache, so that labelling the dataset with the tokenizer is always in its train time.
        cmd.append(f"--policy.token_cache_dir={run_dir / 'token_cache'}")
    elif lr_key == "act":
        cmd += ACT_FLAGS
    elif method == "diffusion":
        cmd += DIFFUSION_FLAGS
    else:
        cmd += mlp_bc_discovery("policy") + MLP_BC_FLAGS
    cmd += dataset_flags(s) + [
        f"--output_dir={run_dir / 'train'}", f"--job_name={method}_s{seed}", f"--seed={seed}",
        f"--steps={s.steps}", f"--batch_size={s.batch_size}", f"--num_workers={s.num_workers}",
        f"--log_freq={max(1, s.steps // 20)}", f"--save_freq={s.steps}", "--env_eval_freq=0",
        "--wandb.enable=false", "--policy.device=cpu", "--policy.push_to_hub=false",
        f"--policy.optimizer_lr={s.lrs[lr_key]}",
    ]
    if lr_key in DEFAULT_WARMUP:
        cmd.append(f"--policy.scheduler_warmup_steps={warmup(lr_key, s.steps)}")
    if method in EXEC_STEPS:
        cmd = [c for c in cmd if not c.startswith("--policy.n_action_steps=")]
        cmd.append(f"--policy.n_action_steps={EXEC_STEPS[method]}")
    return Stage("train", cmd, logs / f"{method}_s{seed}_train.log")


def eval_stage(s: Settings, method: str, seed: int, run_dir: Path, logs: Path) -> Stage:
    cmd = [cli("lerobot-eval")]
    if method == "mlp_bc":
        cmd += mlp_bc_discovery("env")
    cmd += [
        f"--policy.path={run_dir / 'train' / 'checkpoints' / 'last' / 'pretrained_model'}", "--policy.device=cpu",
        f"--env.type={s.embodiment.env_type}", f"--env.task={s.tasks}", "--env.render_mode=null",
    ]
    if s.episode_length is not None:
        cmd.append(f"--env.episode_length={s.episode_length}")
    cmd += [
        f"--eval.n_episodes={s.eval_episodes}", f"--eval.batch_size={s.eval_batch_size}",
        "--eval.use_async_envs=false", f"--seed={s.eval_seed}",
        f"--output_dir={run_dir / 'eval'}",
    ]
    return Stage("eval", cmd, logs / f"{method}_s{seed}_eval.log")


def build_pipelines(s: Settings) -> list[Pipeline]:
    logs = s.out / "logs"
    pipelines = []
    for method in sorted(s.methods, key=RUN_ORDER.index):
        for seed in s.seeds:
            run_dir = s.out / "runs" / method / f"seed{seed}"
            p = Pipeline(method, seed, run_dir)
            if method in AR_METHODS and method not in s.tokenizers:
                p.stages.append(tokenizer_stage(s, method, seed, run_dir, logs))
            p.stages += [train_stage(s, method, seed, run_dir, logs), eval_stage(s, method, seed, run_dir, logs)]
            pipelines.append(p)
    return pipelines


# --------------------------------------------------------------------------------------------- running
class CommandLog:
    """commands.txt: every command, in launch order, with its working environment."""

    def __init__(self, path: Path, env: dict[str, str]):
        self.path = path
        self.lock = threading.Lock()
        header = " ".join(f"{k}={shlex.quote(v)}" for k, v in env.items())
        path.write_text(f"# environment of every command: {header}\n# cwd: {REPO_ROOT}\n")

    def add(self, cmd: list[str], note: str) -> None:
        with self.lock, self.path.open("a") as f:
            f.write(f"# {note}\n{shlex.join(cmd)}\n")


def log_tail(path: Path, n: int = 40) -> str:
    lines = [ln for ln in path.read_text(errors="replace").splitlines() if not any(x in ln for x in LOG_NOISE)]
    return "\n".join(lines[-n:])


def run_stage(stage: Stage, env: dict[str, str], commands: CommandLog, tag: str) -> tuple[float, float]:
    """Run one command; (wall seconds, CPU seconds of the process).

    The CPU time (user + system, from ``wait4``) does not grow when other work shares the machine, so it
    is what budgets an idle machine; the wall time is what this run took."""
    commands.add(stage.cmd, f"{tag} {stage.name} (log: {stage.log.name})")
    start = time.perf_counter()
    with stage.log.open("w") as f:
        proc = subprocess.Popen(stage.cmd, cwd=REPO_ROOT, env=env, stdout=f, stderr=subprocess.STDOUT)
        _, status, usage = os.wait4(proc.pid, 0)
        proc.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        raise RuntimeError(f"{tag} {stage.name} failed (exit {proc.returncode}); log {stage.log}:\n{log_tail(stage.log)}")
    return wall, usage.ru_utime + usage.ru_stime


def parse_train_log(path: Path) -> dict:
    """Parameters and the per-step timings lerobot-train logs (update and data loading, seconds)."""
    text = path.read_text(errors="replace")
    out: dict = {}
    for key in ("num_learnable_params", "num_total_params"):
        m = re.search(rf"{key}=(\d+)", text)
        if m:
            out[key] = int(m.group(1))
    steps = [(float(u), float(d)) for u, d in re.findall(r"updt_s:([\d.]+) data_s:([\d.]+)", text)]
    if len(steps) > 1:
        steps = steps[1:]  # the first window includes the warm-up of the data pipeline
    if steps:
        out["update_s_per_step"] = sum(u for u, _ in steps) / len(steps)
        out["data_s_per_step"] = sum(d for _, d in steps) / len(steps)
    losses = re.findall(r" loss:([\d.eE+-]+)", text)
    if losses:
        out["last_logged_loss"] = float(losses[-1])
    return out


def run_pipeline(p: Pipeline, s: Settings, env: dict[str, str], commands: CommandLog, bar: tqdm) -> Pipeline:
    from lerobot_baat.metaworld_report import find_eval_info, load_eval_info

    tag = p.label
    walls: dict[str, float] = {}
    cpus: dict[str, float] = {}
    try:
        p.run_dir.mkdir(parents=True, exist_ok=True)
        for stage in p.stages:
            logger.info("[%s] %s ...", tag, stage.name)
            walls[stage.name], cpus[stage.name] = run_stage(stage, env, commands, tag)
            logger.info("[%s] %s done in %.0f s (%.0f s CPU)", tag, stage.name, walls[stage.name], cpus[stage.name])
            bar.update(1)
        per_task = load_eval_info(p.run_dir / "eval", s.tasks, s.embodiment)
        info = json.loads(find_eval_info(p.run_dir / "eval").read_text())["overall"]
        rates = [v["success_rate"] for v in per_task.values()]
        p.result = {
            "mean_success": sum(rates) / len(rates),
            "per_task": per_task,
            "tokenizer_wall_s": walls.get("tokenizer", 0.0),
            "policy_train_wall_s": walls["train"],
            "train_wall_s": walls.get("tokenizer", 0.0) + walls["train"],
            "eval_wall_s": walls["eval"],
            "tokenizer_cpu_s": cpus.get("tokenizer", 0.0),
            "policy_train_cpu_s": cpus["train"],
            "eval_cpu_s": cpus["eval"],
            "eval_rollout_s": info.get("eval_s"),
            "eval_episodes_total": info.get("n_episodes"),
            "eval_s_per_episode": info.get("eval_ep_s"),
            **parse_train_log(next(st.log for st in p.stages if st.name == "train")),
        }
        if p.method in AR_METHODS:
            tok_dir = s.tokenizers.get(p.method, p.run_dir / "tokenizer" / "tokenizer")
            p.result.update(tokenizer_result_fields(json.loads((tok_dir / "metrics.json").read_text())))
            p.result["tokenizer_path"] = str(tok_dir)
        logger.info("[%s] mean success %.1f%%", tag, 100 * p.result["mean_success"])
    except Exception as err:  # noqa: BLE001  (keep the other pipelines going; reported in the table)
        p.error = str(err)
        logger.error("[%s] %s", tag, err)
        bar.update(len(p.stages) - len(walls))
    return p


def tokenizer_result_fields(metrics: dict) -> dict:
    """The tokenizer's held-out numbers a result row keeps: its MSE and, for a FAST tokenizer, its mean and
    p99 tokens per chunk and its share of malformed decodes (metrics.json "fast")."""
    out = {"tokenizer_recon_mse": metrics.get("recon_mse_normalized")}
    fast = metrics.get("fast")
    if fast:
        out["tokenizer_tokens_per_chunk"] = fast["tokens_per_chunk"]["mean"]
        out["tokenizer_tokens_p99"] = fast["tokens_per_chunk"]["p99"]
        out["tokenizer_malformed_rate"] = fast["malformed_rate"]
    return out


def start_output(out: Path) -> tuple[dict[str, str], CommandLog]:
    """Create ``out`` and ``out/logs``; the subprocesses' environment and the commands.txt log."""
    out.mkdir(parents=True)
    (out / "logs").mkdir()
    env = {**os.environ, **SUBPROCESS_ENV}
    env.setdefault("MUJOCO_GL", "egl")
    return env, CommandLog(out / "commands.txt", {**SUBPROCESS_ENV, "MUJOCO_GL": env["MUJOCO_GL"]})


def run_pipelines(runs: list[tuple[Settings, Pipeline]], jobs: int, env: dict[str, str], commands: CommandLog,
                  desc: str, dry_run: bool = False) -> None:
    """Run every (settings, pipeline) pair, ``jobs`` at a time, with one progress bar over their commands;
    with ``dry_run``, only write the commands to commands.txt."""
    if dry_run:
        for _, p in runs:
            for st in p.stages:
                commands.add(st.cmd, f"{p.label} {st.name} (dry run)")
        logger.info("Dry run: commands in %s", commands.path)
        return
    bar = tqdm(total=sum(len(p.stages) for _, p in runs), desc=desc, unit="cmd", dynamic_ncols=True)
    with logging_redirect_tqdm(), cf.ThreadPoolExecutor(max_workers=jobs) as pool:
        list(pool.map(lambda sp: run_pipeline(sp[1], sp[0], env, commands, bar), runs))
    bar.close()


# --------------------------------------------------------------------------------------------- report
def machine_info() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    import torch

    try:
        lerobot_version = version("lerobot")
    except PackageNotFoundError:  # pragma: no cover - metadata missing
        lerobot_version = "?"
    return {
        "platform": platform.platform(), "processor": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(), "torch": torch.__version__, "lerobot": lerobot_version,
        "python": platform.python_version(),
    }


def summarize(s: Settings, pipelines: list[Pipeline]) -> dict:
    methods = {}
    for method in s.methods:
        runs = [p for p in pipelines if p.method == method]
        ok = [p for p in runs if p.error is None]
        lr_key = recipe(method)
        entry = {
            "lr": s.lrs[lr_key], "steps": s.steps, "batch_size": s.batch_size,
            "warmup_steps": warmup(lr_key, s.steps) if lr_key in DEFAULT_WARMUP else None,
            "per_seed": {str(p.seed): p.result for p in ok},
            "failed": {str(p.seed): p.error for p in runs if p.error is not None},
        }
        if method in ALIGN_WEIGHT:
            entry["align_weight"] = ALIGN_WEIGHT[method]
        if method in TOKENIZER_KIND:
            entry["tokenizer_kind"] = TOKENIZER_KIND[method]
        if ok:
            means = [p.result["mean_success"] for p in ok]
            entry["mean_success"] = sum(means) / len(means)
            entry["std_success"] = (sum((m - entry["mean_success"]) ** 2 for m in means) / len(means)) ** 0.5
            for key in ("train_wall_s", "tokenizer_wall_s", "policy_train_wall_s", "eval_wall_s", "tokenizer_cpu_s",
                        "policy_train_cpu_s", "eval_cpu_s", "update_s_per_step", "data_s_per_step",
                        "eval_s_per_episode", "last_logged_loss"):
                vals = [p.result[key] for p in ok if p.result.get(key) is not None]
                entry[key] = sum(vals) / len(vals) if vals else None
            entry["num_total_params"] = ok[0].result.get("num_total_params")
            entry["num_learnable_params"] = ok[0].result.get("num_learnable_params")
            tasks = ok[0].result["per_task"]
            entry["per_task_mean"] = {t: sum(p.result["per_task"][t]["success_rate"] for p in ok) / len(ok) for t in tasks}
        methods[method] = entry
    return methods


def fmt_s(x: float | None) -> str:
    if x is None:
        return "-"
    return f"{x:.0f} s" if x < 120 else f"{x / 60:.1f} min"


def fmt_num(entry: dict, key: str, digits: int) -> str:
    return "-" if entry.get(key) is None else f"{entry[key]:.{digits}f}"


def fmt_params(n: int | None) -> str:
    return "-" if n is None else (f"{n / 1e6:.2f}M" if n >= 1e5 else f"{n / 1e3:.0f}k")


def write_markdown(s: Settings, doc: dict, path: Path) -> None:
    meta, methods = doc["settings"], doc["methods"]
    eps = meta["dataset"]["episodes_per_task"]
    n_eps = sum(eps.values())
    lines = [
        f"# {s.embodiment.title} comparison (`{s.preset}` preset)", "",
        (
            f"- dataset: `{s.repo_id}` ({s.dataset_root}): {n_eps} demonstrations, "
            f"{min(eps.values()) if eps else 0}-{max(eps.values()) if eps else 0} per task, "
            f"recorded with seeds {meta['dataset']['recorded_seed_range']}"
        ),
        (
            f"- evaluation: `{s.tasks}` ({len(s.task_names)} tasks) x {s.eval_episodes} episodes per task with "
            f"lerobot-eval, seeds {s.eval_seeds[0]}..{s.eval_seeds[0] + s.eval_episodes - 1} (disjoint from the "
            f"demonstrations), episode length {s.episode_length or s.embodiment.episode_length}"
        ),
        (
            f"- training: {s.steps} policy steps at batch {s.batch_size} for every method (BAAT's tokenizer steps "
            f"come on top, in its train time), training seeds {', '.join(map(str, s.seeds))}, num_workers "
            f"{s.num_workers}, {s.jobs} pipeline(s) at a time, 1 torch thread per process"
        ),
        (
            f"- machine: {meta['machine']['processor']}, {meta['machine']['cpus']} CPUs, torch "
            f"{meta['machine']['torch']}, lerobot {meta['machine']['lerobot']}; load average at start "
            f"{meta['load_start']}, end {meta['load_end']}"
        ),
        f"- started {meta['started']}, total wall time {fmt_s(meta['total_wall_s'])}",
    ]
    if meta["reused_tokenizers"]:
        lines.append(f"- reused tokenizers (not trained here, their cost not counted): {meta['reused_tokenizers']}")
    for method in (m for m in s.methods if m in TOKENIZER_KIND):
        line = (f"- {method} tokenizer: kind `{TOKENIZER_KIND[method]}`, fitted by lerobot-baat-train-tokenizer "
                "with its defaults (no BAAT preset, no tokenizer steps)")
        rows = [r for r in methods.get(method, {}).get("per_seed", {}).values() if r.get("tokenizer_tokens_per_chunk")]
        if rows:
            line += "; held-out " + ", ".join(
                f"{r['tokenizer_tokens_per_chunk']:.1f} tokens per chunk (p99 {r['tokenizer_tokens_p99']:g}), "
                f"{100 * r['tokenizer_malformed_rate']:.2f} percent malformed decodes" for r in rows)
        lines.append(line)
    if meta["tokenizer_config"]:
        lines.append(f"- BAAT tokenizer: {meta['tokenizer_config']}"
                     + (f", {s.tokenizer_steps} steps" if s.tokenizer_steps else "")
                     + (f", lr {s.lr_tokenizer:g}" if s.lr_tokenizer else ""))
    lines += [
        "",
        "| method | mean success (%) | per seed (%) | params | train wall | eval wall | steps | batch | lr |",
        "|---|---:|---|---:|---:|---:|---:|---:|---:|",
    ]
    for method, e in methods.items():
        if "mean_success" not in e:
            lines.append(f"| {method} | failed | - | - | - | - | {e['steps']} | {e['batch_size']} | {e['lr']:g} |")
            continue
        per_seed = ", ".join(f"{100 * r['mean_success']:.1f}" for r in e["per_seed"].values())
        mean = f"{100 * e['mean_success']:.1f}" + (f" ± {100 * e['std_success']:.1f}" if len(e["per_seed"]) > 1 else "")
        train = fmt_s(e["train_wall_s"])
        if e.get("tokenizer_wall_s"):
            train += f" (tokenizer {fmt_s(e['tokenizer_wall_s'])})"
        lines.append(
            f"| {method} | {mean} | {per_seed} | {fmt_params(e['num_total_params'])} | {train} | {fmt_s(e['eval_wall_s'])} "
            f"| {e['steps']} | {e['batch_size']} | {e['lr']:g} |"
        )
    failed = {m: e["failed"] for m, e in methods.items() if e["failed"]}
    if failed:
        lines += ["", "Failed runs (see logs/): " + "; ".join(f"{m} seeds {list(f)}" for m, f in failed.items())]
    lines += ["", (
        "Costs. Wall times grow with other load on the machine; CPU times (user + system of each command, "
        "1 torch thread) are what an idle core needs. Per step: lerobot-train's own log (model update / data "
        "loading, wall). Per episode: lerobot-eval's rollout time (wall)."
    ), "",
              "| method | tokenizer CPU | train CPU | CPU s/step | update s/step | data s/step | eval CPU | eval s/episode |",
              "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for method, e in methods.items():
        if "mean_success" in e:
            lines.append(
                f"| {method} | {fmt_s(e.get('tokenizer_cpu_s') or None)} | {fmt_s(e.get('policy_train_cpu_s'))} "
                f"| {e['policy_train_cpu_s'] / e['steps']:.3f} | {fmt_num(e, 'update_s_per_step', 3)} "
                f"| {fmt_num(e, 'data_s_per_step', 3)} | {fmt_s(e.get('eval_cpu_s'))} "
                f"| {fmt_num(e, 'eval_s_per_episode', 2)} |"
            )
    lines += ["", "Per-task success rates: results.md / results.png. Commands: commands.txt.", ""]
    path.write_text("\n".join(lines))


def write_plot(doc: dict, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    methods = [m for m, e in doc["methods"].items() if "mean_success" in e]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    x = range(len(methods))
    means = [100 * doc["methods"][m]["mean_success"] for m in methods]
    ax1.bar(x, means, color="tab:blue", alpha=0.8)
    for i, m in enumerate(methods):
        seeds = [100 * r["mean_success"] for r in doc["methods"][m]["per_seed"].values()]
        ax1.scatter([i] * len(seeds), seeds, color="black", s=12, zorder=3)
        ax1.text(i, means[i] + 1, f"{means[i]:.1f}", ha="center", fontsize=8)
    ax1.set_xticks(list(x), methods, rotation=20)
    ax1.set_ylabel("mean success over tasks (%)")
    ax1.set_ylim(0, 100)
    ax1.set_title("success (dots: training seeds)")
    tok = [(doc["methods"][m].get("tokenizer_wall_s") or 0) / 60 for m in methods]
    pol = [(doc["methods"][m].get("policy_train_wall_s") or 0) / 60 for m in methods]
    ev = [(doc["methods"][m].get("eval_wall_s") or 0) / 60 for m in methods]
    ax2.bar(x, tok, label="tokenizer", color="tab:purple")
    ax2.bar(x, pol, bottom=tok, label="policy training", color="tab:orange")
    ax2.bar(x, ev, bottom=[a + b for a, b in zip(tok, pol, strict=True)], label="evaluation", color="tab:green")
    ax2.set_xticks(list(x), methods, rotation=20)
    ax2.set_ylabel("wall time per seed (min)")
    ax2.set_title("cost")
    ax2.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# --------------------------------------------------------------------------------------------- main
def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    args = build_parser().parse_args(argv)
    s = resolve_settings(args)
    dataset = check_eval_seeds(s)
    env, commands = start_output(s.out)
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
            "baat_config": str(s.baat_config) if s.baat_config else None,
            "reused_tokenizers": {m: str(t) for m, t in s.tokenizers.items()}, "eval_episodes": s.eval_episodes,
            "eval_batch_size": s.eval_batch_size, "eval_seed": s.eval_seed, "eval_seeds": s.eval_seeds,
            "episode_length": s.episode_length, "num_workers": s.num_workers, "jobs": s.jobs, "lrs": s.lrs,
            "dataset": dataset, "machine": machine_info(), "started": started, "load_start": load_start,
            "load_end": [round(x, 2) for x in os.getloadavg()], "total_wall_s": time.perf_counter() - t0,
        },
        "methods": summarize(s, pipelines),
    }
    (s.out / "comparison.json").write_text(json.dumps(doc, indent=2))
    write_markdown(s, doc, s.out / "comparison.md")
    title = f"{s.embodiment.title} {s.tasks}: {s.steps} steps x batch {s.batch_size}, {s.eval_episodes} episodes/task"
    if any("mean_success" in e for e in doc["methods"].values()):
        write_plot(doc, s.out / "comparison.png", title)
        from lerobot_baat.metaworld_report import write_report

        per_task = {}
        for m, e in doc["methods"].items():
            if "per_task_mean" in e:
                per_task[m] = {
                    t: {"success_rate": v, "n_episodes": sum(r["per_task"][t]["n_episodes"] for r in e["per_seed"].values())}
                    for t, v in e["per_task_mean"].items()
                }
        write_report(per_task, s.out, f"Per-task success, mean over seeds {s.seeds}", [title])
    print((s.out / "comparison.md").read_text())
    failed = [p for p in pipelines if p.error]
    if failed:
        logger.error("%d run(s) failed: %s", len(failed), [f"{p.method}/seed{p.seed}" for p in failed])
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
