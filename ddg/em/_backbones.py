"""Image backbones from torchvision's own building blocks, at paper width or narrowed.

At ``width_div = 1`` the modules and their parameter names equal torchvision's ``vgg16`` features
and ``resnet50`` stem + layer1..layer3, so a local ImageNet weights file loads into them.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import torch
from torch import nn
from torchvision.models.resnet import Bottleneck
from torchvision.models.vgg import make_layers

from ddg.errors import ConfigError, DdgError

__all__ = [
    "VGG_BLOCKS",
    "ResNetTrunk",
    "init_weights",
    "load_backbone_weights",
    "read_weights_file",
    "resnet_stage",
    "vgg_features",
]

log = logging.getLogger("ddg.em")

#: VGG-16's five blocks: (conv layers, paper width).
VGG_BLOCKS = ((2, 64), (2, 128), (3, 256), (3, 512), (3, 512))


def init_weights(module: nn.Module) -> None:
    """He initialisation for convs and linears (ReLU nets), unit/zero batch norms."""
    for m in module.modules():
        if isinstance(m, nn.Conv1d | nn.Conv2d):
            nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, nn.Linear):
            nn.init.kaiming_normal_(m.weight, nonlinearity="relu")
            nn.init.zeros_(m.bias)
        elif isinstance(m, nn.BatchNorm2d):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)


def vgg_features(width) -> nn.Sequential:
    """VGG-16's 13 conv layers and 5 max-pools; ``width(c)`` maps a paper width to this one."""
    cfg: list = []
    for n, c in VGG_BLOCKS:
        cfg += [width(c)] * n + ["M"]
    features = make_layers(cfg, batch_norm=False)
    init_weights(features)
    return features


def resnet_stage(inplanes: int, planes: int, blocks: int, stride: int) -> nn.Sequential:
    """A ResNet-50 stage of bottleneck blocks (torchvision's ``Bottleneck``), He-initialised."""
    out = planes * Bottleneck.expansion
    down = None
    if stride != 1 or inplanes != out:
        down = nn.Sequential(
            nn.Conv2d(inplanes, out, 1, stride=stride, bias=False), nn.BatchNorm2d(out)
        )
    layers = [Bottleneck(inplanes, planes, stride, down)]
    layers += [Bottleneck(out, planes) for _ in range(blocks - 1)]
    stage = nn.Sequential(*layers)
    init_weights(stage)
    return stage


class ResNetTrunk(nn.Module):
    """ResNet-50's stem and its first three stages: (B, 3, S, S) → (B, 4·w(256), S/16, S/16)."""

    def __init__(self, width) -> None:
        super().__init__()
        c = width(64)
        self.conv1 = nn.Conv2d(3, c, 7, stride=2, padding=3, bias=False)
        self.bn1 = nn.BatchNorm2d(c)
        self.relu = nn.ReLU(inplace=True)
        self.maxpool = nn.MaxPool2d(3, stride=2, padding=1)
        self.layer1 = resnet_stage(c, width(64), 3, 1)
        self.layer2 = resnet_stage(4 * width(64), width(128), 4, 2)
        self.layer3 = resnet_stage(4 * width(128), width(256), 6, 2)
        self.out_channels = 4 * width(256)
        init_weights(self.conv1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.maxpool(self.relu(self.bn1(self.conv1(x))))
        return self.layer3(self.layer2(self.layer1(x)))


def read_weights_file(path: str | os.PathLike) -> dict[str, torch.Tensor]:
    """Tensors of a local ``.safetensors`` or torch (``weights_only``) weights file."""
    path = Path(path)
    if not path.is_file():
        raise DdgError(f"backbone weights file {path} does not exist")
    try:
        if path.suffix == ".safetensors":
            from safetensors.torch import load_file

            return load_file(str(path))
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise DdgError(
            f"cannot read backbone weights {path}: {exc}; expected a torchvision state dict "
            "(.pth, loaded with weights_only=True) or a .safetensors file"
        ) from exc
    if not isinstance(state, dict) or not all(torch.is_tensor(v) for v in state.values()):
        raise DdgError(f"backbone weights {path} are not a flat name → tensor state dict")
    return state


def load_backbone_weights(
    targets: dict[str, nn.Module], state: dict[str, torch.Tensor], source: str
) -> int:
    """Copy tensors into modules: ``targets`` maps a key prefix of ``state`` to a module.

    Returns the number of tensors copied. Shape mismatches (e.g. a lite preset) and prefixes
    without any tensor raise ConfigError naming the file.
    """
    n = 0
    for prefix, module in targets.items():
        sub = {k[len(prefix) :]: v for k, v in state.items() if k.startswith(prefix)}
        own = module.state_dict()
        if not sub:
            raise ConfigError(f"backbone weights {source} hold no tensors under {prefix!r}")
        for k, v in own.items():
            if k not in sub:
                raise ConfigError(f"backbone weights {source} lack {prefix}{k}")
            if tuple(sub[k].shape) != tuple(v.shape):
                raise ConfigError(
                    f"backbone weights {source}: {prefix}{k} has shape {tuple(sub[k].shape)}, the "
                    f"model expects {tuple(v.shape)} (paper-width weights need preset 'paper')"
                )
        module.load_state_dict({k: sub[k] for k in own}, strict=True)
        n += len(own)
    log.info("loaded %d ImageNet tensors from %s", n, source)
    return n
