"""Frozen dense backbones behind `api.Backbone`: `mobilenetv2` (ImageNet, shipped in a wheel; default),
`fhog` (weight-free), torchvision ResNet-18/50 and DINOv2 ViT-S/B 14 (local files)."""

from __future__ import annotations

import torch

from eagle_cli.config import BackboneConfig
from eagle_cli.errors import DependencyError, InputError
from eagle_cli.model.features import frames_to_tensor
from eagle_cli.model.interfaces import Backbone

__all__ = ["build_backbone", "check_backbone_files", "frames_to_tensor"]


def check_backbone_files(cfg: BackboneConfig) -> None:
    """DependencyError, before any work, when the weight file `cfg` needs is not there (no model built)."""
    from pathlib import Path

    if cfg.name == "fhog":
        return
    if cfg.name == "mobilenetv2":
        from eagle_cli.model.backbones.mobilenetv2 import wheel_weights_path

        path = Path(cfg.weights) if cfg.weights else wheel_weights_path()
    elif cfg.weights is None:
        raise DependencyError(
            f"backbone {cfg.name} needs its weights: pass --weights PATH to a local checkpoint (see "
            "docs/weights.md); or use --backbone mobilenetv2, which is installed"
        )
    else:
        path = Path(cfg.weights)
    if not path.is_file():
        raise DependencyError(f"--weights {path}: file not found (weights of backbone {cfg.name})")


def build_backbone(cfg: BackboneConfig) -> Backbone:
    """The backbone named by `cfg.name`, on `cfg.device`."""
    if cfg.device.startswith("cuda") and not torch.cuda.is_available():
        raise DependencyError(f"--device {cfg.device}: CUDA is not available in this torch build")
    if cfg.name == "mobilenetv2":
        from eagle_cli.model.backbones.mobilenetv2 import MobileNetV2Backbone

        return MobileNetV2Backbone(cfg)
    if cfg.name in ("resnet18", "resnet50"):
        from eagle_cli.model.backbones.resnet import ResNetBackbone

        return ResNetBackbone(cfg)
    if cfg.name == "fhog":
        from eagle_cli.model.backbones.fhog import FHOGBackbone

        return FHOGBackbone(cfg)
    if cfg.name in ("dinov2_vits14", "dinov2_vitb14"):
        from eagle_cli.model.backbones.dinov2 import DinoV2Backbone

        return DinoV2Backbone(cfg)
    raise InputError(
        f"unknown backbone {cfg.name!r} (expected mobilenetv2, fhog, resnet18, resnet50, dinov2_vits14 or "
        "dinov2_vitb14)"
    )
