"""Fast path of VQ2D scoring for well-formed files: a typed msgspec decode of only the fields the scorer
reads (eval.vq2d_decode), every track gathered in one pass into flat columns, then the vectorised scoring
of eval.vq2d. It gives the full report (per-query arrays for --per-query, --bootstrap, `eagle compare`);
the CLI's metrics-only run first tries eval.vq2d_pure, which needs no numpy, and comes here when that
path does not take the files.

The path covers the common case only: position matching (the official one), a prediction for every
valid GT query set, nothing the reference path (eval.vq2d.evaluate_vq2d) would warn or fail about, and
the value types the reference's own fast check accepts (box frames JSON integers, coordinates and scores
JSON numbers, all finite). Whenever a file leaves that case, score_files returns None and the caller runs
the reference path on the parsed dicts, which owns every message and warning; on the common case both give
the same report, bit for bit (tests/test_eval_vq2d_fast.py). The Query records it returns carry no GT or
prediction dicts (gt=None, pred=None): the report builder, which reads them, uses the reference path.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import chain
from operator import attrgetter
from typing import Any

import numpy as np

from eval.tracks import tracks_from_rows
from eval.vq2d import AREA_RANGE_ALL, VQ2DPerQuery, VQ2DReport, score_tracks
from eval.vq2d_decode import GT, Pred, decode, pair
from eval.vq2d_match import Query, qset_path

__all__ = ["LazyQueries", "decode", "score_files"]  # decode: re-exported for callers of this module

_GT_BOX = attrgetter("frame_number", "x", "y", "width", "height")
_PRED_BOX = attrgetter("fno", "x1", "y1", "x2", "y2")


def _columns(boxes: list, counts: list[int], getter: Any) -> tuple[np.ndarray, np.ndarray] | None:
    """Boxes of all tracks (flat, track after track) -> ((M, 5) float64 values, (M,) float64 query index),
    converted as np.array(list, float64) converts the reference's flat lists; None if a value is not finite
    (or too large for a double)."""
    m = len(boxes)
    try:
        vals = np.fromiter(chain.from_iterable(map(getter, boxes)), np.float64, 5 * m).reshape(m, 5)
    except OverflowError:
        return None
    if not np.isfinite(vals).all():
        return None
    return vals, np.repeat(np.arange(len(counts), dtype=np.float64), counts)


class LazyQueries(Sequence):
    """The Query records of the paired query sets, each made when first read (most runs read none)."""

    def __init__(self, keys: list[tuple]) -> None:
        self._keys = keys  # (v, c, video_uid, clip_uid, a, annotation_uid, qset id) in GT order
        self._made: dict[int, Query] = {}

    def __len__(self) -> int:
        return len(self._keys)

    def __getitem__(self, i: Any) -> Any:
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self._keys)))]
        i = range(len(self._keys))[i]  # negative indices, IndexError
        q = self._made.get(i)
        if q is None:
            v, c, vuid, cuid, a, auid, qid = self._keys[i]
            q = self._made[i] = Query(
                i, v, c, vuid, cuid, a, auid, qid, qset_path("", v, c, a, "annotations", qid), None,  # type: ignore[arg-type]
                qset_path("results.", v, c, a, "predictions", qid),
            )
        return q


def score_files(gt: GT, pred: Pred, ties: str) -> VQ2DReport | None:
    """-> VQ2DReport exactly as eval.vq2d.evaluate_vq2d gives it (position matching), or None when the
    input needs the reference path (a problem to report, a warning, a value type it does not take)."""
    paired = pair(gt, pred)
    if paired is None or not paired[0]:
        return None
    keys, gqs, pqs = paired
    n = len(keys)
    tracks = [qs.response_track for qs in gqs]
    crops = [qs.visual_crop for qs in gqs]
    if None in tracks or None in crops or any(qs.query_frame is None for qs in gqs):
        return None
    g_counts = list(map(len, tracks))
    if 0 in g_counts:
        return None
    g = _columns(list(chain.from_iterable(tracks)), g_counts, _GT_BOX)
    p_tracks = [p.bboxes for p in pqs]
    p = _columns(list(chain.from_iterable(p_tracks)), list(map(len, p_tracks)), _PRED_BOX)
    c = _columns(crops, [], _GT_BOX)  # finiteness of the crop values, as the reference checks them
    if g is None or p is None or c is None:
        return None
    scores = np.asarray([qs.score for qs in pqs])
    if scores.dtype.kind not in "if" or not np.isfinite(scores).all():
        return None
    # visual crop corners with Python arithmetic, as the reference computes them
    try:
        vc = np.array([(b.x, b.y, b.x + b.width, b.y + b.height) for b in crops], dtype=np.float64)
    except OverflowError:  # an int corner beyond a double's range
        return None
    vc_area = np.abs(vc[:, 2] - vc[:, 0]) * np.abs(vc[:, 3] - vc[:, 1])
    gv, gq = g
    g_rows = np.stack([gq, gv[:, 0], gv[:, 1], gv[:, 2], gv[:, 1] + gv[:, 3], gv[:, 2] + gv[:, 4]], axis=1)
    pv, pq = p
    gt_tr = tracks_from_rows(g_rows, n)
    pred_tr = tracks_from_rows(np.concatenate([pq[:, None], pv], axis=1), n)
    if gt_tr.non_contiguous().any() or pred_tr.non_contiguous().any():
        return None
    rt_area = np.zeros(n, dtype=np.float64)
    np.maximum.at(rt_area, gt_tr.q, np.abs(gt_tr.x2 - gt_tr.x1) * np.abs(gt_tr.y2 - gt_tr.y1))
    lo, hi = AREA_RANGE_ALL
    if not ((lo <= vc_area) & (vc_area < hi) & (lo <= rt_area) & (rt_area < hi)).all():
        return None
    metrics, iou, order = score_tracks(pred_tr, gt_tr, scores, ties)
    if (iou.stiou_zero_union | iou.frame_zero_union).any():
        return None
    rank = np.empty(n, dtype=np.int64)
    rank[order] = np.arange(n)
    per_query = VQ2DPerQuery(
        LazyQueries(keys), scores, rank, iou, (pred_tr.t_start, pred_tr.t_end), (gt_tr.t_start, gt_tr.t_end)
    )
    return VQ2DReport(metrics, [], per_query)
