"""MLPBCPolicy: MLP behaviour cloning of one action or a chunk of actions (``--policy.type=mlp_bc``).

``MLP`` is the network (tensors in, tensors out); ``MLPBCPolicy`` adapts it to LeRobot batches:
inputs are the config's STATE/ENV features concatenated (already normalized by the preprocessor),
the target is ``batch["action"]`` at delta indices ``0 .. chunk_size - 1`` (B, H, A), its steps past an
episode's end masked by ``action_is_pad``. ``select_action`` executes ``n_action_steps`` of each chunk from
a queue, then predicts again, as LeRobot's ACT does (chunk_size = 1: a prediction at every step).

No ``from __future__ import annotations``: LeRobot checks ``issubclass(cfg_cls, <config annotation of
__init__>)``, so the annotation must be the class itself, not a string.
"""

import logging
from collections import deque

import torch
import torch.nn.functional as F
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION
from torch import Tensor, nn

from lerobot_baat.baselines.mlp_bc.configuration_mlp_bc import MLPBCConfig

logger = logging.getLogger(__name__)

_ACTIVATIONS = {"relu": nn.ReLU, "gelu": nn.GELU}


class MLP(nn.Module):
    """``in_dim -> hidden_dims... -> out_dim``, activation (and dropout) after each hidden layer."""

    def __init__(self, in_dim: int, out_dim: int, hidden_dims: tuple[int, ...], activation: str, dropout: float):
        super().__init__()
        layers: list[nn.Module] = []
        width = in_dim
        for hidden in hidden_dims:
            layers += [nn.Linear(width, hidden), _ACTIVATIONS[activation]()]
            if dropout > 0:
                layers.append(nn.Dropout(dropout))
            width = hidden
        layers.append(nn.Linear(width, out_dim))
        self.net = nn.Sequential(*layers)

    def forward(self, x: Tensor) -> Tensor:
        return self.net(x)  # (B, in_dim) -> (B, out_dim)


class MLPBCPolicy(PreTrainedPolicy):
    config_class = MLPBCConfig
    name = "mlp_bc"

    def __init__(self, config: MLPBCConfig, dataset_stats: dict | None = None, dataset_meta=None, **kwargs):
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.input_keys = config.state_input_keys
        ignored = sorted(set(config.input_features) - set(self.input_keys))
        if ignored:
            logger.warning("mlp_bc uses only STATE/ENV inputs %s; ignoring %s", self.input_keys, ignored)
        in_dim = sum(int(config.input_features[k].shape[0]) for k in self.input_keys)
        self.action_dim = int(config.action_feature.shape[0])
        # One output per (step, action dim); chunk_size = 1 keeps the one-step floor's layer (and checkpoints).
        self.model = MLP(in_dim, config.chunk_size * self.action_dim, config.hidden_dims, config.activation,
                         config.dropout)
        self.reset()

    def get_optim_params(self) -> dict:
        return self.parameters()

    def reset(self) -> None:
        """Start of an episode: drop the actions left in the queue."""
        self._action_queue: deque[Tensor] = deque(maxlen=self.config.n_action_steps)

    def _inputs(self, batch: dict[str, Tensor]) -> Tensor:
        parts = []
        for key in self.input_keys:
            if key not in batch:
                raise ValueError(f"batch: mlp_bc expected input {key!r}, got keys {sorted(batch)}")
            x = batch[key]
            if x.dim() == 3:  # (B, 1, D) when a delta index of 0 was requested: take the current step
                x = x[:, -1]
            parts.append(x.float())  # (B, D_k)
        return torch.cat(parts, dim=-1)  # (B, sum D_k)

    def forward(self, batch: dict[str, Tensor], reduction: str = "mean") -> tuple[Tensor, dict]:
        """Regression loss over every step of the chunk that ``action_is_pad`` keeps: "mean" gives the mean over
        the kept (sample, step) pairs, "none" (B,) each sample's mean over its kept steps (0 for a sample
        with none)."""
        if reduction not in ("mean", "none"):
            raise ValueError(f"reduction: expected 'mean' or 'none', got {reduction!r}")
        h = self.config.chunk_size
        target = batch[ACTION]
        if target.dim() == 2:
            target = target[:, None]  # (B, A) -> (B, 1, A)
        if tuple(target.shape[1:]) != (h, self.action_dim):
            raise ValueError(f"batch['action']: expected shape (B, chunk_size={h}, A={self.action_dim}) "
                             f"(action_delta_indices), got {tuple(target.shape)}")
        pred = self.predict_chunk(batch)  # (B, H, A)
        if self.config.loss == "mse":
            per_dim = F.mse_loss(pred, target, reduction="none")
        else:
            per_dim = F.l1_loss(pred, target, reduction="none")
        per_step = per_dim.mean(dim=-1)  # (B, H)
        pad = batch.get(f"{ACTION}_is_pad")
        valid = torch.ones_like(per_step) if pad is None else (~pad.reshape(per_step.shape)).float()  # (B, H)
        if reduction == "none":
            per_sample = (per_step * valid).sum(dim=1) / valid.sum(dim=1).clamp(min=1.0)  # (B,)
            return per_sample, {"loss": per_sample.detach().mean().item()}
        loss = (per_step * valid).sum() / valid.sum().clamp(min=1.0)
        return loss, {"loss": loss.item()}

    def predict_chunk(self, batch: dict[str, Tensor]) -> Tensor:
        """Normalized observations -> (B, H, A) normalized actions, with gradients (training and inference)."""
        out = self.model(self._inputs(batch))  # (B, H * A)
        return out.reshape(out.shape[0], self.config.chunk_size, self.action_dim)

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """Observation batch -> (B, H, A) actions; stateless (the async server may call it directly)."""
        self.eval()
        return self.predict_chunk(batch)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        """The next action (B, A): the first ``n_action_steps`` of a chunk are queued and executed one per call,
        then a new chunk is predicted from that call's observation."""
        if not self._action_queue:
            chunk = self.predict_action_chunk(batch)[:, : self.config.n_action_steps]  # (B, n, A)
            self._action_queue.extend(chunk.transpose(0, 1))  # n x (B, A)
        return self._action_queue.popleft()
