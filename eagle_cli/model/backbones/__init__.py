"""Frozen dense backbones behind `api.Backbone`: `fhog` (weight-free default) and DINOv2 ViT-S/B 14."""

from __future__ import annotations

import numpy as np
import torch

from eagle_cli.config import BackboneConfig
from eagle_cli.errors import DependencyError, InputError
from eagle_cli.model.api import Backbone


def build_backbone(cfg: BackboneConfig) -> Backbone:
    """The backbone named by `cfg.name`, on `cfg.device`."""
    if cfg.device.startswith("cuda") and not torch.cuda.is_available():
        raise DependencyError(f"--device {cfg.device}: CUDA is not available in this torch build")
    if cfg.name == "fhog":
        from eagle_cli.model.backbones.fhog import FHOGBackbone

        return FHOGBackbone(cfg)
    if cfg.name in ("dinov2_vits14", "dinov2_vitb14"):
        from eagle_cli.model.backbones.dinov2 import DinoV2Backbone

        return DinoV2Backbone(cfg)
    raise InputError(f"unknown backbone {cfg.name!r} (expected fhog, dinov2_vits14 or dinov2_vitb14)")


def frames_to_tensor(frames: np.ndarray) -> torch.Tensor:
    """(n, S, S, 3) uint8 RGB -> (n, 3, S, S) float32 in [0, 1]."""
    arr = np.ascontiguousarray(frames)
    if arr.ndim == 3:
        arr = arr[None]
    return torch.from_numpy(arr).permute(0, 3, 1, 2).float().div_(255.0)
