"""The visual crop's backbone features matched over whole frames: a per-frame score and box.

The core of the feature-template baseline (`baselines/feature_template.py`, which is a thin user of this
module) and of EAGLE's presence curve (`fusion.presence = "query_match"`, `localizer.py`): both match the
same crop against the same raw backbone features, so the two curves are one computation.

Per query (`QueryMatcher.from_query` / `from_features`): mu = per-channel mean of the crop frame's features
(inside the letterbox's valid area); the template T is (F_crop - mu) inside the crop box's cells. Both T
and every frame's features are first resampled by one factor r <= 1 so that T's longer side spans at most
`template.feature_cells` cells (the correlation cost would otherwise grow with the square of the object's
size), then T is resampled (bilinear) to each scale of `template.scales`.
Per frame (`QueryMatcher.match`), with G = F_frame - mu, the score map at window position p is the cosine
<T, G_p> / (||T|| ||G_p||) (valid correlation, no padding); the best position and scale give the frame's
box (the crop box scaled by the template's actual resampling factor, centred on the window) and score =
clip((cos - floor) / (1 - floor), 0, 1) (`template.score_floor`); a frame no template fits scores 0 with
a NaN box. Boxes are xyxy letterboxed pixels.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
import torch.nn.functional as F

from eagle_cli.config import TemplateConfig
from eagle_cli.geometry.letterbox import Letterbox
from eagle_cli.model.features import frames_to_tensor
from eagle_cli.model.interfaces import Backbone, QueryInput

MATCH_CHUNK = 8  # frames per FFT batch in `QueryMatcher.match_resampled`


def ncc_to_score(ncc: float, floor: float) -> float:
    """NCC (or cosine) in [-1, 1] -> score in [0, 1]: clip((ncc - floor) / (1 - floor), 0, 1).

    A floor sharpens the curve for the 0.8 / 0.7 ratios of the post-processing. On the quick synth set
    (9 queries) floors 0.3 / 0.5 / 0.6 lowered tAP25 from 0.31 to 0.13 / 0.06 / 0.02, so the default is 0.
    """
    return float(np.clip((ncc - floor) / max(1.0 - floor, 1e-6), 0.0, 1.0))


def box_sums(values: torch.Tensor, h: int, w: int) -> torch.Tensor:
    """values (B, H, W) -> (B, H - h + 1, W - w + 1) float64: the sum over each h x w window (valid
    positions), from a float64 integral image, so large sums lose nothing to cancellation."""
    b, hh, ww = values.shape
    ii = torch.zeros(b, hh + 1, ww + 1, dtype=torch.float64)
    ii[:, 1:, 1:] = values.double().cumsum(1).cumsum(2)
    return ii[:, h:, w:] - ii[:, :-h, w:] - ii[:, h:, :-w] + ii[:, :-h, :-w]


def template_spectra(templates: list[torch.Tensor], grid: tuple[int, int]) -> torch.Tensor:
    """K templates (C, h_k, w_k), each fitting in `grid` (H, W) -> (H * (W // 2 + 1), C, K) complex64:
    the conjugate 2-D real FFTs of the templates zero-padded to the grid, frequency first (the layout
    `cosine_maps` multiplies in)."""
    spec = torch.stack([torch.fft.rfft2(t.float(), s=grid) for t in templates])  # (K, C, H, Wf)
    k, c = spec.shape[:2]
    return spec.conj().reshape(k, c, -1).permute(2, 1, 0).contiguous()


def cosine_maps(
    feats: torch.Tensor, templates: list[torch.Tensor], spectra: torch.Tensor | None = None
) -> list[torch.Tensor]:
    """feats (B, C, H, W), K templates (C, h_k, w_k) no larger than (H, W) -> K maps (B, H - h_k + 1,
    W - w_k + 1) float32: the cosine of template k with each window of each frame (valid positions; 0 where
    the window or the template has no energy). `spectra`: `template_spectra(templates, (H, W))`, when the
    caller keeps it across batches.

    The correlations <T_k, G_p> are one product per frequency of the frames' and the templates' FFTs:
    the windows lie inside the frame, so the circular correlation never wraps there. Per frame that is
    one FFT of the C-channel map for all K templates, in place of K correlations of C channels each,
    which a CPU convolution with one output channel does slowly (5-10x faster at 112 x 112 cells). The
    window energies ||G_p||^2 are box sums of the per-cell energy (float64 integral image). On real
    MobileNetV2 features the cosines are within 4e-7 of a float64 computation, as close as the float32
    direct correlation."""
    b, c, hh, ww = feats.shape
    if spectra is None:
        spectra = template_spectra(templates, (hh, ww))
    fg = torch.fft.rfft2(feats.float())  # (B, C, H, Wf)
    wf = fg.shape[-1]
    prod = torch.bmm(fg.reshape(b, c, -1).permute(2, 0, 1).contiguous(), spectra)  # (H Wf, B, K)
    num = torch.fft.irfft2(prod.permute(1, 2, 0).reshape(b, len(templates), hh, wf), s=(hh, ww))
    energy = (feats * feats).sum(1)  # (B, H, W)
    out = []
    for k, t in enumerate(templates):
        h, w = t.shape[-2:]
        den = box_sums(energy, h, w).clamp(min=0).sqrt() * torch.linalg.vector_norm(t.double())
        nk = num[:, k, : hh - h + 1, : ww - w + 1]
        cos = torch.where(den > 1e-12, nk / den.clamp(min=1e-12), torch.zeros_like(nk))
        out.append(cos.clamp(-1.0, 1.0).float())  # rounding must not leave [-1, 1]
    return out


@dataclass
class QueryMatcher:
    """One query's templates, matched against frames' raw backbone features (`match`)."""

    mu: torch.Tensor  # (C,) per-channel mean of the crop frame's valid area, subtracted everywhere
    r: float  # the feature resampling factor (<= 1) of frames and templates
    templates: list[tuple[torch.Tensor, float]]  # [(template (C, h, w) on the resampled grid, its factor
    #   relative to the crop box)], one per scale of template.scales
    crop_wh: tuple[float, float]  # (w, h) of the crop box, letterboxed pixels
    stride: int  # letterboxed pixels per native feature cell
    score_floor: float
    # the templates' spectra on the frames' grid (`template_spectra`), made on first use (the templates
    # never change after construction: a self-template is a QueryMatcher of its own)
    _spectra: dict[tuple[int, int], torch.Tensor] = field(default_factory=dict, repr=False, compare=False)

    @classmethod
    @torch.no_grad()
    def from_query(cls, backbone: Backbone, query: QueryInput, template_cfg: TemplateConfig) -> QueryMatcher:
        """The matcher of `query`: the crop frame (S, S, 3) through `backbone` alone (a batch of one),
        then `from_features`."""
        f0 = backbone(frames_to_tensor(query.crop_frame[None])).float().cpu()[0]
        return cls.from_features(f0, query.frames.letterbox, query.crop_box, backbone.stride, template_cfg)

    @classmethod
    @torch.no_grad()
    def from_features(
        cls,
        crop_feats: torch.Tensor,
        letterbox: Letterbox,
        crop_box: np.ndarray,
        stride: int,
        template_cfg: TemplateConfig,
    ) -> QueryMatcher:
        """crop_feats (C, G, G) raw features of the crop frame, its letterbox (the valid area the mean is
        taken over), crop_box (4,) xyxy letterboxed pixels, stride (pixels per cell) -> the matcher."""
        st = stride
        f0 = crop_feats
        lb = letterbox
        grid = f0.shape[-1]
        ys = slice(int(lb.pad_y // st), int(np.ceil((lb.pad_y + lb.new_h) / st)))
        xs = slice(int(lb.pad_x // st), int(np.ceil((lb.pad_x + lb.new_w) / st)))
        mu = f0[:, ys, xs].mean(dim=(-2, -1))
        x1, y1, x2, y2 = (float(v) / st for v in crop_box)
        c0, r0 = int(np.clip(np.floor(x1), 0, grid - 1)), int(np.clip(np.floor(y1), 0, grid - 1))
        c1, r1 = int(np.clip(np.ceil(x2), c0 + 1, grid)), int(np.clip(np.ceil(y2), r0 + 1, grid))
        base = (f0 - mu[:, None, None])[:, r0:r1, c0:c1]
        r = min(1.0, template_cfg.feature_cells / max(base.shape[1:]))
        if r < 1.0:
            h0, w0 = base.shape[1:]
            base = F.interpolate(base[None], size=(max(1, round(h0 * r)), max(1, round(w0 * r))),
                                 mode="bilinear", align_corners=False, antialias=True)[0]
            r_y, r_x = base.shape[1] / h0, base.shape[2] / w0
        else:
            r_y = r_x = 1.0
        grid = max(1, round(grid * r))
        temps = []
        for sc in template_cfg.scales:
            h = int(np.clip(round(base.shape[1] * sc), 1, grid))
            w = int(np.clip(round(base.shape[2] * sc), 1, grid))
            t = base if (h, w) == base.shape[1:] else F.interpolate(
                base[None], size=(h, w), mode="bilinear", align_corners=False
            )[0]
            temps.append((t, 0.5 * (h / base.shape[1] + w / base.shape[2])))
        bw = float(crop_box[2] - crop_box[0])
        bh = float(crop_box[3] - crop_box[1])
        return cls(mu, 0.5 * (r_y + r_x), temps, (bw, bh), int(stride), float(template_cfg.score_floor))

    @torch.no_grad()
    def resample(self, raw_feats: torch.Tensor) -> tuple[torch.Tensor, float]:
        """raw_feats (B, C, H, W) -> (the centred features resampled by r (B, C, h, w), letterboxed pixels
        per cell of that grid)."""
        feats = raw_feats - self.mu[None, :, None, None]
        native = feats.shape[3]
        if self.r < 1.0:
            size = (max(1, round(feats.shape[2] * self.r)), max(1, round(native * self.r)))
            feats = F.interpolate(feats, size=size, mode="bilinear", align_corners=False, antialias=True)
        return feats, self.stride * native / feats.shape[3]

    @torch.no_grad()
    def match_resampled(self, feats: torch.Tensor, st: float) -> tuple[np.ndarray, np.ndarray]:
        """`resample`'s output -> (scores (B,) float64 in [0, 1], boxes (B, 4) float64 xyxy letterboxed
        pixels, NaN rows where no template fits). Per frame the best window over all scales; a tie keeps
        the earlier scale, and within a map the first position in row-major order."""
        bw, bh = self.crop_wh
        n = feats.shape[0]
        scores = np.zeros(n)
        boxes = np.full((n, 4), np.nan)
        grid = (int(feats.shape[2]), int(feats.shape[3]))
        fit = [(t, f) for t, f in self.templates if t.shape[1] <= grid[0] and t.shape[2] <= grid[1]]
        if not fit or n == 0:
            return scores, boxes
        if grid not in self._spectra:  # one grid per clip: the frames' resampled size
            self._spectra = {grid: template_spectra([t for t, _ in fit], grid)}
        best = np.full(n, -np.inf)
        for lo in range(0, n, MATCH_CHUNK):  # bounds the memory of a batch's spectra
            hi = min(n, lo + MATCH_CHUNK)
            maps = cosine_maps(feats[lo:hi], [t for t, _ in fit], self._spectra[grid])
            for (t, factor), cos in zip(fit, maps, strict=True):
                v, arg = cos.flatten(1).max(dim=1)
                for j in range(hi - lo):
                    if float(v[j]) > best[lo + j]:
                        iy, ix = divmod(int(arg[j]), cos.shape[-1])
                        cx, cy = (ix + t.shape[2] / 2) * st, (iy + t.shape[1] / 2) * st
                        w, h = bw * factor, bh * factor
                        best[lo + j] = float(v[j])
                        boxes[lo + j] = [cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2]
        for k in range(n):
            scores[k] = ncc_to_score(best[k], self.score_floor) if np.isfinite(best[k]) else 0.0
        return scores, boxes

    def match(self, raw_feats: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
        """raw_feats (B, C, H, W) raw backbone features of B frames (as `ClipFeatures.get` serves them) ->
        (scores (B,) float64 in [0, 1], boxes (B, 4) float64 xyxy letterboxed pixels, NaN where none)."""
        return self.match_resampled(*self.resample(raw_feats))


def pick_confident_frames(scores: np.ndarray, boxes: np.ndarray, k: int, gap: int) -> list[int]:
    """scores (n,), boxes (n, 4) (NaN rows: no box) -> up to k indices, best score first, each with a
    finite box and more than `gap` indices away from every earlier pick (ties: the lower index first)."""
    picks: list[int] = []
    for i in np.argsort(-np.asarray(scores, dtype=np.float64), kind="stable"):
        if len(picks) == k:
            break
        if np.all(np.isfinite(boxes[i])) and all(abs(int(i) - j) > gap for j in picks):
            picks.append(int(i))
    return picks


def self_template_presence(base: np.ndarray, extra: list[np.ndarray]) -> np.ndarray:
    """The crop's curve (n,) and the curves (n,) of the templates cut from the query's own frames -> their
    mean (n,): one confident frame matched by mistake moves the curve by 1 / (1 + len(extra)) at most."""
    return (np.asarray(base, dtype=np.float64) + np.sum(extra, axis=0)) / (1 + len(extra)) if extra else base
