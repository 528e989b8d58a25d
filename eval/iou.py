"""Temporal, spatio-temporal and per-frame IoU of one prediction per query, vectorised.

Operation order follows the official Python code (evaluation reference 2.3) so every value is the
same double: inclusive temporal IoU, signed unclipped areas, sequential volume sums, union computed
as (a + b) - inter, and 0/0 (or x/0) reported instead of returned.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from eval.tracks import Tracks, sequential_track_sums


def segment_iou(ps: np.ndarray, pe: np.ndarray, gs: np.ndarray, ge: np.ndarray) -> np.ndarray:
    """Inclusive-frame temporal IoU of segments [ps, pe] and [gs, ge] (int arrays, same shape) -> float64.

    inter = max(min(pe, ge) - max(ps, gs) + 1, 0); union = (ge - gs + 1) + (pe - ps + 1) - inter.
    An empty prediction (0, -1) gets 0.
    """
    ps, pe, gs, ge = (np.asarray(a, dtype=np.int64) for a in (ps, pe, gs, ge))
    inter = np.maximum(np.minimum(pe, ge) - np.maximum(ps, gs) + 1, 0)
    union = (ge - gs + 1) + (pe - ps + 1) - inter
    return inter / union


def _frame_keys(a: Tracks, b: Tracks) -> tuple[np.ndarray, np.ndarray]:
    """Integer keys (query, frame) comparable across the two track sets, increasing in sort order."""
    fmin = min(int(a.f.min()) if a.f.size else 0, int(b.f.min()) if b.f.size else 0)
    fmax = max(int(a.f.max()) if a.f.size else 0, int(b.f.max()) if b.f.size else 0)
    span = fmax - fmin + 1
    return a.q * span + (a.f - fmin), b.q * span + (b.f - fmin)


def _intersection(ax1, ay1, ax2, ay2, bx1, by1, bx2, by2) -> np.ndarray:
    """clip(min(x2) - max(x1), 0, inf) * clip(min(y2) - max(y1), 0, inf) (official spatial_intersection)."""
    w = np.clip(np.minimum(ax2, bx2) - np.maximum(ax1, bx1), 0, np.inf)
    h = np.clip(np.minimum(ay2, by2) - np.maximum(ay1, by1), 0, np.inf)
    return w * h


def box_iou_xyxy(a: Sequence[float], b: Sequence[float]) -> float:
    """IoU of two boxes (x1, y1, x2, y2), as the scorer computes a frame's IoU (the official clipped
    intersection, signed areas, union = (a + b) - inter); 0 where the union is not positive."""
    inter = float(_intersection(*(float(v) for v in a), *(float(v) for v in b)))
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


@dataclass
class TrackIoU:
    """Per-query results. tiou, stiou: (n,) float64; recovered: (n,) int64 GT frames with IoU >= 0.5;
    gt_frames: (n,) int64 = GT track length; stiou_zero_union, frame_zero_union: (n,) bool division by
    zero that makes the official code raise."""

    tiou: np.ndarray
    stiou: np.ndarray
    recovered: np.ndarray
    gt_frames: np.ndarray
    stiou_zero_union: np.ndarray
    frame_zero_union: np.ndarray
    first_bad_frame: np.ndarray  # (n,) int64, -1 if none


def track_ious(pred: Tracks, gt: Tracks, recovery_threshold: float = 0.5) -> TrackIoU:
    """One prediction track per query vs one GT track per query (same n)."""
    n = gt.n
    tiou = segment_iou(pred.t_start, pred.t_end, gt.t_start, gt.t_end)

    pk, gk = _frame_keys(pred, gt)
    p_last = pred.last_of_frame()
    pk_last = pk[p_last]
    p_idx_last = np.nonzero(p_last)[0]
    # stIoU: for every GT box (duplicates too) the prediction box a {fno: box} dict keeps
    pos = np.searchsorted(pk_last, gk)
    pos_c = np.minimum(pos, max(pk_last.shape[0] - 1, 0))
    found = (
        (pos < pk_last.shape[0]) & (pk_last[pos_c] == gk) if pk_last.shape[0] else np.zeros(gk.shape, bool)
    )
    inter_box = np.zeros(gk.shape[0], dtype=np.float64)
    j = p_idx_last[pos_c[found]]
    g = np.nonzero(found)[0]
    inter_box[g] = _intersection(
        pred.x1[j], pred.y1[j], pred.x2[j], pred.y2[j], gt.x1[g], gt.y1[g], gt.x2[g], gt.y2[g]
    )
    # adding 0.0 for unmatched GT boxes leaves the sequential sum unchanged
    inter = sequential_track_sums(inter_box, gt.q, gt.pos, n)
    pvol = sequential_track_sums(pred.areas(), pred.q, pred.pos, n)
    gvol = sequential_track_sums(gt.areas(), gt.q, gt.pos, n)
    union = (pvol + gvol) - inter
    st_zero = union == 0
    with np.errstate(divide="ignore", invalid="ignore"):
        stiou = inter / np.where(st_zero, 1.0, union)
    stiou[st_zero] = np.nan

    # recovery: every predicted box on a GT frame is compared with the GT box a {fno: box} dict keeps;
    # the last predicted box of the frame is the one that counts
    g_last = gt.last_of_frame()
    gk_last = gk[g_last]
    g_idx_last = np.nonzero(g_last)[0]
    gpos = np.searchsorted(gk_last, pk)
    gpos_c = np.minimum(gpos, max(gk_last.shape[0] - 1, 0))
    on_gt = (
        (gpos < gk_last.shape[0]) & (gk_last[gpos_c] == pk) if gk_last.shape[0] else np.zeros(pk.shape, bool)
    )
    pi = np.nonzero(on_gt)[0]
    gi = g_idx_last[gpos_c[on_gt]]
    f_inter = _intersection(
        gt.x1[gi], gt.y1[gi], gt.x2[gi], gt.y2[gi], pred.x1[pi], pred.y1[pi], pred.x2[pi], pred.y2[pi]
    )
    ga = (gt.x2[gi] - gt.x1[gi]) * (gt.y2[gi] - gt.y1[gi])
    pa = (pred.x2[pi] - pred.x1[pi]) * (pred.y2[pi] - pred.y1[pi])
    f_union = (ga + pa) - f_inter
    f_zero = f_union == 0
    with np.errstate(divide="ignore", invalid="ignore"):
        f_iou = f_inter / np.where(f_zero, 1.0, f_union)
    frame_zero = np.zeros(n, dtype=bool)
    first_bad = np.full(n, -1, dtype=np.int64)
    if f_zero.any():
        bad_q = pred.q[pi[f_zero]]
        frame_zero[bad_q] = True
        # first offending frame per query (for the message)
        rev = np.nonzero(f_zero)[0][::-1]
        first_bad[pred.q[pi[rev]]] = pred.f[pi[rev]]
    counted = p_last[pi] & ~f_zero & (f_iou >= recovery_threshold)
    recovered = np.bincount(pred.q[pi[counted]], minlength=n).astype(np.int64)
    return TrackIoU(tiou, stiou, recovered, gt.count.copy(), st_zero, frame_zero, first_bad)
