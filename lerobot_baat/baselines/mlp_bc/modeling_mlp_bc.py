"""MLPBCPolicy: single-step MLP behaviour cloning (``--policy.type=mlp_bc``).

``MLP`` is the network (tensors in, tensors out); ``MLPBCPolicy`` adapts it to LeRobot batches:
inputs are the config's STATE/ENV features concatenated (already normalized by the preprocessor),
the target is ``batch["action"]`` at delta index 0.

No ``from __future__ import annotations``: LeRobot checks ``issubclass(cfg_cls, <config annotation of
__init__>)``, so the annotation must be the class itself, not a string.
"""

import logging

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
        self.model = MLP(in_dim, self.action_dim, config.hidden_dims, config.activation, config.dropout)

    def get_optim_params(self) -> dict:
        return self.parameters()

    def reset(self) -> None:
        """Stateless: nothing to clear between episodes."""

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
        target = batch[ACTION]
        if target.dim() == 3:
            target = target[:, 0]  # (B, 1, A) -> (B, A)
        pred = self.model(self._inputs(batch))  # (B, A)
        if self.config.loss == "mse":
            per_dim = F.mse_loss(pred, target, reduction="none")
        else:
            per_dim = F.l1_loss(pred, target, reduction="none")
        per_sample = per_dim.mean(dim=-1)  # (B,)
        pad = batch.get(f"{ACTION}_is_pad")
        if pad is not None:
            valid = (~pad.reshape(pad.shape[0], -1)[:, 0]).float()  # (B,)
            per_sample = per_sample * valid
        else:
            valid = torch.ones_like(per_sample)
        if reduction == "none":
            return per_sample, {"loss": per_sample.detach().mean().item()}
        if reduction != "mean":
            raise ValueError(f"reduction: expected 'mean' or 'none', got {reduction!r}")
        loss = per_sample.sum() / valid.sum().clamp(min=1.0)
        return loss, {"loss": loss.item()}

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        self.eval()
        return self.model(self._inputs(batch)).unsqueeze(1)  # (B, 1, A)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        return self.predict_action_chunk(batch)[:, 0]  # (B, A)
