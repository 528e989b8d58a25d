"""The differentiable forward pass of one training episode (paper: Training).

The reference frame's mask (ground truth, not the initial-mask method) initialises both banks through the
same `EagleLocalizer.initialize` the inference uses, with the memories in differentiable mode: sigma (AMM)
and the DCF c (GLM) are unrolled steepest-descent iterates, functions of P, W, the GLM labels and the
regularisations. Then, for each later frame j:

- L_seg: the Lovasz hinge of the decoder's logits (`EagleLocalizer.step`: logit(p_wf) +
  D(A_sigma(F_j) + kappa(h_j / h_query)) in the residual form) against M_j on the feature grid (area-averaged
  mask >= 0.5; with `train.seg_level` = pixel, the default, on the pixel grid after the bilinear
  upsampling inference uses, so that the loss sees the mask and box inference will cut), the GLM map taken
  over the inference's scale pyramid (`train.fusion_pyramid`; else at the query's scale);
- L_tck: DiMP's hinge loss of every GLM iterate's scores on frame j (its target window at the target's
  canonical scale; the whole frame at the query's scale when the target is absent) against the Gaussian
  label, averaged over the iterates;
- the AMM then admits frame j with its *predicted* mask when that prediction's s_conf >= amm.admit_conf and
  takes N_update iterations (LWL trains on its own predictions); the GLM stays fixed within the episode.

L = mean_j L_seg + rho mean_j L_tck.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from eagle_cli.config import TrainConfig
from eagle_cli.model.fusion import mask_from_probability, upsample_cells_to_pixels
from eagle_cli.model.interfaces import QueryInput
from eagle_cli.model.localizer import EagleLocalizer
from eagle_cli.model.memories.bank import mask_bbox
from eagle_cli.train.data import Episode, TrainSequence
from eagle_cli.train.losses import hinge_tracking_loss, lovasz_hinge
from eagle_cli.utils.lru import TensorLRU


class FeatureStore:
    """Raw backbone features (1, C, h, w) of training frames, LRU within `max_bytes` (frozen backbone)."""

    def __init__(self, localizer: EagleLocalizer, max_bytes: int) -> None:
        self.loc = localizer
        self._store = TensorLRU(max_bytes)

    def get(self, seq: TrainSequence, i: int) -> torch.Tensor:
        key = (seq.name, int(i))
        hit = self._store.get(key)
        if hit is None:
            hit = self.loc.features(seq.frames([i]))
            self._store.put(key, hit)
        return hit


def query_of(seq: TrainSequence, ref: int) -> tuple[QueryInput, np.ndarray]:
    """The query an episode starts from: the reference frame `ref` of `seq` as the crop frame, its mask's
    box as the crop box, the whole sequence as the search window -> (QueryInput, that mask (S, S))."""
    mask = seq.mask(ref)
    box = mask_bbox(mask)
    assert box is not None, "the reference frame shows the target"
    frame = seq.frame(ref)
    q = QueryInput(
        clip_uid=seq.name,
        video_uid=seq.name,
        annotation_index=0,
        qset_id="1",
        query_frame=seq.num_frames,
        frames=seq,  # type: ignore[arg-type]
        crop_frame_number=ref,
        crop_frame=frame,
        crop_box=np.asarray(box, np.float64),
        crop_image_orig=frame,
        crop_box_orig=np.asarray(box, np.float64),
    )
    return q, mask


def pixel_logits(logits: torch.Tensor, stride: int, size: int) -> torch.Tensor:
    """(H, W) cell logits -> (size, size) logits of p upsampled to pixels as inference does it
    (`fusion.upsample_cells_to_pixels`: bilinear, cell centres on pixel centres, zeros beyond the map),
    so that logit > 0 is exactly the pixel mask at p > 0.5."""
    p = torch.sigmoid(logits)[None, None]
    up = F.interpolate(p, scale_factor=stride, mode="bilinear", align_corners=False)[0, 0]
    out = p.new_zeros((size, size))
    hh, ww = min(size, up.shape[0]), min(size, up.shape[1])
    out[:hh, :ww] = up[:hh, :ww]
    return torch.logit(out.clamp(1e-6, 1.0 - 1e-6))


def box_extent_loss(logits: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """(S, S) pixel logits, (S, S) bool mask -> 0-d: the Lovasz hinge of the column maxima against the
    mask's columns plus that of the row maxima against its rows. A column holds a predicted pixel
    exactly when its maximum logit is > 0, so the two terms are the 1-D IoUs of the predicted mask's
    extent with the target box's (x and y), the extent the inference box is cut from."""
    return lovasz_hinge(logits.max(dim=0).values, mask.any(dim=0)) + lovasz_hinge(
        logits.max(dim=1).values, mask.any(dim=1)
    )


def gaussian_of(dist: torch.Tensor, sigma: float) -> torch.Tensor:
    return torch.exp(-(dist**2) / (2 * sigma**2))


def episode_loss(
    loc: EagleLocalizer,
    episode: Episode,
    tcfg: TrainConfig,
    features: Callable[[TrainSequence, int], torch.Tensor],
) -> dict[str, torch.Tensor]:
    """{'loss', 'seg', 'tck', 'iou', 'absent_fp'} 0-d tensors of one episode (`loc` has differentiable
    weights attached; only 'loss' is meant for backward)."""
    assert loc.weights is not None and loc.differentiable
    cfg = loc.cfg
    query, mask0 = query_of(episode.sequence, episode.reference)
    st = loc.initialize(query, initial_mask=mask0)
    glm, amm = st.glm, st.amm
    stride = loc.backbone.stride
    size = episode.sequence.letterbox.size
    sigma_g = cfg.glm.label_sigma_factor * cfg.glm.target_cells
    segs, tcks, ious, absent_fp = [], [], [], []
    for seq, j in episode.later:
        feat = loc.memory_features(features(seq, j))
        m = seq.mask(j) if seq is episode.sequence else np.zeros((size, size), np.float32)
        # the fused map as inference computes it (the GLM's scale pyramid included)
        fs = loc.step(feat, scales=None if tcfg.fusion_pyramid else (1.0,))
        assert fs.logits is not None
        logits = fs.logits[0]
        if tcfg.seg_level == "pixel":
            seg_logits, gt = pixel_logits(logits, stride, size), m >= 0.5
        else:  # the feature cells, against the area-averaged mask
            h, w = feat.shape[-2:]
            seg_logits, gt = logits, cv2.resize(m, (w, h), interpolation=cv2.INTER_AREA) >= 0.5
        gt_t = torch.from_numpy(gt)
        seg = lovasz_hinge(seg_logits, gt_t)
        if tcfg.box_weight > 0 and tcfg.seg_level == "pixel":
            seg = seg + tcfg.box_weight * box_extent_loss(seg_logits, gt_t)
        segs.append(seg)
        with torch.no_grad():
            pred = (seg_logits > 0).numpy()
        if gt.any():
            ious.append(float((pred & gt).sum() / max(1, (pred | gt).sum())))
        else:
            absent_fp.append(float(pred.any()))
        sample = glm.make_sample(feat[0], m, static=False) if gt.any() else None
        if sample is not None and sample.dist is not None:
            label = gaussian_of(sample.dist, sigma_g)[None]
        else:  # target absent: the whole frame at the query's scale, against a zero label
            sample, label = None, torch.zeros(1)
        scores = glm.iterate_scores(feat, sample)  # lazily: each iterate's loss before the next's scores
        tcks.append(torch.stack([hinge_tracking_loss(h, label, tcfg.hinge_threshold) for h in scores]).mean())
        # the AMM learns from its own prediction, as at inference (GLM fixed within the episode)
        p = fs.p.detach()[0].numpy()
        out = mask_from_probability(
            upsample_cells_to_pixels(p, stride, size), cfg.fusion.mask_threshold, cfg.fusion.lam
        )
        if out.mask.any() and out.s_conf >= cfg.amm.admit_conf:
            a = amm.make_sample(feat[0], out.mask.astype(np.float32), stride, st.valid_rect)
            if a is not None:
                amm.admit(a, j)
                amm.update()
    seg = torch.stack(segs).mean()
    tck = torch.stack(tcks).mean()
    nan = torch.tensor(float("nan"))
    return {
        "loss": seg + tcfg.rho * tck,
        "seg": seg,
        "tck": tck,
        # monitoring only (not differentiated): cell-mask IoU on frames with the target, and the share of
        # frames without it where some cell was predicted
        "iou": torch.tensor(float(np.mean(ious))) if ious else nan,
        "absent_fp": torch.tensor(float(np.mean(absent_fp))) if absent_fp else nan,
    }
