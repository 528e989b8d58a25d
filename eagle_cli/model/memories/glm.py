"""GLM: geometry-aware localisation memory (the tracking branch's correlation filter c).

The DCF c (1, C, k, k), k = cfg.filter_size (DiMP: 4), is learned by the shared steepest-descent
engine on the hinge/mask residual (`residuals.GLMResidual`) over O_GLM.

Scale: a DCF is scale specific, and the search is global (whole letterboxed frames), so the GLM
works on feature maps resampled by a per-query factor r_q that makes the query target span
`target_cells` cells (as the target roughly fills DiMP's 4x4 filter). A sample is a whole frame's
feature map resampled so that *its* target has that canonical size; at inference the frame's
features are resampled by r_q * rho for rho in `scales` (a small pyramid) and the best-scoring
scale gives the response map and a target-size estimate (size = query size / rho).

Sample labels on the filter's output grid: G = Gaussian at the mask centroid with sigma =
label_sigma_factor * target_cells; S = the target mask (area averaged, values in [0, 1]); sw_G =
centre_weight inside the target box scaled isotropically by snapshot_scale (1.5), 1 elsewhere.
O_GLM keeps the query (and its augmented copies) as static snapshots and confident results as
dynamic snapshots in FIFO order. Update rule (paper): if more than history_fail_ratio of the
frames seen since the last reset failed to give a high response, re-learn from the static
snapshots only; otherwise update on the bank including the newest dynamic snapshot.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from eagle_cli.config import GLMConfig
from eagle_cli.model.learners.filters import (
    apply_filter,
    correlate_taps,
    default_padding,
    filter_output_offset,
    tap_maps,
    tap_maps_channels_last,
)
from eagle_cli.model.learners.residuals import GLMResidual
from eagle_cli.model.learners.steepest_descent import (
    DescentResult,
    steepest_descent,
    steepest_descent_unrolled,
)
from eagle_cli.model.memories.bank import MemoryBank, mask_bbox, mask_centroid
from eagle_cli.model.resample import resample_bilinear, resample_bilinear_hwc

MIN_FACTOR, MAX_FACTOR = 0.15, 3.0


@dataclass
class GLMSample:
    feat: torch.Tensor  # (C, h, w) frame features at the canonical scale
    label: torch.Tensor  # (1, ho, wo) Gaussian G on the output grid
    mask: torch.Tensor  # (1, ho, wo) S
    spatial_weight: torch.Tensor  # (1, ho, wo) sw_G
    static: bool
    dist: torch.Tensor | None = None  # (1, ho, wo) distance (canonical cells) to the target centre


@dataclass
class GLMResponse:
    """Per frame of a batch: calibrated map on the native cell grid and the best scale."""

    score: torch.Tensor  # (B, H, W) calibrated response in [0, 1] on native cells
    raw: torch.Tensor  # (B, H, W) raw response h on native cells
    raw_peak: torch.Tensor  # (B,) raw peak h at the best scale
    peak: torch.Tensor  # (B,) calibrated peak
    scale: torch.Tensor  # (B,) best rho
    size_cells: torch.Tensor  # (B,) estimated target side (native cells) = query side / rho


def target_size_cells(box: np.ndarray, stride: int) -> float:
    """Geometric-mean side of a pixel box, in feature cells."""
    return math.sqrt(max(1.0, (box[2] - box[0])) * max(1.0, (box[3] - box[1]))) / stride


def rms_cell_norm(feat: torch.Tensor) -> torch.Tensor:
    """(B, C, H, W) -> (B,): the root mean square over cells of the per-cell feature norm."""
    return (feat * feat).sum(1).mean(dim=(-2, -1)).sqrt()


def resampled_size(shape: tuple[int, ...], factor: float) -> tuple[int, int]:
    """(.., H, W) -> (h, w) = the sides times `factor`, rounded, at least 4 cells."""
    return max(4, int(round(shape[-2] * factor))), max(4, int(round(shape[-1] * factor)))


def banded_resample_applies(feat: torch.Tensor, factor: float) -> bool:
    """Whether `feat` is shrunk by `resample_bilinear`'s banded products: antialiased shrinking on the
    CPU, outside autograd (PyTorch's CPU kernel for it is scalar code, about 2x slower here)."""
    return factor < 1 and feat.device.type == "cpu" and not feat.requires_grad


def resample_features(
    feat: torch.Tensor, factor: float, rms_in: torch.Tensor | None = None
) -> tuple[torch.Tensor, float, float]:
    """(B, C, H, W) -> (B, C, h, w) with h = round(H * factor); returns the exact per-axis factors.
    `rms_in`: `rms_cell_norm(feat)` when the caller already has it (one per frame, for all scales)."""
    h, w = resampled_size(feat.shape, factor)
    if (h, w) == tuple(feat.shape[-2:]):
        return feat, 1.0, 1.0
    if banded_resample_applies(feat, factor):
        out = resample_bilinear(feat, (h, w), antialias=True)
    else:
        out = F.interpolate(feat, size=(h, w), mode="bilinear", align_corners=False, antialias=factor < 1)
    # keep the RMS cell norm: smoothing by the resampling must not bias the scale selection
    rms_in = rms_cell_norm(feat) if rms_in is None else rms_in
    rms_out = rms_cell_norm(out).clamp(min=1e-8)
    out = out * (rms_in / rms_out)[:, None, None, None]
    return out, h / feat.shape[-2], w / feat.shape[-1]


def output_grid_coords(n_out: int, kernel: int, padding: int) -> np.ndarray:
    """Continuous input-cell coordinate of each output index of the filter."""
    return np.arange(n_out) + filter_output_offset(kernel, padding)


def cells_to_output_grid(
    cell_map: np.ndarray, n_out: tuple[int, int], kernel: int, padding: int
) -> np.ndarray:
    """(h, w) map on cells -> (ho, wo) values at the output-grid positions (bilinear, 0 outside)."""
    ys = output_grid_coords(n_out[0], kernel, padding) - 0.5  # cell-index coordinates
    xs = output_grid_coords(n_out[1], kernel, padding) - 0.5
    mx, my = np.meshgrid(xs.astype(np.float32), ys.astype(np.float32))
    return cv2.remap(cell_map.astype(np.float32), mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)


class LocalisationModel:
    """The GLM: bank of snapshots, the DCF c, the scale pyramid and the response calibration."""

    def __init__(self, cfg: GLMConfig, stride: int, label_encoder=None) -> None:
        self.cfg = cfg
        # learned y(d), sw(d) (`learned.DistanceLabelEncoder`); None = weight-free Gaussian / centre weight
        self.label_encoder = label_encoder
        # training: unrolled iterations in the autograd graph (`iterate_scores` reads them), learned
        # reg_lambda
        self.differentiable = False
        # learned weights were trained through the unrolled steps, which never backtrack: inference with
        # them takes the same steps (False); the weight-free GLM keeps the monotone guard
        self.monotone = True
        self.reg_lambda: float | torch.Tensor = cfg.reg_lambda
        self._iterates: list[torch.Tensor] = []  # the last learning call's unrolled filters (differentiable)
        self.stride = stride
        self.k = cfg.filter_size
        self.p = default_padding(cfg.filter_size)
        self.bank: MemoryBank[GLMSample] = MemoryBank(cfg.capacity)
        self.c: torch.Tensor | None = None
        self._query: list[GLMSample] = []
        self._query_c: torch.Tensor | None = None
        self.query_size = 1.0  # query target side in native cells
        self.query_factor = 1.0
        self.h_ref = 1.0
        self.history: list[bool] = []
        self.last_result: DescentResult | None = None
        self.used_static_only = False

    # -- samples -----------------------------------------------------------------------------
    def factor_for(self, size_cells: float) -> float:
        hi = min(MAX_FACTOR, self.cfg.max_factor)
        return float(np.clip(self.cfg.target_cells / max(size_cells, 1e-3), MIN_FACTOR, hi))

    def make_sample(self, feat_map: torch.Tensor, mask: np.ndarray, static: bool) -> GLMSample | None:
        """feat_map (C, H, W) native cells, mask (S, S) pixels in [0, 1] -> snapshot (None if empty)."""
        box = mask_bbox(mask)
        centre = mask_centroid(mask)
        if box is None or centre is None:
            return None
        size = target_size_cells(box, self.stride)
        full, fy, fx = resample_features(feat_map[None], self.factor_for(size))
        # the window of sample_cells x sample_cells canonical cells around the target, cut to the
        # frame: beyond it the features are zero, so h = 0 there (but for filter windows overlapping
        # the frame edge by one cell) and those cells add only a constant to the loss; leaving them
        # out saves most of the update cost
        n = int(self.cfg.sample_cells)
        cx_full, cy_full = centre[0] / self.stride * fx, centre[1] / self.stride * fy
        hf, wf = full.shape[-2:]
        x0, y0 = int(round(cx_full - n / 2)), int(round(cy_full - n / 2))
        x0, y0, x1, y1 = max(0, x0), max(0, y0), min(wf, x0 + n), min(hf, y0 + n)
        if x1 <= x0 or y1 <= y0:
            return None
        feat = full[0, :, y0:y1, x0:x1].contiguous()
        h, w = y1 - y0, x1 - x0
        ho, wo = h + 2 * self.p - self.k + 1, w + 2 * self.p - self.k + 1
        ys = output_grid_coords(ho, self.k, self.p)[:, None]
        xs = output_grid_coords(wo, self.k, self.p)[None, :]
        cx, cy = cx_full - x0, cy_full - y0
        sigma = self.cfg.label_sigma_factor * self.cfg.target_cells
        g = np.exp(-((xs - cx) ** 2 + (ys - cy) ** 2) / (2 * sigma**2))
        s_full = cv2.resize(mask.astype(np.float32), (wf, hf), interpolation=cv2.INTER_AREA)
        s = cells_to_output_grid(s_full[y0:y1, x0:x1], (ho, wo), self.k, self.p)
        half_w = 0.5 * self.cfg.snapshot_scale * (box[2] - box[0]) / self.stride * fx
        half_h = 0.5 * self.cfg.snapshot_scale * (box[3] - box[1]) / self.stride * fy
        inside = (np.abs(xs - cx) <= half_w) & (np.abs(ys - cy) <= half_h)
        sw = np.where(inside, self.cfg.centre_weight, 1.0)
        t = lambda a: torch.from_numpy(np.asarray(a, np.float32))[None].to(feat.dtype)  # noqa: E731
        dist = t(np.sqrt((xs - cx) ** 2 + (ys - cy) ** 2))
        g_t, sw_t = t(g), t(sw)
        if self.label_encoder is not None:
            with torch.set_grad_enabled(self.differentiable):
                g_t, sw_t = (v[0] for v in self.label_encoder(dist[None]))
        return GLMSample(feat, g_t, t(s), sw_t, static, dist)

    def _residual(self, samples: list[GLMSample]) -> GLMResidual:
        h = max(s.feat.shape[-2] for s in samples)
        w = max(s.feat.shape[-1] for s in samples)
        ho, wo = h + 2 * self.p - self.k + 1, w + 2 * self.p - self.k + 1
        dtype = samples[0].feat.dtype
        n, c = len(samples), samples[0].feat.shape[0]
        feats = torch.zeros(n, c, h, w, dtype=dtype)
        labels = torch.zeros(n, 1, ho, wo, dtype=dtype)
        masks = torch.zeros(n, 1, ho, wo, dtype=dtype)
        sws = torch.zeros(n, 1, ho, wo, dtype=dtype)  # weight 0 on batch padding
        for i, s in enumerate(samples):
            fh, fw = s.feat.shape[-2:]
            lh, lw = s.label.shape[-2:]
            feats[i, :, :fh, :fw] = s.feat
            labels[i, :, :lh, :lw] = s.label
            masks[i, :, :lh, :lw] = s.mask
            sws[i, :, :lh, :lw] = s.spatial_weight
        return GLMResidual(feats, labels, masks, sws, self.reg_lambda, self.k)

    def _descend(self, samples: list[GLMSample], x0: torch.Tensor, num_iter: int) -> torch.Tensor:
        module = self._residual(samples)
        if self.differentiable:
            self._iterates = steepest_descent_unrolled(module, x0, num_iter)
            return self._iterates[-1] if self._iterates else x0
        self.last_result = steepest_descent(module, x0, num_iter, monotone=self.monotone)
        return self.last_result.x

    # -- learning ----------------------------------------------------------------------------
    def set_query(self, samples: list[GLMSample], query_size_cells: float) -> None:
        if not samples:
            raise ValueError("the GLM needs at least the query snapshot")
        self._query = list(samples)
        self.query_size = query_size_cells
        self.query_factor = self.factor_for(query_size_cells)
        self.bank = MemoryBank(self.cfg.capacity)
        for s in samples:
            self.bank.add(s, -1, permanent=self.cfg.static_permanent)
        c0 = torch.zeros(1, samples[0].feat.shape[0], self.k, self.k, dtype=samples[0].feat.dtype)
        self.c = self._descend(self.bank.samples, c0, self.cfg.n_init)
        self._query_c = self.c.clone()
        self._calibrate()
        self.history = []

    def _calibrate(self) -> None:
        """Reference level: median peak of the current filter over the query snapshot and its copies."""
        assert self.c is not None
        with torch.no_grad():
            peaks = torch.stack([apply_filter(q.feat[None], self.c, self.p).max() for q in self._query])
        self.h_ref = max(1e-3, float(peaks.median()))

    def record(self, calibrated_peak: float) -> None:
        self.history.append(calibrated_peak >= self.cfg.high_response)

    def fail_ratio(self) -> float:
        return 1.0 - float(np.mean(self.history)) if self.history else 0.0

    def admit(self, sample: GLMSample, frame: int) -> None:
        if self.cfg.enabled:
            self.bank.add(sample, frame, permanent=False)

    def update(self, num_iter: int | None = None) -> None:
        """The 60%-history rule: static snapshots only when responses mostly failed, else the bank."""
        if self.c is None or not self.cfg.enabled:
            return
        n = self.cfg.n_update if num_iter is None else num_iter
        self.used_static_only = self.fail_ratio() > self.cfg.history_fail_ratio
        samples = [s for s in self.bank.samples if s.static] if self.used_static_only else self.bank.samples
        if not samples:
            samples = self.bank.samples
        self.c = self._descend(samples, self.c, n)
        self._calibrate()

    def revert(self) -> None:
        self.bank = MemoryBank(self.cfg.capacity)
        for s in self._query:
            self.bank.add(s, -1, permanent=self.cfg.static_permanent)
        if self._query_c is not None:
            self.c = self._query_c.clone()
            self._calibrate()
        self.history = []

    # -- training ----------------------------------------------------------------------------
    def iterate_scores(self, feats: torch.Tensor, sample: GLMSample | None = None) -> Iterator[torch.Tensor]:
        """Training (`differentiable`): the raw scores (1, 1, ho, wo) of every unrolled steepest-descent
        iterate of the last learning call (`set_query` / `update`), in order, on one frame: on `sample`'s
        window at its target's canonical scale (`make_sample`), or, without a sample (target absent), on
        the whole frame `feats` (1, C, H, W, native cells) resampled by the query's factor. Lazily: each
        iterate's scores are computed when taken, so a caller that reduces them one by one builds the
        autograd graph in that order. Empty when the GLM is not differentiable (no steps are kept)."""
        if not self._iterates:
            return
        x = sample.feat[None] if sample is not None else resample_features(feats, self.query_factor)[0]
        for c in self._iterates:
            yield apply_filter(x, c, self.p)

    # -- inference ---------------------------------------------------------------------------
    def calibrate(self, h: torch.Tensor) -> torch.Tensor:
        floor = self.cfg.response_floor
        return ((h / self.h_ref - floor) / (1.0 - floor)).clamp(0.0, 1.0)

    def _response_channels_last(
        self, feats: torch.Tensor, factor: float, rms_in: torch.Tensor
    ) -> tuple[torch.Tensor, float, float]:
        """feats (B, C, H, W) -> (h (B, 1, ho, wo), fy, fx): `apply_filter` of `resample_features(feats,
        factor, rms_in)` with the filter c, computed on the channels-last map the banded resampling
        leaves: its RMS norm and the tap product then read the channels contiguously, and the norm's
        scale is applied to the one response map instead of the C resampled channels."""
        hs, ws = resampled_size(feats.shape, factor)
        fr = resample_bilinear_hwc(feats, (hs, ws), antialias=True)  # (B, h, w, C)
        rms_out = rms_cell_norm(fr.permute(0, 3, 1, 2)).clamp(min=1e-8)  # a view: no copy
        h = correlate_taps(tap_maps_channels_last(fr, self.c), self.k, self.p)
        return h * (rms_in / rms_out)[:, None, None, None], hs / feats.shape[-2], ws / feats.shape[-1]

    def respond(self, feats: torch.Tensor, scales: tuple[float, ...] | None = None) -> GLMResponse:
        """feats (B, C, H, W) native cells -> best-scale response per frame, on the native grid
        (`scales` overrides cfg.scales; training uses (1.0,))."""
        assert self.c is not None, "set_query first"
        b, _, hn, wn = feats.shape
        maps, peaks, rhos = [], [], []
        done: dict[float, tuple[torch.Tensor, torch.Tensor]] = {}
        # 'taps': resample the filter's k x k tap maps instead of the C feature channels
        taps = self.cfg.response_norm == "taps"
        src = tap_maps(feats, self.c) if taps else feats
        rms_in = rms_cell_norm(src)
        off = filter_output_offset(self.k, self.p)
        for rho in self.cfg.scales if scales is None else scales:
            # cap the map size (small targets): the response is then computed slightly coarser
            factor = min(self.query_factor * rho, max(self.cfg.max_factor, self.query_factor))
            rhos.append(factor / self.query_factor)
            if factor not in done:  # capped scales share one factor: the same map, computed once
                # (B, 1, ho, wo)
                if not taps and banded_resample_applies(src, factor):
                    h, fy, fx = self._response_channels_last(src, factor, rms_in)
                else:
                    fr, fy, fx = resample_features(src, factor, rms_in)
                    h = correlate_taps(fr, self.k, self.p) if taps else apply_filter(fr, self.c, self.p)
                ho, wo = h.shape[-2:]
                # native cell centres -> output indices of the resampled map
                iy = (torch.arange(hn, dtype=feats.dtype) + 0.5) * fy - off
                ix = (torch.arange(wn, dtype=feats.dtype) + 0.5) * fx - off
                gy = 2 * iy / max(ho - 1, 1) - 1
                gx = 2 * ix / max(wo - 1, 1) - 1
                grid = torch.stack(torch.meshgrid(gy, gx, indexing="ij")[::-1], dim=-1)
                native = F.grid_sample(h, grid[None].expand(b, -1, -1, -1), align_corners=True)[:, 0]
                done[factor] = (native, h.flatten(1).max(dim=1).values)
            maps.append(done[factor][0])
            peaks.append(done[factor][1])
        all_maps = torch.stack(maps, 1)  # (B, nS, H, W)
        all_peaks = torch.stack(peaks, 1)  # (B, nS)
        best = all_peaks.argmax(dim=1)
        raw = all_maps[torch.arange(b), best]
        raw_peak = all_peaks[torch.arange(b), best]
        rho = torch.tensor(rhos, dtype=feats.dtype)[best]
        return GLMResponse(
            score=self.calibrate(raw),
            raw=raw,
            raw_peak=raw_peak,
            peak=self.calibrate(raw_peak),
            scale=rho,
            size_cells=self.query_size / rho,
        )
