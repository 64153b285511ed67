"""The commands of every method's pipeline (tokenizer, lerobot-train, lerobot-eval), built from `Settings`."""


from __future__ import annotations

import logging
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path

from lerobot_baat.benchmark.compare.settings import (
    DEFAULT_WARMUP,
    METHODS,
    REPLAY_TAIL_STEPS,
    RUN_ORDER,
    Settings,
    is_fitted,
    pixel_flags,
    policy_flags,
    recipe,
    tokenizer_overrides,
)

logger = logging.getLogger("compare_metaworld")

def cli(name: str) -> str:
    local = Path(sys.executable).parent / name
    found = str(local) if local.exists() else shutil.which(name)
    if not found:
        raise FileNotFoundError(f"{name}: not found next to {sys.executable} nor on PATH (is lerobot_policy_baat installed?)")
    return found


def plugin_discovery(method: str, prefix: str) -> list[str]:
    """The flag that loads a method's policy plugin (Method.plugin) while `lerobot_baat` itself does not register
    its type.

    With `--policy.path`, lerobot-eval forwards every `--policy.*` flag to the saved config, including
    `--policy.discover_packages_path`, so eval loads the plugin through `--env.discover_packages_path`.
    """
    from lerobot.configs import PreTrainedConfig

    import lerobot_baat  # noqa: F401  (what LeRobot's plugin discovery imports)

    m = METHODS[method]
    if m.plugin is None or m.policy["type"] in PreTrainedConfig.get_known_choices():
        return []
    return [f"--{prefix}.discover_packages_path={m.plugin}"]


def warmup(method: str, steps: int) -> int:
    return max(1, min(DEFAULT_WARMUP[method], steps // 10))


@dataclass
class Stage:
    name: str  # tokenizer | train | resize | eval | latency | replay
    cmd: list[str]
    log: Path
    # What the command writes (inside its run folder): removed before a --resume run repeats the stage, so
    # a run cut off mid-stage, or one whose earlier stage was repeated, starts that stage clean.
    outputs: tuple[Path, ...] = ()


@dataclass
class Pipeline:
    method: str
    seed: int
    run_dir: Path
    stages: list[Stage] = field(default_factory=list)
    result: dict = field(default_factory=dict)
    error: str | None = None
    label: str = ""  # how logs and commands.txt name this pipeline; default "<method> seed <seed>"
    reused: list[str] = field(default_factory=list)  # stages taken from an earlier invocation (--resume)
    # The pipeline (same seed) it runs after (`Method.after`): a schedule row's base, whose checkpoint it
    # evaluates, or a policy-side row's `tokenizer_of`, whose tokenizer it trains on.
    base: str | None = None

    def __post_init__(self):
        self.label = self.label or f"{self.method} seed {self.seed}"


def dataset_flags(s: Settings) -> list[str]:
    return [f"--dataset.repo_id={s.repo_id}", f"--dataset.root={s.dataset_root}"]


def tokenizer_stage(s: Settings, method: str, seed: int, run_dir: Path, logs: Path) -> Stage:
    cmd = [cli("lerobot-baat-train-tokenizer")]
    run = dataset_flags(s) + [f"--output_dir={run_dir / 'tokenizer'}", f"--seed={seed}", "--device=cpu"]
    kind = METHODS[method].tokenizer_type
    if is_fitted(kind):  # fitted, not trained: the BAAT preset, steps and lr do not apply
        return Stage("tokenizer", cmd + run + [f"--tokenizer.type={kind}"],
                     logs / f"{method}_s{seed}_tokenizer.log", (run_dir / "tokenizer",))
    if kind == "baat":
        cmd += [f"--config_path={s.tokenizer_config}", *run, *tokenizer_overrides(method)]
    else:  # trained from its kind's preset (which sets the kind): no alignment weight
        cmd += [f"--config_path={s.type_tokenizer_configs[kind]}", *run]
    if s.tokenizer_steps is not None:
        cmd += [f"--steps={s.tokenizer_steps}", f"--save_freq={s.tokenizer_steps}"]
    if s.lr_tokenizer is not None:
        cmd.append(f"--lr={s.lr_tokenizer}")
    return Stage("tokenizer", cmd, logs / f"{method}_s{seed}_tokenizer.log", (run_dir / "tokenizer",))


def tokenizer_dir(s: Settings, method: str, run_dir: Path) -> Path:
    """The tokenizer an AR method's policy uses: the reused one, or the one its tokenizer stage trains."""
    owner = METHODS[method].tokenizer_of
    if owner is not None:  # the same seed's tokenizer of the row it shares it with
        return tokenizer_dir(s, owner, run_dir.parent.parent / owner / run_dir.name)
    return s.tokenizers.get(method, run_dir / "tokenizer" / "tokenizer")


def replay_stage(s: Settings, method: str, seed: int, run_dir: Path, logs: Path, episodes_per_task: int) -> Stage:
    """The tokenizer's replay success rate (lerobot_baat.benchmark.replay_sr: up to `episodes_per_task`
    recorded demonstrations per task, decoded with the executed history and replayed from their seeds; also
    within REPLAY_TAIL_STEPS more steps of the padded demo) into ``run_dir/replay_sr.json``, which
    `run_pipeline` reads into the row."""
    cmd = [sys.executable, "-m", "lerobot_baat.benchmark.replay_sr", f"--tokenizer={tokenizer_dir(s, method, run_dir)}",
           f"--dataset_root={s.dataset_root}", f"--repo_id={s.repo_id}",
           f"--max_episodes_per_task={episodes_per_task}", f"--tail_steps={REPLAY_TAIL_STEPS}",
           f"--out={run_dir / 'replay_sr.json'}"]
    return Stage("replay", cmd, logs / f"{method}_s{seed}_replay.log", (run_dir / "replay_sr.json",))


def train_stage(s: Settings, method: str, seed: int, run_dir: Path, logs: Path) -> Stage:
    """lerobot-train: a "baat" row on the embodiment's BAAT policy preset as it is (its schedule included), on
    its own tokenizer; a LeRobot policy with its recipe's flags; then the harness's shared budget."""
    cmd = [cli("lerobot-train")]
    lr_key = recipe(method)
    if METHODS[method].pipeline == "baat":
        cmd.append(f"--config_path={s.baat_config}")
        cmd.append(f"--policy.tokenizer_path={tokenizer_dir(s, method, run_dir)}")
        # Its own label cache, so that labelling the dataset with the tokenizer is always in its train time.
        cmd.append(f"--policy.token_cache_dir={run_dir / 'token_cache'}")
    cmd += plugin_discovery(method, "policy") + policy_flags(method)
    cmd += dataset_flags(s) + [
        f"--output_dir={run_dir / 'train'}", f"--job_name={method}_s{seed}", f"--seed={seed}",
        f"--steps={s.steps}", f"--batch_size={s.batch_size}", f"--num_workers={s.num_workers}",
        f"--log_freq={max(1, s.steps // 20)}", f"--save_freq={s.steps}", "--env_eval_freq=0",
        "--wandb.enable=false", "--policy.device=cpu", "--policy.push_to_hub=false",
        f"--policy.optimizer_lr={s.lrs[lr_key]}",
    ]
    if lr_key in DEFAULT_WARMUP:
        cmd.append(f"--policy.scheduler_warmup_steps={warmup(lr_key, s.steps)}")
    if s.image_size is not None:
        cmd += pixel_flags(method, s.image_size, s.image_shift)
    return Stage("train", cmd, logs / f"{method}_s{seed}_train.log", (run_dir / "train", run_dir / "token_cache"))


def resize_stage(s: Settings, method: str, seed: int, run_dir: Path, logs: Path) -> Stage:
    """A LeRobot policy's checkpoint on a pixel dataset: BAAT's resize step added to its pre-processor
    (lerobot_baat.benchmark.resize_checkpoint), so that lerobot-eval's 480 px frames reach it at the dataset's
    size, as they reach BAAT. It rewrites the train stage's checkpoint, which a repeated train stage remakes."""
    cmd = [sys.executable, "-m", "lerobot_baat.benchmark.resize_checkpoint",
           f"--policy_path={checkpoint(s, method, seed)}", f"--image_size={s.image_size}"]
    return Stage("resize", cmd, logs / f"{method}_s{seed}_resize.log")


def checkpoint(s: Settings, method: str, seed: int) -> Path:
    """The pretrained_model a method evaluates: its own run's last checkpoint, or for a schedule row its base's."""
    trained = METHODS[method].base or method
    return s.out / "runs" / trained / f"seed{seed}" / "train" / "checkpoints" / "last" / "pretrained_model"


def eval_overrides(method: str) -> list[str]:
    """A schedule row's evaluation flags (`--policy.<field>=<value>`); none for a trained method."""
    return policy_flags(method) if METHODS[method].pipeline == "schedule" else []


def eval_stage(s: Settings, method: str, seed: int, run_dir: Path, logs: Path) -> Stage:
    cmd = [cli("lerobot-eval")] + plugin_discovery(METHODS[method].base or method, "env")
    cmd += [
        f"--policy.path={checkpoint(s, method, seed)}", "--policy.device=cpu", *eval_overrides(method),
        f"--env.type={s.embodiment.env_type}", f"--env.task={s.embodiment.env_task(s.tasks)}",
        "--env.render_mode=null",
    ]
    if s.episode_length is not None:
        cmd.append(f"--env.episode_length={s.episode_length}")
    cmd += [
        f"--eval.n_episodes={s.eval_episodes}", f"--eval.batch_size={s.eval_batch_size}",
        "--eval.use_async_envs=false", f"--seed={s.eval_seed}",
        f"--output_dir={run_dir / 'eval'}",
    ]
    return Stage("eval", cmd, logs / f"{method}_s{seed}_eval.log", (run_dir / "eval",))


def latency_stage(s: Settings, method: str, seed: int, run_dir: Path, logs: Path) -> Stage:
    """The trained checkpoint's per-chunk and per-step inference latency at batch 1, on the dataset's
    observations, with its saved processors (lerobot_baat.benchmark.latency) into ``run_dir/latency.json``."""
    cmd = [sys.executable, "-m", "lerobot_baat.benchmark.latency", f"--policy_path={checkpoint(s, method, seed)}",
           f"--dataset_root={s.dataset_root}", f"--repo_id={s.repo_id}", "--threads=1",
           f"--out={run_dir / 'latency.json'}", *eval_overrides(method)]
    return Stage("latency", cmd, logs / f"{method}_s{seed}_latency.log", (run_dir / "latency.json",))


def build_pipelines(s: Settings) -> list[Pipeline]:
    logs = s.out / "logs"
    pipelines = []
    for method in sorted(s.methods, key=RUN_ORDER.index):
        m = METHODS[method]
        for seed in s.seeds:
            run_dir = s.out / "runs" / method / f"seed{seed}"
            if m.pipeline == "schedule":  # the base's checkpoint at other evaluation flags: nothing to train
                pipelines.append(Pipeline(method, seed, run_dir, base=m.after, stages=[
                    eval_stage(s, method, seed, run_dir, logs), latency_stage(s, method, seed, run_dir, logs)]))
                continue
            p = Pipeline(method, seed, run_dir, base=m.after)
            if m.pipeline == "baat" and method not in s.tokenizers and m.tokenizer_of is None:
                p.stages.append(tokenizer_stage(s, method, seed, run_dir, logs))
            p.stages.append(train_stage(s, method, seed, run_dir, logs))
            if m.pipeline == "lerobot" and s.image_size is not None:
                p.stages.append(resize_stage(s, method, seed, run_dir, logs))
            p.stages += [eval_stage(s, method, seed, run_dir, logs), latency_stage(s, method, seed, run_dir, logs)]
            # Last: it needs only the tokenizer, so an output from before this stage existed resumes by
            # adding it, without repeating the policy's stages.
            if m.pipeline == "baat" and m.tokenizer_of is None and s.replay_episodes_per_task > 0:
                p.stages.append(replay_stage(s, method, seed, run_dir, logs, s.replay_episodes_per_task))
            pipelines.append(p)
    return pipelines
