"""Observation/task conditioning tokens for the factorized AR policy.

Token order (all (B, *, d_model)):
  [state (1)] [env_state (1)] [camera_0 (h0*w0)] ... [camera_k (hk*wk)] [task (1)]
with each bracket present only when that modality is configured.

- state, env_state: one token each from a small MLP (Linear -> GELU -> Linear).
- cameras: one trunk shared by all cameras, a 1x1 conv to d_model, and one token per feature-map position
  with a fixed 2-D sinusoidal position embedding plus a learned per-camera embedding. The trunk
  (`image_backbone`) is a torchvision ResNet (avgpool/fc removed; 1/32 of the input side) or "conv4", a small
  from-scratch trunk sized for a CPU: four 3x3 stride-2 convolutions of 32 channels, each with GroupNorm and
  ReLU (1/16 of the input side: 4 x 4 tokens at 64 px; ~28K parameters against ResNet-18's 11M), DrQ's
  encoder width with every layer strided. Images are used as given: normalize them beforehand (e.g. with the
  policy's preprocessor; ImageNet statistics when using pretrained weights).
  Normalization layers: with `pretrained_backbone_weights` the ResNet trunk uses frozen BatchNorm (its
  ImageNet statistics are kept, as in LeRobot's ACT); from scratch it uses GroupNorm (16 channels per
  group), which does not depend on batch statistics.
  Augmentation: with `random_shift` > 0, each camera image is shifted by up to +-random_shift px
  (image_transforms.random_shift: edge-pad and random crop, DrQ) in training mode only; `eval()`
  turns it off. Images reach the encoder at the policy's resolution: the pre-processor resizes them
  (`BAATConfig.image_size`).
- task: one token from HashedTextEncoder (offline hashed n-grams, no download).

Inputs for modalities that are not configured are ignored (e.g. extra camera keys in `images`).
"""

from __future__ import annotations

import logging
import math

import torch
import torch.nn.functional as F  # noqa: N812
import torchvision
from torch import Tensor, nn
from torchvision.ops.misc import Conv2dNormActivation, FrozenBatchNorm2d

from lerobot_baat.policy.image_transforms import random_shift as shift_images
from lerobot_baat.policy.text_encoding import HashedTextEncoder
from lerobot_baat.tokenizer.decoder.functional import linear_act_linear, without_onednn

logger = logging.getLogger(__name__)

_RESNETS = ("resnet18", "resnet34", "resnet50", "resnet101", "resnet152")
CONV_TRUNK = "conv4"  # the small from-scratch trunk (`conv_trunk`)
VISION_BACKBONES = (CONV_TRUNK, *_RESNETS)
CONV_TRUNK_CHANNELS = 32
CONV_TRUNK_LAYERS = 4


def _sinusoid_1d(n: int, dim: int, device: torch.device, dtype: torch.dtype) -> Tensor:
    """(n, dim) sinusoidal embedding of positions 0..n-1 (sin on even, cos on odd channels)."""
    pos = torch.arange(n, device=device, dtype=torch.float32)[:, None]  # (n, 1)
    half = (dim + 1) // 2
    freq = torch.exp(-math.log(10000.0) * torch.arange(half, device=device, dtype=torch.float32) / half)
    ang = pos * freq[None, :]  # (n, half)
    emb = torch.stack([ang.sin(), ang.cos()], dim=-1).flatten(1)[:, :dim]  # (n, dim)
    return emb.to(dtype)


def sinusoid_2d(h: int, w: int, dim: int, device: torch.device, dtype: torch.dtype) -> Tensor:
    """(h * w, dim) 2-D sinusoidal embedding, row-major: first dim // 2 channels encode y, the rest x."""
    dy = dim // 2
    ey = _sinusoid_1d(h, dy, device, dtype)  # (h, dy)
    ex = _sinusoid_1d(w, dim - dy, device, dtype)  # (w, dim - dy)
    return torch.cat([ey[:, None].expand(h, w, dy), ex[None, :].expand(h, w, dim - dy)], -1).flatten(0, 1)


def _mlp(in_dim: int, d_model: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(in_dim, d_model), nn.GELU(), nn.Linear(d_model, d_model))


def feature_hw(backbone: str, h: int, w: int) -> tuple[int, int]:
    """Spatial size of a trunk's output for an (h, w) image: each stride-2 stage (3x3 or 7x7 conv with padding,
    or ResNet's max pool) gives ceil(x / 2); a ResNet has 5 of them, "conv4" 4."""
    for _ in range(CONV_TRUNK_LAYERS if backbone == CONV_TRUNK else 5):
        h, w = (h + 1) // 2, (w + 1) // 2
    return h, w


def conv_trunk(channels: int = CONV_TRUNK_CHANNELS, layers: int = CONV_TRUNK_LAYERS) -> nn.Sequential:
    """(B, 3, H, W) -> (B, channels, ceil(H / 2^layers), ceil(W / 2^layers)): 3x3 stride-2 conv, GroupNorm, ReLU,
    `layers` times (torchvision's Conv2dNormActivation)."""
    return nn.Sequential(*(
        Conv2dNormActivation(3 if i == 0 else channels, channels, kernel_size=3, stride=2, norm_layer=_group_norm)
        for i in range(layers)
    ))


class ObservationEncoder(nn.Module):
    """Observations (+ task string) -> (B, P, d_model) conditioning tokens.

    Args:
        d_model: token dimension.
        state_dim: S, the robot state size (`observation.state`), or None for no state token.
        env_state_dim: E, the environment state size (`observation.environment_state`), or None.
        camera_keys: names of the cameras (keys of `images` at forward); [] for no images.
        use_task: add one token for the task string.
        image_backbone: "conv4" (the small from-scratch trunk) or a torchvision ResNet name ("resnet18",
            "resnet34", "resnet50", ...).
        pretrained_backbone_weights: None (random init, nothing downloads) or a torchvision weights
            enum name such as "ResNet18_Weights.IMAGENET1K_V1", which torchvision DOWNLOADS on first use
            (or loads from its cache, $TORCH_HOME).
        dropout: dropout on the output tokens.
        random_shift: training-time random shift of camera images, in px (0 = off); never in eval mode.
    """

    def __init__(
        self,
        d_model: int,
        state_dim: int | None,
        env_state_dim: int | None,
        camera_keys: list[str],
        use_task: bool,
        image_backbone: str = "resnet18",
        pretrained_backbone_weights: str | None = None,
        dropout: float = 0.0,
        random_shift: int = 0,
    ):
        super().__init__()
        camera_keys = list(camera_keys)
        if state_dim is None and env_state_dim is None and not camera_keys and not use_task:
            raise ValueError(
                "ObservationEncoder needs at least one modality: got state_dim=None, env_state_dim=None, "
                "camera_keys=[], use_task=False"
            )
        for name, dim in (("state_dim", state_dim), ("env_state_dim", env_state_dim)):
            if dim is not None and dim < 1:
                raise ValueError(f"{name} must be None or >= 1, got {name}={dim}")
        if isinstance(random_shift, bool) or not isinstance(random_shift, int) or random_shift < 0:
            raise ValueError(f"random_shift must be an integer >= 0 (px), got random_shift={random_shift!r}")
        if len(set(camera_keys)) != len(camera_keys):
            raise ValueError(f"camera_keys must be distinct, got camera_keys={camera_keys}")
        self.d_model = d_model
        self.state_dim = state_dim
        self.env_state_dim = env_state_dim
        self.camera_keys = camera_keys
        self.use_task = use_task
        self.random_shift = random_shift
        self.image_backbone = image_backbone

        self.state_mlp = _mlp(state_dim, d_model) if state_dim is not None else None
        self.env_state_mlp = _mlp(env_state_dim, d_model) if env_state_dim is not None else None

        self.backbone: nn.Module | None = None
        if camera_keys:
            if image_backbone not in VISION_BACKBONES:
                raise ValueError(
                    f"image_backbone must be one of {VISION_BACKBONES}, got image_backbone={image_backbone!r}"
                )
            if image_backbone == CONV_TRUNK:
                if pretrained_backbone_weights is not None:
                    raise ValueError(f"pretrained_backbone_weights must be None with image_backbone={CONV_TRUNK!r} "
                                     f"(it has no pretrained weights), got {pretrained_backbone_weights!r}")
                self.backbone = conv_trunk()
                feat_channels = CONV_TRUNK_CHANNELS
            else:
                self.backbone, feat_channels = _resnet_trunk(image_backbone, pretrained_backbone_weights)
            self.feature_proj = nn.Conv2d(feat_channels, d_model, kernel_size=1)
            self.camera_embedding = nn.Parameter(torch.randn(len(camera_keys), d_model) * 0.02)

        self.task_encoder = HashedTextEncoder(d_model) if use_task else None
        self.dropout = nn.Dropout(dropout)

    def num_tokens(self, image_shapes: dict[str, tuple[int, int, int]] | None = None) -> int:
        """P, the number of tokens `forward` returns for images of the given (C, H, W) shapes."""
        image_shapes = image_shapes or {}
        n = int(self.state_mlp is not None) + int(self.env_state_mlp is not None) + int(self.use_task)
        for key in self.camera_keys:
            if key not in image_shapes:
                raise ValueError(
                    f"image_shapes is missing camera {key!r}: expected keys {self.camera_keys}, "
                    f"got {sorted(image_shapes)}"
                )
            _, h, w = image_shapes[key]
            fh, fw = feature_hw(self.image_backbone, h, w)
            n += fh * fw
        return n

    @staticmethod
    def _check_vector(name: str, x: Tensor | None, dim: int, batch: int | None) -> None:
        if x is None:
            raise ValueError(f"{name} is required (configured with dim {dim}) but got None")
        if x.dim() != 2 or x.shape[1] != dim or (batch is not None and x.shape[0] != batch):
            raise ValueError(
                f"{name} must have shape (B{'=' + str(batch) if batch is not None else ''}, {dim}), "
                f"got shape {tuple(x.shape)}"
            )

    def _encode_cameras(self, images: dict[str, Tensor], batch: int) -> list[Tensor]:
        """Per camera, (B, 3, H, W) -> (B, h * w, d) tokens."""
        imgs = []
        for key in self.camera_keys:
            img = images.get(key)
            if img is None:
                raise ValueError(
                    f"images is missing camera {key!r}: expected keys {self.camera_keys}, got {sorted(images)}"
                )
            if img.dim() != 4 or img.shape[0] != batch or img.shape[1] != 3:
                raise ValueError(
                    f"images[{key!r}] must have shape (B={batch}, 3, H, W), got {tuple(img.shape)}"
                )
            if not img.dtype.is_floating_point:
                raise ValueError(f"images[{key!r}] must be a floating-point tensor, got dtype {img.dtype}")
            if self.training and self.random_shift:
                img = shift_images(img, self.random_shift)
            imgs.append(img)
        if len({tuple(i.shape) for i in imgs}) == 1:
            # Same size everywhere: one backbone pass over all cameras stacked on the batch axis.
            feats = self.feature_proj(self.backbone(torch.cat(imgs, dim=0))).split(batch, dim=0)
        else:
            feats = [self.feature_proj(self.backbone(i)) for i in imgs]
        tokens = []
        for c, f in enumerate(feats):  # f: (B, d, h, w)
            _, d, h, w = f.shape
            pos = sinusoid_2d(h, w, d, f.device, f.dtype)  # (h * w, d)
            tokens.append(f.flatten(2).transpose(1, 2) + pos + self.camera_embedding[c].to(f.dtype))
        return tokens  # each (B, h * w, d)

    def forward(
        self,
        state: Tensor | None = None,
        env_state: Tensor | None = None,
        images: dict[str, Tensor] | None = None,
        task: list[str] | None = None,
    ) -> Tensor:
        """
        Args:
            state: (B, S) or None when state_dim is None.
            env_state: (B, E) or None when env_state_dim is None.
            images: camera key -> (B, 3, H, W) float images (already normalized); None without cameras.
            task: B task strings; None when use_task is False.
        Returns:
            (B, P, d_model) tokens, P = num_tokens(image shapes).
        """
        batch = None
        for x in (state, env_state):
            if x is not None and x.dim() >= 1:
                batch = x.shape[0]
                break
        if batch is None and images and self.camera_keys and self.camera_keys[0] in images:
            batch = images[self.camera_keys[0]].shape[0]
        if batch is None and task is not None:
            batch = len(task)

        tokens: list[Tensor] = []
        if self.state_mlp is not None:
            self._check_vector("state", state, self.state_dim, batch)
        if self.env_state_mlp is not None:
            self._check_vector("env_state", env_state, self.env_state_dim, batch)
        with without_onednn(next(self.parameters()).device):  # its GELU, slow on a few rows (without_onednn)
            if self.state_mlp is not None:
                tokens.append(linear_act_linear(self.state_mlp, state, F.gelu)[:, None])  # (B, 1, d)
            if self.env_state_mlp is not None:
                tokens.append(linear_act_linear(self.env_state_mlp, env_state, F.gelu)[:, None])  # (B, 1, d)
        if self.camera_keys:
            if images is None:
                raise ValueError(f"images is required (camera_keys={self.camera_keys}) but got None")
            tokens.extend(self._encode_cameras(images, batch))
        if self.use_task:
            if task is None:
                raise ValueError("task is required (use_task=True) but got None")
            if isinstance(task, str) or len(task) != batch:
                raise ValueError(f"task must be a list of B={batch} strings, got {task!r:.200}")
            tokens.append(self.task_encoder(list(task))[:, None])  # (B, 1, d)
        dtype = tokens[0].dtype
        out = torch.cat([t if t.dtype == dtype else t.to(dtype) for t in tokens], dim=1)  # (B, P, d)
        return self.dropout(out) if self.training else out


def _resnet_trunk(name: str, weights: str | None) -> tuple[nn.Sequential, int]:
    """A torchvision ResNet without avgpool and fc, (B, 3, H, W) -> (B, C, h, w), and C."""
    if weights is not None:
        try:  # resolve the enum name first, so a typo fails here and not after a download
            torchvision.models.get_model_weights(name).verify(weights)
        except (KeyError, ValueError, TypeError) as err:
            raise ValueError(
                f"pretrained_backbone_weights must name a torchvision weights enum of {name} "
                f"such as 'ResNet18_Weights.IMAGENET1K_V1', got {weights!r}"
            ) from err
        logger.info("Loading %s weights %s (may download)", name, weights)
        norm_layer = FrozenBatchNorm2d
    else:
        norm_layer = _group_norm
    resnet = getattr(torchvision.models, name)(weights=weights, norm_layer=norm_layer)
    # conv1, bn1, relu, maxpool, layer1..layer4 (drop avgpool and fc)
    return nn.Sequential(*list(resnet.children())[:-2]), resnet.fc.in_features


def _group_norm(num_channels: int) -> nn.GroupNorm:
    return nn.GroupNorm(max(1, num_channels // 16), num_channels)
