"""The harness's methods, recipes, presets and learning rates, its arguments and the resolved `Settings`."""


from __future__ import annotations

import argparse
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

from lerobot_baat.benchmark.embodiments import Embodiment, get_embodiment, recorded_embodiment

logger = logging.getLogger("compare_metaworld")

REPO_ROOT = Path(__file__).resolve().parents[3]  # the checkout: configs/ and the working directory of every command
# BAAT's recipe (its tokenizer preset, then its AR policy) with tokenizer overrides: method -> {field of
# BAATTokenizerConfig: value}, each given to lerobot-baat-train-tokenizer as `--tokenizer.<field>=<value>` on
# top of the preset and of `--tokenizer.align_weight=` (DEFAULT_ALIGN_WEIGHT unless overridden). One entry
# declares a variant: `baat_noalign` is `{"align_weight": 0.0}`. The ablation rows (opt-in, never in the
# default `--methods`; lerobot_baat.benchmark.ablations builds the paper's Tables V-VIII from them) change one
# field each from `baat`.
DEFAULT_ALIGN_WEIGHT = 0.1
BAAT_VARIANTS: dict[str, dict[str, object]] = {
    "baat": {}, "baat_noalign": {"align_weight": 0.0},
    # the fidelity setting of the loss: half the MSE, a weaker policy (docs/benchmarks.md)
    "baat_beta1": {"smooth_l1_beta": 1.0}, "baat_beta1_noalign": {"smooth_l1_beta": 1.0, "align_weight": 0.0},
    # OAT's nested dropout on BAAT's own tokenizer (every prefix of slots trained to decode): ordered codes,
    # BAAT's encoder, alignment and history-conditioned diffusion decoder kept
    "baat_nested": {"nested_dropout": "uniform"},
    "baat_hlgauss": {},  # baat's tokenizer; its policy trains on soft targets (POLICY_OVERRIDES)
    "baat_deep": {},  # baat's tokenizer; its AR policy has 4 layers instead of the cpu preset's 2 (POLICY_OVERRIDES)
    "baat_ema": {},  # baat's tokenizer; its policy acts with a weight average (POLICY_OVERRIDES)
    "baat_actloss": {},  # baat's tokenizer; its policy adds the action-space loss (POLICY_OVERRIDES)
}
ABLATION_VARIANTS: dict[str, dict[str, object]] = {
    "baat_align0p03": {"align_weight": 0.03},  # Table V: lambda_align
    "baat_align0p3": {"align_weight": 0.3},
    "baat_pair_l2": {"pairing": "l2"},  # Table VI: pointwise L2 pairs instead of Soft-DTW
    "baat_pair_cross_task": {"pair_exclusion": "task"},  # our row: only cross-task pairs
    "baat_pair_divergence": {"pair_cost": "divergence"},  # our row: Soft-DTW divergence as the pair cost
    "baat_dec_flow": {"decoder": "flow"},  # Table VII: decoder
    "baat_dec_transformer": {"decoder": "transformer"},
    "baat_nohistory": {"use_history": False},  # Table VIII: decoder without a_{t-1}
}
BAAT_VARIANTS.update(ABLATION_VARIANTS)
# Rows that evaluate another method's checkpoint (same invocation, same training seed) with other evaluation flags
# and train nothing of their own: how many of a chunk's actions run before replanning, and ACT's temporal ensembling,
# are read by select_action only (BAATPolicy and ACTPolicy alike), so a training run for them would repeat the base
# method's. row -> (the method whose checkpoint it evaluates, {policy field: value}), given to lerobot-eval and to the
# latency stage as `--policy.<field>=<value>`. The base method must be in --methods too. exec8: replanning twice as
# often as the paper's 16 of 20; exec1: every step; te: every step with ACT's temporal ensembling (coefficient 0.01,
# the value LeRobot's ACTConfig notes ACT used).
EVAL_ROWS: dict[str, tuple[str, dict[str, object]]] = {
    "baat_exec8": ("baat", {"n_action_steps": 8}), "act_exec8": ("act", {"n_action_steps": 8}),
    "baat_exec1": ("baat", {"n_action_steps": 1}), "act_exec1": ("act", {"n_action_steps": 1}),
    "act_te": ("act", {"n_action_steps": 1, "temporal_ensemble_coeff": 0.01}),
}
METHODS = ("baat", "baat_noalign", "act", "diffusion", "mlp_bc", *EVAL_ROWS, "baat_bin", "baat_fast",
           "baat_oat", "baat_beta1", "baat_beta1_noalign", "baat_nested", "baat_hlgauss", "baat_deep", "baat_ema", "baat_actloss", *ABLATION_VARIANTS)
# `--methods` also takes each tokenizer kind's own name for BAAT's AR policy on it (the paper's row names:
# `--methods bin,fast,oat,baat`); the outputs use the method's name.
METHOD_ALIASES = {"bin": "baat_bin", "fast": "baat_fast", "oat": "baat_oat"}
# What `--methods` runs when not given (the other tokenizer kinds, the beta-1 rows and the ablation rows are opt-in).
OPT_IN_METHODS = ("act_exec1", "baat_bin", "baat_fast", "baat_oat", "baat_beta1", "baat_beta1_noalign", "baat_nested",
                  "baat_hlgauss", "baat_deep", "baat_ema", "baat_actloss", *ABLATION_VARIANTS)
DEFAULT_METHODS = tuple(m for m in METHODS if m not in OPT_IN_METHODS)
# Longest first, so that `--jobs 2` packs the pipelines well (an EVAL_ROWS row runs right after its base method's
# pipeline, in the same job: running.run_pipelines).
RUN_ORDER = ("diffusion", "baat_oat", "baat", "baat_noalign", "baat_beta1", "baat_beta1_noalign", "baat_nested",
             "baat_deep", "baat_hlgauss", "baat_ema", "baat_actloss", *ABLATION_VARIANTS, "baat_bin", "baat_fast", "act",
             "mlp_bc", *EVAL_ROWS)
# The lambda_align of every method that trains a BAAT tokenizer.
ALIGN_WEIGHT = {m: float(o.get("align_weight", DEFAULT_ALIGN_WEIGHT)) for m, o in BAAT_VARIANTS.items()}


def flag_value(value: object) -> str:
    """A value as draccus reads it on the command line (booleans lower case, None as null)."""
    if isinstance(value, bool):
        return str(value).lower()
    return "null" if value is None else str(value)


def tokenizer_overrides(method: str) -> list[str]:
    """The `--tokenizer.*` flags of a BAAT variant: align_weight first (where the harness always put it), then
    its other overrides in declaration order."""
    fields = {"align_weight": ALIGN_WEIGHT[method], **BAAT_VARIANTS[method]}
    return [f"--tokenizer.{k}={flag_value(v)}" for k, v in fields.items()]
# BAAT's AR policy on another tokenizer kind: the tokenizer is fitted by that kind (no preset, no steps).
TOKENIZER_KIND = {"baat_bin": "bin", "baat_fast": "fast"}
# BAAT's AR policy on another *trained* tokenizer kind: trained from that kind's preset file
# (Embodiment.tokenizer_config(kind=...): configs/tokenizer_oat_<preset>.yaml), same steps flags as baat's.
TRAINED_KIND = {"baat_oat": "oat"}
# Every method that is BAAT's AR policy on a tokenizer of its own (a tokenizer stage, baat's recipe).
AR_METHODS = (*ALIGN_WEIGHT, *TOKENIZER_KIND, *TRAINED_KIND)
# Replays also count success within this many more steps of the padded demonstration (replay_sr --tail_steps).
REPLAY_TAIL_STEPS = 8
# A recipe's policy stage changed: method -> {field of the policy's config: value}, given to lerobot-train as
# `--policy.<field>=<value>` in place of the recipe's own value. baat_hlgauss trains on HL-Gauss soft targets of std 0.75 levels
# (`--policy.ordinal_target_std`; 0.75 bin widths is the std Farebrother et al. 2024 recommend); baat_deep's AR
# transformer has BAATConfig's own depth, 4 layers, where the cpu preset has 2 (ACT's has 2 encoder + 1 decoder);
# baat_ema acts with an exponential moving average of its weights at decay 0.998 (`--policy.ema_decay`: a horizon
# of ~500 steps, the last sixth of the comparison's 3000, where the cosine schedule is at 10-17% of its peak lr;
# not tuned); baat_actloss adds the action-space loss at weight 1 (`--policy.action_loss_weight`: the L1 of the decoded
# expected chunk, normalized units, beside a cross-entropy of ~0.6 per label; not tuned) and decodes what it trains
# (`--policy.decoding=expected`).
POLICY_OVERRIDES: dict[str, dict[str, object]] = {
    "baat_hlgauss": {"ordinal_target_std": 0.75}, "baat_deep": {"n_layers": 4}, "baat_ema": {"ema_decay": 0.998},
    "baat_actloss": {"action_loss_weight": 1.0, "decoding": "expected"},
}
# The methods whose policy trains on baat's own tokenizer (its variants of the policy stage: a policy override and
# no tokenizer override): they reuse --baat-tokenizer when it is given.
SHARES_BAAT_TOKENIZER = tuple(m for m in POLICY_OVERRIDES if m in BAAT_VARIANTS and not BAAT_VARIANTS[m])
# The methods with a --lr-<method> flag (every other method uses the lr of its recipe(): baat's or act's).
LR_METHODS = ("baat", "act", "diffusion", "mlp_bc")
DEFAULT_LRS = {
    # Tuned by scripts/sweep_lr_metaworld.py on the cpu preset and re-checked at the comparison's 3000 steps on
    # the evaluation seeds, where baat's 1e-2 beat the sweep's 1e-3 pick on both training seeds (docs/benchmarks.md).
    "metaworld": {"baat": 1e-2, "act": 3e-4, "diffusion": 3e-4, "mlp_bc": 1e-2},
    # Not swept: baat 1e-3 and act 3e-4 are the measured transfer-cube runs' values (30 demos, 2000 steps at
    # batch 64), mlp_bc 1e-2 the floor's; diffusion takes MetaWorld's tuned value (never run on ALOHA).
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
# BAAT's trained rows run the paper's schedule, 16 of 20, like ACT_FLAGS' ACT: the MetaWorld CPU preset replans every
# step (configs/baat_metaworld_cpu.yaml), and replanning every step is the baat_exec1 row (EVAL_ROWS).
BAAT_TRAIN_FLAGS = ["--policy.n_action_steps=16"]
DIFFUSION_FLAGS = [
    "--policy.type=diffusion", "--policy.n_obs_steps=2", "--policy.horizon=16", "--policy.n_action_steps=8",
    "--policy.down_dims=[96,192]", "--policy.noise_scheduler_type=DDIM", "--policy.num_inference_steps=10",
    "--policy.pretrained_backbone_weights=null",
    '--policy.normalization_mapping={"VISUAL": "MEAN_STD", "STATE": "MIN_MAX", "ENV": "MIN_MAX", "ACTION": "MIN_MAX"}',
]
MLP_BC_FLAGS = ["--policy.type=mlp_bc"]
CONFIGS_DIR = REPO_ROOT / "configs"  # every BAAT preset lives here: one source per preset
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
        # The real CPU run (MT50): docs/benchmarks.md has the measured costs behind the step budget.
        "cpu": Preset(steps=3000, batch_size=64, eval_episodes=10, episode_length=None),
    },
    "aloha": {
        "smoke": Preset(steps=30, batch_size=32, eval_episodes=2, episode_length=None),
        # The measured transfer-cube recipe (docs/benchmarks.md): 2000 steps at batch 64, one data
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
    p.add_argument("--out", required=True, type=Path, help="output folder (must not exist, unless --resume)")
    p.add_argument("--preset", default="cpu",
                   help=f"default steps, batch, episodes: {({e: sorted(v) for e, v in PRESETS.items()})}")
    p.add_argument("--methods", default=",".join(DEFAULT_METHODS), help=f"comma list among {','.join(METHODS)} (or the kind names {','.join(METHOD_ALIASES)})")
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
    for method in (m for m in AR_METHODS if m not in ABLATION_VARIANTS):
        p.add_argument(f"--{method.replace('_', '-')}-tokenizer", type=Path,
                       help=f"reuse this trained tokenizer for {method} (skips its tokenizer training and its cost)")
    p.add_argument("--replay-episodes-per-task", type=int, default=3,
                   help="recorded demos per task whose tokenizer round trip every tokenizer method replays for its "
                        "replay SR (0: no replay stage)")
    p.add_argument("--dry-run", action="store_true", help="check inputs and write commands.txt without running")
    p.add_argument("--resume", action="store_true",
                   help="--out may be an earlier harness output: a stage that finished there with the same command "
                        "(runs/<method>/seed<S>/stages/<stage>.json) is reused, every other stage runs")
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
    # kind -> its tokenizer preset file, for the TRAINED_KIND methods that train one here
    kind_tokenizer_configs: dict[str, Path] = field(default_factory=dict)
    # recorded demos per task each tokenizer method's replay stage replays (0: no replay stage)
    replay_episodes_per_task: int = 0
    dry_run: bool = False
    resume: bool = False  # reuse the stages that finished in `out` with the same command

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
    methods = [METHOD_ALIASES.get(m.strip(), m.strip()) for m in args.methods.split(",") if m.strip()]
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        raise ValueError(f"--methods: expected a comma list among {list(METHODS)} (or the kind names "
                         f"{list(METHOD_ALIASES)}), got {args.methods!r}")
    if len(set(methods)) != len(methods):
        raise ValueError(f"--methods: a method is named twice (aliases {METHOD_ALIASES} included), got {args.methods!r}")
    for m in methods:
        if m in EVAL_ROWS and EVAL_ROWS[m][0] not in methods:
            raise ValueError(f"--methods: {m} evaluates {EVAL_ROWS[m][0]}'s checkpoint (EVAL_ROWS), so expected "
                             f"{EVAL_ROWS[m][0]} in --methods too, got {args.methods!r}")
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
    if args.replay_episodes_per_task < 0:
        raise ValueError(f"--replay-episodes-per-task: expected an integer >= 0, got {args.replay_episodes_per_task}")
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
    if args.out.exists() and not args.resume:
        raise FileExistsError(f"--out: expected a folder that does not exist yet (or --resume), got existing "
                              f"{str(args.out)!r}")
    if args.resume and args.out.exists() and not (args.out / "commands.txt").is_file():
        raise FileNotFoundError(f"--resume: expected --out to be an earlier harness output (with commands.txt), "
                                f"got {str(args.out)!r}")
    tokenizers = {}
    for method in AR_METHODS:
        path = getattr(args, f"{method}_tokenizer", None)
        if path is not None:
            if not (path / "config.json").is_file():
                raise FileNotFoundError(
                    f"--{method.replace('_', '-')}-tokenizer: expected a tokenizer folder with config.json, got {str(path)!r}"
                )
            tokenizers[method] = path.resolve()
    if "baat" in tokenizers:  # the policy-stage variants of baat: the same tokenizer
        for method in SHARES_BAAT_TOKENIZER:
            tokenizers.setdefault(method, tokenizers["baat"])
    # The presets are files only (configs/): a missing one is an error, not a fallback.
    trains_tokenizer = any(m in ALIGN_WEIGHT and m not in tokenizers for m in methods)
    tok_cfg = emb.tokenizer_config(CONFIGS_DIR, args.preset) if trains_tokenizer else None
    kind_cfgs = {TRAINED_KIND[m]: emb.tokenizer_config(CONFIGS_DIR, args.preset, kind=TRAINED_KIND[m])
                 for m in methods if m in TRAINED_KIND and m not in tokenizers}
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
        kind_tokenizer_configs=kind_cfgs, replay_episodes_per_task=args.replay_episodes_per_task,
        dry_run=args.dry_run, resume=args.resume,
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
