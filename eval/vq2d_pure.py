"""The VQ2D metrics without numpy: what `eagle evaluate vq2d` runs on well-formed files.

Importing numpy costs a process a third of the scorer's 0.3 s budget, so the command's common case (no
--per-query, no --bootstrap) scores the typed structs of eval.vq2d_decode in plain Python. Every value is
the double the numpy path computes (eval.iou, eval.ap, eval.vq2d.score_tracks): IEEE +, -, *, / and
comparisons are the same operations on Python floats, sums are taken in the same order (left to right
per track, numpy's pairwise order for the AP areas, eval.pairwise_sum) and ties are ranked by the same
introsort (eval.introsort). tests/test_eval_vq2d_pure.py compares the metrics with the reference path,
bit for bit.

It takes a narrower case than eval.vq2d_fast, and returns None for anything else (the caller then runs
that path, which runs the reference path in turn where needed):
- everything eval.vq2d_fast refuses (problems, warnings, a zero union, areas outside [0, 1e10));
- tracks whose frames are not exactly t_start, t_start + 1, ... in file order (unsorted or repeated
  frames: the numpy path sorts them and keeps the last box of a frame), frame numbers or integer scores
  of 2**53 or more (numpy turns them into doubles, which are no longer exact), and any sum that leaves
  the finite doubles.
With consecutive frames the n-th predicted box and the n-th GT box of the overlap are of the same frame,
so the per-frame IoU of the recovery and the intersections of the stIoU come from one pass.
"""

from __future__ import annotations

from typing import Any

from eval.constants import AP_THRESHOLDS, AREA_RANGE_ALL, RECOVERY_THRESHOLD, SUCCESS_THRESHOLD
from eval.introsort import legacy_ascending
from eval.pairwise_sum import mean_of_four, pairwise_sum
from eval.vq2d_decode import GT, Pred, pair

EXACT = 2**53  # integers of smaller magnitude are exact doubles, as numpy's float64 columns hold them


class MetricsReport:
    """The metrics of one run, the part of eval.vq2d.VQ2DReport that `eagle evaluate` prints or writes."""

    __slots__ = ("metrics", "warnings", "per_query", "bootstrap")

    def __init__(self, metrics: dict[str, float | int]) -> None:
        self.metrics = metrics
        self.warnings: list[str] = []
        self.per_query = None
        self.bootstrap: dict[str, Any] | None = None

    def per_query_rows(self) -> list[dict[str, Any]]:
        return []  # no per-query values: --per-query takes eval.vq2d_fast


def track_ious(gt_boxes: list, pred_boxes: list) -> tuple[float, float, int] | None:
    """One GT track (non-empty) and one predicted track -> (tIoU, stIoU, recovered GT frames), or None.

    Follows eval.iou.track_ious step by step: volumes as sequential sums of signed areas from 0.0,
    union = (pvol + gvol) - inter, clipped box intersections, per-frame union (ga + pa) - inter. Every
    loop also checks that its boxes are on the frames it expects (one pass over the boxes)."""
    lg, lp = len(gt_boxes), len(pred_boxes)
    gs = gt_boxes[0].frame_number
    ge = gs + lg - 1
    if lp:
        ps = pred_boxes[0].fno
        pe = ps + lp - 1
    else:
        ps, pe = 0, -1  # the official extent of an empty track
    if not (-EXACT < gs <= ge < EXACT and ps > -EXACT and pe < EXACT):
        return None
    # temporal IoU on inclusive frame ranges; integer arithmetic, as numpy's int64 (values < 2**53)
    t_inter = (pe if pe < ge else ge) - (ps if ps > gs else gs) + 1
    if t_inter < 0:
        t_inter = 0
    tiou = t_inter / ((ge - gs + 1) + (pe - ps + 1) - t_inter)

    a = ps if ps > gs else gs  # the common frames a..a + t_inter - 1
    g0, p0 = (a - gs, a - ps) if t_inter else (0, 0)
    g1, p1 = g0 + t_inter, p0 + t_inter
    gvol = pvol = inter = 0.0
    recovered = 0
    hi = AREA_RANGE_ALL[1]  # |area| >= 0 = AREA_RANGE_ALL[0] always holds
    # each volume adds its boxes in frame order; the three runs (before, common, after) keep that order
    f = gs
    for g in gt_boxes[:g0]:
        if g.frame_number != f:
            return None
        f += 1
        x1, y1 = g.x, g.y
        ga = ((x1 + g.width) - x1) * ((y1 + g.height) - y1)
        if not abs(ga) < hi:  # response-track area stratification (NaN fails too)
            return None
        gvol += ga
    f = ps
    for p in pred_boxes[:p0]:
        if p.fno != f:
            return None
        f += 1
        pvol += (p.x2 - p.x1) * (p.y2 - p.y1)
    f = a
    for g, p in zip(gt_boxes[g0:g1], pred_boxes[p0:p1], strict=True):
        if g.frame_number != f or p.fno != f:
            return None
        f += 1
        gx1, gy1 = g.x, g.y
        gx2, gy2 = gx1 + g.width, gy1 + g.height
        ga = (gx2 - gx1) * (gy2 - gy1)
        if not abs(ga) < hi:
            return None
        gvol += ga
        px1, py1, px2, py2 = p.x1, p.y1, p.x2, p.y2
        pa = (px2 - px1) * (py2 - py1)
        pvol += pa
        # clip(min(x2) - max(x1), 0, inf) * clip(min(y2) - max(y1), 0, inf); a zero adds nothing to inter
        w = (px2 if px2 < gx2 else gx2) - (px1 if px1 > gx1 else gx1)
        if w > 0.0:
            h = (py2 if py2 < gy2 else gy2) - (py1 if py1 > gy1 else gy1)
            if h > 0.0:
                f_inter = w * h
                inter += f_inter
                f_union = (ga + pa) - f_inter
                if f_union == 0.0:
                    return None  # 0/0: the reference reports it
                if f_inter / f_union >= RECOVERY_THRESHOLD:
                    recovered += 1
                continue
        if ga + pa == 0.0:  # no overlap: the union is ga + pa
            return None
    f = gs + g1
    for g in gt_boxes[g1:]:
        if g.frame_number != f:
            return None
        f += 1
        x1, y1 = g.x, g.y
        ga = ((x1 + g.width) - x1) * ((y1 + g.height) - y1)
        if not abs(ga) < hi:
            return None
        gvol += ga
    f = ps + p1
    for p in pred_boxes[p1:]:
        if p.fno != f:
            return None
        f += 1
        pvol += (p.x2 - p.x1) * (p.y2 - p.y1)
    if pvol - pvol != 0.0:  # inf or NaN: a predicted area (or their sum) left the finite doubles
        return None
    union = (pvol + gvol) - inter
    if union == 0.0:
        return None
    return tiou, inter / union, recovered


def _crop_ok(c: Any) -> bool:
    """Visual-crop area |x2 - x1| * |y2 - y1| in [0, 1e10), corners as the reference converts them."""
    if not -EXACT < c.frame_number < EXACT:  # the numpy path converts it too
        return False
    lo, hi = AREA_RANGE_ALL
    try:
        x1, y1 = float(c.x), float(c.y)
        area = abs(float(c.x + c.width) - x1) * abs(float(c.y + c.height) - y1)
    except OverflowError:  # an int beyond a double's range
        return False
    return lo <= area < hi


def average_precision(iou_ranked: list[float], npos: int) -> list[float]:
    """IoUs in rank order -> AP per threshold, as eval.ap.average_precision computes it.

    The recall changes only at true positives, so the interpolated-precision areas are one per true
    positive (plus the step to recall 1.0 if it is not reached), and the running maximum of the precision
    from the right is taken over the true positives (between two of them the precision only falls)."""
    out = []
    for thr in AP_THRESHOLDS:
        tp_at = [j for j, v in enumerate(iou_ranked) if v >= thr]
        recs = [(c + 1) / npos for c in range(len(tp_at))]
        precs = [(c + 1) / (j + 1) for c, j in enumerate(tp_at)]
        m = 0.0
        for k in range(len(precs) - 1, -1, -1):  # np.maximum.accumulate from the right
            if precs[k] > m:
                m = precs[k]
            precs[k] = m
        terms = []
        prev = 0.0
        for r, p in zip(recs, precs, strict=True):
            if r != prev:
                terms.append((r - prev) * p)
            prev = r
        if prev != 1.0:
            terms.append((1.0 - prev) * 0.0)
        out.append(pairwise_sum(terms))
    return out


def _descending(scores: list, ties: str) -> list[int]:
    if ties == "legacy":
        return legacy_ascending(scores)[::-1]  # official `argsort()[::-1]`
    neg = [-s for s in scores]
    return sorted(range(len(scores)), key=neg.__getitem__)  # stable: equal scores in GT order


def score_metrics(gt: GT, pred: Pred, ties: str) -> MetricsReport | None:
    """-> the metrics eval.vq2d.evaluate_vq2d gives (position matching), or None (see the module doc)."""
    if ties not in ("legacy", "stable"):
        return None
    paired = pair(gt, pred, with_keys=False)
    if paired is None or not paired[1]:
        return None
    _, gqs, pqs = paired
    n = len(gqs)
    tious: list[float] = []
    stious: list[float] = []
    recovered = frames = 0
    for qs, p in zip(gqs, pqs, strict=True):
        rt = qs.response_track
        if not rt or qs.query_frame is None or qs.visual_crop is None or not _crop_ok(qs.visual_crop):
            return None
        r = track_ious(rt, p.bboxes)
        if r is None:
            return None
        tious.append(r[0])
        stious.append(r[1])
        recovered += r[2]
        frames += len(rt)
    scores = [p.score for p in pqs]
    for s in scores:  # floats from the decoder are finite; ints must be exact as doubles
        if type(s) is int and not -EXACT < s < EXACT:
            return None
    order = _descending(scores, ties)
    t_ap = average_precision([tious[i] for i in order], n)
    st_ap = average_precision([stious[i] for i in order], n)
    success = sum(1 for v in stious if v >= SUCCESS_THRESHOLD) / n * 100  # an exact count, then as numpy
    metrics: dict[str, float | int] = {
        "tAP": mean_of_four(t_ap),
        "tAP_25": t_ap[0],
        "stAP": mean_of_four(st_ap),
        "stAP_25": st_ap[0],
        "recovery": 100.0 * recovered / frames,
        "success": success,
        "num_queries": n,
    }
    return MetricsReport(metrics)
