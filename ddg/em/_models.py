"""EM1, EM2, EM3: image branch (cacheable per view) + grasp branch + joint head, 2-way output.

Every model splits into ``image_features(image)``, which depends on the image alone, and
``head(features, grasp)``; ``forward = head(image_features(image), grasp)``. In eval mode the
features of one view can therefore be computed once and reused for any number of grasps.
"""

from __future__ import annotations

import logging
import os

import torch
import torch.nn.functional as F
from torch import nn

from ddg.em._backbones import (
    VGG_BLOCKS,
    ResNetTrunk,
    init_weights,
    load_backbone_weights,
    read_weights_file,
    resnet_stage,
    vgg_features,
)
from ddg.em._config import EMConfig
from ddg.errors import ConfigError

__all__ = ["EM1", "EM2", "EM3", "EvaluativeModel", "build_model"]

log = logging.getLogger("ddg.em")


def _fc(n_in: int, n_out: int, dropout: float) -> list[nn.Module]:
    return [nn.Linear(n_in, n_out), nn.ReLU(inplace=True), nn.Dropout(dropout)]


class EvaluativeModel(nn.Module):
    """Base of the EMs: input normalisation, shape checks, the image/head split."""

    def __init__(self, config: EMConfig) -> None:
        super().__init__()
        self.config = config
        n = config.norm
        g = config.grasp_dim
        gm = torch.zeros(g) if n.grasp_mean is None else torch.tensor(n.grasp_mean)
        gs = torch.ones(g) if n.grasp_std is None else torch.tensor(n.grasp_std)
        # Non-persistent: the config (JSON sidecar) is the one record of the normalisation.
        self.register_buffer("image_mean", torch.tensor(n.image_mean).view(1, 3, 1, 1), False)
        self.register_buffer("image_std", torch.tensor(n.image_std).view(1, 3, 1, 1), False)
        self.register_buffer("grasp_mean", gm.float(), False)
        self.register_buffer("grasp_std", gs.float(), False)

    def set_norm(self, config: EMConfig) -> None:
        """Adopt ``config``'s input normalisation (same architecture)."""
        fresh = EvaluativeModel(config).to(self.image_mean.device)
        for name in ("image_mean", "image_std", "grasp_mean", "grasp_std"):
            getattr(self, name).copy_(getattr(fresh, name))
        self.config = config

    def prepare_image(self, image: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) float32 → resized to ``image_size`` and normalised per channel."""
        if image.ndim != 4 or image.shape[1] != 3:
            raise ConfigError(
                f"EM image batch has shape {tuple(image.shape)}; expected (B, 3, H, W)"
            )
        if self.config.upright:
            image = image.flip(-2, -1)
        s = self.config.image_size
        if image.shape[-2:] != (s, s):
            image = F.interpolate(
                image, size=(s, s), mode="bilinear", align_corners=False, antialias=True
            )
        return (image - self.image_mean) / self.image_std

    def prepare_grasp(self, grasp: torch.Tensor) -> torch.Tensor:
        """(M, G) raw camera-frame grasp vectors → normalised per feature."""
        if grasp.ndim != 2 or grasp.shape[1] != self.config.grasp_dim:
            raise ConfigError(
                f"grasp batch has shape {tuple(grasp.shape)}; expected (M, {self.config.grasp_dim})"
            )
        return (grasp - self.grasp_mean) / self.grasp_std

    def image_features(self, image: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) float32 EM images → the per-view features the head consumes."""
        return self.after_trunk(self.trunk_features(image))

    def trunk_features(self, image: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) float32 EM images → the output of the image trunk (the conv layers that
        an ImageNet or pre-trained weights file initialises)."""
        return self.trunk_module()(self.prepare_image(image))

    def trunk_frozen(self) -> bool:
        """True when no parameter of the image trunk trains (and it has no batch norm to
        update), so training can compute its output once per view instead of once per pair."""
        params = list(self.trunk_module().parameters())
        return (
            bool(params)
            and not any(p.requires_grad for p in params)
            and not any(isinstance(m, nn.BatchNorm2d) for m in self.trunk_module().modules())
        )

    def head(self, features: torch.Tensor, grasp: torch.Tensor) -> torch.Tensor:
        """Logits (M, 2) [failure, success] for features (M or 1, ...) and grasps (M, G)."""
        g = self.prepare_grasp(grasp)
        if features.shape[0] == 1 and g.shape[0] != 1:
            features = features.expand(g.shape[0], *features.shape[1:])
        if features.shape[0] != g.shape[0]:
            raise ConfigError(
                f"{features.shape[0]} image feature rows for {g.shape[0]} grasps; expected equal "
                "counts or one view"
            )
        return self._head(features, g)

    def forward(self, image: torch.Tensor, grasp: torch.Tensor) -> torch.Tensor:
        """Logits (B, 2) for images (B, 3, H, W) and raw grasp vectors (B, G)."""
        return self.head(self.image_features(image), grasp)

    def success_probability(self, image: torch.Tensor, grasp: torch.Tensor) -> torch.Tensor:
        """(B,) softmax probability of the success class."""
        return torch.softmax(self(image, grasp), dim=-1)[:, 1]

    def frozen_parameters(self) -> list[str]:
        """Names of parameters that training leaves unchanged."""
        return [n for n, p in self.named_parameters() if not p.requires_grad]

    def load_backbone(self, path: str | os.PathLike) -> int:
        """Load local ImageNet weights (torchvision state dict) into the image branch."""
        return load_backbone_weights(self._backbone_targets(), read_weights_file(path), str(path))

    def _freeze_vgg(self, features: nn.Sequential, k: int) -> None:
        convs = [m for m in features if isinstance(m, nn.Conv2d)]
        for m in convs[:k]:
            m.requires_grad_(False)


class EM1(EvaluativeModel):
    """VGG-16 (13 conv layers frozen by default) → fc6, fc7 → FC-1024, plus grasp → FC-1024,
    added element-wise, then 4 × FC-1024 and FC-2."""

    def __init__(self, config: EMConfig) -> None:
        super().__init__(config)
        w, p = config.width, config.dropout
        self.features = vgg_features(w)
        side = config.image_size // 32
        self.pool = nn.AdaptiveAvgPool2d((side, side))
        self.fc6 = nn.Linear(w(512) * side * side, w(4096))
        self.fc7 = nn.Linear(w(4096), w(4096))
        self.image_fc = nn.Linear(w(4096), w(1024))
        self.grasp_fc = nn.Linear(config.grasp_dim, w(1024))
        self.joint = nn.Sequential(*sum((_fc(w(1024), w(1024), p) for _ in range(4)), []))
        self.out = nn.Linear(w(1024), 2)
        self.drop = nn.Dropout(p)
        init_weights(nn.ModuleList([self.fc6, self.fc7, self.image_fc, self.grasp_fc, self.joint]))
        self._freeze_vgg(self.features, config.frozen_image_layers)

    def trunk_module(self) -> nn.Module:
        return self.features

    def after_trunk(self, t: torch.Tensor) -> torch.Tensor:
        x = torch.flatten(self.pool(t), 1)
        x = self.drop(F.relu(self.fc6(x)))
        x = self.drop(F.relu(self.fc7(x)))
        return F.relu(self.image_fc(x))

    def _head(self, f: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
        return self.out(self.joint(f + F.relu(self.grasp_fc(g))))

    def _backbone_targets(self) -> dict[str, nn.Module]:
        return {"features.": self.features, "classifier.0.": self.fc6, "classifier.3.": self.fc7}


class EM2(EvaluativeModel):
    """ResNet-50 stem + stages 1-3 (14×14×1024 at 224 px) + grasp → FC-1024 tiled and added,
    a randomly initialised final bottleneck stage (9 convs), GAP, 2 × FC-64, FC-2."""

    def __init__(self, config: EMConfig) -> None:
        super().__init__(config)
        w, p = config.width, config.dropout
        self.trunk = ResNetTrunk(w)
        c = self.trunk.out_channels
        self.grasp_fc = nn.Linear(config.grasp_dim, c)
        self.layer4 = resnet_stage(c, w(512), 3, 2)
        self.joint = nn.Sequential(*_fc(4 * w(512), w(64), p), *_fc(w(64), w(64), p))
        self.out = nn.Linear(w(64), 2)
        init_weights(nn.ModuleList([self.grasp_fc, self.joint]))
        self._frozen: list[nn.Module] = []
        k = config.frozen_image_layers
        if k:
            # Freeze the stem (1 conv), then whole bottleneck blocks (3 convs each).
            blocks = [
                b for s in (self.trunk.layer1, self.trunk.layer2, self.trunk.layer3) for b in s
            ]
            self._frozen = [
                nn.ModuleList([self.trunk.conv1, self.trunk.bn1]),
                *blocks[: (k - 1) // 3],
            ]
            for m in self._frozen:
                m.requires_grad_(False)

    def train(self, mode: bool = True) -> EM2:
        super().train(mode)
        for m in self._frozen:
            m.eval()  # frozen batch-norm statistics stay fixed
        return self

    def trunk_module(self) -> nn.Module:
        return self.trunk

    def after_trunk(self, t: torch.Tensor) -> torch.Tensor:
        return t

    def _head(self, f: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
        x = f + F.relu(self.grasp_fc(g))[:, :, None, None]
        x = torch.flatten(F.adaptive_avg_pool2d(self.layer4(x), 1), 1)
        return self.out(self.joint(x))

    def _backbone_targets(self) -> dict[str, nn.Module]:
        t = self.trunk
        return {
            "conv1.": t.conv1,
            "bn1.": t.bn1,
            "layer1.": t.layer1,
            "layer2.": t.layer2,
            "layer3.": t.layer3,
        }


class EM3(EvaluativeModel):
    """VGG-16 conv layers (all trained) → GAP 512; the trajectory as a 10-step sequence of
    27 + 10 channels (waypoint numbers + the type one-hot repeated at every step) through a
    VGG-like 1-D conv net (13 convs, kernel 3) → GAP 512; concatenated; 2 × FC-4096; FC-2."""

    def __init__(self, config: EMConfig) -> None:
        super().__init__(config)
        w, p = config.width, config.dropout
        self.features = vgg_features(w)
        layers: list[nn.Module] = []
        c_in = config.waypoint_dim + config.n_types
        for b, (n, c) in enumerate(VGG_BLOCKS):
            for _ in range(n):
                layers += [nn.Conv1d(c_in, w(c), 3, padding=1), nn.ReLU(inplace=True)]
                c_in = w(c)
            if b < len(VGG_BLOCKS) - 1:
                # ceil_mode keeps 10 steps alive through four pools: 10 → 5 → 3 → 2 → 1.
                layers.append(nn.MaxPool1d(2, ceil_mode=True))
        self.traj = nn.Sequential(*layers)
        self.joint = nn.Sequential(*_fc(2 * w(512), w(4096), p), *_fc(w(4096), w(4096), p))
        self.out = nn.Linear(w(4096), 2)
        init_weights(nn.ModuleList([self.traj, self.joint]))
        self._freeze_vgg(self.features, config.frozen_image_layers)

    def trunk_module(self) -> nn.Module:
        return self.features

    def after_trunk(self, t: torch.Tensor) -> torch.Tensor:
        return torch.flatten(F.adaptive_avg_pool2d(t, 1), 1)

    def _head(self, f: torch.Tensor, g: torch.Tensor) -> torch.Tensor:
        c = self.config
        k = c.n_waypoints * c.waypoint_dim
        seq = g[:, :k].reshape(-1, c.n_waypoints, c.waypoint_dim).transpose(1, 2)
        types = g[:, k:, None].expand(-1, -1, c.n_waypoints)
        t = self.traj(torch.cat([seq, types], dim=1)).mean(dim=2)
        return self.out(self.joint(torch.cat([f, t], dim=1)))

    def _backbone_targets(self) -> dict[str, nn.Module]:
        return {"features.": self.features}


_ARCH = {"em1": EM1, "em2": EM2, "em3": EM3}


def build_model(
    config: EMConfig, backbone_weights: str | os.PathLike | None = None, seed: int | None = 0
) -> EvaluativeModel:
    """A fresh EM for ``config``: He-initialised with ``seed`` (None = torch's global RNG), then
    ImageNet weights from a local file if given, else a random image branch (logged)."""
    if seed is None:
        model = _ARCH[config.arch](config)
    else:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            model = _ARCH[config.arch](config)
    if backbone_weights is not None:
        model.load_backbone(backbone_weights)
    else:
        log.info(
            "%s (%s): no backbone weights file given; image branch randomly initialised "
            "(the paper starts from ImageNet)",
            config.arch.upper(),
            config.preset,
        )
    return model
