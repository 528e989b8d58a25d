"""P_theta (pseudo-label modulator) and W_theta (target re-weighting) of the AMM.

Both map a target mask on the feature grid, (N, 1, h, w) float in [0, 1] (area-averaged from
pixels, so boundary cells hold fractions), to (N, D, h, w) (W may return (N, 1, h, w)).

Weight-free defaults (no checkpoint; documented, used by default):
- `WeightFreeLabelEncoder`: D = 3 channels [mask, interior, centre-ness]:
  mask = the cell mask itself; interior = tanh(signed distance to the mask boundary / r) with r =
  a quarter of the target's mean side in cells (positive inside); centre-ness = exp(-d^2 / 2 r^2)
  of the distance d to the mask centroid. With P disabled (ablation 'w/o P') D = 1: the mask only.
  The weight-free decoder reads channel 0 (the mask).
- `WeightFreeWeightEncoder`: class balance, so a small target is not swamped by its context:
  W = sqrt(0.5 / p_fg) on the target and sqrt(0.5 / p_bg) elsewhere (p = the classes' area
  fractions, floored at 0.05, W clipped to [0.3, 3]). With W disabled (ablation 'w/o W'): W = 1.

Learned versions: `LearnedMaskEncoder`, one small conv net on the cell mask (LWL style, D =
cfg.amm.label_dim) used twice, as P (role "label") and as W (role "weight"). W is either LWL's (last conv
at weight 0, bias 1, so W starts at 1) or, in the residual form of format-2 checkpoints, the weight-free
class balance times a learned positive factor that starts at 1. They load from the fusion checkpoint
(`label_encoder.*`, `weight_encoder.*`).
"""

from __future__ import annotations

from typing import Literal

import cv2
import numpy as np
import torch
from torch import nn


def _signed_distance(mask: np.ndarray) -> np.ndarray:
    """(h, w) bool -> signed Euclidean distance (cells) to the boundary, positive inside."""
    m = mask.astype(np.uint8)
    inside = cv2.distanceTransform(m, cv2.DIST_L2, 3) if m.any() else np.zeros(m.shape, np.float32)
    outside = cv2.distanceTransform(1 - m, cv2.DIST_L2, 3) if (1 - m).any() else np.zeros(m.shape, np.float32)
    return inside - outside


class WeightFreeLabelEncoder:
    """Mask -> [mask, interior, centre-ness] (or [mask] when `use_modulator` is False)."""

    def __init__(self, use_modulator: bool = True) -> None:
        self.use_modulator = use_modulator
        self.out_channels = 3 if use_modulator else 1

    def __call__(self, mask_cells: torch.Tensor) -> torch.Tensor:
        if not self.use_modulator:
            return mask_cells.clone()
        out = torch.zeros(mask_cells.shape[0], 3, *mask_cells.shape[2:], dtype=mask_cells.dtype)
        for n in range(mask_cells.shape[0]):
            m = mask_cells[n, 0].detach().cpu().numpy().astype(np.float64)
            binary = m >= 0.5
            out[n, 0] = mask_cells[n, 0]
            if not binary.any():
                continue
            ys, xs = np.nonzero(binary)
            r = max(0.5, 0.25 * 0.5 * ((xs.max() - xs.min() + 1) + (ys.max() - ys.min() + 1)))
            sd = _signed_distance(binary)
            out[n, 1] = torch.from_numpy(np.tanh(sd / r))
            yy, xx = np.mgrid[0 : m.shape[0], 0 : m.shape[1]]
            cy, cx = np.average(ys, weights=m[ys, xs]), np.average(xs, weights=m[ys, xs])
            out[n, 2] = torch.from_numpy(np.exp(-((yy - cy) ** 2 + (xx - cx) ** 2) / (2 * r * r)))
        return out


class WeightFreeWeightEncoder:
    """Mask -> class-balance weights (N, 1, h, w), or ones when `use_reweighting` is False."""

    def __init__(
        self, use_reweighting: bool = True, floor: float = 0.05, clip: tuple[float, float] = (0.3, 3.0)
    ) -> None:
        self.use_reweighting = use_reweighting
        self.floor = floor
        self.clip = clip

    def __call__(self, mask_cells: torch.Tensor, valid: torch.Tensor | None = None) -> torch.Tensor:
        """valid (N, 1, h, w) 0/1 marks cells that belong to the sample (others get weight 0)."""
        valid = torch.ones_like(mask_cells) if valid is None else valid
        if not self.use_reweighting:
            return valid.clone()
        n_valid = valid.sum(dim=(1, 2, 3), keepdim=True).clamp(min=1.0)
        p_fg = (mask_cells * valid).sum(dim=(1, 2, 3), keepdim=True) / n_valid
        p_fg = p_fg.clamp(self.floor, 1 - self.floor)
        w = mask_cells * torch.sqrt(0.5 / p_fg) + (1 - mask_cells) * torch.sqrt(0.5 / (1 - p_fg))
        return w.clamp(*self.clip) * valid


class LearnedMaskEncoder(nn.Module):
    """Trainable P_theta or W_theta: conv3x3-ReLU-conv3x3-ReLU-conv1x1 on the cell mask, D output channels
    (parameters `net.0`, `net.2`, `net.4` in either role).

    role "label" (P): P = net(mask), PyTorch's default initialisation.
    role "weight" (W), the last conv initialised to weight 0: direct form (format 1, `residual` False):
    W = net(mask) (x valid) with bias 1 (LWL), so W starts at 1; residual form (format 2): W =
    W_wf(mask) x exp(net(mask)) with bias 0, so W starts at the weight-free class balance and learns a
    positive factor."""

    def __init__(
        self,
        out_channels: int = 16,
        hidden: int = 16,
        *,
        role: Literal["label", "weight"] = "label",
        residual: bool = False,
    ) -> None:
        super().__init__()
        if role not in ("label", "weight"):
            raise ValueError(f"role must be 'label' or 'weight', not {role!r}")
        if residual and role != "weight":
            raise ValueError("only the weight encoder has a residual form")
        self.role = role
        self.out_channels = out_channels
        self.residual = residual
        self.net = nn.Sequential(
            nn.Conv2d(1, hidden, 3, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(hidden, hidden, 3, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv2d(hidden, out_channels, 1),
        )
        if role == "weight":
            last = self.net[-1]
            assert isinstance(last, nn.Conv2d)
            nn.init.zeros_(last.weight)
            if residual:
                nn.init.zeros_(last.bias)
            else:
                nn.init.ones_(last.bias)
            self._base = WeightFreeWeightEncoder(True)

    def forward(self, mask_cells: torch.Tensor, valid: torch.Tensor | None = None) -> torch.Tensor:
        """mask_cells (N, 1, h, w) -> (N, D, h, w); `valid` (N, 1, h, w) 0/1 masks W (ignored by P)."""
        w = self.net(mask_cells)
        if self.role == "label":
            return w
        if self.residual:
            return self._base(mask_cells, valid) * torch.exp(w)
        return w if valid is None else w * valid
