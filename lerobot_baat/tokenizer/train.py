"""`lerobot-baat-train-tokenizer`: train a BAAT tokenizer on any LeRobotDataset (stage 1 of the paper).

    lerobot-baat-train-tokenizer --dataset.repo_id=ID [--dataset.root=DIR] --output_dir=DIR \
        [--config_path=configs/tokenizer_cpu.yaml] [--tokenizer.align_weight=0.1] [--steps=N] [--resume=true]
    lerobot-baat-train-tokenizer --tokenizer.type=bin [--tokenizer.num_bins=256] ...
    lerobot-baat-train-tokenizer --tokenizer.type=fast [--tokenizer.scale=10] [--tokenizer.vocab_size=1024] ...
    lerobot-baat-train-tokenizer --tokenizer.type=oat [--config_path=configs/tokenizer_oat_cpu.yaml] ...

`--tokenizer.type=oat` trains like baat (OAT's recipe: oat_tokenizer.py); its metrics.json also has
"prefix_mse_normalized", the held-out MSE decoded from the first k slots only.

`--tokenizer.type=bin` and `--tokenizer.type=fast` take no gradient step: bin fits the bin range on the
training episodes' actions, fast its normalization on them and its BPE (and token cap) on the chunk of
every training frame (padded past an episode's end as LeRobot pads, as the policy's labels are), then
both write `tokenizer/` with the same held-out metrics (no checkpoints; --steps, --resume and the
optimizer flags are unused). metrics.json of a fast tokenizer also has "fast": tokens per chunk,
malformed decodes, and the fit's counts.

Output directory:
    train_config.json                 the full run configuration
    checkpoints/<step>/tokenizer/     a loadable tokenizer at that step
    checkpoints/<step>/training_state/ optimizer, scheduler, RNG and sampler state, step
    checkpoints/last -> <step>        the newest checkpoint (used by --resume=true)
    tokenizer/                        the final tokenizer with its held-out metrics.json
"""

from __future__ import annotations

import dataclasses
import json
import logging
import shutil
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import draccus
import numpy as np
import torch
from safetensors.torch import load_file, save_file
from tqdm import tqdm

from lerobot_baat.tokenizer.alignment import pair_groups
from lerobot_baat.tokenizer.base import ActionTokenizer, make_tokenizer, normalization_from_actions
from lerobot_baat.tokenizer.chunks import (
    ChunkSampler,
    load_episode_actions,
    padded_chunk_rows,
    split_episodes,
)
from lerobot_baat.tokenizer.config import BAATTokenizerConfig, TokenizerConfig
from lerobot_baat.tokenizer.metrics import evaluate_tokenizer
from lerobot_baat.tokenizer.schedule import warmup_cosine

logger = logging.getLogger(__name__)

TRAIN_CONFIG_NAME = "train_config.json"
# Fields that may differ between a run and its resumption.
RESUMABLE_FIELDS = {
    "resume", "output_dir", "steps", "log_freq", "save_freq", "push_to_hub", "hub_repo_id", "device", "prefetch_pairs",
}


@dataclass
class TokenizerDatasetConfig:
    # Hub id of the LeRobotDataset (also the local name when `root` is given).
    repo_id: str = ""
    # Local dataset directory; None = the hub cache ($HF_LEROBOT_HOME/<repo_id>).
    root: str | None = None
    # Episode indices to use; None = all.
    episodes: list[int] | None = None


@dataclass
class TrainTokenizerConfig:
    dataset: TokenizerDatasetConfig = field(default_factory=TokenizerDatasetConfig)
    # Where checkpoints and the final tokenizer go. Required.
    output_dir: str | None = None
    # Tokenizer hyperparameters (paper sizes by default; configs/tokenizer_cpu.yaml for a CPU).
    tokenizer: TokenizerConfig = field(default_factory=BAATTokenizerConfig)
    # Optimizer steps.
    steps: int = 5000
    # Chunks per mini-batch; Soft-DTW pairs are selected among them.
    batch_size: int = 256
    # AdamW peak learning rate, reached after `warmup_steps`, then cosine decay to `min_lr_ratio` of it.
    lr: float = 3e-4
    # AdamW weight decay.
    weight_decay: float = 1e-4
    # Linear warm-up steps to the peak learning rate.
    warmup_steps: int = 200
    # Learning rate at the last step as a fraction of the peak (cosine floor), in [0, 1].
    min_lr_ratio: float = 0.1
    # Gradient-norm clip; 0 disables clipping.
    grad_clip_norm: float = 1.0
    # Seed of the weights, the batches and the held-out episode split.
    seed: int = 1000
    # "cuda", "cpu", "mps"...; None = auto-select.
    device: str | None = None
    # Select each batch's alignment pairs (Soft-DTW, no gradient; about half of a CPU-preset step) on a worker
    # thread one batch ahead of the gradient step. Same batches, pairs and weights as inline selection; with a
    # free core the step stops waiting for the selection. False selects them inline.
    prefetch_pairs: bool = True
    # Fraction of episodes held out for metrics.json.
    eval_fraction: float = 0.1
    # Log the loss terms every `log_freq` steps.
    log_freq: int = 100
    # Checkpoint every `save_freq` steps (and at the end); <= 0 only at the end.
    save_freq: int = 1000
    # Continue the run in `output_dir` from checkpoints/last.
    resume: bool = False
    # Publish the final tokenizer to the hub as `hub_repo_id`.
    push_to_hub: bool = False
    # Hub model repo (user/name) of the final tokenizer; required by push_to_hub.
    hub_repo_id: str | None = None

    def __post_init__(self) -> None:
        if not self.dataset.repo_id:
            raise ValueError("--dataset.repo_id is required (a hub id, or any name with --dataset.root)")
        if not self.output_dir:
            raise ValueError("--output_dir is required")
        for name in ("steps", "batch_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"--{name} must be >= 1, got {getattr(self, name)}")
        if self.batch_size < 2 and self.tokenizer.alignment_enabled:
            raise ValueError(f"--batch_size must be >= 2 for pair selection, got {self.batch_size}")
        if self.lr <= 0:
            raise ValueError(f"--lr must be > 0, got {self.lr}")
        if not 0.0 <= self.min_lr_ratio <= 1.0:
            raise ValueError(f"--min_lr_ratio must be in [0, 1], got {self.min_lr_ratio}")
        if not 0.0 <= self.eval_fraction < 1.0:
            raise ValueError(f"--eval_fraction must be in [0, 1), got {self.eval_fraction}")
        if self.resume and not self.tokenizer.trainable:
            raise ValueError(f"--resume=true: a tokenizer of type {self.tokenizer.type!r} is fitted in one pass, not resumed")
        if self.push_to_hub and not self.hub_repo_id:
            raise ValueError("--push_to_hub=true needs --hub_repo_id=<user/name>")

    def comparable(self) -> dict:
        """The run's configuration (the tokenizer's with its `type`), JSON-ready, less what a resumption may change."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in RESUMABLE_FIELDS}
        d["dataset"] = dataclasses.asdict(self.dataset)
        d["tokenizer"] = self.tokenizer.to_dict()
        return d


def check_output_dir(cfg: TrainTokenizerConfig) -> Path:
    """Refuse to mix two runs in one directory; with --resume, insist on the same run."""
    out = Path(cfg.output_dir)
    saved = out / TRAIN_CONFIG_NAME
    if cfg.resume:
        if not (out / "checkpoints" / "last").exists():
            raise FileNotFoundError(f"--resume=true but {out}/checkpoints/last does not exist")
        old = json.loads(saved.read_text())
        new = json.loads(json.dumps(cfg.comparable(), default=str))
        old_cmp = {k: v for k, v in old.items() if k not in RESUMABLE_FIELDS}
        if old_cmp != new:
            diff = sorted(k for k in set(old_cmp) | set(new) if old_cmp.get(k) != new.get(k))
            raise ValueError(f"--resume=true with a different configuration than the run in {out}: fields {diff} differ")
    elif out.exists() and any(out.iterdir()):
        raise FileExistsError(
            f"--output_dir={out} already holds files of another run; choose a new directory or pass --resume=true"
        )
    return out


def resolve_device(name: str | None) -> torch.device:
    if name:
        return torch.device(name)
    from lerobot.utils.device_utils import auto_select_torch_device

    return auto_select_torch_device()


def save_checkpoint(out: Path, step: int, total: int, tokenizer, optimizer, scheduler,
                    sampler_state: torch.Tensor) -> None:
    """checkpoints/<step>/: tokenizer/ (what a user loads, and the weights training resumes) and training_state/
    (optimizer, schedule, RNGs, sampler, step). `sampler_state` is the batch generator's state from which the
    batch of step `step + 1` is drawn."""
    from lerobot.common.train_utils import get_step_checkpoint_dir, update_last_checkpoint
    from lerobot.optim.optimizers import save_optimizer_state
    from lerobot.optim.schedulers import save_scheduler_state
    from lerobot.utils.random_utils import save_rng_state

    ckpt = get_step_checkpoint_dir(out, total, step)
    tmp = ckpt.with_name(ckpt.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    state_dir = tmp / "training_state"
    state_dir.mkdir(parents=True)
    tokenizer.save_pretrained(tmp / "tokenizer")
    save_optimizer_state(optimizer, state_dir)
    save_scheduler_state(scheduler, state_dir)
    save_rng_state(state_dir)
    save_file({"sampler_generator": sampler_state}, str(state_dir / "sampler_state.safetensors"))
    (state_dir / "training_step.json").write_text(json.dumps({"step": step}))
    shutil.rmtree(ckpt, ignore_errors=True)
    tmp.rename(ckpt)
    update_last_checkpoint(ckpt)


def load_checkpoint(out: Path, tokenizer, optimizer, scheduler, generator) -> int:
    from lerobot.optim.optimizers import load_optimizer_state
    from lerobot.optim.schedulers import load_scheduler_state
    from lerobot.utils.random_utils import load_rng_state

    ckpt = (out / "checkpoints" / "last").resolve()
    saved = ActionTokenizer.from_pretrained(ckpt / "tokenizer", map_location=str(tokenizer.action_loc.device))
    state_dir = ckpt / "training_state"
    step_info = json.loads((state_dir / "training_step.json").read_text())
    tokenizer.load_state_dict(saved.state_dict())
    load_optimizer_state(optimizer, state_dir)
    load_scheduler_state(scheduler, state_dir)
    load_rng_state(state_dir)
    generator.set_state(load_file(str(state_dir / "sampler_state.safetensors"))["sampler_generator"])
    return step_info["step"]


def build_tokenizer(cfg: TokenizerConfig, actions, chunks=None) -> ActionTokenizer:
    """A fresh tokenizer of `cfg.type` for data of this action dim, normalized with these actions'
    statistics (for kind "bin", that is the whole fit: the bin range). Kind "fast" is also fitted on
    `chunks` (N, H, D), the raw training chunks (its BPE and token cap)."""
    d = actions.shape[1]
    if cfg.action_dim is not None and cfg.action_dim != d:
        raise ValueError(f"tokenizer.action_dim={cfg.action_dim} does not match the dataset's action dim {d}")
    cfg = dataclasses.replace(cfg, action_dim=d)
    loc, scale = normalization_from_actions(actions, cfg.normalization, cfg.normalization_eps)
    if cfg.type == "fast":
        from lerobot_baat.tokenizer.fast_tokenizer import FastTokenizer

        if chunks is None:
            raise ValueError("tokenizer.type='fast' is fitted on the training chunks: pass chunks (N, H, D)")
        return FastTokenizer.fit(cfg, chunks, loc, scale)
    return make_tokenizer(cfg, loc, scale)


def training_chunks(data, episodes: list[int], horizon: int):
    """(N, H, D) raw chunk of every frame of these episodes, padded past an episode's end as LeRobot pads
    (the last action repeated): exactly the chunks the policy is trained to predict."""
    rows = padded_chunk_rows(data, horizon)[np.isin(data.episode_index, episodes)]
    return data.actions[rows]


class PrefetchedBatches:
    """Training batches in sampling order, each with its alignment set P selected one batch ahead.

    Pair selection (Soft-DTW over every pair of the batch, paper Sec. III-B) needs no gradient and reads
    only the batch and the tokenizer's fixed normalization, yet it is ~45% of a CPU-preset step. While the
    caller trains on batch t, a worker thread selects batch t+1's pairs, so with a free core a step costs
    about max(model, selection) instead of their sum. Batches come from `generator` in the same order as
    drawing them one per step, and selection runs the same ops in either thread, so the weights are the
    same as with inline selection (`enabled=False`, or alignment off: pairs None, selected by compute_loss).
    """

    def __init__(self, sampler: ChunkSampler, batch_size: int, generator: torch.Generator, device: torch.device,
                 tokenizer, exclusion: str, enabled: bool):
        self.sampler, self.batch_size, self.generator, self.device = sampler, batch_size, generator, device
        self.tokenizer, self.exclusion = tokenizer, exclusion
        self.pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="alignment-pairs") if enabled else None
        self.sampler_state = generator.get_state()  # draws the next batch `next()` returns
        self.ahead = self._draw()

    def _draw(self) -> tuple[dict, Future | None]:
        window = {k: v.to(self.device) for k, v in self.sampler.sample(self.batch_size, self.generator).items()}
        groups = pair_groups(window, self.exclusion)
        pairs = None if self.pool is None else self.pool.submit(self.tokenizer.alignment_pairs, window["actions"], None, groups)
        return window, pairs

    def next(self) -> tuple[dict, torch.Tensor | None]:
        """The next batch and its pairs (None: let compute_loss select them); draws the one after it."""
        window, pairs = self.ahead
        self.sampler_state = self.generator.get_state()
        self.ahead = self._draw()
        return window, None if pairs is None else pairs.result()

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(cancel_futures=True)


def train_tokenizer(cfg: TrainTokenizerConfig) -> ActionTokenizer:
    """Run (or resume) a tokenizer training; returns the final tokenizer, also saved under output_dir."""
    out = check_output_dir(cfg)
    from lerobot.utils.random_utils import set_seed

    set_seed(cfg.seed)
    device = resolve_device(cfg.device)
    data = load_episode_actions(cfg.dataset.repo_id, cfg.dataset.root, cfg.dataset.episodes)
    all_eps = sorted(set(data.episode_index.tolist()))
    train_eps, eval_eps = split_episodes(all_eps, cfg.eval_fraction, cfg.seed)
    shift = cfg.tokenizer.next_chunk_shift
    sampler = ChunkSampler(data, cfg.tokenizer.horizon, episodes=train_eps, shift=shift)
    train_rows = torch.isin(torch.from_numpy(data.episode_index), torch.tensor(sampler.episodes))
    chunks = training_chunks(data, train_eps, cfg.tokenizer.horizon) if cfg.tokenizer.type == "fast" else None
    tokenizer = build_tokenizer(cfg.tokenizer, data.actions[train_rows.numpy()], chunks).to(device)
    logger.info(
        "Tokenizer: %d params; %d train chunks from %d episodes, %d held-out episodes; device %s",
        sum(p.numel() for p in tokenizer.parameters()), len(sampler), len(sampler.episodes), len(eval_eps), device,
    )
    if not cfg.resume:
        out.mkdir(parents=True, exist_ok=True)
        (out / TRAIN_CONFIG_NAME).write_text(json.dumps(cfg.comparable(), indent=2, default=str))
    if not cfg.tokenizer.trainable:  # fitted by build_tokenizer: no gradient step
        return finish(cfg, tokenizer.eval(), data, eval_eps or sampler.episodes, bool(eval_eps), out, train_steps=0)
    optimizer = torch.optim.AdamW(tokenizer.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, lambda s: warmup_cosine(s, 0, cfg.steps, cfg.warmup_steps, cfg.min_lr_ratio))
    generator = torch.Generator().manual_seed(cfg.seed)
    start = 0
    if cfg.resume:
        start = load_checkpoint(out, tokenizer, optimizer, scheduler, generator)
        logger.info("Resumed from step %d", start)

    tokenizer.train()
    batches = PrefetchedBatches(sampler, cfg.batch_size, generator, device, tokenizer, cfg.tokenizer.pair_exclusion,
                                enabled=cfg.prefetch_pairs and cfg.tokenizer.alignment_enabled)
    try:
        _train_steps(cfg, tokenizer, batches, optimizer, scheduler, start, out)
    finally:
        batches.close()
    return finish(cfg, tokenizer.eval(), data, eval_eps or sampler.episodes, bool(eval_eps), out, train_steps=cfg.steps)


def _train_steps(cfg: TrainTokenizerConfig, tokenizer, batches: PrefetchedBatches, optimizer, scheduler, start: int,
                 out: Path) -> None:
    """Gradient steps start..cfg.steps on `batches`, logging every log_freq and checkpointing every save_freq."""
    bar = tqdm(range(start, cfg.steps), desc="tokenizer", initial=start, total=cfg.steps, dynamic_ncols=True)
    for step in bar:
        window, pairs = batches.next()
        loss, stats = tokenizer.compute_loss(
            window["actions"], window["history"], window["history_mask"],
            groups=pair_groups(window, cfg.tokenizer.pair_exclusion), task_index=window["task_index"],
            next_actions=window.get("next_actions"), next_valid=window.get("next_valid"), pairs=pairs,
        )
        if not torch.isfinite(loss):
            raise FloatingPointError(f"Tokenizer loss became {loss.item()} at step {step}: {stats}")
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.grad_clip_norm > 0:
            torch.nn.utils.clip_grad_norm_(tokenizer.parameters(), cfg.grad_clip_norm)
        optimizer.step()
        scheduler.step()
        done = step + 1
        if done % cfg.log_freq == 0 or done == cfg.steps:
            bar.set_postfix(loss=f"{stats['loss']:.4f}", rec=f"{stats['rec_loss']:.4f}")
            logger.info("step %d %s", done, " ".join(f"{k}={v:.4g}" for k, v in stats.items()))
        if (cfg.save_freq > 0 and done % cfg.save_freq == 0) or done == cfg.steps:
            save_checkpoint(out, done, cfg.steps, tokenizer, optimizer, scheduler, batches.sampler_state)


def finish(cfg: TrainTokenizerConfig, tokenizer: ActionTokenizer, data, eval_eps: list[int], held_out: bool, out: Path,
           train_steps: int) -> ActionTokenizer:
    """Held-out metrics, the final `tokenizer/` artifact, and the optional hub upload."""
    metrics = evaluate_tokenizer(tokenizer, data, eval_eps)
    metrics["evaluated_on"] = "held-out episodes" if held_out else "training episodes (no episode held out)"
    metrics["train_steps"] = train_steps
    tokenizer.save_pretrained(out / "tokenizer", metrics=metrics)
    logger.info("Held-out metrics: %s", json.dumps(metrics))
    if cfg.push_to_hub:
        tokenizer.push_to_hub(cfg.hub_repo_id)
    return tokenizer


def main() -> None:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s", force=True)
    cfg = draccus.parse(TrainTokenizerConfig)
    train_tokenizer(cfg)
    logger.info("Tokenizer written to %s/tokenizer", cfg.output_dir)


if __name__ == "__main__":
    main()
