"""The checkpoint file of EAGLE's learned parts (`learned.EagleWeights`): its format, reading and writing.

Checkpoint file (torch, read with ``weights_only=True``): a dict with ``format`` = FORMAT_NAME,
``format_version`` (3: with the feature adapter, what training writes by default; 2: the residual fusion and
W without it; 1: the direct form), ``backbone``
{name, taps, channels}, ``config`` (the full EagleConfig that trained it), ``state_dict``, and, for
training runs, ``train`` (iteration, optimiser state). A newer format version or a backbone other than
the one configured fails with an InputError naming the file.

The shipped model is DEFAULT_CHECKPOINT (`fusion.checkpoint=default`), in this package's `weights/`.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any

import torch

from eagle_cli.config import EagleConfig
from eagle_cli.errors import InputError
from eagle_cli.model.learned import EagleWeights

FORMAT_NAME = "eagle-vq-checkpoint"
# 3: + the feature adapter (an older eagle-vq must refuse it, not misread it); 2: residual fusion and W;
# 1: the direct form; all still read
FORMAT_VERSION = 3
DEFAULT_CHECKPOINT = Path(__file__).parent / "weights" / "eagle_default.pt"


def backbone_signature(cfg: EagleConfig) -> dict[str, Any]:
    """What a checkpoint's features must come from: backbone name and, for MobileNetV2, its taps."""
    b = cfg.backbone
    return {"name": b.name, "taps": b.mobilenet_taps if b.name == "mobilenetv2" else None}


def checkpoint_payload(weights: EagleWeights, cfg: EagleConfig, train: dict[str, Any] | None = None) -> dict:
    """The checkpoint dict of `weights` trained under `cfg` (format version from the weights' form: 3 with
    the feature adapter, 2 residual, 1 direct), with `train` (iteration, optimiser state) when given."""
    out: dict[str, Any] = {
        "format": FORMAT_NAME,
        "format_version": 3 if weights.adapter is not None else 2 if weights.residual else 1,
        "backbone": backbone_signature(cfg),
        "config": cfg.model_dump(mode="json"),
        "state_dict": {k: v.detach().clone() for k, v in weights.state_dict().items()},
    }
    if train is not None:
        out["train"] = train
    return out


def save_checkpoint(path: Path, payload: dict) -> None:
    """Atomic write: a temp file in the same folder, then rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(payload, tmp)
    tmp.replace(path)


def read_checkpoint(path: str | Path) -> dict:
    """Read and check a checkpoint's envelope (not yet its backbone). InputError naming the file."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: checkpoint not found (expected a file written by `eagle train`)")
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises many types here
        raise InputError(f"{path}: cannot read as a torch checkpoint ({type(exc).__name__}: {exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT_NAME:
        found = type(data).__name__ if not isinstance(data, dict) else f"format={data.get('format')!r}"
        raise InputError(
            f"{path}: not an eagle-vq checkpoint (expected format={FORMAT_NAME!r}, found {found})"
        )
    version = data.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise InputError(
            f"{path}: checkpoint format_version {version!r} is newer than this eagle-vq reads "
            f"({FORMAT_VERSION}); upgrade eagle-vq"
        )
    for key in ("backbone", "config", "state_dict"):
        if key not in data:
            raise InputError(f"{path}: checkpoint lacks its {key!r} entry")
    sd = data["state_dict"]
    if not isinstance(sd, dict) or not all(isinstance(k, str) and isinstance(v, torch.Tensor)
                                           for k, v in sd.items()):
        found = type(sd).__name__ if not isinstance(sd, dict) else "a dict with entries that are not tensors"
        raise InputError(
            f"{path}: checkpoint entry 'state_dict': expected a dict of parameter name -> tensor, "
            f"found {found}"
        )
    return data


def check_backbone(path: str | Path, data: dict, cfg: EagleConfig) -> None:
    """InputError naming `path` when the checkpoint `data` was trained on another backbone than `cfg`'s."""
    want = backbone_signature(cfg)
    have = data["backbone"]
    if have != want:
        raise InputError(
            f"{path}: checkpoint was trained on backbone {have} but the config asks for {want}; "
            "pass --backbone/--set backbone.* to match it, or --checkpoint none for the weight-free model"
        )


def load_weights(path: str | Path, cfg: EagleConfig) -> EagleWeights:
    """The checkpoint's EagleWeights for `cfg` (backbone and label_dim checked)."""
    data = read_checkpoint(path)
    check_backbone(path, data, cfg)
    sd = data["state_dict"]
    adapter, inner = sd.get("adapter.weight"), sd.get("adapter.inner")
    weights = EagleWeights(
        cfg,
        residual=data["format_version"] >= 2,
        adapter_channels=int(adapter.shape[0]) if isinstance(adapter, torch.Tensor) else 0,
        adapter_hidden=int(inner.shape[0]) if isinstance(inner, torch.Tensor) else 0,
    )
    try:
        weights.load_state_dict(data["state_dict"])
    except RuntimeError as exc:
        raise InputError(
            f"{path}: checkpoint does not fit amm.label_dim={cfg.amm.label_dim} ({exc})"
        ) from None
    return weights.eval()


def resolve_checkpoint(value: str | None) -> Path | None:
    """fusion.checkpoint -> a file: 'default' = the shipped model, None / 'none' = weight-free."""
    if value is None or value.lower() == "none":
        return None
    if value == "default":
        return DEFAULT_CHECKPOINT
    return Path(value)


def file_digest(path: Path) -> str:
    """The first 16 hex digits of the file's SHA-256 (how records and provenance name a checkpoint)."""
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]
