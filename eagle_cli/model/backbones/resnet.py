"""ResNet-18 / ResNet-50 (He et al. 2016), written in-project, loading torchvision-format ImageNet state
dicts from a local file (the DiMP / LWL backbones).

torchvision layout: `conv1` (7x7 stride 2, 64 ch) + `bn1` + ReLU + 3x3 max-pool stride 2, then `layer1`
.. `layer4` of (2, 2, 2, 2) BasicBlocks (ResNet-18: conv1/bn1/conv2/bn2, 3x3 each) or (3, 4, 6, 3)
Bottlenecks (ResNet-50: conv1 1x1, conv2 3x3 carrying the stride, conv3 1x1 x4 channels), each block
with a `downsample.{0: conv 1x1, 1: bn}` shortcut where the stride or width changes; `fc` is the
classifier (loaded for the exact key check, unused). Output strides: layer1 4, layer2 8, layer3 16.

Taps (`BackboneConfig.resnet_taps`): `s8` = layer2 (128 ch / 512 ch), `s16` = layer3 (256 / 1024),
`s8+s16` = both on the stride-8 grid (layer3 bilinearly upsampled). RGB in, ImageNet normalisation.
"""

from __future__ import annotations

from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

from eagle_cli.config import BackboneConfig
from eagle_cli.errors import DependencyError, InputError
from eagle_cli.model.backbones.mobilenetv2 import concat_on_first_grid, fold_batchnorm
from eagle_cli.model.backbones.weights import check_state_dict, imagenet_normalise, read_state_dict

LAYERS = {"resnet18": ("basic", (2, 2, 2, 2)), "resnet50": ("bottleneck", (3, 4, 6, 3))}
TAP_LAYER = {"s8": 2, "s16": 3}  # tap -> index of the residual stage (layer2, layer3)


class BasicBlock(nn.Module):
    expansion = 1

    def __init__(self, cin: int, width: int, stride: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(cin, width, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(width)
        self.conv2 = nn.Conv2d(width, width, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(width)
        self.downsample = _shortcut(cin, width, stride)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        return F.relu(y + (x if self.downsample is None else self.downsample(x)))


class Bottleneck(nn.Module):
    expansion = 4

    def __init__(self, cin: int, width: int, stride: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(cin, width, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(width)
        self.conv2 = nn.Conv2d(width, width, 3, stride, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(width)
        self.conv3 = nn.Conv2d(width, width * 4, 1, bias=False)
        self.bn3 = nn.BatchNorm2d(width * 4)
        self.downsample = _shortcut(cin, width * 4, stride)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.relu(self.bn1(self.conv1(x)))
        y = F.relu(self.bn2(self.conv2(y)))
        y = self.bn3(self.conv3(y))
        return F.relu(y + (x if self.downsample is None else self.downsample(x)))


def _shortcut(cin: int, cout: int, stride: int) -> nn.Sequential | None:
    if stride == 1 and cin == cout:
        return None
    return nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))


class ResNet(nn.Module):
    """torchvision-named ResNet; `stages(x)` yields the outputs of layer1 .. layer4."""

    def __init__(self, name: str) -> None:
        super().__init__()
        kind, counts = LAYERS[name]
        block = BasicBlock if kind == "basic" else Bottleneck
        self.conv1 = nn.Conv2d(3, 64, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(64)
        cin = 64
        for i, (n, width) in enumerate(zip(counts, (64, 128, 256, 512), strict=True)):
            blocks = []
            for j in range(n):
                blocks.append(block(cin, width, 2 if (j == 0 and i > 0) else 1))
                cin = width * block.expansion
            setattr(self, f"layer{i + 1}", nn.Sequential(*blocks))
        self.fc = nn.Linear(cin, 1000)
        self.channels = {i + 1: w * block.expansion for i, w in enumerate((64, 128, 256, 512))}

    def stem(self, x: torch.Tensor) -> torch.Tensor:
        return F.max_pool2d(F.relu(self.bn1(self.conv1(x))), 3, 2, 1)


def load_resnet(name: str, weights: str | Path | None) -> ResNet:
    """`name` (resnet18 | resnet50) with the local torchvision-format state dict `weights`."""
    if weights is None:
        raise DependencyError(
            f"backbone {name} needs its weights: pass --weights PATH to a torchvision-format ImageNet "
            f"state dict ({name}-*.pth from torchvision's model zoo); or use --backbone mobilenetv2, "
            "which is installed"
        )
    path = Path(weights)
    if not path.is_file():
        raise DependencyError(f"{path}: {name} weights not found (expected a torchvision {name} state dict)")
    sd = read_state_dict(path, f"torchvision {name} state dict")
    model = ResNet(name)
    check_state_dict(model, sd, str(path), f"torchvision {name}")
    model.load_state_dict(sd, strict=True)
    return model.eval()


class ResNetBackbone:
    """api.Backbone: (B, 3, S, S) RGB in [0, 1] -> layer2 / layer3 / both on the stride-8 grid."""

    def __init__(self, cfg: BackboneConfig, model: ResNet | None = None) -> None:
        taps = [t for t in cfg.resnet_taps.split("+") if t]
        if not taps or any(t not in TAP_LAYER for t in taps):
            raise InputError(f"backbone.resnet_taps={cfg.resnet_taps!r}: expected s8, s16 or s8+s16")
        self.taps = sorted(set(taps), key=TAP_LAYER.get)
        self.name = cfg.name
        self.device = torch.device(cfg.device)
        net = model if model is not None else load_resnet(cfg.name, cfg.weights)
        self.depth = max(TAP_LAYER[t] for t in self.taps)
        for i in range(self.depth + 1, 5):
            setattr(net, f"layer{i}", nn.Sequential())  # never run
        net.fc = nn.Identity()
        fold_batchnorm(net)  # folds the shortcut BNs (Sequential); the blocks' own BNs run as they are
        self.net = net.eval().to(self.device)
        for p in self.net.parameters():
            p.requires_grad_(False)
        self.stride = 8 if "s8" in self.taps else 16
        self.channels = sum(net.channels[TAP_LAYER[t]] for t in self.taps)

    @torch.no_grad()
    def __call__(self, images: torch.Tensor) -> torch.Tensor:
        x = self.net.stem(imagenet_normalise(images, self.device, 16))
        outs = {}
        for i in range(1, self.depth + 1):
            x = getattr(self.net, f"layer{i}")(x)
            outs[i] = x
        return concat_on_first_grid([outs[TAP_LAYER[t]] for t in self.taps])
