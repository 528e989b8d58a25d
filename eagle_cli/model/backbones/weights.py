"""Reading local backbone checkpoints: state-dict unwrapping, exact key/shape checks, ImageNet constants."""

from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from eagle_cli.errors import InputError, Problem

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


def imagenet_normalise(images: torch.Tensor, device: torch.device, multiple: int) -> torch.Tensor:
    """(B, 3, S, S) RGB in [0, 1] -> ImageNet-normalised float32 on `device`; ValueError unless 4-D RGB with
    sides that are multiples of `multiple` (the network's total stride)."""
    if images.ndim != 4 or images.shape[1] != 3:
        raise ValueError(f"expected (B, 3, S, S) images, got {tuple(images.shape)}")
    if images.shape[-1] % multiple or images.shape[-2] % multiple:
        raise ValueError(f"image side {tuple(images.shape[-2:])} is not a multiple of {multiple}")
    mean = torch.tensor(IMAGENET_MEAN, device=device).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD, device=device).view(1, 3, 1, 1)
    return (images.to(device, torch.float32) - mean) / std


def unwrap_state_dict(obj: object) -> dict[str, torch.Tensor] | None:
    """A bare state dict of tensors, or one wrapped as {'model' | 'state_dict' | 'teacher': sd}."""
    if isinstance(obj, dict) and obj and all(isinstance(v, torch.Tensor) for v in obj.values()):
        return obj  # type: ignore[return-value]
    if isinstance(obj, dict):
        for key in ("model", "state_dict", "teacher"):
            inner = obj.get(key)
            if isinstance(inner, dict):
                sd = unwrap_state_dict(inner)
                if sd is not None:
                    return sd
    return None


def read_state_dict(path: Path, expected: str) -> dict[str, torch.Tensor]:
    """torch.load(weights_only=True) of `path` -> its state dict; InputError naming `expected` otherwise."""
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises many types for a bad file
        raise InputError(f"{path}: cannot read as a torch checkpoint ({type(exc).__name__}: {exc})") from None
    sd = unwrap_state_dict(obj)
    if sd is None:
        raise InputError(f"{path}: expected a state dict of tensors ({expected}), found {type(obj).__name__}")
    return sd


def check_state_dict(model: nn.Module, sd: dict[str, torch.Tensor], source: str, layout: str) -> None:
    """InputError listing every missing, unexpected and shape-mismatched key of `sd` against `model`."""
    expected = model.state_dict()
    problems: list[Problem] = []
    for k in sorted(set(expected) - set(sd)):
        problems.append(Problem(source, k, f"tensor {tuple(expected[k].shape)}", "missing key"))
    for k in sorted(set(sd) - set(expected)):
        found = f"unexpected key {tuple(sd[k].shape)}"
        problems.append(Problem(source, k, f"no such key in {layout}", found))
    for k in sorted(set(sd) & set(expected)):
        if tuple(sd[k].shape) != tuple(expected[k].shape):
            found = f"shape {tuple(sd[k].shape)}"
            problems.append(Problem(source, k, f"shape {tuple(expected[k].shape)}", found))
    if problems:
        raise InputError(
            f"{source}: not a {layout} checkpoint ({len(problems)} key problem(s))",
            problems,
        )
