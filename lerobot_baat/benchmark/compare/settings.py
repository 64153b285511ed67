"""The harness's methods, recipes, presets and learning rates, its arguments and the resolved `Settings`."""


from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from lerobot_baat.benchmark.embodiments import Embodiment, get_embodiment, recorded_embodiment
from lerobot_baat.benchmark.embodiments import image_size as dataset_image_size

logger = logging.getLogger("compare_metaworld")

REPO_ROOT = Path(__file__).resolve().parents[3]  # the checkout: configs/ and the working directory of every command
DEFAULT_ALIGN_WEIGHT = 0.1  # the lambda_align of a BAAT tokenizer row that does not set its own
PIPELINES = ("baat", "lerobot", "schedule")


@dataclass(frozen=True)
class Method:
    """One method of the comparison, declared once in `METHODS`: the harness's commands, checks, flags and
    report for it all follow from these fields."""

    name: str
    # "baat": a tokenizer stage, then BAAT's AR policy on that tokenizer (lerobot-train on the embodiment's BAAT
    # policy preset, configs/baat_<embodiment>_<preset>.yaml, as it is); "lerobot": a LeRobot policy trained by
    # lerobot-train with `policy`'s flags; "schedule": `base`'s checkpoint of the same seed evaluated again with
    # `policy`'s flags (how many of a chunk's actions run before replanning, ACT's temporal ensembling and BAAT's
    # decoding are read at inference only, so a training run of its own would repeat the base's).
    pipeline: str
    # "baat" rows: the tokenizer's kind. "baat" is trained from the embodiment's BAAT tokenizer preset with
    # `tokenizer`'s overrides; another trained kind ("oat") from its own preset (Embodiment.tokenizer_config(kind=));
    # a fitted kind ("bin", "fast") by lerobot-baat-train-tokenizer --tokenizer.type=<kind>, no preset and no steps.
    tokenizer_type: str = "baat"
    # Tokenizer overrides {field of BAATTokenizerConfig: value}: `--tokenizer.<field>=<value>` on top of the
    # preset (kind "baat" only).
    tokenizer: dict[str, object] = field(default_factory=dict)
    # `--policy.<field>=<value>` flags: lerobot-train's for a trained row (a "baat" row's on top of its preset),
    # lerobot-eval's and the latency stage's for a "schedule" row.
    policy: dict[str, object] = field(default_factory=dict)
    base: str | None = None  # "schedule" rows: the method whose checkpoint it evaluates (in --methods too)
    # A "baat" row that changes the policy only (`policy`'s flags on top of the preset): the "baat" row whose
    # tokenizer of the same seed it trains on instead of training its own (in --methods too; it runs after it).
    tokenizer_of: str | None = None
    plugin: str | None = None  # the package that registers its policy type, for when lerobot_baat does not
    # A "lerobot" row that is another row's recipe with other policy flags: the method whose learning rate and
    # warm-up it takes (None: its own, with a --lr-<method> flag).
    recipe_of: str | None = None
    default: bool = True  # in --methods when the flag is not given (False: opt-in)
    alias: str | None = None  # another name --methods takes for it
    ablation: bool = False  # a row of the paper's Tables V-VIII (lerobot_baat.benchmark.ablations): opt-in
    # Its pipeline's wall time relative to the others': --jobs starts the costliest pipelines first, so that
    # they pack well (a schedule row runs in its base's job, after it: running.groups).
    cost: int = 0
    # In the default --methods on a pixel dataset too. There every evaluated step renders a frame (~100x a state
    # step), so by default only BAAT and the two peers that read the camera run; the others run when named.
    on_pixels: bool = False
    # A "lerobot" row's random-crop field (Diffusion Policy's crop_shape): on a pixel dataset of side S it is set
    # to S - 2 x the BAAT pixel preset's image_random_shift, the same +-shift augmentation (`pixel_flags`).
    crop_field: str | None = None

    def __post_init__(self):
        if self.pipeline not in PIPELINES:
            raise ValueError(f"Method {self.name}.pipeline: expected one of {list(PIPELINES)}, got {self.pipeline!r}")
        if (self.pipeline == "schedule") != (self.base is not None):
            raise ValueError(f"Method {self.name}.base: expected a base method exactly for a schedule row, got "
                             f"{self.base!r} for pipeline {self.pipeline!r}")
        if self.recipe_of is not None and self.pipeline != "lerobot":
            raise ValueError(f"Method {self.name}.recipe_of: expected it on a \"lerobot\" row only, got it on a "
                             f"{self.pipeline!r} row")
        if self.tokenizer_of is not None and (self.pipeline != "baat" or self.tokenizer):
            raise ValueError(f"Method {self.name}.tokenizer_of: expected it on a \"baat\" row without tokenizer "
                             f"overrides, got it on a {self.pipeline!r} row with {self.tokenizer}")
        if self.tokenizer and (self.pipeline, self.tokenizer_type) != ("baat", "baat"):
            raise ValueError(f"Method {self.name}.tokenizer: expected no overrides for a row without a BAAT "
                             f"tokenizer preset, got {self.tokenizer}")

    @property
    def after(self) -> str | None:
        """The method whose pipeline (same seed) this one needs first: a schedule row's base, a policy-side row's
        `tokenizer_of`."""
        return self.base or self.tokenizer_of

    @property
    def align_weight(self) -> float | None:
        """The lambda_align of a row trained from the BAAT tokenizer preset (None for every other row)."""
        if (self.pipeline, self.tokenizer_type) != ("baat", "baat"):
            return None
        return float(self.tokenizer.get("align_weight", DEFAULT_ALIGN_WEIGHT))


def _ablation(name: str, **tokenizer: object) -> Method:
    return Method(name, "baat", tokenizer=tokenizer, default=False, ablation=True, cost=3)


# Every method the harness runs, in the order of its report's tables.
_REGISTRY = (
    # The paper's method: the embodiment's tokenizer preset at lambda_align 0.1, then the policy preset.
    Method("baat", "baat", cost=3, on_pixels=True),
    Method("baat_noalign", "baat", tokenizer={"align_weight": 0.0}, cost=3),  # no alignment term
    # LeRobot's ACT at width 128 (~1.1M parameters), chunk 20 with 16 executed; on a pixel dataset its ResNet-18
    # trunk from scratch (no weight download). Both baselines would leave observation.environment_state
    # unnormalized (their normalization_mapping has no ENV entry): each normalizes it as its robot state.
    Method("act", "lerobot", policy={
        "type": "act", "dim_model": 128, "n_heads": 4, "dim_feedforward": 512, "n_encoder_layers": 2,
        "n_decoder_layers": 1, "use_vae": True, "latent_dim": 32, "n_vae_encoder_layers": 2, "chunk_size": 20,
        "n_action_steps": 16, "dropout": 0.0, "pretrained_backbone_weights": None,
        "normalization_mapping": {"VISUAL": "MEAN_STD", "STATE": "MEAN_STD", "ENV": "MEAN_STD", "ACTION": "MEAN_STD"},
    }, cost=1, on_pixels=True),
    # LeRobot's Diffusion Policy with a 2-level U-Net (~2.6M parameters; LeRobot's default is 252M), DDIM 10 steps;
    # on a pixel dataset its ResNet-18 trunk with GroupNorm from scratch and a random crop (crop_field).
    Method("diffusion", "lerobot", policy={
        "type": "diffusion", "n_obs_steps": 2, "horizon": 16, "n_action_steps": 8, "down_dims": [96, 192],
        "noise_scheduler_type": "DDIM", "num_inference_steps": 10, "pretrained_backbone_weights": None,
        "normalization_mapping": {"VISUAL": "MEAN_STD", "STATE": "MIN_MAX", "ENV": "MIN_MAX", "ACTION": "MIN_MAX"},
    }, cost=5, on_pixels=True, crop_field="crop_shape"),
    # The floor: a plain 3 x 256 MLP behaviour cloning, single step.
    Method("mlp_bc", "lerobot", policy={"type": "mlp_bc"}, plugin="lerobot_baat.baselines.mlp_bc"),
    # The chunking control (opt-in): the floor's network, loss and recipe predicting BAAT's horizon of 20 actions
    # from each observation and executing the first at every step, as baat's MetaWorld cpu preset replans.
    Method("mlp_bc_chunk", "lerobot", policy={"type": "mlp_bc", "chunk_size": 20, "n_action_steps": 1},
           plugin="lerobot_baat.baselines.mlp_bc", recipe_of="mlp_bc", default=False),
    # Schedule rows, named by what they evaluate: exec<N> executes N of a chunk's actions before replanning
    # (16: the paper's schedule; 1: every step, each chunk decoded from the action just executed); te: every step
    # with ACT's temporal ensembling (coefficient 0.01, the value LeRobot's ACTConfig notes ACT used). One that
    # would evaluate its base's own schedule (the preset's n_action_steps) is left out of the default --methods
    # and refused by name (resolve_settings).
    Method("baat_exec16", "schedule", base="baat", policy={"n_action_steps": 16}),
    Method("baat_exec8", "schedule", base="baat", policy={"n_action_steps": 8}),
    Method("baat_exec1", "schedule", base="baat", policy={"n_action_steps": 1}),
    Method("act_exec8", "schedule", base="act", policy={"n_action_steps": 8}),
    Method("act_exec1", "schedule", base="act", policy={"n_action_steps": 1}, default=False),
    Method("act_te", "schedule", base="act", policy={"n_action_steps": 1, "temporal_ensemble_coeff": 0.01}),
    # baat's checkpoint decoding each factor by sampling from its softmax instead of the argmax (opt-in): at
    # temperature 1 (the trained distribution) and 0.5, paired with baat on the same episodes.
    Method("baat_sampled", "schedule", base="baat", policy={"decoding": "sample", "temperature": 1.0}, default=False),
    Method("baat_sampled_t0p5", "schedule", base="baat", policy={"decoding": "sample", "temperature": 0.5},
           default=False),
    # Policy-side levers (opt-in): BAAT's policy trained on baat's tokenizer of the same seed with one policy field
    # changed. scheduled_sampling: half the slots the policy is conditioned on in training are its own argmax.
    Method("baat_ss", "baat", policy={"scheduled_sampling": 0.5}, tokenizer_of="baat", default=False, cost=2),
    Method("baat_ss_sampled", "schedule", base="baat_ss", policy={"decoding": "sample", "temperature": 1.0},
           default=False),  # both levers: baat_ss's checkpoint decoded as baat_sampled decodes
    # BAAT's AR policy on the other tokenizer kinds (opt-in; --methods also takes the kinds' own names, the
    # paper's row names, and the outputs use the method's name).
    Method("baat_bin", "baat", tokenizer_type="bin", default=False, alias="bin", cost=2),
    Method("baat_fast", "baat", tokenizer_type="fast", default=False, alias="fast", cost=2),
    Method("baat_oat", "baat", tokenizer_type="oat", default=False, alias="oat", cost=4),
    # The paper's ablations: one tokenizer field changed from baat each; lerobot_baat.benchmark.ablations builds
    # the tables from them.
    _ablation("baat_align0p03", align_weight=0.03),  # Table V: lambda_align
    _ablation("baat_align0p3", align_weight=0.3),
    _ablation("baat_pair_l2", pairing="l2"),  # Table VI: pointwise L2 pairs instead of Soft-DTW
    _ablation("baat_pair_cross_task", pair_exclusion="task"),  # our row: only cross-task pairs
    _ablation("baat_dec_flow", decoder="flow"),  # Table VII: decoder
    _ablation("baat_dec_transformer", decoder="transformer"),
    _ablation("baat_nohistory", use_history=False),  # Table VIII: decoder without a_{t-1}
)


def _by_name(methods: tuple[Method, ...]) -> dict[str, Method]:
    """The registry by name, each schedule row's base checked to be a trained method declared before it."""
    out: dict[str, Method] = {}
    for m in methods:
        if m.name in out:
            raise ValueError(f"Method.name: expected a name of its own, got {m.name!r} declared twice")
        if m.base is not None and (m.base not in out or out[m.base].pipeline == "schedule"):
            raise ValueError(f"Method {m.name}.base: expected a trained method declared before it, got {m.base!r}")
        if m.tokenizer_of is not None and (m.tokenizer_of not in out or out[m.tokenizer_of].pipeline != "baat"
                                           or out[m.tokenizer_of].tokenizer_of is not None):
            raise ValueError(f"Method {m.name}.tokenizer_of: expected a \"baat\" row with its own tokenizer declared "
                             f"before it, got {m.tokenizer_of!r}")
        if m.recipe_of is not None and (m.recipe_of not in out or out[m.recipe_of].recipe_of is not None
                                        or out[m.recipe_of].pipeline != "lerobot"):
            raise ValueError(f"Method {m.name}.recipe_of: expected a \"lerobot\" row with its own recipe declared "
                             f"before it, got {m.recipe_of!r}")
        out[m.name] = m
    return out


METHODS = _by_name(_REGISTRY)
METHOD_ALIASES = {m.alias: m.name for m in _REGISTRY if m.alias}
DEFAULT_METHODS = tuple(m.name for m in _REGISTRY if m.default)
PIXEL_DEFAULT_METHODS = tuple(m.name for m in _REGISTRY if m.default and m.on_pixels)
AR_METHODS = tuple(m.name for m in _REGISTRY if m.pipeline == "baat")  # BAAT's AR policy on a tokenizer of its own
RUN_ORDER = tuple(sorted(METHODS, key=lambda m: -METHODS[m].cost))  # costliest first, then in declaration order


def recipe(method: str) -> str:
    """The method whose learning rate and warm-up a method uses: every "baat" row baat's, a schedule row its
    base's, a LeRobot policy its own or its `recipe_of`'s."""
    m = METHODS[method]
    if m.pipeline == "schedule":
        return recipe(m.base)
    if m.recipe_of is not None:
        return m.recipe_of
    return "baat" if m.pipeline == "baat" else method


# The methods with a --lr-<method> flag: those whose recipe is their own (DEFAULT_LRS has each one's default).
LR_METHODS = tuple(m for m in METHODS if recipe(m) == m)


def flag_value(value: object) -> str:
    """A value as draccus reads it on the command line (booleans lower case, None as null, a mapping as JSON,
    a list as [a,b])."""
    if isinstance(value, bool):
        return str(value).lower()
    if value is None:
        return "null"
    if isinstance(value, dict):
        return json.dumps(value)
    if isinstance(value, list | tuple):
        return "[" + ",".join(flag_value(v) for v in value) + "]"
    return str(value)


def policy_flags(method: str) -> list[str]:
    """A method's `--policy.<field>=<value>` flags (Method.policy)."""
    return [f"--policy.{k}={flag_value(v)}" for k, v in METHODS[method].policy.items()]


def tokenizer_overrides(method: str) -> list[str]:
    """The `--tokenizer.*` flags of a row trained from the BAAT tokenizer preset: align_weight first (where the
    harness always put it), then its other overrides in declaration order."""
    m = METHODS[method]
    fields = {"align_weight": m.align_weight, **m.tokenizer}
    return [f"--tokenizer.{k}={flag_value(v)}" for k, v in fields.items()]


def is_fitted(tokenizer_type: str) -> bool:
    """Whether a tokenizer type is fitted from the actions ("bin", "fast"), not trained by gradient steps."""
    from lerobot_baat.tokenizer.config import TokenizerConfig

    return not TokenizerConfig.get_choice_class(tokenizer_type).trainable


ACT_FLAGS = policy_flags("act")
# Replays also count success within this many more steps of the padded demonstration (replay_sr --tail_steps).
REPLAY_TAIL_STEPS = 8
DEFAULT_LRS = {
    # Tuned by scripts/sweep_lr_metaworld.py on the cpu preset and re-checked at the comparison's 3000 steps on
    # the evaluation seeds, where baat's 1e-2 beat the sweep's 1e-3 pick on both training seeds (docs/benchmarks.md).
    "metaworld": {"baat": 1e-2, "act": 3e-4, "diffusion": 3e-4, "mlp_bc": 1e-2},
    # Not swept: baat 1e-3 and act 3e-4 are the measured transfer-cube runs' values (30 demos, 2000 steps at
    # batch 64), mlp_bc 1e-2 the floor's; diffusion takes MetaWorld's tuned value (never run on ALOHA).
    "aloha": {"baat": 1e-3, "act": 3e-4, "diffusion": 3e-4, "mlp_bc": 1e-2},
    # Not swept: baat 1e-3, its pixel presets' own (state MetaWorld's 1e-2 was tuned without a camera trunk);
    # the others MetaWorld-state's.
    "metaworld_pixels": {"baat": 1e-3, "act": 3e-4, "diffusion": 3e-4, "mlp_bc": 1e-2},
}
# Each recipe's scheduler warm-up at most (min(this, steps // 10), so a short budget is not spent warming up);
# ACT has no scheduler.
DEFAULT_WARMUP = {"baat": 200, "diffusion": 500, "mlp_bc": 100}
SUBPROCESS_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1", "TOKENIZERS_PARALLELISM": "false"}
CONFIGS_DIR = REPO_ROOT / "configs"  # every BAAT preset lives here: one source per preset
LOG_NOISE = ("torchcodec", "libav", "FFmpeg", "load_library", "ctypes", "_dlopen", "direct cause", "Could not load")


@dataclass(frozen=True)
class Preset:
    steps: int
    batch_size: int
    eval_episodes: int
    episode_length: int | None  # None = the env's default (MetaWorld 500, ALOHA 400)
    num_workers: int = 0  # lerobot-train --num_workers
    tokenizer_steps: int | None = None  # BAAT tokenizer steps; None = the tokenizer preset file's
    # lerobot-eval --eval.batch_size; None = the episodes per task, at most 10. A batch of LeRobot's synchronous
    # envs steps every env until its slowest episode ends, so one failed episode makes the batch run all of them.
    eval_batch_size: int | None = None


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
    # Pixel datasets (lerobot-baat-record-metaworld --obs_type=pixels_agent_pos) on LeRobot's metaworld env, whose
    # every step renders (~0.2 s here) and whose failed episodes run 500 steps: the evaluation is the budget. One
    # env at a time renders each episode's own steps only: a batch of 5 with one failure renders 5 x 500 frames.
    "metaworld_pixels": {
        # Plumbing only: 1 episode per task; the tokenizer's smoke preset as it is.
        "smoke": Preset(steps=30, batch_size=16, eval_episodes=1, episode_length=None, eval_batch_size=1),
        # One method's record + train + evaluation in about an hour on 2 cores (docs/harness.md has the
        # arithmetic): the steps, batch and data worker of configs/baat_metaworld_pixels_cpu.yaml, 5 episodes per
        # task, 2000 tokenizer steps (the MT50 preset's 6000 are sized for 50 tasks).
        "cpu": Preset(steps=2000, batch_size=32, eval_episodes=5, episode_length=None, num_workers=1,
                      tokenizer_steps=2000, eval_batch_size=1),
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
    p.add_argument("--embodiment", help="metaworld, metaworld_pixels or aloha: must match the dataset's recorder and "
                                        "its observations (default: the dataset's)")
    p.add_argument("--tasks", help="evaluation tasks. metaworld: names, comma list, mt10/mt50, ... (default mt50; on "
                                   "a pixel dataset its own tasks); "
                                   "aloha: one of transfer_cube, insertion (default transfer_cube)")
    p.add_argument("--out", required=True, type=Path, help="output folder (must not exist, unless --resume)")
    p.add_argument("--preset", default="cpu",
                   help=f"default steps, batch, episodes: {({e: sorted(v) for e, v in PRESETS.items()})}")
    p.add_argument("--methods",
                   help=f"comma list among {','.join(METHODS)} (or the kind names {','.join(METHOD_ALIASES)}); "
                        f"default {','.join(DEFAULT_METHODS)} (on a pixel dataset {','.join(PIXEL_DEFAULT_METHODS)}), "
                        "less a schedule row that would evaluate its base's own schedule")
    p.add_argument("--seeds", default="1000", help="training seeds, comma list (one full run per seed)")
    p.add_argument("--steps", type=int, help="policy training steps for every method (default: preset)")
    p.add_argument("--batch-size", type=int, help="batch size for every policy (default: preset)")
    p.add_argument("--tokenizer-steps", type=int, help="BAAT tokenizer steps (default: tokenizer yaml)")
    p.add_argument("--eval-episodes", type=int, help="episodes per task (default: preset)")
    p.add_argument("--eval-batch-size", type=int, help="parallel envs per task in lerobot-eval (default: the preset's; else episodes, at most 10)")
    p.add_argument("--eval-seed", type=int, default=1000, help="lerobot-eval --seed (episode i gets seed + i)")
    p.add_argument("--episode-length", type=int, help="evaluation step limit per episode (default: preset / env)")
    p.add_argument("--num-workers", type=int, help="lerobot-train --num_workers for every method (default: preset)")
    p.add_argument("--jobs", type=int, default=1, help="method pipelines run at the same time (2 on a 2-core CPU)")
    for method in LR_METHODS:
        defaults = ", ".join(f"{e} {lrs[method]:g}" for e, lrs in DEFAULT_LRS.items())
        p.add_argument(f"--lr-{method.replace('_', '-')}", type=float,
                       help=f"{method} peak learning rate (default: {defaults}; see DEFAULT_LRS)")
    p.add_argument("--lr-tokenizer", type=float, help="BAAT tokenizer learning rate (default: tokenizer yaml)")
    for method in (m for m in AR_METHODS if not METHODS[m].ablation):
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
    # Pixel datasets: the side of their frames (what every policy is shown; the peers' checkpoints resize the env's
    # 480 px frames to it) and the BAAT pixel preset's random shift (the peers' crop); None on state datasets.
    image_size: int | None = None
    image_shift: int | None = None
    tokenizers: dict[str, Path] = field(default_factory=dict)  # method -> pre-trained tokenizer to reuse
    # kind -> its tokenizer preset file, for the rows of another trained kind (oat) that train one here
    type_tokenizer_configs: dict[str, Path] = field(default_factory=dict)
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


def parse_methods(text: str) -> list[str]:
    """`--methods` as method names (aliases resolved), each schedule row's base among them; a ValueError naming
    the flag otherwise."""
    methods = [METHOD_ALIASES.get(m.strip(), m.strip()) for m in text.split(",") if m.strip()]
    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        raise ValueError(f"--methods: expected a comma list among {list(METHODS)} (or the kind names "
                         f"{list(METHOD_ALIASES)}), got {text!r}")
    if len(set(methods)) != len(methods):
        raise ValueError(f"--methods: a method is named twice (aliases {METHOD_ALIASES} included), got {text!r}")
    for m in methods:
        base, tokenizer_of = METHODS[m].base, METHODS[m].tokenizer_of
        if base is not None and base not in methods:
            raise ValueError(f"--methods: {m} evaluates {base}'s checkpoint (a schedule row), so expected {base} in "
                             f"--methods too, got {text!r}")
        if tokenizer_of is not None and tokenizer_of not in methods:
            raise ValueError(f"--methods: {m} trains on {tokenizer_of}'s tokenizer, so expected {tokenizer_of} in "
                             f"--methods too, got {text!r}")
    return methods


def policy_preset(path: Path) -> dict:
    """The `policy:` section of a BAAT policy preset file (configs/baat_<embodiment>_<preset>.yaml)."""
    return yaml.safe_load(path.read_text()).get("policy") or {}


def evaluated_schedule(method: str, fields: list[str], baat_config: Path | None) -> dict[str, object]:
    """What a trained method's own evaluation sets each of `fields` of its policy to: its flags (on top of the
    BAAT policy preset for a "baat" row), else the preset's value, else its policy type's default."""
    import lerobot.policies  # noqa: F401  (registers LeRobot's policy types)
    from lerobot.configs import PreTrainedConfig

    m = METHODS[method]
    declared = {**(policy_preset(baat_config) if m.pipeline == "baat" else {}), **m.policy}
    config_class = PreTrainedConfig.get_choice_class(declared.get("type", "baat"))
    defaults = {f.name: f.default for f in dataclasses.fields(config_class)}
    return {k: declared.get(k, defaults[k]) for k in fields}


def default_tasks(emb: Embodiment, dataset_root: Path) -> str:
    """--tasks when it is not given: the embodiment's (mt50 on MetaWorld-state), but a pixel dataset's own tasks,
    whose every evaluated step renders a frame."""
    if not emb.pixels:
        return emb.default_tasks
    return ",".join(emb.load_recorded_seeds(dataset_root))


def default_methods(emb: Embodiment) -> tuple[str, ...]:
    """The methods --methods names when it is not given: fewer on a pixel dataset (`Method.on_pixels`)."""
    return PIXEL_DEFAULT_METHODS if emb.pixels else DEFAULT_METHODS


def pixel_flags(method: str, image_size: int, image_shift: int) -> list[str]:
    """A trained method's flags on a pixel dataset of side ``image_size``: BAAT's image_size (its resize, so that
    it sees what the peers see), a peer's random crop (`Method.crop_field`) of the same +-``image_shift``."""
    m = METHODS[method]
    if m.pipeline == "baat":
        return [f"--policy.image_size={image_size}"]
    if m.crop_field is not None:
        side = image_size - 2 * image_shift
        return [f"--policy.{m.crop_field}={flag_value([side, side])}"]
    return []


def without_repeated_schedules(methods: list[str], baat_config: Path | None, text: str,
                               explicit: bool = True) -> list[str]:
    """`methods` less each schedule row whose flags are its base's own schedule (baat_exec1 where the preset
    replans every step, baat_exec16 where it executes 16 of 20): it would evaluate the base's very row again.
    Left out of the default --methods (``explicit`` False); named in --methods (`text`), a ValueError."""
    kept = []
    for name in methods:
        m = METHODS[name]
        if m.pipeline == "schedule" and evaluated_schedule(m.base, list(m.policy), baat_config) == m.policy:
            flags = " ".join(policy_flags(name))
            where = f" ({baat_config.name})" if METHODS[m.base].pipeline == "baat" else ""
            if explicit:
                raise ValueError(f"--methods: {name} evaluates {flags} on {m.base}'s checkpoint, which is "
                                 f"{m.base}'s own schedule{where}; expected it left out, got {text!r}")
            logger.info("%s left out of the default --methods: %s is %s's own schedule%s", name, flags, m.base, where)
            continue
        kept.append(name)
    return kept


def resolve_settings(args: argparse.Namespace) -> Settings:
    emb = dataset_embodiment(args.dataset_root, args.embodiment)
    if args.preset not in PRESETS[emb.name]:
        raise ValueError(f"--preset: expected one of {sorted(PRESETS[emb.name])} for the {emb.name} embodiment, "
                         f"got {args.preset!r}")
    preset = PRESETS[emb.name][args.preset]
    tasks = args.tasks if args.tasks is not None else default_tasks(emb, args.dataset_root)
    task_names = emb.task_list(tasks, "--tasks")
    methods_text = args.methods if args.methods is not None else ",".join(default_methods(emb))
    methods = parse_methods(methods_text)
    seeds = parse_int_list(args.seeds, "seeds")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds: expected distinct seeds, got {seeds}")
    steps = args.steps if args.steps is not None else preset.steps
    batch = args.batch_size if args.batch_size is not None else preset.batch_size
    episodes = args.eval_episodes if args.eval_episodes is not None else preset.eval_episodes
    if args.eval_batch_size is not None:
        eval_batch = args.eval_batch_size
    else:
        eval_batch = preset.eval_batch_size if preset.eval_batch_size is not None else min(episodes, 10)
    num_workers = args.num_workers if args.num_workers is not None else preset.num_workers
    for name, value in (("steps", steps), ("batch-size", batch), ("eval-episodes", episodes),
                        ("eval-batch-size", eval_batch), ("jobs", args.jobs)):
        if value < 1:
            raise ValueError(f"--{name}: expected an integer >= 1, got {value}")
    if args.tokenizer_steps is not None and args.tokenizer_steps < 1:
        raise ValueError(f"--tokenizer-steps: expected an integer >= 1, got {args.tokenizer_steps}")
    image_size = image_shift = None
    if emb.pixels:
        image_size = dataset_image_size(args.dataset_root)
        image_shift = int(policy_preset(emb.policy_config(CONFIGS_DIR, args.preset)).get("image_random_shift", 0))
        if not 0 <= 2 * image_shift < image_size:
            raise ValueError(f"{emb.policy_config(CONFIGS_DIR, args.preset).name}: image_random_shift expected in "
                             f"[0, {image_size} / 2) for the dataset's {image_size} px frames, got {image_shift}")
    if num_workers < 0:
        raise ValueError(f"--num-workers: expected an integer >= 0, got {num_workers}")
    if args.replay_episodes_per_task < 0:
        raise ValueError(f"--replay-episodes-per-task: expected an integer >= 0, got {args.replay_episodes_per_task}")
    if args.eval_seed < 0:
        raise ValueError(f"--eval-seed: expected an integer >= 0, got {args.eval_seed}")
    episode_length = args.episode_length if args.episode_length is not None else preset.episode_length
    if episode_length is not None and episode_length < 1:
        raise ValueError(f"--episode-length: expected an integer >= 1, got {episode_length}")
    if episode_length is not None and not emb.settable_episode_length and episode_length != emb.episode_length:
        raise ValueError(f"--episode-length: the {emb.env_type} env of {emb.name} datasets always runs "
                         f"{emb.episode_length} steps (it does not read --env.episode_length), so expected it unset "
                         f"or {emb.episode_length}, got {episode_length}")
    tokenizer_steps = args.tokenizer_steps if args.tokenizer_steps is not None else preset.tokenizer_steps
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
    # The presets are files only (configs/): a missing one is an error, not a fallback.
    own_tokenizer = [METHODS[m] for m in methods if METHODS[m].pipeline == "baat" and m not in tokenizers]
    trains_tokenizer = any(m.tokenizer_type == "baat" for m in own_tokenizer)
    tok_cfg = emb.tokenizer_config(CONFIGS_DIR, args.preset) if trains_tokenizer else None
    kind_cfgs = {m.tokenizer_type: emb.tokenizer_config(CONFIGS_DIR, args.preset, kind=m.tokenizer_type)
                 for m in own_tokenizer if m.tokenizer_type != "baat" and not is_fitted(m.tokenizer_type)}
    baat_cfg = None
    if any(m in AR_METHODS for m in methods):
        baat_cfg = emb.policy_config(CONFIGS_DIR, args.preset)
    methods = without_repeated_schedules(methods, baat_cfg, methods_text, explicit=args.methods is not None)
    return Settings(
        dataset_root=args.dataset_root.resolve(), repo_id=args.repo_id, embodiment=emb, tasks=tasks,
        task_names=task_names, out=args.out.resolve(), preset=args.preset,
        methods=methods, seeds=seeds, steps=steps, batch_size=batch, tokenizer_steps=tokenizer_steps,
        eval_episodes=episodes, eval_batch_size=eval_batch, eval_seed=args.eval_seed,
        episode_length=episode_length, num_workers=num_workers, jobs=args.jobs, lrs=lrs,
        lr_tokenizer=args.lr_tokenizer, tokenizer_config=tok_cfg, baat_config=baat_cfg, tokenizers=tokenizers,
        type_tokenizer_configs=kind_cfgs, replay_episodes_per_task=args.replay_episodes_per_task,
        dry_run=args.dry_run, resume=args.resume, image_size=image_size, image_shift=image_shift,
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
