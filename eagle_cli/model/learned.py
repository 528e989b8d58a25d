"""EAGLE's learned parts in one module, and the checkpoint file that holds them.

`EagleWeights` groups what `eagle train` learns on top of the frozen backbone:

- `label_encoder` P and `weight_encoder` W of the AMM (`label_encoder.py`, LWL style, D = amm.label_dim);
- `fusion`: kappa (conv-bn-relu on the GLM map, 1 -> D) and the decoder D (D -> 1 logits) (`fusion.py`);
- `glm_label`: the GLM's label y(d) and spatial weight sw(d) as functions of the distance d (canonical
  cells) to the target centre, piecewise linear over `bins` bins (DiMP's distance-binned label encoders),
  initialised to the weight-free Gaussian and centre weight;
- the steepest-descent regularisations delta (AMM) and lambda (GLM), as log-parameters;
- optionally (`train.feature_adapter`) `adapter`: a residual 1x1 conv on the normalised backbone features
  that both memories read, starting at the identity.

Checkpoint file (torch, read with ``weights_only=True``): a dict with ``format`` = FORMAT_NAME,
``format_version`` (3: with the feature adapter, what training writes by default; 2: the residual fusion and
W without it; 1: the direct form), ``backbone``
{name, taps, channels}, ``config`` (the full EagleConfig that trained it), ``state_dict``, and, for
training runs, ``train`` (iteration, optimiser state). A newer format version or a backbone other than
the one configured fails with an InputError naming the file.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from eagle_cli.config import EagleConfig
from eagle_cli.errors import InputError
from eagle_cli.model.fusion import LearnedFusion
from eagle_cli.model.label_encoder import LearnedLabelEncoder, LearnedWeightEncoder

FORMAT_NAME = "eagle-vq-checkpoint"
# 3: + the feature adapter (an older eagle-vq must refuse it, not misread it); 2: residual fusion and W;
# 1: the direct form; all still read
FORMAT_VERSION = 3
DEFAULT_CHECKPOINT = Path(__file__).parent / "weights" / "eagle_default.pt"


class DistanceLabelEncoder(nn.Module):
    """d (N, 1, h, w) distance in canonical cells -> (label y, spatial weight sw), each (N, 1, h, w).

    y and sw are piecewise linear in d over knots 0, w, 2w, ... (n - 1) w (constant beyond), with
    sw = softplus(.) >= 0. Initialised to the weight-free labels: y = exp(-d^2 / 2 s^2) and sw =
    centre_weight for d <= radius, 1 beyond."""

    def __init__(
        self, bins: int, bin_width: float, sigma: float, centre_weight: float, radius: float
    ) -> None:
        super().__init__()
        self.bins = bins
        self.bin_width = bin_width
        knots = torch.arange(bins, dtype=torch.float32) * bin_width
        self.label_values = nn.Parameter(torch.exp(-(knots**2) / (2 * sigma**2)))
        target_sw = torch.where(knots <= radius, torch.tensor(float(centre_weight)), torch.tensor(1.0))
        self.weight_values = nn.Parameter(target_sw + torch.log(-torch.expm1(-target_sw)))  # softplus^-1

    def basis(self, d: torch.Tensor) -> torch.Tensor:
        """(N, 1, h, w) -> (N, bins, h, w) hat functions (a partition of unity)."""
        knots = torch.arange(self.bins, dtype=d.dtype) * self.bin_width
        dc = d.clamp(max=float(knots[-1]))
        return torch.relu(1.0 - (dc - knots[None, :, None, None]).abs() / self.bin_width)

    def forward(self, d: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        b = self.basis(d)
        y = (b * self.label_values[None, :, None, None]).sum(1, keepdim=True)
        sw = F.softplus((b * self.weight_values[None, :, None, None]).sum(1, keepdim=True))
        return y, sw


class FeatureAdapter(nn.Module):
    """(N, C, h, w) normalised backbone features -> (N, C, h, w): f + W f + b (hidden = 0), or
    f + W relu(V f + a) + b with `hidden` channels (V drawn at random, a = 0), a learned 1x1 map added to
    the features both memories read. W and b start at zero, so an untrained adapter is the identity."""

    def __init__(self, channels: int, hidden: int = 0) -> None:
        super().__init__()
        self.hidden = hidden
        if hidden > 0:
            self.inner = nn.Parameter(torch.randn(hidden, channels) / channels**0.5)
            self.inner_bias = nn.Parameter(torch.zeros(hidden))
        self.weight = nn.Parameter(torch.zeros(channels, hidden if hidden > 0 else channels))
        self.bias = nn.Parameter(torch.zeros(channels))

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        x = f
        if self.hidden > 0:
            pre = torch.einsum("dc,nchw->ndhw", self.inner, f) + self.inner_bias[None, :, None, None]
            x = torch.relu(pre)
        return f + torch.einsum("dc,nchw->ndhw", self.weight, x) + self.bias[None, :, None, None]


class EagleWeights(nn.Module):
    """Everything `eagle train` learns (see the module docstring). `adapter_channels` > 0 adds a
    FeatureAdapter over that many backbone channels (`train.feature_adapter`)."""

    def __init__(
        self, cfg: EagleConfig, residual: bool = True, adapter_channels: int = 0, adapter_hidden: int = 0
    ) -> None:
        super().__init__()
        d = cfg.amm.label_dim
        g = cfg.glm
        self.residual = residual
        self.label_encoder = LearnedLabelEncoder(d)
        self.weight_encoder = LearnedWeightEncoder(d, residual=residual)
        self.fusion = LearnedFusion(d, residual=residual)
        self.glm_label = DistanceLabelEncoder(
            bins=12,
            bin_width=0.5,
            sigma=g.label_sigma_factor * g.target_cells,
            centre_weight=g.centre_weight,
            radius=0.5 * g.snapshot_scale * g.target_cells,
        )
        self.log_reg_delta = nn.Parameter(torch.tensor(math.log(cfg.amm.reg_delta)))
        self.log_reg_lambda = nn.Parameter(torch.tensor(math.log(g.reg_lambda)))
        # a batch of one frame has no useful batch statistics: kappa's BN keeps its (identity) running
        # statistics and learns only its affine part, in training as at inference
        self.fusion.kappa[1].eval()
        self.init_like_weight_free()
        # created after the seeded initialisation above, so that the other parts start as they did
        # without it
        self.adapter = FeatureAdapter(adapter_channels, adapter_hidden) if adapter_channels > 0 else None

    def adapt(self, f: torch.Tensor) -> torch.Tensor:
        """(N, C, h, w) normalised features -> what the memories read (the adapter's output, if any)."""
        return f if self.adapter is None else self.adapter(f)

    @torch.no_grad()
    def init_like_weight_free(self, gain_amm: float = 4.0, gain_glm: float = 2.0, small: float = 0.1) -> None:
        """Start at (residual form) or near (direct form) the weight-free model, so that short CPU runs
        refine a working model. Both forms: P's channel 0 is the mask itself (what the weight-free
        read-out calibrates) and channel 1 is left to the GLM. Residual form: W and the decoder's last
        conv start at 0 (see LearnedWeightEncoder, LearnedFusion), so p is the weight-free p.
        Direct form: kappa puts relu(h / h_query) on channel 1 and the decoder starts as logit =
        gain_amm x F_N[0] + gain_glm x F_N[1] - (gain_amm + gain_glm) / 2 (both branches at half strength
        give p = 0.5). Every other weight keeps a small random value (x `small`) to break the symmetry of
        the remaining channels."""
        enc = self.label_encoder.net
        for conv in (enc[0], enc[2], enc[4]):
            conv.weight.mul_(small)
            conv.bias.mul_(small)
        for conv in (enc[0], enc[2]):
            k = conv.weight.shape[-1] // 2
            conv.weight[0].zero_()
            conv.bias[0] = 0.0
            conv.weight[0, 0, k, k] = 1.0
        enc[4].weight[:2].zero_()
        enc[4].bias[:2].zero_()
        enc[4].weight[0, 0, 0, 0] = 1.0
        if self.residual:
            return
        kappa = self.fusion.kappa[0]
        kappa.weight.zero_()
        kappa.bias.zero_()
        kappa.weight[1, 0, 1, 1] = 1.0
        dec0, dec2 = self.fusion.decoder[0], self.fusion.decoder[2]
        dec0.weight.mul_(small)
        dec0.bias.mul_(small)
        dec2.weight.mul_(small)
        for ch in (0, 1):
            dec0.weight[ch].zero_()
            dec0.bias[ch] = 0.0
            dec0.weight[ch, ch, 1, 1] = 1.0
        dec2.weight[0, 0, 1, 1] = gain_amm
        dec2.weight[0, 1, 1, 1] = gain_glm
        dec2.bias[0] = -(gain_amm + gain_glm) / 2

    def train(self, mode: bool = True) -> EagleWeights:
        super().train(mode)
        self.fusion.kappa[1].eval()
        return self

    def reg_delta(self) -> torch.Tensor:
        return self.log_reg_delta.exp()

    def reg_lambda(self) -> torch.Tensor:
        return self.log_reg_lambda.exp()


def backbone_signature(cfg: EagleConfig) -> dict[str, Any]:
    """What a checkpoint's features must come from: backbone name and, for MobileNetV2, its taps."""
    b = cfg.backbone
    return {"name": b.name, "taps": b.mobilenet_taps if b.name == "mobilenetv2" else None}


def checkpoint_payload(weights: EagleWeights, cfg: EagleConfig, train: dict[str, Any] | None = None) -> dict:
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
    return data


def check_backbone(path: str | Path, data: dict, cfg: EagleConfig) -> None:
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
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16]
