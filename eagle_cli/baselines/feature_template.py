"""`--method template --backbone NAME`: the template baseline on the same backbone features as EAGLE.

What EAGLE adds (memories, fusion, verification) is measured against this: the visual crop's features,
matched by cosine correlation against every processed frame's features, multi-scale, with no memory.

Per query: mu = per-channel mean of the crop frame's features (inside the letterbox's valid area); the
template T is (F_crop - mu) inside the crop box's cells. Both T and every frame's features are first
resampled by one factor r <= 1 so that T's longer side spans at most `template.feature_cells` cells (the
correlation cost would otherwise grow with the square of the object's size), then T is resampled
(bilinear) to each scale of `cfg.template.scales`.
Per frame, with G = F_frame - mu, the score map at window position p is the cosine
<T, G_p> / (||T|| ||G_p||) (valid correlation, no padding); the best position and scale give the frame's
box (the crop box scaled by the template's actual resampling factor, centred on the window) and score =
clip((cos - floor) / (1 - floor), 0, 1) (`template.score_floor`). Features come from the per-clip store,
so queries of one clip share them. Boxes are xyxy letterboxed pixels; timings are CPU seconds.
"""

from __future__ import annotations

import time

import numpy as np
import torch
import torch.nn.functional as F

from eagle_cli.baselines.template import box_only_result, ncc_to_score
from eagle_cli.config import EagleConfig
from eagle_cli.model.features import ClipFeatures, aligned_batches, frames_to_tensor
from eagle_cli.model.interfaces import Backbone, LocalizationResult, ProgressFn, QueryInput


def cosine_map(feat: torch.Tensor, template: torch.Tensor) -> torch.Tensor:
    """feat (C, H, W), template (C, h, w) -> (H - h + 1, W - w + 1) cosine of the template with each
    window of feat (0 where the window or the template has no energy)."""
    num = F.conv2d(feat[None], template[None])[0, 0]
    energy = F.conv2d((feat * feat).sum(0)[None, None], torch.ones(1, 1, *template.shape[-2:]))[0, 0]
    den = torch.sqrt(energy.clamp(min=0)) * torch.linalg.vector_norm(template)
    return torch.where(den > 1e-12, num / den.clamp(min=1e-12), torch.zeros_like(num))


class FeatureTemplateLocalizer:
    """api.Localizer: multi-scale cosine template matching on backbone features."""

    def __init__(self, cfg: EagleConfig, backbone: Backbone | None = None) -> None:
        self.cfg = cfg
        if backbone is None:
            from eagle_cli.model.backbones import build_backbone

            backbone = build_backbone(cfg.backbone)
        self.backbone = backbone
        mb = cfg.runner.feature_cache_mb
        self.clip_features = ClipFeatures(backbone, cfg.schedule.batch_frames, mb * 2**20)

    @torch.no_grad()
    def templates(self, query: QueryInput) -> tuple[torch.Tensor, float, list[tuple[torch.Tensor, float]]]:
        """(mu (C,), the feature resampling factor r, [(template (C, h, w) on the resampled grid, its
        resampling factor relative to the crop box)])."""
        st = self.backbone.stride
        f0 = self.backbone(frames_to_tensor(query.crop_frame[None])).float().cpu()[0]
        lb = query.frames.letterbox
        grid = f0.shape[-1]
        ys = slice(int(lb.pad_y // st), int(np.ceil((lb.pad_y + lb.new_h) / st)))
        xs = slice(int(lb.pad_x // st), int(np.ceil((lb.pad_x + lb.new_w) / st)))
        mu = f0[:, ys, xs].mean(dim=(-2, -1))
        x1, y1, x2, y2 = (float(v) / st for v in query.crop_box)
        c0, r0 = int(np.clip(np.floor(x1), 0, grid - 1)), int(np.clip(np.floor(y1), 0, grid - 1))
        c1, r1 = int(np.clip(np.ceil(x2), c0 + 1, grid)), int(np.clip(np.ceil(y2), r0 + 1, grid))
        base = (f0 - mu[:, None, None])[:, r0:r1, c0:c1]
        r = min(1.0, self.cfg.template.feature_cells / max(base.shape[1:]))
        if r < 1.0:
            h0, w0 = base.shape[1:]
            base = F.interpolate(base[None], size=(max(1, round(h0 * r)), max(1, round(w0 * r))),
                                 mode="bilinear", align_corners=False, antialias=True)[0]
            r_y, r_x = base.shape[1] / h0, base.shape[2] / w0
        else:
            r_y = r_x = 1.0
        grid = max(1, round(grid * r))
        out = []
        for sc in self.cfg.template.scales:
            h = int(np.clip(round(base.shape[1] * sc), 1, grid))
            w = int(np.clip(round(base.shape[2] * sc), 1, grid))
            t = base if (h, w) == base.shape[1:] else F.interpolate(
                base[None], size=(h, w), mode="bilinear", align_corners=False
            )[0]
            out.append((t, 0.5 * (h / base.shape[1] + w / base.shape[2])))
        return mu, 0.5 * (r_y + r_x), out

    def localize(self, query: QueryInput, progress: ProgressFn | None = None) -> LocalizationResult:
        t0 = time.process_time()
        mu, r, temps = self.templates(query)
        bw = float(query.crop_box[2] - query.crop_box[0])
        bh = float(query.crop_box[3] - query.crop_box[1])
        n = max(0, min(int(query.query_frame), int(query.frames.num_frames)))
        scores = np.zeros(n)
        boxes = np.full((n, 4), np.nan)
        timings = {"template_init": time.process_time() - t0, "backbone": 0.0, "match": 0.0}
        for idx in aligned_batches(list(range(n)), self.clip_features.block):
            t1 = time.process_time()
            feats = self.clip_features.get(query.frames, idx) - mu[None, :, None, None]
            native = feats.shape[3]
            if r < 1.0:
                size = (max(1, round(feats.shape[2] * r)), max(1, round(native * r)))
                feats = F.interpolate(feats, size=size, mode="bilinear", align_corners=False, antialias=True)
            st = self.backbone.stride * native / feats.shape[3]  # pixels per cell of the resampled grid
            timings["backbone"] += time.process_time() - t1
            t1 = time.process_time()
            for k, i in enumerate(idx):
                best, box = -np.inf, np.full(4, np.nan)
                for t, factor in temps:
                    if t.shape[1] > feats.shape[2] or t.shape[2] > feats.shape[3]:
                        continue
                    cos = cosine_map(feats[k], t)
                    v = float(cos.max())
                    if v > best:
                        iy, ix = divmod(int(torch.argmax(cos)), cos.shape[-1])
                        cx, cy = (ix + t.shape[2] / 2) * st, (iy + t.shape[1] / 2) * st
                        w, h = bw * factor, bh * factor
                        best, box = v, np.array([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2])
                scores[i] = ncc_to_score(best, self.cfg.template.score_floor) if np.isfinite(best) else 0.0
                boxes[i] = box
            timings["match"] += time.process_time() - t1
            if progress is not None:
                progress(len(idx))
        return box_only_result(scores, boxes, timings)
