"""AMM: appearance-aware meta-learning memory (the segmentation branch's target model A_sigma).

A_sigma(x) = x * sigma, sigma (D, C, K, K), learned by the steepest-descent engine
(`learners/steepest_descent.py`) on the AMM residual (`learners/residuals.py`) over the memory bank
(`memories/bank.py`): N_init iterations from zero when the bank is built from the query, N_update
iterations warm-started after each update.

Samples are square crops of a full frame's feature map around the predicted mask (paper's 1.5x
crop with the 2.25 -> 1.44 -> 1.0 fallback), cut on the cell grid at native scale and zero padded
where the square leaves the feature map, so sigma applies to whole frames unchanged. Samples of
different sizes are batched by zero-padding them to the largest one with weight 0 there.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
import torch

from eagle_cli.config import AMMConfig
from eagle_cli.model.learners.filters import apply_filter, default_padding
from eagle_cli.model.learners.residuals import AMMResidual
from eagle_cli.model.learners.steepest_descent import (
    DescentResult,
    steepest_descent,
    steepest_descent_unrolled,
)
from eagle_cli.model.memories.bank import MemoryBank, choose_sample_crop, mask_bbox, mask_centroid
from eagle_cli.model.memories.label_encoder import WeightFreeLabelEncoder, WeightFreeWeightEncoder


@dataclass
class AMMSample:
    feat: torch.Tensor  # (C, h, h) features of the square crop (zero outside the feature map)
    mask_cells: torch.Tensor  # (1, h, h) area-averaged target mask on the crop's cells
    label: torch.Tensor  # (D, h, h) P(M)
    weight: torch.Tensor  # (D | 1, h, h) W(M)
    area_ratio: float
    cell_box: tuple[int, int, int]  # (x0, y0, side) of the crop in feature cells of the frame


def crop_cells(
    feat_map: torch.Tensor, mask: np.ndarray, stride: int, square: Sequence[float]
) -> tuple[torch.Tensor, torch.Tensor, tuple[int, int, int]]:
    """Cut a pixel square out of a frame's features and mask, on the cell grid, zero padded.

    feat_map (C, H, W) cells; mask (S, S) float in [0, 1] pixels; square xyxy pixels ->
    (feat (C, n, n), mask_cells (1, n, n) area average, (x0, y0, n) in cells).
    """
    c, hc, wc = feat_map.shape
    n = int(max(2, round((square[2] - square[0]) / stride)))
    n = min(n, 2 * max(hc, wc))
    cx = 0.5 * (square[0] + square[2]) / stride
    cy = 0.5 * (square[1] + square[3]) / stride
    x0 = int(round(cx - n / 2))
    y0 = int(round(cy - n / 2))
    out = torch.zeros(c, n, n, dtype=feat_map.dtype)
    sx0, sy0 = max(0, x0), max(0, y0)
    sx1, sy1 = min(wc, x0 + n), min(hc, y0 + n)
    if sx1 > sx0 and sy1 > sy0:
        out[:, sy0 - y0 : sy1 - y0, sx0 - x0 : sx1 - x0] = feat_map[:, sy0:sy1, sx0:sx1]
    # mask: the same square in pixels, zero padded, area-averaged to cells
    side_px = n * stride
    h_px, w_px = mask.shape
    mcrop = np.zeros((side_px, side_px), np.float32)
    px0, py0 = x0 * stride, y0 * stride
    qx0, qy0 = max(0, px0), max(0, py0)
    qx1, qy1 = min(w_px, px0 + side_px), min(h_px, py0 + side_px)
    if qx1 > qx0 and qy1 > qy0:
        mcrop[qy0 - py0 : qy1 - py0, qx0 - px0 : qx1 - px0] = mask[qy0:qy1, qx0:qx1]
    mcells = cv2.resize(mcrop, (n, n), interpolation=cv2.INTER_AREA)
    return out, torch.from_numpy(mcells)[None].to(feat_map.dtype), (x0, y0, n)


def augment_query(
    frame: np.ndarray, mask: np.ndarray, cfg: AMMConfig, rng: np.random.Generator
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Augmented copies of the query frame and mask (paper: flip, random translation, blur).

    frame (S, S, 3) uint8, mask (S, S) float -> cfg.n_augment pairs cycling through
    [flip, translate, blur, translate + blur]; shifts are up to translate_frac of the box side.
    """
    box = mask_bbox(mask)
    side = 0.0 if box is None else max(box[2] - box[0], box[3] - box[1])
    out: list[tuple[np.ndarray, np.ndarray]] = []
    for i in range(cfg.n_augment):
        kind = ("flip", "translate", "blur", "translate_blur")[i % 4]
        f, m = frame, mask
        if kind == "flip":
            axis = 0 if cfg.flip == "vertical" else 1
            f, m = np.ascontiguousarray(np.flip(f, axis)), np.ascontiguousarray(np.flip(m, axis))
        if kind.startswith("translate"):
            dx, dy = rng.uniform(-1, 1, size=2) * cfg.translate_frac * side
            a = np.float32([[1, 0, dx], [0, 1, dy]])
            size = (frame.shape[1], frame.shape[0])
            f = cv2.warpAffine(f, a, size, flags=cv2.INTER_LINEAR, borderValue=0)
            m = cv2.warpAffine(m.astype(np.float32), a, size, flags=cv2.INTER_NEAREST, borderValue=0)
        if kind.endswith("blur"):
            f = cv2.GaussianBlur(f, (0, 0), cfg.blur_sigma)
        out.append((f, m.astype(np.float32)))
    return out


class AppearanceModel:
    """The AMM: memory bank, label/weight encoders and the target model sigma."""

    def __init__(self, cfg: AMMConfig, label_encoder=None, weight_encoder=None) -> None:
        self.cfg = cfg
        self.label_encoder = label_encoder or WeightFreeLabelEncoder(cfg.use_modulator)
        self.weight_encoder = weight_encoder or WeightFreeWeightEncoder(cfg.use_reweighting)
        self.bank: MemoryBank[AMMSample] = MemoryBank(cfg.capacity)
        self.sigma: torch.Tensor | None = None
        self._query: list[AMMSample] = []
        self._query_sigma: torch.Tensor | None = None
        self.fg_ref = 1.0
        self.bg_ref = 0.0
        self.last_result: DescentResult | None = None
        # training (`eagle train`): labels, weights and sigma stay in the autograd graph, the iterations
        # are unrolled, and reg_delta may be a learned 0-d tensor
        self.differentiable = False
        self.reg_delta: float | torch.Tensor = cfg.reg_delta

    # -- samples -----------------------------------------------------------------------------
    def make_sample(
        self, feat_map: torch.Tensor, mask: np.ndarray, stride: int, valid_rect: Sequence[float]
    ) -> AMMSample | None:
        """feat_map (C, H, W), mask (S, S) in [0, 1] -> a bank sample (None for an empty mask)."""
        box = mask_bbox(mask)
        centre = mask_centroid(mask)
        if box is None or centre is None:
            return None
        choice = choose_sample_crop(
            centre, box, valid_rect, self.cfg.crop_area_ratios, self.cfg.max_pad_fraction
        )
        feat, mcells, cell_box = crop_cells(feat_map, mask, stride, choice.square)
        cap = self.cfg.max_crop_cells
        if feat.shape[-1] > cap:  # rare huge masks: resample so one sample cannot blow up the batch
            feat = torch.nn.functional.interpolate(feat[None], size=(cap, cap), mode="area")[0]
            mcells = torch.nn.functional.interpolate(mcells[None], size=(cap, cap), mode="area")[0]
        with torch.set_grad_enabled(self.differentiable):
            label = self.label_encoder(mcells[None])[0].to(feat.dtype)
            weight = self.weight_encoder(mcells[None])[0].to(feat.dtype)
        return AMMSample(feat, mcells, label, weight, choice.area_ratio, cell_box)

    def _stack(self, samples: list[AMMSample]) -> AMMResidual:
        n = max(s.feat.shape[-1] for s in samples)
        c = samples[0].feat.shape[0]
        d = samples[0].label.shape[0]
        dw = samples[0].weight.shape[0]
        dtype = samples[0].feat.dtype
        feats = torch.zeros(len(samples), c, n, n, dtype=dtype)
        labels = torch.zeros(len(samples), d, n, n, dtype=dtype)
        weights = torch.zeros(len(samples), dw, n, n, dtype=dtype)
        for i, s in enumerate(samples):
            h = s.feat.shape[-1]
            feats[i, :, :h, :h] = s.feat
            labels[i, :, :h, :h] = s.label
            weights[i, :, :h, :h] = s.weight
        return AMMResidual(feats, labels, weights, self.reg_delta, self.cfg.kernel_size)

    def _descend(self, samples: list[AMMSample], x0: torch.Tensor, num_iter: int) -> torch.Tensor:
        module = self._stack(samples)
        if self.differentiable:
            return steepest_descent_unrolled(module, x0, num_iter)[-1] if num_iter > 0 else x0
        self.last_result = steepest_descent(module, x0, num_iter)
        return self.last_result.x

    # -- learning ----------------------------------------------------------------------------
    def set_query(self, samples: list[AMMSample]) -> None:
        """Build the bank from the query sample (first) and its augmented copies; learn sigma."""
        if not samples:
            raise ValueError("the AMM needs at least the query sample")
        self._query = list(samples)
        self.bank = MemoryBank(self.cfg.capacity)
        for s in samples:
            self.bank.add(s, -1, permanent=self.cfg.query_permanent)
        c = samples[0].feat.shape[0]
        d = samples[0].label.shape[0]
        k = self.cfg.kernel_size
        x0 = torch.zeros(d, c, k, k, dtype=samples[0].feat.dtype)
        self.sigma = self._descend(self.bank.samples, x0, self.cfg.n_init)
        self._query_sigma = self.sigma.clone()
        self._calibrate(samples[0])

    def _calibrate(self, query: AMMSample) -> None:
        """Reference levels of the mask channel on the query crop (target, context)."""
        with torch.no_grad():
            out = self.apply(query.feat[None])[0, 0]
        m = query.mask_cells[0]
        fg = out[m >= 0.5]
        bg = out[m < 0.5]
        self.fg_ref = float(fg.mean()) if fg.numel() else 1.0
        self.bg_ref = float(bg.mean()) if bg.numel() else 0.0
        if self.fg_ref - self.bg_ref < 1e-3:
            self.fg_ref = self.bg_ref + 1e-3

    def admit(self, sample: AMMSample, frame: int) -> None:
        if self.cfg.enabled:
            self.bank.add(sample, frame, permanent=False)

    def update(self, num_iter: int | None = None) -> None:
        """N_update warm-started iterations over the current bank."""
        if self.sigma is None or not self.cfg.enabled or len(self.bank) == 0:
            return
        n = self.cfg.n_update if num_iter is None else num_iter
        self.sigma = self._descend(self.bank.samples, self.sigma, n)
        self._calibrate(self._query[0])

    def revert(self) -> None:
        """Back to the query-only state (bank and sigma as after `set_query`)."""
        self.bank = MemoryBank(self.cfg.capacity)
        for s in self._query:
            self.bank.add(s, -1, permanent=self.cfg.query_permanent)
        if self._query_sigma is not None:
            self.sigma = self._query_sigma.clone()
            self._calibrate(self._query[0])

    # -- inference ---------------------------------------------------------------------------
    def apply(self, feats: torch.Tensor) -> torch.Tensor:
        """A_sigma(F): (B, C, H, W) -> (B, D, H, W)."""
        assert self.sigma is not None, "set_query first"
        return apply_filter(feats, self.sigma, default_padding(self.cfg.kernel_size))

    def apply_readout(self, feats: torch.Tensor) -> torch.Tensor:
        """Channel 0 of A_sigma(F) alone, (B, C, H, W) -> (B, 1, H, W): all that `foreground` reads, as
        one filter's correlation (a product over the channels: on a CPU about 3x faster than the
        convolution for the weight-free label's D = 3 channels)."""
        assert self.sigma is not None, "set_query first"
        return apply_filter(feats, self.sigma[:1], default_padding(self.cfg.kernel_size))

    def foreground(self, out: torch.Tensor) -> torch.Tensor:
        """Weight-free decoder read-out: channel 0 calibrated to the query's levels, (B, H, W) in [0, 1]."""
        return ((out[:, 0] - self.bg_ref) / (self.fg_ref - self.bg_ref)).clamp(0.0, 1.0)
