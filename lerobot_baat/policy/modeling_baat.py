"""BAATPolicy: the factorized autoregressive policy over frozen BAAT tokens (paper Section III-D, Fig. 1).

The policy class orchestrates; the math lives in named modules:
- the tokenizer of `tokenizer.kind` (tokenizer_base.py `make_tokenizer`): `BAATTokenizer` (tokenizer.py:
  encoder + FSQ + history-conditioned decoder, trained in stage 1) or `BinTokenizer` (bin_tokenizer.py:
  per-dim uniform bins, L = H slots x M = D factors, fitted from the dataset's statistics: no stage 1) or
  `FastTokenizer` (fast_tokenizer.py: DCT + BPE, variable length, fitted offline: needs tokenizer_path; its
  AR loss skips the slots after the end token (`label_mask`) and decoding is constrained to decodable
  sequences (`decoding_constraint`, `BAATConfig.constrained_decoding`));
- `ObservationEncoder` (observation_encoder.py): state / environment state / cameras / task -> tokens;
- `FactorizedARTransformer` (ar_transformer.py): eq. (8), L slots x M parallel factor heads, KV cache.

Stages inside one `lerobot-train` run (design note 3). `train_step` (a buffer saved in model.safetensors)
counts optimizer steps through `update()`. While `train_step < tokenizer_steps` (and no tokenizer_path
was given), `forward` is the tokenizer objective, eq. (6); after it the tokenizer is frozen (no grads,
eval mode, its optimizer group at lr 0 and gradient-free so AdamW leaves it bit-identical), the
dataset's chunks are tokenized once (token_cache.py), and `forward` is eq. (8). A checkpoint on either
side resumes into the right stage because `train_step` travels with the weights. A tokenizer that is not
trained (kind "bin", or any tokenizer_path) is frozen from the first step.

Executed history (design note 2). Training: `action_delta_indices` starts at -1, so `batch["action"]`
is (B, 1 + H, A) and its first step is a_{t-1}, flagged absent by `action_is_pad` at an episode's first
frame. Run time: `select_action` keeps the last action it actually emitted per environment and passes it
to the decoder when a new chunk is planned (with H=20 and 16 executed, that is executed action 16, not
predicted action 20). At an episode's first chunk there is no executed action: the history is flagged
absent, exactly as at an episode's first frame in training. `reset()` clears it.

Action statistics. The tokenizer normalizes actions with its own (loc, scale) buffers. A policy built
without dataset statistics (e.g. `BAATPolicy(config)`, as LeRobot's generic policy tests do) constructs,
saves and reloads with those buffers at NaN, meaning "not known yet"; stage 1 fills them when it starts
(from the dataset metadata, else from its first batch; a "bin" tokenizer, which has no stage 1, when
its first batch arrives). Using such a policy for anything that needs them
(select_action, predict_action_chunk, stage-2 forward) raises a ValueError saying so.

No `from __future__ import annotations` here: LeRobot inspects `BAATPolicy.__init__`'s `config`
annotation at run time (`issubclass(cfg_cls, annotation)`), which must be the class, not a string.
"""

import logging
import threading
from collections import deque
from pathlib import Path
from typing import Self

import torch
from lerobot.policies.act.modeling_act import ACTTemporalEnsembler
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_ENV_STATE, OBS_STATE
from torch import Tensor, nn

from lerobot_baat.policy.action_loss import action_space_loss
from lerobot_baat.policy.ar_transformer import FactorizedARTransformer
from lerobot_baat.policy.configuration_baat import BAATConfig
from lerobot_baat.policy.observation_encoder import ObservationEncoder
from lerobot_baat.policy.token_cache import LABELS_KEY, TokenLabeler, register_labeler
from lerobot_baat.tokenizer.alignment import pair_groups
from lerobot_baat.tokenizer.base import (
    ActionTokenizer,
    make_tokenizer,
    normalization_from_actions,
    normalization_from_stats,
)
from lerobot_baat.tokenizer.config import BAATTokenizerConfig, reconcile_tokenizer_config
from lerobot_baat.tokenizer.ema import make_ema

logger = logging.getLogger(__name__)

TOKENIZER_SUBDIR = "tokenizer"
_loading = threading.local()


def action_stats_to_normalization(stats: dict | None, cfg: BAATTokenizerConfig) -> tuple[Tensor, Tensor] | None:
    """Tokenizer (loc, scale) from LeRobot's dataset stats of `action`; None when they lack what it needs."""
    if not stats or ACTION not in stats:
        return None
    try:
        return normalization_from_stats(stats[ACTION], cfg.normalization, cfg.normalization_eps)
    except KeyError as missing:
        logger.warning("The dataset's action stats have no %s for normalization=%r", missing, cfg.normalization)
        return None


def unknown_action_statistics(action_dim: int) -> tuple[Tensor, Tensor]:
    """(loc, scale) of a tokenizer whose statistics are not known yet: NaN, filled when stage 1 starts."""
    return torch.full((action_dim,), float("nan")), torch.full((action_dim,), float("nan"))


class BAATPolicy(PreTrainedPolicy):
    config_class = BAATConfig
    name = "baat"

    def __init__(self, config: BAATConfig, dataset_stats: dict | None = None, dataset_meta=None, **kwargs):
        super().__init__(config)
        config.validate_features()
        self.config = config
        from_checkpoint = getattr(_loading, "active", False)
        artifact = None
        if config.tokenizer_path is not None and not from_checkpoint:
            artifact = ActionTokenizer.from_pretrained(config.tokenizer_path)
            config.tokenizer = reconcile_tokenizer_config(config.tokenizer, artifact.config, config.tokenizer_path)
        tcfg = config.tokenizer
        norm = None if artifact is not None else action_stats_to_normalization(dataset_stats, tcfg)
        if artifact is None and norm is None:
            # No statistics yet (or a checkpoint, whose weights hold them): stage 1 (or, for a tokenizer
            # that is not trained, the first batch) fills them.
            norm = unknown_action_statistics(tcfg.action_dim)
        self.tokenizer = make_tokenizer(tcfg, *(norm or (None, None)))
        if artifact is not None:
            self.tokenizer.load_state_dict(artifact.state_dict())
            self.tokenizer.metrics = artifact.metrics
        elif not from_checkpoint and not self.tokenizer.is_fitted:
            raise ValueError(
                f"BAATConfig.tokenizer_path is required for tokenizer.kind={tcfg.kind!r} (fitted offline on the dataset's "
                f"chunks: lerobot-baat-train-tokenizer --tokenizer.kind={tcfg.kind}), got None"
            )
        self.obs_encoder = ObservationEncoder(
            d_model=config.dim_model,
            state_dim=config.robot_state_feature.shape[0] if config.robot_state_feature else None,
            env_state_dim=config.env_state_feature.shape[0] if config.env_state_feature else None,
            camera_keys=sorted(config.image_features),
            use_task=config.use_task,
            image_backbone=config.vision_backbone,
            pretrained_backbone_weights=config.pretrained_backbone_weights,
            dropout=config.dropout,
        )
        self.ar = FactorizedARTransformer(
            levels=tcfg.fsq_levels,
            num_slots=tcfg.num_slots,
            d_model=config.dim_model,
            n_layers=config.n_layers,
            n_heads=config.n_heads,
            dim_feedforward=config.dim_feedforward,
            dropout=config.dropout,
            max_prefix_len=max(64, self.obs_encoder.num_tokens(self._image_shapes()) + 1),
        )
        # The weight average that acts (config.ema_decay; None when off). Integer buffers (the AR model's
        # label offsets) cannot be averaged, so buffers are copied.
        self.ema = make_ema(self._policy_network(), config.ema_decay, average_buffers=False)
        # Optimizer steps taken so far: decides the stage and travels with the checkpoint.
        self.register_buffer("train_step", torch.zeros((), dtype=torch.long))
        self.labeler = TokenLabeler(self.tokenizer, config.token_cache_dir)
        register_labeler(config.label_key, self.labeler)
        self._dataset_meta = dataset_meta or getattr(config, "_runtime_dataset_meta", None)
        self._warned_no_task = False
        if not config.trains_tokenizer:
            self.tokenizer.requires_grad_(False)
        self.reset()

    # ------------------------------------------------------------------ loading / saving
    @classmethod
    def from_pretrained(cls, pretrained_name_or_path, *, config: BAATConfig | None = None, **kwargs) -> Self:
        """Load a checkpoint: the tokenizer comes from its weights, not from `tokenizer_path`."""
        kwargs.setdefault("strict", True)
        _loading.active = True
        try:
            policy = super().from_pretrained(pretrained_name_or_path, config=config, **kwargs)
        finally:
            _loading.active = False
        policy.check_named_tokenizer()
        return policy

    def check_named_tokenizer(self) -> None:
        """A checkpoint whose tokenizer differs from the readable `tokenizer_path` it names is an error."""
        path = self.config.tokenizer_path
        if path is None or not Path(path).is_dir():
            return
        named = ActionTokenizer.from_pretrained(path)
        if named.fingerprint() != self.tokenizer.fingerprint():
            raise ValueError(
                f"The checkpoint's tokenizer (fingerprint {self.tokenizer.fingerprint()}) differs from the one "
                f"named by tokenizer_path={path} (fingerprint {named.fingerprint()})"
            )

    def _save_pretrained(self, save_directory: Path, state_dict: dict[str, Tensor] | None = None) -> None:
        super()._save_pretrained(save_directory, state_dict=state_dict)
        # The tokenizer as a standalone artifact beside the policy weights (usable as --policy.tokenizer_path).
        metrics = dict(self.tokenizer.metrics)
        metrics["policy_train_step"] = int(self.train_step)
        metrics["frozen"] = not self.in_tokenizer_stage
        self.tokenizer.save_pretrained(Path(save_directory) / TOKENIZER_SUBDIR, metrics=metrics)

    # ------------------------------------------------------------------ action statistics
    @property
    def has_action_statistics(self) -> bool:
        """Whether the tokenizer knows the actions' (loc, scale); False for a policy built without stats."""
        tok = self.tokenizer
        return bool(torch.isfinite(tok.action_loc).all() and torch.isfinite(tok.action_scale).all())

    def require_action_statistics(self, use: str) -> None:
        if not self.has_action_statistics:
            raise ValueError(
                f"BAAT cannot {use}: the policy has no action statistics yet (it was built without dataset "
                "statistics and has not started training). Build it with dataset_stats "
                "(make_policy(cfg, ds_meta=...) or BAATPolicy(cfg, dataset_stats=meta.stats)), train it "
                "(stage 1 takes them from the dataset), or load a trained checkpoint or tokenizer_path"
            )

    def _ensure_action_statistics(self, chunk: Tensor, valid: Tensor, history: Tensor, history_mask: Tensor) -> None:
        """Stage 1 start: a policy built without statistics takes them from the dataset metadata, else
        from the valid actions of its first batch."""
        if self.has_action_statistics:
            return
        tcfg = self.config.tokenizer
        norm = action_stats_to_normalization(getattr(self._dataset_meta, "stats", None), tcfg)
        if norm is not None:
            logger.info("BAAT action statistics taken from the dataset metadata at step %d", int(self.train_step))
        else:
            actions = torch.cat([chunk[valid], history[history_mask]]).detach().cpu().double().numpy()
            norm = normalization_from_actions(actions, tcfg.normalization, tcfg.normalization_eps)
            logger.warning(
                "BAAT has no dataset statistics: action normalization estimated from the first batch "
                "(%d actions); pass dataset_stats or dataset_meta for the dataset's own", len(actions)
            )
        self.tokenizer.set_normalization(*(t.to(self.tokenizer.action_loc) for t in norm))

    # ------------------------------------------------------------------ stages
    @property
    def in_tokenizer_stage(self) -> bool:
        return self.config.trains_tokenizer and int(self.train_step) < self.config.tokenizer_steps

    def update(self) -> None:
        """Called by lerobot-train after every optimizer step: count it and, in stage 2, move the weight
        average (the step just taken trained the policy when the stage was 2 before counting it)."""
        policy_step = not self.in_tokenizer_stage
        self.train_step += 1
        if self.ema is not None and policy_step:
            self.ema.update_parameters(self._policy_network())

    def _policy_network(self) -> nn.ModuleDict:
        """The trained weights of stage 2 (not registered: the encoder and AR model are already submodules)."""
        return nn.ModuleDict({"obs_encoder": self.obs_encoder, "ar": self.ar})

    def _acting_network(self) -> nn.Module:
        """The network that predicts the labels: the weight average when config.ema_decay > 0 and it has
        averaged a step and the policy is not training, else the raw weights."""
        if self.ema is not None and not self.training and int(self.ema.n_averaged) > 0:
            return self.ema.module
        return self._policy_network()

    def _ensure_frozen(self) -> None:
        """Stage 2 entry: freeze the tokenizer and tokenize the dataset once (idempotent)."""
        if self.labeler.active:
            return
        self.require_action_statistics("tokenize the dataset")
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
        backbone = [p for n, p in self.obs_encoder.named_parameters() if "backbone" in n]
        backbone_ids = {id(p) for p in backbone}
        policy = [p for p in [*self.obs_encoder.parameters(), *self.ar.parameters()] if id(p) not in backbone_ids]
        groups = [{"params": policy, "baat_stage": "policy"}]
        if backbone:
            groups.append({"params": backbone, "lr": self.config.optimizer_lr_backbone, "baat_stage": "policy"})
        if self.config.trains_tokenizer:
            # Last, so that the lr lerobot-train logs (param_groups[0]) is the policy's.
            groups.append(
                {"params": list(self.tokenizer.parameters()), "lr": self.config.optimizer_tokenizer_lr, "baat_stage": "tokenizer"}
            )
        return groups

    # ------------------------------------------------------------------ observations
    def _image_shapes(self) -> dict[str, tuple[int, ...]]:
        return {k: tuple(f.shape) for k, f in self.config.image_features.items()}

    def _check_observation(self, batch: dict) -> None:
        for key, feat in self.config.input_features.items():
            if key not in batch:
                raise ValueError(
                    f"Observation feature {key!r} (shape {tuple(feat.shape)}) is missing from the batch; "
                    f"batch has {sorted(k for k in batch if k.startswith('observation'))}"
                )
            x = batch[key]
            if tuple(x.shape[1:]) != tuple(feat.shape):
                raise ValueError(f"Observation {key!r} must have shape (B, {tuple(feat.shape)}), got {tuple(x.shape)}")
            if not torch.isfinite(x).all():
                raise ValueError(f"Observation {key!r} contains NaN or inf values")

    def _encode_observation(self, batch: dict, obs_encoder: nn.Module | None = None) -> Tensor:
        """-> (B, P, dim_model) conditioning tokens (from `obs_encoder`, default the raw one)."""
        task = batch.get("task")
        b = next(batch[k] for k in self.config.input_features).shape[0]
        if self.config.use_task:
            if task is None:
                if not self._warned_no_task:
                    logger.warning("BAAT uses the task string but the batch has none: using an empty task")
                    self._warned_no_task = True
                task = [""] * b
            elif isinstance(task, str):
                task = [task] * b
        return (self.obs_encoder if obs_encoder is None else obs_encoder)(
            state=batch.get(OBS_STATE) if self.config.robot_state_feature else None,
            env_state=batch.get(OBS_ENV_STATE) if self.config.env_state_feature else None,
            images={k: batch[k] for k in self.config.image_features} or None,
            task=list(task) if self.config.use_task else None,
        )

    # ------------------------------------------------------------------ training
    def _split_action_window(self, batch: dict) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        """(B, 1 + H, A) window -> history (B, A), history mask (B,), chunk (B, H, A), valid (B, H)."""
        h, a_dim = self.config.tokenizer.horizon, self.config.tokenizer.action_dim
        action = batch[ACTION]
        if action.ndim != 3 or tuple(action.shape[1:]) != (h + 1, a_dim):
            raise ValueError(
                f"batch['action'] must have shape (B, 1 + H={h + 1}, A={a_dim}) (history then chunk, from "
                f"action_delta_indices), got {tuple(action.shape)}"
            )
        if not torch.isfinite(action).all():
            raise ValueError("batch['action'] contains NaN or inf values")
        pad = batch.get(f"{ACTION}_is_pad")
        if pad is None:
            pad = torch.zeros(action.shape[:2], dtype=torch.bool, device=action.device)
        return action[:, 0], ~pad[:, 0], action[:, 1:], ~pad[:, 1:]

    def forward(self, batch: dict, reduction: str = "mean") -> tuple[Tensor, dict]:
        history, history_mask, chunk, valid = self._split_action_window(batch)
        if self.in_tokenizer_stage:
            if reduction != "mean":
                raise ValueError(f"BAAT's tokenizer stage supports reduction='mean' only, got {reduction!r}")
            self._ensure_action_statistics(chunk, valid, history, history_mask)
            exclusion = self.config.tokenizer.pair_exclusion
            groups = pair_groups(batch, exclusion)
            loss, stats = self.tokenizer.compute_loss(
                chunk, history, history_mask, valid, groups=groups, task_index=batch.get("task_index")
            )
            return loss, {**stats, "stage": 1}
        if not self.config.tokenizer.trainable:
            self._ensure_action_statistics(chunk, valid, history, history_mask)  # fitted, never trained
        self.require_action_statistics("train the policy (stage 2)")
        self._ensure_frozen()
        labels = batch.get(LABELS_KEY)
        if labels is None:
            labels = self.labeler.labels(chunk, batch.get("index"))
        prefix = self._encode_observation(batch)  # (B, P, d)
        labels = labels.to(prefix.device)
        logits = self.ar(prefix, labels)  # M x (B, L, K_m)
        loss, acc = self.ar.loss(logits, labels, reduction=reduction, mask=self.tokenizer.label_mask(labels),
                                 target_std=self.config.ordinal_target_std)
        stats = {"ar_loss": float(loss.detach().mean()), "stage": 2}
        stats.update({f"acc_f{m}": a for m, a in enumerate(acc)})
        if self.config.action_loss_weight > 0:
            action_loss = action_space_loss(self.tokenizer, logits, chunk, valid, history, history_mask, reduction)
            loss = loss + self.config.action_loss_weight * action_loss
            stats["action_loss"] = float(action_loss.detach().mean())
        return loss, stats

    # ------------------------------------------------------------------ inference
    def reset(self) -> None:
        """Start of an episode: empty the action queue (or the temporal ensemble) and forget the executed history."""
        self._queue: deque[Tensor] = deque(maxlen=self.config.n_action_steps)
        self._ensembler = (None if self.config.temporal_ensemble_coeff is None
                           else ACTTemporalEnsembler(self.config.temporal_ensemble_coeff, self.config.tokenizer.horizon))
        self._last_action: Tensor | None = None
        self._episode_batch: int | None = None  # number of environments of the current episode

    @torch.no_grad()
    def predict_labels(self, batch: dict, generator: torch.Generator | None = None,
                       return_probs: bool = False) -> Tensor | tuple[Tensor, Tensor]:
        """Observation batch -> labels (B, L, M) by autoregressive decoding (KV cache); with `return_probs`,
        also each slot's label distributions (B, L, M, K_max) (`FactorizedARTransformer.generate`)."""
        self._check_observation(batch)
        network = self._acting_network()
        prefix = self._encode_observation(batch, network["obs_encoder"])
        greedy = self.config.decoding != "sample"  # "expected" follows the greedy labels
        constraint = self.tokenizer.decoding_constraint(prefix.shape[0], prefix.device, self.config.constrained_decoding)
        return network["ar"].generate(
            prefix, temperature=0.0 if greedy else self.config.temperature,
            top_k=None if greedy else self.config.top_k, generator=generator, constraint=constraint,
            return_probs=return_probs,
        )

    @torch.no_grad()
    def predict_coords(self, batch: dict, generator: torch.Generator | None = None) -> Tensor:
        """Observation batch -> the coordinates Z_q (B, L, M) the tokenizer decodes: those of the predicted
        labels, or with decoding="expected" their mean under each factor's predicted distribution."""
        if self.config.decoding == "expected":
            _, probs = self.predict_labels(batch, generator, return_probs=True)
            return self.tokenizer.expected_coords(probs)
        return self.tokenizer.labels_to_coords(self.predict_labels(batch, generator))

    def supports_rtc(self) -> bool:
        """Real-time chunking needs a tokenizer whose decoding takes a prefix (`supports_prefix`): every
        kind here ("baat": inpainting in the decoder's sampler; "bin": a blend of the bin centres)."""
        return bool(getattr(self.tokenizer, "supports_prefix", False))

    def rtc_prefix(
        self, prev_chunk_left_over: Tensor | None, inference_delay: int | None, batch_size: int,
        execution_horizon: int | None = None,
    ) -> tuple[Tensor, Tensor, int] | None:
        """LeRobot's RTC arguments -> (prefix (B, H, A) raw, weights (H,), d) for the decoder, or None
        (un-steered: no leftover, d = 0, RTC disabled on `config.rtc_config`, or nothing but padding).

        P is the previous chunk's unexecuted rest, as `predict_action_chunk` returned it (raw units: the
        `baat` post-processor does not change actions), (T, A) or (B, T, A). LeRobot's engine truncates it
        to `execution_horizon` and right-pads it with exact zero rows; trailing all-zero rows are taken for
        that padding (GR00T's rule in LeRobot), so d and the schedule's end are capped by the real rows.
        Weights: LeRobot's `RTCProcessor.get_prefix_weights(d, end, H)` for `prefix_attention_schedule`
        (LINEAR, the default: 1 on the first d steps, then linearly down to 0 at end = min(execution
        horizon, real rows); ZEROS: the first d steps only)."""
        rtc = getattr(self.config, "rtc_config", None)
        if rtc is not None and not rtc.enabled:
            return None  # LeRobot's queue then appends chunks: the new one starts after the leftover
        if prev_chunk_left_over is None or inference_delay is None or int(inference_delay) <= 0:
            return None
        from lerobot.policies.rtc.configuration_rtc import RTCConfig
        from lerobot.policies.rtc.modeling_rtc import RTCProcessor

        rtc = rtc or RTCConfig()
        tok = self.tokenizer
        h, a = tok.config.horizon, tok.config.action_dim
        p = torch.as_tensor(prev_chunk_left_over).to(device=tok.action_loc.device, dtype=torch.float32)
        if p.ndim == 2:
            p = p.unsqueeze(0)
        if p.ndim != 3 or p.shape[-1] != a or p.shape[0] not in (1, batch_size):
            raise ValueError(
                f"prev_chunk_left_over must have shape (T, A={a}) or (B={batch_size}, T, A={a}), "
                f"got {tuple(p.shape)}"
            )
        p = p.expand(batch_size, -1, -1)
        real = (p != 0).any(dim=2).any(dim=0)  # (T,) rows that are not LeRobot's zero padding
        if not bool(real.any()):
            return None
        n = min(int(real.nonzero()[-1]) + 1, h)
        if not torch.isfinite(p[:, :n]).all():
            raise ValueError("prev_chunk_left_over contains NaN or inf values")
        d = min(int(inference_delay), n)
        end = min(int(execution_horizon or rtc.execution_horizon), n)
        weights = RTCProcessor(rtc).get_prefix_weights(d, max(end, d), h).to(p)  # (H,)
        prefix = p.new_zeros(batch_size, h, a)
        prefix[:, :n] = p[:, :n]
        return prefix, weights, d

    def rtc_default_history(self, prefix: Tensor, d: int) -> Tensor | None:
        """The decoder history of a steered chunk when the caller gave none (`config.rtc_history`)."""
        mode = self.config.rtc_history
        if mode == "first_leftover":
            return prefix[:, 0]
        if mode == "junction":
            return prefix[:, d - 1]
        return None

    @torch.no_grad()
    def predict_action_chunk(
        self,
        batch: dict,
        history: Tensor | None = None,
        inference_delay: int | None = None,
        prev_chunk_left_over: Tensor | None = None,
        execution_horizon: int | None = None,
        **kwargs,
    ) -> Tensor:
        """Observation batch -> (B, H, A) raw actions.

        `history` (B, A) is the action executed just before this chunk; None = absent (an episode's first
        chunk). Called directly (e.g. by LeRobot's async server) it uses no internal state.

        Real-time chunking (LeRobot's `--inference.type=rtc`): `prev_chunk_left_over` P (T, A) or
        (B, T, A), raw, the previous chunk's unexecuted rest, and `inference_delay` d, the steps executed
        from P while this chunk is computed. The tokens still come from the AR model; only the decoding is
        steered so that the first d actions are P's (`rtc_prefix` gives the schedule) and the following
        ones blend from P into the new plan. With no `history`, the history is `config.rtc_history` of P.
        d = 0 or None, or P None, is exactly the un-steered chunk.
        """
        self.require_action_statistics("predict actions")
        self.eval()
        z_q = self.predict_coords(batch, generator=kwargs.get("generator"))  # (B, L, M)
        steps = self.config.decoder_inference_steps
        steer = self.rtc_prefix(prev_chunk_left_over, inference_delay, z_q.shape[0], execution_horizon)
        if steer is None:
            return self.tokenizer.decode_coords(z_q, history, num_steps=steps)
        if not self.supports_rtc():
            raise ValueError(
                f"BAAT tokenizer kind {self.tokenizer.kind!r} cannot decode onto a prefix, so real-time "
                "chunking (inference_delay > 0 with prev_chunk_left_over) is not supported; use "
                "--inference.type=sync or a tokenizer kind with supports_prefix"
            )
        prefix, weights, d = steer
        if history is None:
            history = self.rtc_default_history(prefix, d)
        return self.tokenizer.decode_coords(z_q, history, num_steps=steps, prefix=prefix, prefix_weights=weights)

    @torch.no_grad()
    def select_action(self, batch: dict, **kwargs) -> Tensor:
        """Execute `n_action_steps` of each chunk, then replan with the last executed action as history; with
        `temporal_ensemble_coeff`, predict a chunk at every step and execute the ensemble's action for this step.

        The number of environments is fixed within an episode (the queue and the history are per
        environment): a batch of another size before `reset()` is an error, at any step."""
        self._check_observation(batch)
        b = next(batch[k] for k in self.config.input_features).shape[0]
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
