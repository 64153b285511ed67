"""The BAAT policy (paper Section III-D, Fig. 1) in LeRobot's shape: `BAATPolicy` orchestrates, `BAATModel` computes.

What is where:
- `BAATModel` (here): the observation encoder (observation_encoder.py) and the factorized AR transformer
  (ar_transformer.py, eq. 8). Observation tensors and labels in; loss, or generated labels, out. It knows
  nothing of LeRobot batches, stages or the tokenizer, as LeRobot's `ACT` under `ACTPolicy`.
- `BAATPolicy` (here): LeRobot's policy API and nothing else: the two training stages, the frozen
  tokenizer's labels (token_cache.py), the action queue, the executed history, temporal ensembling,
  real-time chunking (rtc.py turns LeRobot's arguments into the decoder's prefix) and the batch plumbing.
- tokenizer_setup.py: the one place the policy's tokenizer is built (`load_tokenizer`): a kind of
  `tokenizer.type` (lerobot_baat.tokenizer: "baat" trained in stage 1; "bin" fitted from the dataset's
  statistics; "fast" and any tokenizer_path loaded from an artifact), and its action statistics.

Stages inside one `lerobot-train` run (design note 3). `train_step` (a buffer saved in model.safetensors)
counts optimizer steps through `update()`. While `train_step < tokenizer_steps` (and no tokenizer_path
was given), `forward` is the tokenizer objective, eq. (6); after it the tokenizer is frozen (no grads,
eval mode, its optimizer group at lr 0 and gradient-free so AdamW leaves it bit-identical), the
dataset's chunks are tokenized once (`self.labeler`, looked up by each sample's `index`), and `forward`
is eq. (8). A checkpoint on either side resumes into the right stage because `train_step` travels with
the weights. A tokenizer that is not trained (kind "bin", or any tokenizer_path) is frozen from the first
step. With the tokenizer's overlap loss, the action window also holds the chunk `overlap_shift` steps
later (`BAATConfig.next_chunk_shift`), which stage 1 passes to it.

Executed history (design note 2). Training: `action_delta_indices` starts at -1, so `batch["action"]`
is (B, 1 + H, A) and its first step is a_{t-1}, flagged absent by `action_is_pad` at an episode's first
frame. Run time: `select_action` keeps the last action it actually emitted per environment and passes it
to the decoder when a new chunk is planned (with H=20 and 16 executed, that is executed action 16, not
predicted action 20). At an episode's first chunk there is no executed action: the history is flagged
absent, exactly as at an episode's first frame in training. `reset()` clears it.

Action statistics (tokenizer_setup.py). A policy built without dataset statistics (e.g. `BAATPolicy(config)`,
as LeRobot's generic policy tests do) constructs, saves and reloads with the tokenizer's at NaN, meaning
"not known yet"; stage 1 fills them when it starts (a "bin" tokenizer, which has no stage 1, when its
first batch arrives). Using such a policy for anything that needs them (select_action,
predict_action_chunk, stage-2 forward) raises a ValueError saying so.

No `from __future__ import annotations` here: LeRobot inspects `BAATPolicy.__init__`'s `config`
annotation at run time (`issubclass(cfg_cls, annotation)`), which must be the class, not a string.
"""

import logging
from collections import deque
from pathlib import Path
from typing import Self

import torch
from lerobot.configs import PreTrainedConfig
from lerobot.policies.act.modeling_act import ACTTemporalEnsembler
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE
from torch import Tensor, nn

from lerobot_baat.policy.ar_transformer import FactorizedARTransformer
from lerobot_baat.policy.configuration_baat import BAATConfig
from lerobot_baat.policy.observation_encoder import ObservationEncoder
from lerobot_baat.policy.rtc import decoding_arguments
from lerobot_baat.policy.token_cache import LABELS_KEY, TokenLabeler
from lerobot_baat.policy.tokenizer_setup import (
    check_named_tokenizer,
    fill_action_statistics,
    has_action_statistics,
    load_tokenizer,
    require_action_statistics,
)
from lerobot_baat.tokenizer.alignment import pair_groups

logger = logging.getLogger(__name__)

TOKENIZER_SUBDIR = "tokenizer"
# `PreTrainedPolicy.from_pretrained`'s download arguments, which also locate the checkpoint's config.json.
HUB_ARGS = ("force_download", "resume_download", "proxies", "token", "cache_dir", "local_files_only", "revision")


class BAATModel(nn.Module):
    """Observation encoder + factorized AR transformer: observations -> (B, P, d) tokens -> labels (B, L, M).

    Observation inputs, each None when the config has no such feature: `state` (B, S), `env_state` (B, E),
    `images` {camera key: (B, 3, H, W)}, `task` (B strings)."""

    def __init__(self, config: BAATConfig):
        super().__init__()
        tokenizer = config.resolve_tokenizer()
        self.obs_encoder = ObservationEncoder(
            d_model=config.dim_model,
            state_dim=config.robot_state_feature.shape[0] if config.robot_state_feature else None,
            env_state_dim=config.env_state_feature.shape[0] if config.env_state_feature else None,
            camera_keys=sorted(config.image_features),
            use_task=config.use_task,
            image_backbone=config.vision_backbone,
            pretrained_backbone_weights=config.pretrained_backbone_weights,
            random_shift=config.image_random_shift,
            dropout=config.dropout,
        )
        image_shapes = {k: tuple(f.shape) for k, f in config.image_features.items()}
        self.ar = FactorizedARTransformer(
            levels=tokenizer.levels, num_slots=tokenizer.num_slots, d_model=config.dim_model,
            n_layers=config.n_layers, n_heads=config.n_heads, dim_feedforward=config.dim_feedforward,
            dropout=config.dropout, max_prefix_len=max(64, self.obs_encoder.num_tokens(image_shapes) + 1),
        )
        self.scheduled_sampling = config.scheduled_sampling

    def forward(self, labels: Tensor, label_mask: Tensor | None = None, reduction: str = "mean",
                **observation) -> tuple[Tensor, list[float]]:
        """Teacher-forced NLL of eq. (8) of labels (B, L, M) (over the slots `label_mask` (B, L) keeps) ->
        (loss: scalar, or (B,) with reduction="none"; per-factor accuracy: M floats). In training mode with
        `scheduled_sampling` > 0 the earlier slots it is conditioned on are partly the model's own
        (`FactorizedARTransformer.scheduled_sampling_inputs`)."""
        prefix = self.obs_encoder(**observation)
        inputs = labels
        if self.training and self.scheduled_sampling > 0:
            inputs = self.ar.scheduled_sampling_inputs(prefix, labels, self.scheduled_sampling)
        logits = self.ar(prefix, inputs)  # M x (B, L, K_m)
        return self.ar.loss(logits, labels, reduction=reduction, mask=label_mask)

    @torch.no_grad()
    def generate(self, temperature: float = 0.0, top_k: int | None = None, generator: torch.Generator | None = None,
                 constraint=None, **observation) -> Tensor:
        """Labels (B, L, M) by autoregressive decoding: greedy at temperature 0, else sampled (`generate`)."""
        return self.ar.generate(self.obs_encoder(**observation), temperature, top_k, generator, constraint)


class BAATPolicy(PreTrainedPolicy):
    config_class = BAATConfig
    name = "baat"

    def __init__(self, config: BAATConfig, dataset_stats: dict | None = None, dataset_meta=None, **kwargs):
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.tokenizer = load_tokenizer(config, dataset_stats)
        self.model = BAATModel(config)
        # Optimizer steps taken so far: decides the stage and travels with the checkpoint.
        self.register_buffer("train_step", torch.zeros((), dtype=torch.long))
        self.labeler = TokenLabeler(self.tokenizer, config.token_cache_dir)
        self._dataset_meta = dataset_meta
        self._warned_no_task = False
        self._derived: dict = {}  # values made from weights or buffers, reused while they are unchanged
        if not config.trains_tokenizer:
            self.tokenizer.requires_grad_(False)
        self.reset()

    # ------------------------------------------------------------------ loading / saving
    @classmethod
    def from_pretrained(cls, pretrained_name_or_path, *, config: BAATConfig | None = None, **kwargs) -> Self:
        """LeRobot's loader, strict; the checkpoint holds the tokenizer (weights, and hyperparameters in its
        config.json, whose `pretrained_path` is set as LeRobot's --policy.path sets it), not `tokenizer_path`."""
        if config is None:
            config = PreTrainedConfig.from_pretrained(pretrained_name_or_path, **{k: kwargs[k] for k in HUB_ARGS if k in kwargs})
            config.pretrained_path = Path(pretrained_name_or_path)
        kwargs.setdefault("strict", True)
        policy = super().from_pretrained(pretrained_name_or_path, config=config, **kwargs)
        check_named_tokenizer(policy.config, policy.tokenizer)
        return policy

    def _save_pretrained(self, save_directory: Path, state_dict: dict[str, Tensor] | None = None) -> None:
        super()._save_pretrained(save_directory, state_dict=state_dict)
        # The tokenizer as a standalone artifact beside the policy weights (usable as --policy.tokenizer_path).
        metrics = {**self.tokenizer.metrics, "policy_train_step": int(self.train_step), "frozen": not self.in_tokenizer_stage}
        self.tokenizer.save_pretrained(Path(save_directory) / TOKENIZER_SUBDIR, metrics=metrics)

    @property
    def has_action_statistics(self) -> bool:
        """Whether the tokenizer knows the actions' (loc, scale); False for a policy built without stats."""
        return has_action_statistics(self.tokenizer)

    # ------------------------------------------------------------------ stages
    @property
    def in_tokenizer_stage(self) -> bool:
        return self.config.trains_tokenizer and int(self.train_step) < self.config.tokenizer_steps

    def update(self) -> None:
        """Called by lerobot-train after every optimizer step: count it."""
        self.train_step += 1

    def _ensure_frozen(self) -> None:
        """Stage 2 entry: freeze the tokenizer and tokenize the dataset once (idempotent)."""
        if self.labeler.active:
            return
        require_action_statistics(self.tokenizer, "tokenize the dataset")
        self.tokenizer.requires_grad_(False)
        self.tokenizer.eval()
        self.labeler.activate(self._dataset_meta)
        logger.info("BAAT tokenizer frozen at step %d (fingerprint %s)", int(self.train_step), self.tokenizer.fingerprint())

    def train(self, mode: bool = True) -> Self:
        super().train(mode)
        if not self.in_tokenizer_stage:
            self.tokenizer.eval()  # frozen: no dropout in the labels or the decoder
        return self

    def get_optim_params(self) -> list[dict]:
        backbone = [p for n, p in self.model.named_parameters() if "backbone" in n]
        groups = [{"params": [p for n, p in self.model.named_parameters() if "backbone" not in n], "baat_stage": "policy"}]
        if backbone:
            groups.append({"params": backbone, "lr": self.config.optimizer_lr_backbone, "baat_stage": "policy"})
        if self.config.trains_tokenizer:
            # Last, so that the lr lerobot-train logs (param_groups[0]) is the policy's.
            groups.append(
                {"params": list(self.tokenizer.parameters()), "lr": self.config.optimizer_tokenizer_lr, "baat_stage": "tokenizer"}
            )
        return groups

    # ------------------------------------------------------------------ batch plumbing
    def _check_observation(self, batch: dict, finite: bool = True) -> int:
        """The configured observation features are present, shaped (B, *feature) and (`finite`) finite; returns B."""
        for key, feat in self.config.input_features.items():
            if key not in batch:
                raise ValueError(
                    f"Observation feature {key!r} (shape {tuple(feat.shape)}) is missing from the batch; "
                    f"batch has {sorted(k for k in batch if k.startswith('observation'))}"
                )
            x = batch[key]
            if tuple(x.shape[1:]) != tuple(feat.shape):
                raise ValueError(f"Observation {key!r} must have shape (B, {tuple(feat.shape)}), got {tuple(x.shape)}")
            if finite and not torch.isfinite(x).all():
                raise ValueError(f"Observation {key!r} contains NaN or inf values")
        return x.shape[0]

    def _observation(self, batch: dict) -> dict:
        """LeRobot batch -> `BAATModel`'s observation inputs (a batch without `task` gets empty strings)."""
        cfg = self.config
        task = batch.get("task") if cfg.use_task else None
        if cfg.use_task and not isinstance(task, list | tuple):
            if task is None and not self._warned_no_task:
                logger.warning("BAAT uses the task string but the batch has none: using an empty task")
                self._warned_no_task = True
            task = [task or ""] * next(batch[k] for k in cfg.input_features).shape[0]
        return {
            "state": batch.get(OBS_STATE) if cfg.robot_state_feature else None,
            "env_state": batch.get(OBS_ENV_STATE) if cfg.env_state_feature else None,
            "images": {k: batch[k] for k in cfg.image_features} or None,
            "task": None if task is None else list(task),
        }

    def split_action_window(self, batch: dict) -> tuple[Tensor, ...]:
        """(B, W, A) window of `action_delta_indices` -> history (B, A), its mask (B,), chunk (B, H, A), its
        valid steps (B, H), and the chunk S = next_chunk_shift steps later with its valid steps (None when S = 0)."""
        h, a_dim, s = self.config.tokenizer.horizon, self.config.tokenizer.action_dim, self.config.next_chunk_shift
        action, width = batch[ACTION], len(self.config.action_delta_indices)
        if action.ndim != 3 or tuple(action.shape[1:]) != (width, a_dim):
            raise ValueError(
                f"batch['action'] must have shape (B, {'1 + H + S' if s else '1 + H'}={width}, A={a_dim}) (history, "
                f"chunk{f', then the last S={s} steps of the chunk S steps later' if s else ''}, from "
                f"action_delta_indices), got {tuple(action.shape)}"
            )
        if not torch.isfinite(action).all():
            raise ValueError("batch['action'] contains NaN or inf values")
        pad = batch.get(f"{ACTION}_is_pad")
        valid = torch.ones(action.shape[:2], dtype=torch.bool, device=action.device) if pad is None else ~pad
        nxt = (action[:, 1 + s :], valid[:, 1 + s :]) if s else (None, None)
        return action[:, 0], valid[:, 0], action[:, 1 : 1 + h], valid[:, 1 : 1 + h], *nxt

    # ------------------------------------------------------------------ training
    def forward(self, batch: dict, reduction: str = "mean") -> tuple[Tensor, dict]:
        history, history_mask, chunk, valid, next_chunk, next_valid = self.split_action_window(batch)
        if self.in_tokenizer_stage or not self.config.tokenizer.trainable:  # stage 1 starts, or a fitted tokenizer's first batch
            actions = torch.cat([chunk[valid], history[history_mask]])  # (N, A)
            fill_action_statistics(self.tokenizer, self.config, self._dataset_meta, actions)
        if self.in_tokenizer_stage:
            if reduction != "mean":
                raise ValueError(f"BAAT's tokenizer stage supports reduction='mean' only, got {reduction!r}")
            overlap = {} if next_chunk is None else {"next_actions": next_chunk, "next_valid": next_valid}
            loss, stats = self.tokenizer.compute_loss(
                chunk, history, history_mask, valid, groups=pair_groups(batch, self.config.tokenizer.pair_exclusion),
                task_index=batch.get("task_index"), **overlap,
            )
            return loss, {**stats, "stage": 1}
        require_action_statistics(self.tokenizer, "train the policy (stage 2)")
        self._ensure_frozen()
        labels = batch.get(LABELS_KEY)  # the caller's own labels; by default the token cache's
        labels = (self.labeler.labels(chunk, batch.get("index")) if labels is None else labels).to(chunk.device)
        loss, acc = self.model(labels, self.tokenizer.label_mask(labels), reduction, **self._observation(batch))
        return loss, {"ar_loss": float(loss.detach().mean()), "stage": 2, **{f"acc_f{m}": a for m, a in enumerate(acc)}}

    # ------------------------------------------------------------------ inference
    def reset(self) -> None:
        """Start of an episode: empty the action queue (or the temporal ensemble) and forget the executed history."""
        self._queue: deque[Tensor] = deque(maxlen=self.config.n_action_steps)
        self._ensembler = (None if self.config.temporal_ensemble_coeff is None
                           else ACTTemporalEnsembler(self.config.temporal_ensemble_coeff, self.config.tokenizer.horizon))
        self._last_action: Tensor | None = None
        self._episode_batch: int | None = None  # number of environments of the current episode

    @torch.no_grad()
    def predict_labels(self, batch: dict, generator: torch.Generator | None = None) -> Tensor:
        """Observation batch -> labels (B, L, M) by autoregressive decoding (`config.decoding`)."""
        b, cfg = self._check_observation(batch), self.config
        constraint = self.tokenizer.decoding_constraint(b, self.train_step.device, cfg.constrained_decoding)
        greedy = cfg.decoding == "greedy"
        return self.model.generate(0.0 if greedy else cfg.temperature, None if greedy else cfg.top_k, generator,
                                   constraint, **self._observation(batch))

    def supports_rtc(self) -> bool:
        """Real-time chunking needs a tokenizer whose decoding takes a prefix (`supports_prefix`): every
        kind here ("baat": inpainting in the decoder's sampler; "bin": a blend of the bin centres)."""
        return bool(getattr(self.tokenizer, "supports_prefix", False))

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict, history: Tensor | None = None, inference_delay: int | None = None,
                             prev_chunk_left_over: Tensor | None = None, execution_horizon: int | None = None,
                             **kwargs) -> Tensor:
        """Observation batch -> (B, H, A) raw actions, decoded with `history` (B, A), the action executed just
        before this chunk (None = absent: an episode's first chunk); no internal state, so LeRobot's async
        server may call it directly. LeRobot's real-time chunking arguments steer the decoding onto the
        previous chunk's leftover (rtc.py); d = 0 or None, or no leftover, is exactly the un-steered chunk."""
        require_action_statistics(self.tokenizer, "predict actions", self._derived)
        if self.training:  # eval() walks every module: a real cost at every control step
            self.eval()
        z_q = self.tokenizer.labels_to_coords(self.predict_labels(batch, kwargs.get("generator")))  # (B, L, M)
        decoding = decoding_arguments(self.tokenizer, self.config, history, prev_chunk_left_over, inference_delay,
                                      execution_horizon, z_q)
        return self.tokenizer.decode_coords(z_q, num_steps=self.config.decoder_inference_steps, **decoding)

    @torch.no_grad()
    def select_action(self, batch: dict, **kwargs) -> Tensor:
        """Execute `n_action_steps` of each chunk, then replan with the last executed action as history; with
        `temporal_ensemble_coeff`, predict a chunk at every step and execute the ensemble's action for this step.

        The number of environments is fixed within an episode (the queue and the history are per
        environment): a batch of another size before `reset()` is an error, at any step."""
        b = self._check_observation(batch, finite=False)  # predict_labels checks the values it uses
        if self._episode_batch is not None and b != self._episode_batch:
            raise ValueError(
                f"select_action got a batch of {b} environments inside an episode of {self._episode_batch}; "
                "call reset() when the number of environments changes"
            )
        if self._ensembler is not None or not self._queue:
            chunk = self.predict_action_chunk(batch, history=self._last_action, **kwargs)  # (B, H, A)
            self._episode_batch = b
            if self._ensembler is None:
                self._queue.extend(chunk[:, : self.config.n_action_steps].transpose(0, 1))  # n x (B, A)
        action = self._queue.popleft() if self._ensembler is None else self._ensembler.update(chunk)  # (B, A)
        self._last_action = action.clone()
        return action
