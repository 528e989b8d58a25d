"""Frozen dense backbones behind `api.Backbone`: `mobilenetv2` (ImageNet, shipped in a wheel; default),
`fhog` (weight-free), torchvision ResNet-18/50 and DINOv2 ViT-S/B 14 (local files)."""

from __future__ import annotations

import torch

from eagle_cli.config import BackboneConfig
from eagle_cli.errors import DependencyError, InputError
from eagle_cli.model.api import Backbone
from eagle_cli.model.features import frames_to_tensor

__all__ = ["build_backbone", "frames_to_tensor"]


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
