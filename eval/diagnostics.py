"""Diagnostics of one VQ2D run against per-frame truth (where the target is present in every clip frame).

Pure numpy on arrays (no files, no record layout): `bench/bench_predict.py` and `eagle report` turn the
per-query records, the GT response tracks and `frame_truth.json` into these arrays
(eagle_cli/vq2d/diagnose.py) and show what comes out. Definitions (docs/evaluation.md, "Diagnostics
against frame truth"):

- presence AUC: ROC AUC of the per-frame ranking score, positives the searched GT response-track
  frames, negatives the searched frames where the target is absent; frames showing another (earlier)
  occurrence are left out (present, but not the answer). Mean over queries (primary) and pooled.
- window precision / recall: share of the predicted window's frames on the GT track / share of the
  searched GT frames in the window.
- per GT frame (searched): the per-frame box's centre inside the GT box, IoU >= 0.5, the area ratio
  pred / GT; split by the GT box's share of the frame (SIZE_BINS).
- a failure cause per query (CAUSES, `failure_cause`).
- with `in_view` (frames the annotation calls absent while part of the target is in view, frame truth's
  optional list): the presence AUC with those frames left out of the negatives, the window frames split
  into GT track / another occurrence / in view / absent, and the causes with in-view frames counted as
  showing the target. The plain numbers above never read `in_view`.

Frames are clip frame numbers (5 fps); boxes are xyxy original pixels, NaN rows where there is none.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from eval.iou import box_iou_xyxy

IOU_HIT = 0.5

# GT box area / frame area: [lo, hi) per bin name (the middle bin holds both of its edges, see size_bins)
SIZE_EDGES = (0.005, 0.02)
SIZE_BINS = ("area_lt0.5pct", "area_0.5to2pct", "area_gt2pct")
SIZE_LABELS = {"area_lt0.5pct": "< 0.5 % of the frame", "area_0.5to2pct": "0.5-2 % of the frame",
               "area_gt2pct": "> 2 % of the frame"}

MISSED = "missed"
ONLY_ABSENT = "fired only where absent"
EARLIER = "earlier occurrence"
RAN_INTO_ABSENT = "ran into absent frames"
LOOSE_BOX = "loose box"
GOOD = "good"
CAUSES = (MISSED, ONLY_ABSENT, EARLIER, RAN_INTO_ABSENT, LOOSE_BOX, GOOD)
CAUSE_SLUGS = {MISSED: "missed", ONLY_ABSENT: "fired_only_where_absent", EARLIER: "earlier_occurrence",
               RAN_INTO_ABSENT: "ran_into_absent", LOOSE_BOX: "loose_box", GOOD: "good"}
# "ran into absent frames": a run of more than MAX_ABSENT_RUN consecutive absent window frames, or more than
# MAX_ABSENT_SHARE of the window absent. 2 = half the default median filter (postprocess.median_window 5):
# the filter bridges a dip of up to 2 frames by design, so only a longer absent run inside the window says
# the score itself stayed high where the target was not; 25 %: two absent frames at the ends of an
# 8-frame window (an occurrence's annotated edge is uncertain by a frame or so) do not yet count.
MAX_ABSENT_RUN = 2
MAX_ABSENT_SHARE = 0.25
BOX_MIN = 0.5  # "loose box": fewer than this share of the overlap frames with IoU >= IOU_HIT


def _ints(a: Any) -> np.ndarray:
    return np.asarray(a, dtype=np.int64).reshape(-1)


def _bools(a: Any) -> np.ndarray:
    """A per-clip-frame 0/1 list (present, in_view) -> (N,) bool."""
    return np.asarray(a).reshape(-1).astype(bool)


def _boxes(a: Any, n: int, name: str) -> np.ndarray:
    out = np.asarray(a, dtype=np.float64).reshape(-1, 4) if n else np.zeros((0, 4))
    if out.shape != (n, 4):
        raise ValueError(f"{name}: expected shape ({n}, 4), got {out.shape}")
    return out


def presence_auc(scores: Sequence[float], present: Sequence[bool]) -> float:
    """ROC AUC of (n,) finite scores for the (n,) labels `present` (truthy = positive): the chance that
    a random positive scores above a random negative, ties counting 1/2; NaN when a class is empty.

    By ranks, O(n log n): tied scores share their mean rank, AUC = (R+ - P (P + 1) / 2) / (P N) with R+
    the positives' rank sum (Mann-Whitney U / (P N))."""
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    y = _bools(present)
    if s.shape != y.shape:
        raise ValueError(f"scores {s.shape} and labels {y.shape} differ in length")
    if not np.all(np.isfinite(s)):
        raise ValueError("presence_auc: scores must be finite")
    n_pos = int(y.sum())
    n_neg = int(y.size - n_pos)
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    order = np.argsort(s, kind="stable")
    ss = s[order]
    starts = np.flatnonzero(np.r_[True, ss[1:] != ss[:-1]])
    ends = np.r_[starts[1:], ss.size]  # tie group g holds sorted positions starts[g]..ends[g]-1
    ranks = np.empty(s.size, dtype=np.float64)
    ranks[order] = np.repeat((starts + 1 + ends) / 2.0, ends - starts)  # mean of ranks starts+1..ends
    u = float(ranks[y].sum()) - n_pos * (n_pos + 1) / 2.0
    return u / (n_pos * n_neg)


def answer_vs_absent(
    frames: Sequence[int], scores: Sequence[float], gt_frames: Sequence[int], present: Sequence[bool],
    in_view: Sequence[bool] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The frames one query's presence AUC ranks: frames (n,) searched clip frames, scores (n,), gt_frames
    (g,) the GT response track, present (N,) per clip frame -> (scores (m,), is_answer (m,) bool) of the
    searched frames on the GT track (positives) and those where the target is absent (negatives); frames
    where it is present off the GT track (another occurrence) are left out, and so are the frames `in_view`
    (N,) marks (absent, but part of the target in view) when it is given."""
    f = _ints(frames)
    s = np.asarray(scores, dtype=np.float64).reshape(-1)
    if s.shape != f.shape:
        raise ValueError(f"frames {f.shape} and scores {s.shape} differ in length")
    pres = _bools(present)
    if f.size and (f.min() < 0 or f.max() >= pres.size):
        raise ValueError(f"frame {int(f.max())} outside the {pres.size} frames of the presence array")
    on_gt = np.isin(f, _ints(gt_frames))
    keep = on_gt | ~pres[f]
    if in_view is not None:
        keep &= on_gt | ~_in_view_mask(in_view, pres.size)[f]
    return s[keep], on_gt[keep]


def _in_view_mask(in_view: Sequence[bool], n: int) -> np.ndarray:
    m = _bools(in_view)
    if m.size != n:
        raise ValueError(f"in_view has {m.size} frames, the presence array {n}")
    return m


def window_precision_recall(window_frames: Sequence[int], gt_frames: Sequence[int]) -> tuple[float, float]:
    """(w,) predicted window frames and (g,) GT track frames (the searched ones) -> (precision, recall):
    the share of distinct window frames on the GT track and of distinct GT frames in the window; NaN for an
    empty window (precision) or an empty GT (recall)."""
    w, g = np.unique(_ints(window_frames)), np.unique(_ints(gt_frames))
    inter = np.intersect1d(w, g).size
    return (inter / w.size if w.size else float("nan"), inter / g.size if g.size else float("nan"))


def window_summary(window_sizes: Sequence[int], gt_sizes: Sequence[int], overlaps: Sequence[int]
                   ) -> dict[str, float]:
    """Per query (q,) counts: window frames, searched GT frames, window frames on the GT track ->
    precision / recall as the mean over queries with a non-empty window (recall: and a non-empty GT),
    the pooled ratios (sum of overlaps over the sum of window / GT frames, every query) and the number
    of empty windows."""
    w, g, o = (np.asarray(a, dtype=np.int64).reshape(-1) for a in (window_sizes, gt_sizes, overlaps))
    nw, ng = w > 0, (w > 0) & (g > 0)
    return {
        "precision": float(np.mean(o[nw] / w[nw])) if nw.any() else float("nan"),
        "recall": float(np.mean(o[ng] / g[ng])) if ng.any() else float("nan"),
        "precision_pooled": float(o.sum() / w.sum()) if w.sum() else float("nan"),
        "recall_pooled": float(o.sum() / g.sum()) if g.sum() else float("nan"),
        "empty_windows": int((~nw).sum()),
        "queries": int(w.size),
    }


def box_centre_inside(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """(m, 4) predicted and (m, 4) GT boxes xyxy -> (m,) bool: the predicted box's centre lies in the GT box
    (edges included); False where the prediction is a NaN row."""
    p, g = _boxes(pred, len(pred), "pred"), _boxes(gt, len(gt), "gt")
    cx, cy = (p[:, 0] + p[:, 2]) / 2, (p[:, 1] + p[:, 3]) / 2
    with np.errstate(invalid="ignore"):
        return (cx >= g[:, 0]) & (cx <= g[:, 2]) & (cy >= g[:, 1]) & (cy <= g[:, 3])


def frame_box_stats(pred: np.ndarray, gt: np.ndarray) -> dict[str, np.ndarray]:
    """(m, 4) per-frame predicted boxes (NaN rows: none) and (m, 4) GT boxes -> per frame: centre_in (m,)
    bool, iou (m,) (eval.iou.box_iou_xyxy, 0 without a box), area_ratio (m,) pred / GT area (NaN without a
    box)."""
    p, g = _boxes(pred, len(pred), "pred"), _boxes(gt, len(gt), "gt")
    has = np.all(np.isfinite(p), axis=1)
    iou = np.array([box_iou_xyxy(a, b) if h else 0.0 for a, b, h in zip(p, g, has, strict=True)], float)
    area_p = (p[:, 2] - p[:, 0]) * (p[:, 3] - p[:, 1])
    area_g = (g[:, 2] - g[:, 0]) * (g[:, 3] - g[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(has & (area_g > 0), area_p / np.where(area_g > 0, area_g, 1.0), np.nan)
    return {"centre_in": box_centre_inside(p, g) & has, "iou": iou, "area_ratio": ratio}


def box_summary(centre_in: np.ndarray, iou: np.ndarray, area_ratio: np.ndarray) -> dict[str, float]:
    """Per-frame arrays of frame_box_stats (m,) -> frames, the shares centre_in_box, iou50 and
    iou50_given_centre (IoU >= 0.5 among the centre-in frames), and the quartiles of the area ratio over
    the frames with a box (numpy's linear percentiles); NaN for a share over no frame."""
    c = np.asarray(centre_in, dtype=bool).reshape(-1)
    hit = np.asarray(iou, dtype=np.float64).reshape(-1) >= IOU_HIT
    r = np.asarray(area_ratio, dtype=np.float64).reshape(-1)
    r = r[np.isfinite(r)]
    q = np.percentile(r, [25, 50, 75]) if r.size else [float("nan")] * 3
    nan = float("nan")
    return {
        "frames": int(c.size),
        "centre_in_box": float(c.mean()) if c.size else nan,
        "iou50": float(hit.mean()) if c.size else nan,
        "iou50_given_centre": float(hit[c].mean()) if c.any() else nan,
        "area_ratio_q1": float(q[0]), "area_ratio_median": float(q[1]), "area_ratio_q3": float(q[2]),
    }


def size_bins(gt: np.ndarray, frame_area: Sequence[float] | float) -> np.ndarray:
    """(m, 4) GT boxes and the frame area in pixels (scalar or (m,), NaN: unknown) -> (m,) index into
    SIZE_BINS: box area / frame area < 0.005 -> 0, 0.005..0.02 (both included) -> 1, > 0.02 -> 2; -1 where
    the frame area is unknown."""
    g = _boxes(gt, len(gt), "gt")
    area = np.broadcast_to(np.asarray(frame_area, dtype=np.float64), (g.shape[0],))
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = (g[:, 2] - g[:, 0]) * (g[:, 3] - g[:, 1]) / area
    out = np.where(frac < SIZE_EDGES[0], 0, np.where(frac <= SIZE_EDGES[1], 1, 2))
    return np.where(np.isfinite(frac) & (area > 0), out, -1).astype(np.int64)


def longest_run(mask: Sequence[bool]) -> int:
    """Length of the longest run of consecutive True values of an (n,) mask (0 for none)."""
    m = _bools(mask)
    if not m.any():
        return 0
    edges = np.diff(np.r_[0, m.astype(np.int8), 0])
    return int((np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)).max())


def failure_cause(window_frames: Sequence[int], gt_frames: Sequence[int], present: Sequence[bool],
                  window_iou: Sequence[float], in_view: Sequence[bool] | None = None) -> str:
    """The cause of one query's outcome (a CAUSES name), the first rule that applies:

    1. missed: the window is empty;
    2. fired only where absent: no window frame shows the target;
    3. earlier occurrence: window frames show the target, none on the GT track (another occurrence; the
       answer is the last one, so any other lies earlier);
    4. ran into absent frames: the window overlaps the GT track, but holds a run of more than
       MAX_ABSENT_RUN consecutive absent frames or more than MAX_ABSENT_SHARE of its frames are absent;
    5. loose box: in time, but fewer than BOX_MIN of the overlap frames have IoU >= 0.5;
    6. good.

    window_frames (w,) ascending clip frames of the predicted track, gt_frames (g,) the GT track, present
    (N,) per clip frame (GT track frames count as present whatever it says: the annotation wins),
    window_iou (w,) IoU of each window box with the GT box of its frame (read on GT frames only); `in_view`
    (N,), when given: those frames count as showing the target (rules 2-4)."""
    w = _ints(window_frames)
    if w.size == 0:
        return MISSED
    pres = _bools(present)
    if w.min() < 0 or w.max() >= pres.size:
        raise ValueError(f"window frame {int(w.max())} outside the {pres.size} frames of the presence array")
    iou = np.asarray(window_iou, dtype=np.float64).reshape(-1)
    if iou.shape != w.shape:
        raise ValueError(f"window_iou {iou.shape} and window frames {w.shape} differ in length")
    on_gt = np.isin(w, _ints(gt_frames))
    shown = pres[w] | on_gt
    if in_view is not None:
        shown |= _in_view_mask(in_view, pres.size)[w]
    if not shown.any():
        return ONLY_ABSENT
    if not on_gt.any():
        return EARLIER
    absent = ~shown
    if longest_run(absent) > MAX_ABSENT_RUN or absent.mean() > MAX_ABSENT_SHARE:
        return RAN_INTO_ABSENT
    if (iou[on_gt] >= IOU_HIT).sum() < BOX_MIN * on_gt.sum():
        return LOOSE_BOX
    return GOOD


@dataclass
class QueryDiagnosis:
    """One query against frame truth. auc_scores / auc_labels (m,): the frames its presence AUC ranks
    (answer_vs_absent); window / gt / overlap: window frames, searched GT frames, window frames on the GT
    track; per searched GT frame (k,): centre_in, iou, area_ratio (frame_box_stats), size_bin (size_bins).
    With `in_view` (else NaN, zeros and the plain cause): presence_auc_in_view_out, the window frames
    split into window_other (the target's other occurrences), window_in_view and window_absent (absent,
    not in view), and cause_in_view_out."""

    auc_scores: np.ndarray
    auc_labels: np.ndarray
    presence_auc: float
    window: int
    gt: int
    overlap: int
    precision: float
    recall: float
    centre_in: np.ndarray
    iou: np.ndarray
    area_ratio: np.ndarray
    size_bin: np.ndarray
    cause: str
    presence_auc_in_view_out: float = float("nan")
    window_other: int = 0
    window_in_view: int = 0
    window_absent: int = 0
    cause_in_view_out: str = ""
    auc_left_out: int = 0  # the in-view negatives presence_auc_in_view_out leaves out


def window_composition(window_frames: Sequence[int], gt_frames: Sequence[int], present: Sequence[bool],
                       in_view: Sequence[bool]) -> tuple[int, int, int, int]:
    """Distinct window frames (w,), GT track (g,), present and in_view (N,) per clip frame -> the window's
    frames (on the GT track, on another occurrence, absent but in view, absent): four counts summing to the
    window's size."""
    w = np.unique(_ints(window_frames))
    pres = _bools(present)
    seen = _in_view_mask(in_view, pres.size)
    on_gt = np.isin(w, _ints(gt_frames))
    other = ~on_gt & pres[w]
    view = ~on_gt & ~pres[w] & seen[w]
    return int(on_gt.sum()), int(other.sum()), int(view.sum()), int((~on_gt & ~other & ~view).sum())


def diagnose_query(
    frames: Sequence[int],
    scores: Sequence[float],
    boxes: np.ndarray,
    window_frames: Sequence[int],
    window_boxes: np.ndarray,
    gt_frames: Sequence[int],
    gt_boxes: np.ndarray,
    present: Sequence[bool],
    frame_area: Sequence[float] | float,
    in_view: Sequence[bool] | None = None,
) -> QueryDiagnosis:
    """Every diagnostic of one query. frames (n,) searched clip frames ascending, scores (n,) the
    per-frame ranking score, boxes (n, 4) the per-frame boxes (NaN rows), window_frames (w,) and
    window_boxes (w, 4) the predicted response track, gt_frames (g,) and gt_boxes (g, 4) the GT response
    track, present (N,) per clip frame, frame_area: the frame's pixels (scalar or (g,); NaN unknown), in_view
    (N,) or None: the absent frames that show part of the target."""
    f = _ints(frames)
    b = _boxes(boxes, f.size, "boxes")
    wf = _ints(window_frames)
    wb = _boxes(window_boxes, wf.size, "window_boxes")
    gf = _ints(gt_frames)
    gb = _boxes(gt_boxes, gf.size, "gt_boxes")
    pres = _bools(present)
    bad = [int(v) for v in (*f, *wf) if not 0 <= v < pres.size]
    if bad:
        raise ValueError(f"frame {bad[0]} outside the {pres.size} frames of the presence array")
    auc_s, auc_y = answer_vs_absent(f, scores, gf, pres)
    searched = np.isin(gf, f)
    gt_s = gf[searched]
    overlap = int(np.intersect1d(np.unique(wf), np.unique(gt_s)).size)
    prec, rec = window_precision_recall(wf, gt_s)
    pos = {int(v): i for i, v in enumerate(f)}
    per_frame = frame_box_stats(b[[pos[int(v)] for v in gt_s]], gb[searched])
    area = np.broadcast_to(np.asarray(frame_area, dtype=np.float64), (gf.size,))[searched]
    gt_by_frame = {int(v): gb[i] for i, v in enumerate(gf)}
    w_iou = np.array([box_iou_xyxy(wb[i], gt_by_frame[int(v)]) if int(v) in gt_by_frame else np.nan
                      for i, v in enumerate(wf)], dtype=np.float64)
    extra: dict[str, Any] = {}
    if in_view is not None:
        s_v, y_v = answer_vs_absent(f, scores, gf, pres, in_view)
        _, other, view, absent = window_composition(wf, gf, pres, in_view)
        extra = dict(presence_auc_in_view_out=presence_auc(s_v, y_v), window_other=other, window_in_view=view,
                     window_absent=absent, cause_in_view_out=failure_cause(wf, gf, pres, w_iou, in_view),
                     auc_left_out=int(auc_y.size - y_v.size))
    return QueryDiagnosis(
        auc_scores=auc_s, auc_labels=auc_y, presence_auc=presence_auc(auc_s, auc_y),
        window=int(np.unique(wf).size), gt=int(np.unique(gt_s).size), overlap=overlap,
        precision=prec, recall=rec, centre_in=per_frame["centre_in"], iou=per_frame["iou"],
        area_ratio=per_frame["area_ratio"], size_bin=size_bins(gb[searched], area),
        cause=failure_cause(wf, gf, pres, w_iou), **extra,
    )


def summarize_diagnoses(diags: Sequence[QueryDiagnosis]) -> dict[str, Any]:
    """A set of queries -> {"presence": {auc (mean over the queries with both classes: the primary
    number), auc_pooled (every query's ranked frames in one ROC), queries (with both classes)},
    "window": window_summary, "frames": {"all": box_summary, <SIZE_BINS name>: box_summary}, "causes":
    {CAUSES name: queries}, "queries": n}; when the queries were diagnosed with `in_view`, also "in_view":
    {queries, auc (mean), frames_left_out (in-view negatives the AUC left out), window_other /
    window_in_view / window_absent (pooled shares of the window frames), causes}."""
    aucs = np.array([d.presence_auc for d in diags], dtype=np.float64)
    ok = np.isfinite(aucs)
    scores = np.concatenate([d.auc_scores for d in diags]) if diags else np.zeros(0)
    labels = np.concatenate([d.auc_labels for d in diags]) if diags else np.zeros(0, bool)
    cat = {k: (np.concatenate([getattr(d, k) for d in diags]) if diags else np.zeros(0))
           for k in ("centre_in", "iou", "area_ratio", "size_bin")}
    frames = {"all": box_summary(cat["centre_in"], cat["iou"], cat["area_ratio"])}
    for i, name in enumerate(SIZE_BINS):
        m = cat["size_bin"] == i
        frames[name] = box_summary(cat["centre_in"][m], cat["iou"][m], cat["area_ratio"][m])
    return {
        "queries": len(diags),
        "presence": {"auc": float(aucs[ok].mean()) if ok.any() else float("nan"),
                     "auc_pooled": presence_auc(scores, labels), "queries": int(ok.sum())},
        "window": window_summary(*([getattr(d, k) for d in diags] for k in ("window", "gt", "overlap"))),
        "frames": frames,
        "causes": {c: sum(d.cause == c for d in diags) for c in CAUSES},
        **({"in_view": in_view_summary(diags)} if any(d.cause_in_view_out for d in diags) else {}),
    }


def in_view_summary(diags: Sequence[QueryDiagnosis]) -> dict[str, Any]:
    """The in-view figures of the queries diagnosed with `in_view` (see summarize_diagnoses)."""
    ds = [d for d in diags if d.cause_in_view_out]
    aucs = np.array([d.presence_auc_in_view_out for d in ds], dtype=np.float64)
    ok = np.isfinite(aucs)
    total = max(1, sum(d.window for d in ds))
    return {
        "queries": len(ds),
        "auc": float(aucs[ok].mean()) if ok.any() else float("nan"),
        "frames_left_out": sum(d.auc_left_out for d in ds),
        "window_other": sum(d.window_other for d in ds) / total,
        "window_in_view": sum(d.window_in_view for d in ds) / total,
        "window_absent": sum(d.window_absent for d in ds) / total,
        "causes": {c: sum(d.cause_in_view_out == c for d in ds) for c in CAUSES},
    }
