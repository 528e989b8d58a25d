"""Frozen dense backbones behind `api.Backbone`: `mobilenetv2` (ImageNet, shipped in a wheel; default),
`fhog` (weight-free), torchvision ResNet-18/50 and DINOv2 ViT-S/B 14 (local files)."""

from __future__ import annotations

import torch

from eagle_cli.config import BackboneConfig, EagleConfig
from eagle_cli.errors import DependencyError, InputError
from eagle_cli.model.features import frames_to_tensor
from eagle_cli.model.interfaces import Backbone

__all__ = ["build_backbone", "check_backbone_files", "frames_to_tensor", "presence_extra_taps"]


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


def presence_extra_taps(cfg: EagleConfig) -> str | None:
    """The MobileNetV2 taps EAGLE's presence curve reads as the backbone's second output ("extra"), or None
    when it reads the main features: presence off, `fusion.presence_taps` "backbone" or the same set as
    `backbone.mobilenet_taps`, another backbone, or the template baseline."""
    fc = cfg.fusion
    if cfg.method != "eagle" or fc.presence != "query_match" or cfg.backbone.name != "mobilenetv2":
        return None
    if fc.presence_taps == "backbone":
        return None
    same = set(fc.presence_taps.split("+")) == set(cfg.backbone.mobilenet_taps.split("+"))
    return None if same else fc.presence_taps


def build_backbone(cfg: BackboneConfig, extra_taps: str | None = None) -> Backbone:
    """The backbone named by `cfg.name`, on `cfg.device`; `extra_taps` (mobilenetv2 only, see
    `presence_extra_taps`): a second tap set served from the same trunk pass."""
    if cfg.device.startswith("cuda") and not torch.cuda.is_available():
        raise DependencyError(f"--device {cfg.device}: CUDA is not available in this torch build")
    if extra_taps is not None and cfg.name != "mobilenetv2":
        raise InputError(f"extra taps {extra_taps!r} need backbone mobilenetv2, not {cfg.name!r}")
    if cfg.name == "mobilenetv2":
        from eagle_cli.model.backbones.mobilenetv2 import MobileNetV2Backbone

        return MobileNetV2Backbone(cfg, extra_taps=extra_taps)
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
