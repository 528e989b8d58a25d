"""Dual-branch fusion F_N = A_sigma(F) + kappa(H_J), the decoder D, the mask, its box and s_conf.

Weight-free default (no checkpoint): on the native cell grid,

    p = (1 - w) * a + w * kappa(j)

with a = the AMM mask channel calibrated to the query's own levels (context -> 0, target -> 1),
j = the GLM response calibrated to the query's own peak, and the weight-free kappa = a max filter
over the GLM's estimated target extent (the DCF response is a Gaussian bump at the centre; the
max filter spreads it over the target so that it can vote for the whole object). With the
default w = 0.5 and mask threshold 0.5 a cell needs support from both branches (a strong AMM
response far from any GLM response stays at <= 0.5). p is upsampled to pixels (bilinear, cell
centres on pixel centres) and thresholded to the mask.

Learned fusion (trained by `eagle train`, part of `learned.EagleWeights`): kappa = conv3x3-BN-ReLU
(1 -> D) on the GLM map h / h_query (the raw response relative to the query's own peak), decoder =
conv3x3-ReLU-conv3x3 (D -> 1) logits on A_sigma(F) + kappa(H_J), p = sigmoid. In the residual form
(what `eagle train` writes now) the decoder's logits are added to logit(p_wf), the weight-free p above:
training starts from the weight-free model and learns where to correct it.

Box: the bounding rectangle of the mask component holding a peak of p (with
`fusion.merge_glm_box`, also every component overlapping the GLM's target box: centred on the GLM
peak, side = the estimated target size). The mask threshold is cfg.fusion.mask_threshold, lowered to
relative_threshold x the peak's p when that is smaller and the peak >= min_peak (so a weak yet clear
detection still yields a box while its s_conf stays low). s_conf = mean p inside the mask; P_av =
s_conf, P_lambda = mean of the mask's p above lambda, P_max = max. With an empty mask (max p <
min_peak): s_conf = P_av = P_max = max p, P_lambda = 0, box and centre NaN.

Candidates (`fusion.candidates` = N > 1): the N strongest local maxima of p (`candidate_peaks`) each
give a mask at their own level (`peak_yx`); the tracker keeps the one its ranking score likes best.
Why: with the weight-free parts the strongest peak of p lies on the target in about half of the
frames that show it, one of the five strongest in about 60 %; the verification against the query
crop picks among them, and the mask at the candidate's own level is tighter than one cut at the
frame's global maximum.

Optional size priors (off by default; `fusion.window_factor`, `fusion.spread_factor`), given the
expected target size (query box / GLM scale): the mask is cut to a window of window_factor x that
size around the peak of p, and s_conf is multiplied by min(1, spread_factor x expected area /
thresholded area), so a map that answers everywhere (target gone, background lit up) scores low.
With them on, s_conf = P_av x that gate (P_av itself stays the mean).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

# p_wf is clamped to [eps, 1 - eps] before its logit: far below any mask threshold or min_peak
RESIDUAL_EPS = 1e-4


def max_filter(cell_map: torch.Tensor, k: int) -> torch.Tensor:
    """(H, W) map -> (H, W): the max over the k x k window centred on each cell (for an even k the window
    reaches k // 2 cells back and k // 2 - 1 on), cells outside the map ignored: F.max_pool2d with stride 1
    and padding k // 2, cut to (H, W). On a CPU map without autograd this is OpenCV's dilation, the same
    values (a max is exact) at a hundredth of the cost of the pooling op on one small map."""
    if cell_map.requires_grad or cell_map.device.type != "cpu" or cell_map.dtype not in (torch.float32,
                                                                                         torch.float64):
        h, w = cell_map.shape
        return F.max_pool2d(cell_map[None, None], k, stride=1, padding=k // 2)[0, 0, :h, :w]
    arr = np.ascontiguousarray(cell_map.detach().numpy())
    out = cv2.dilate(arr, np.ones((k, k), np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=-np.inf)
    return torch.from_numpy(out.reshape(arr.shape))


def weight_free_fusion(
    amm_fg: torch.Tensor,
    glm_score: torch.Tensor,
    size_cells: torch.Tensor,
    mode: str = "product",
    glm_weight: float = 0.5,
) -> torch.Tensor:
    """amm_fg (B, H, W), glm_score (B, H, W) in [0, 1], size_cells (B,) -> p (B, H, W) in [0, 1]."""
    out = torch.empty_like(amm_fg)
    for i in range(amm_fg.shape[0]):
        k = int(2 * round(0.5 * float(size_cells[i])) + 1)
        k = max(1, min(k, 2 * max(amm_fg.shape[-2:]) - 1))
        spread = max_filter(glm_score[i], k)[: amm_fg.shape[-2], : amm_fg.shape[-1]]
        if mode == "product":
            out[i] = amm_fg[i] * spread
        else:
            out[i] = (1.0 - glm_weight) * amm_fg[i] + glm_weight * spread
    return out.clamp(0.0, 1.0)


class LearnedFusion(nn.Module):
    """kappa (conv-bn-relu, 1 -> D) + decoder (D -> 1 logits).

    Direct form (format-1 checkpoints): logits = D(A_sigma(F) + kappa(H)), as the paper writes it.
    Residual form (format 2): logits = logit(p_wf) + D(A_sigma(F) + kappa(H)) with D's last conv at 0, so
    the untrained model is the weight-free fusion p_wf and training learns a correction to it."""

    def __init__(self, channels: int, hidden: int = 16, residual: bool = False) -> None:
        super().__init__()
        self.residual = residual
        self.kappa = nn.Sequential(nn.Conv2d(1, channels, 3, padding=1), nn.BatchNorm2d(channels), nn.ReLU())
        self.decoder = nn.Sequential(
            nn.Conv2d(channels, hidden, 3, padding=1), nn.ReLU(), nn.Conv2d(hidden, 1, 3, padding=1)
        )
        if residual:
            nn.init.zeros_(self.decoder[2].weight)
            nn.init.zeros_(self.decoder[2].bias)

    def logits(
        self, amm_out: torch.Tensor, glm_map: torch.Tensor, base_p: torch.Tensor | None = None
    ) -> torch.Tensor:
        """amm_out (B, D, H, W), glm_map (B, H, W), base_p (B, H, W) the weight-free p (residual form)
        -> segmentation logits (B, H, W)."""
        out = self.decoder(amm_out + self.kappa(glm_map[:, None]))[:, 0]
        if self.residual:
            if base_p is None:
                raise ValueError("the residual fusion needs the weight-free p")
            out = out + torch.logit(base_p.clamp(RESIDUAL_EPS, 1.0 - RESIDUAL_EPS))
        return out

    def forward(
        self, amm_out: torch.Tensor, glm_map: torch.Tensor, base_p: torch.Tensor | None = None
    ) -> torch.Tensor:
        """-> p (B, H, W) in (0, 1)."""
        return torch.sigmoid(self.logits(amm_out, glm_map, base_p))


def upsample_cells_to_pixels(p_cells: np.ndarray, stride: int, size: int) -> np.ndarray:
    """(H, W) cell map -> (size, size) pixel map; cell centres land on pixel centres (bilinear)."""
    h, w = p_cells.shape
    up = cv2.resize(p_cells.astype(np.float32), (w * stride, h * stride), interpolation=cv2.INTER_LINEAR)
    out = np.zeros((size, size), np.float32)
    hh, ww = min(size, up.shape[0]), min(size, up.shape[1])
    out[:hh, :ww] = up[:hh, :ww]
    return out


@dataclass
class FrameOutput:
    mask: np.ndarray  # (S, S) bool
    box: np.ndarray  # (4,) xyxy letterboxed, NaN if none
    center: np.ndarray  # (2,) mask centroid (x, y), NaN if none
    s_conf: float
    p_av: float
    p_lambda: float
    p_max: float


def candidate_peaks(p_cells: np.ndarray, k: int, nms: int = 5, min_value: float = 0.0) -> np.ndarray:
    """(H, W) cell map -> (n, 2) int cells (row, col) of its n <= k strongest local maxima, strongest
    first: cells equal to the max over their nms x nms neighbourhood and above min_value (ties in a
    flat top all count; the caller's components merge them)."""
    local = max_filter(torch.from_numpy(np.ascontiguousarray(p_cells, dtype=np.float32)), nms).numpy()
    ys, xs = np.nonzero((p_cells >= local) & (p_cells > min_value))
    order = np.argsort(-p_cells[ys, xs], kind="stable")[:k]
    return np.stack([ys[order], xs[order]], axis=1).astype(np.int64)


def mask_from_probability(
    prob: np.ndarray,
    threshold: float,
    lam: float,
    glm_box: np.ndarray | None = None,
    relative: float = 0.0,
    min_peak: float = 0.0,
    expected_wh: np.ndarray | None = None,
    window_factor: float = 0.0,
    spread_factor: float = 0.0,
    peak_yx: tuple[int, int] | None = None,
) -> FrameOutput:
    """prob (S, S) in [0, 1] -> mask (selected components), box, centroid and the probability stats.

    The mask is prob > t with t = threshold, lowered to relative * (reference peak) when that is
    smaller and the peak >= min_peak (so a weak but clear peak still gives a box; its low
    probabilities keep s_conf low). relative = 0 disables the adaptive part. The reference peak is
    max(prob), or prob at pixel `peak_yx` (row, col) when given: then the mask is the component
    holding that pixel (a candidate detection other than the strongest one).
    """
    pmax_all = float(prob.max()) if prob.size else 0.0
    pmax = pmax_all if peak_yx is None else float(prob[peak_yx])
    if relative > 0 and pmax >= min_peak:
        threshold = min(threshold, relative * pmax)
    binary = (prob > threshold).astype(np.uint8)
    spread_gate = 1.0
    if expected_wh is not None and np.all(np.isfinite(expected_wh)) and binary.any():
        exp_area = max(1.0, float(expected_wh[0] * expected_wh[1]))
        if spread_factor > 0:
            # a mask spread far beyond the query's expected size is not a detection (background
            # answering everywhere): scale s_conf down by the excess of the thresholded area
            spread_gate = min(1.0, spread_factor * exp_area / float(binary.sum()))
        if window_factor > 0:
            # keep the mask inside a window of window_factor x the expected size around the peak (the
            # candidate's own peak when given)
            iy, ix = divmod(int(np.argmax(prob)), prob.shape[1]) if peak_yx is None else peak_yx
            hw, hh = 0.5 * window_factor * expected_wh[0], 0.5 * window_factor * expected_wh[1]
            x0, x1 = max(0, int(ix + 0.5 - hw)), int(np.ceil(ix + 0.5 + hw))
            y0, y1 = max(0, int(iy + 0.5 - hh)), int(np.ceil(iy + 0.5 + hh))
            win = np.zeros_like(binary)
            win[y0:y1, x0:x1] = 1
            binary &= win
    nan2, nan4 = np.full(2, np.nan), np.full(4, np.nan)
    rows, cols = np.flatnonzero(binary.any(axis=1)), np.flatnonzero(binary.any(axis=0))
    if rows.size == 0:
        return FrameOutput(np.zeros(prob.shape, bool), nan4, nan2, pmax_all, pmax_all, 0.0, pmax_all)
    # components never leave the box of the foreground pixels: label only that part of the frame (the
    # same components at a fraction of the cost; their numbering does not matter, only which are kept)
    r0, r1, c0, c1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
    sub, sub_prob = binary[r0:r1, c0:c1], prob[r0:r1, c0:c1]
    n, labels, stats, _ = cv2.connectedComponentsWithStats(sub, connectivity=8)
    if peak_yx is not None and binary[peak_yx]:
        peak_label = labels[peak_yx[0] - r0, peak_yx[1] - c0]
    else:
        peak_label = labels.flat[int(np.argmax(np.where(sub > 0, sub_prob, -1.0)))]
    keep = {int(peak_label)}
    if glm_box is not None and np.all(np.isfinite(glm_box)):
        x1, y1, x2, y2 = glm_box
        for lab in range(1, n):
            bx, by, bw, bh = stats[lab, :4]
            bx, by = bx + c0, by + r0
            if bx < x2 and bx + bw > x1 and by < y2 and by + bh > y1:
                keep.add(lab)
    sub_mask = np.isin(labels, sorted(keep))
    mask = np.zeros(prob.shape, bool)
    mask[r0:r1, c0:c1] = sub_mask
    ys, xs = np.nonzero(sub_mask)
    vals = sub_prob[ys, xs]
    ys, xs = ys + r0, xs + c0
    box = np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], dtype=np.float64)
    w = vals.astype(np.float64)
    center = np.array([np.average(xs + 0.5, weights=w), np.average(ys + 0.5, weights=w)])
    above = vals[vals > lam]
    p_av = float(vals.mean())
    p_lam = float(above.mean()) if above.size else 0.0
    s_conf = p_av * spread_gate
    return FrameOutput(mask, box, center, s_conf, p_av, p_lam, float(vals.max()))
