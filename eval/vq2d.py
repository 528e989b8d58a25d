"""VQ2D scores bit-identical to the official Ego4D `evaluate_vq.py` (evaluation reference 2.x).

evaluate_vq2d(gt, pred) -> VQ2DReport with metrics {tAP, tAP_25, stAP, stAP_25, recovery, success,
num_queries}: AP as fractions, recovery and success as percentages, exactly as the official scorer
returns them. Where the official code crashes (assert, ValueError, ZeroDivisionError) this raises
InputError naming every affected query instead.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from operator import itemgetter
from typing import Any

import numpy as np

from eagle_cli.errors import InputError, Problem
from eval.ap import AP_THRESHOLDS, ap_summary, average_precision
from eval.constants import AREA_RANGE_ALL, RECOVERY_THRESHOLD, SUCCESS_THRESHOLD
from eval.constants import METRIC_KEYS as METRIC_KEYS  # re-exported: callers import it from here
from eval.iou import TrackIoU, track_ious
from eval.legacy_sort import descending_order
from eval.tracks import Tracks, tracks_from_rows
from eval.vq2d_match import Query, match_predictions


@dataclass
class VQ2DPerQuery:
    """Per-query arrays, all (n,) in GT query order."""

    queries: list[Query]
    score: np.ndarray
    rank: np.ndarray  # 0-based position in the global ranking
    iou: TrackIoU
    pred_extent: tuple[np.ndarray, np.ndarray]
    gt_extent: tuple[np.ndarray, np.ndarray]


@dataclass
class VQ2DReport:
    metrics: dict[str, float | int]
    warnings: list[str] = field(default_factory=list)
    per_query: VQ2DPerQuery | None = None
    bootstrap: dict[str, Any] | None = None

    def per_query_rows(self) -> list[dict[str, Any]]:
        pq = self.per_query
        if pq is None:
            return []
        rows = []
        for i, qr in enumerate(pq.queries):
            t, st = float(pq.iou.tiou[i]), float(pq.iou.stiou[i])
            rows.append(
                {
                    "query_index": i,
                    "video_uid": qr.video_uid,
                    "clip_uid": qr.clip_uid,
                    "annotation_index": qr.annotation_index,
                    "annotation_uid": qr.annotation_uid or "",
                    "qset_id": qr.qset_id,
                    "missing_prediction": qr.missing,
                    "score": float(pq.score[i]),
                    "rank": int(pq.rank[i]),
                    "pred_start": int(pq.pred_extent[0][i]),
                    "pred_end": int(pq.pred_extent[1][i]),
                    "gt_start": int(pq.gt_extent[0][i]),
                    "gt_end": int(pq.gt_extent[1][i]),
                    "tiou": t,
                    "stiou": st,
                    **{f"tp_t@{thr:g}": int(t >= thr) for thr in AP_THRESHOLDS},
                    **{f"tp_st@{thr:g}": int(st >= thr) for thr in AP_THRESHOLDS},
                    "success": int(st >= SUCCESS_THRESHOLD),
                    "recovered_frames": int(pq.iou.recovered[i]),
                    "gt_frames": int(pq.iou.gt_frames[i]),
                }
            )
        return rows


_GT_BOX = itemgetter("frame_number", "x", "y", "width", "height")
_PRED_BOX = itemgetter("fno", "x1", "y1", "x2", "y2")


_INT = {int}
_NUM = {int, float}


class _UncheckedError(Exception):
    """A value the scorer reads is not of the type the schema allows (the schema check names it)."""


def _rows(flat: list, counts: list[int], n_cols: int, strict: bool) -> tuple[np.ndarray, np.ndarray]:
    """Flat box values (n_cols per box) + boxes per query -> ((M, n_cols) float64, (M,) query index).

    strict: column 0 must hold JSON integers and the others JSON numbers (no bools, no strings), all
    finite, as the schema requires; otherwise _UncheckedError."""
    if strict and flat and not (set(map(type, flat[0::n_cols])) <= _INT and set(map(type, flat)) <= _NUM):
        raise _UncheckedError
    vals = np.array(flat, dtype=np.float64).reshape(-1, n_cols)
    if strict and not np.isfinite(vals).all():
        raise _UncheckedError
    return vals, np.repeat(np.arange(len(counts), dtype=np.float64), counts)


def _number_text(v: object) -> str:
    """A JSON number for a message: huge integers by their size, not their thousand digits."""
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) >= 10**20:
        return f"an integer of {len(str(abs(v)))} digits"
    return repr(v)


def _gt_rows(
    queries: list[Query], gt_file: str, probs: list[Problem], strict: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """GT tracks as rows [q, frame, x, y, x + w, y + h] (M, 6) and visual-crop areas |x2-x1|*|y2-y1| (n,)."""
    flat: list = []
    ext = flat.extend
    counts: list[int] = []
    crop_vals: list = []
    vc = np.zeros((len(queries), 4), dtype=np.float64)
    for qr in queries:
        qs = qr.gt
        rt = qs.get("response_track")
        if rt is None:
            probs.append(
                Problem(
                    gt_file,
                    f"{qr.gt_path}.response_track",
                    "a response track to score against (a test-unannotated file cannot be scored; "
                    "use `eagle validate`)",
                    "none",
                )
            )
            rt = []
        elif strict and type(rt) is not list:
            raise _UncheckedError
        elif len(rt) == 0:
            probs.append(
                Problem(
                    gt_file,
                    f"{qr.gt_path}.response_track",
                    "a non-empty GT response track (official: ValueError in area stratification)",
                    "[]",
                )
            )
        for b in rt:
            ext(_GT_BOX(b))
        counts.append(len(rt))
        c = qs.get("visual_crop")
        if c is None:
            probs.append(Problem(gt_file, f"{qr.gt_path}.visual_crop", "a visual crop box", "none"))
            continue
        if strict:
            crop_vals.extend(_GT_BOX(c))
        try:
            vc[qr.index] = (c["x"], c["y"], c["x"] + c["width"], c["y"] + c["height"])
        except OverflowError:  # integers beyond a double's range: no box the scorer can measure
            vc[qr.index] = 0.0  # numpy may have filled the row in part
            probs.append(
                Problem(
                    gt_file,
                    f"{qr.gt_path}.visual_crop",
                    "coordinates within the range of a double (|x|, |x + width| < 1.8e308)",
                    ", ".join(f"{k}={_number_text(c[k])}" for k in ("x", "y", "width", "height")),
                )
            )
    if strict:
        _rows(crop_vals, [], 5, strict)  # type check only
    vc_area = np.abs(vc[:, 2] - vc[:, 0]) * np.abs(vc[:, 3] - vc[:, 1])
    vals, q = _rows(flat, counts, 5, strict)
    # x2 = x + width as the official BBox does (float64 add, same as Python's for these values)
    rows = np.stack(
        [q, vals[:, 0], vals[:, 1], vals[:, 2], vals[:, 1] + vals[:, 3], vals[:, 2] + vals[:, 4]], axis=1
    )
    return rows, vc_area


def pred_rows(queries: list[Query], strict: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Predicted tracks as rows [q, fno, x1, y1, x2, y2] (M, 6) and scores (n,); strict as in _rows."""
    flat: list = []
    ext = flat.extend
    counts: list[int] = []
    scores = []
    for qr in queries:
        p = qr.pred or {}
        bb = p.get("bboxes", [])
        if strict and type(bb) is not list:
            raise _UncheckedError
        for b in bb:
            ext(_PRED_BOX(b))
        counts.append(len(bb))
        scores.append(p.get("score"))
    vals, q = _rows(flat, counts, 5, strict)
    score_arr = np.asarray(scores)
    if strict and not (set(map(type, scores)) <= _NUM and np.isfinite(score_arr).all()):
        raise _UncheckedError
    return np.concatenate([q[:, None], vals], axis=1), score_arr


def contiguity_problems(tr: Tracks, queries: list[Query], file: str, what: str, leaf: str) -> list[Problem]:
    probs = []
    for i in np.nonzero(tr.non_contiguous())[0]:
        qr = queries[i]
        path = f"{qr.gt_path}.response_track" if what == "GT" else f"{qr.pred_path}.bboxes"
        probs.append(
            Problem(
                file,
                path,
                f"a contiguous {what} track (frames t_start..t_end, one box each; official: ValueError)",
                f"{int(tr.count[i])} {leaf} over frames {int(tr.t_start[i])}..{int(tr.t_end[i])}",
            )
        )
    return probs


def _select(tr: Tracks, keep: np.ndarray) -> Tracks:
    """Tracks restricted to queries `keep` (bool (n,)), re-indexed 0..k-1."""
    new_index = np.cumsum(keep) - 1
    box_keep = keep[tr.q]
    rows = np.stack(
        [
            new_index[tr.q[box_keep]],
            tr.f[box_keep],
            tr.x1[box_keep],
            tr.y1[box_keep],
            tr.x2[box_keep],
            tr.y2[box_keep],
        ],
        axis=1,
    ).astype(np.float64)
    return tracks_from_rows(rows, int(keep.sum()))


def score_tracks(
    pred: Tracks, gt: Tracks, scores: np.ndarray, ties: str = "legacy"
) -> tuple[dict[str, float | int], TrackIoU, np.ndarray]:
    """Official metrics of one prediction per query -> (metrics, per-query IoUs, rank order)."""
    n = gt.n
    iou = track_ious(pred, gt, RECOVERY_THRESHOLD)
    order = descending_order(scores, ties)
    if n == 0:
        zero = {"tAP": 0.0, "tAP_25": 0.0, "stAP": 0.0, "stAP_25": 0.0, "recovery": 0.0, "success": 0.0}
        return {**zero, "num_queries": 0}, iou, order
    t_ap = average_precision(iou.tiou[order], n)
    st_ap = average_precision(iou.stiou[order], n)
    tAP, tAP_25 = ap_summary(t_ap)
    stAP, stAP_25 = ap_summary(st_ap)
    success = float(np.mean((iou.stiou >= SUCCESS_THRESHOLD).astype(np.float64))) * 100
    total = int(iou.gt_frames.sum())
    recovery = 100.0 * int(iou.recovered.sum()) / total if total else 0.0
    metrics = {
        "tAP": tAP,
        "tAP_25": tAP_25,
        "stAP": stAP,
        "stAP_25": stAP_25,
        "recovery": recovery,
        "success": success,
        "num_queries": n,
    }
    return metrics, iou, order


def evaluate_vq2d(
    gt: dict[str, Any],
    pred: dict[str, Any],
    *,
    match: str = "position",
    allow_missing: bool = False,
    ties: str = "legacy",
    gt_file: str = "<gt>",
    pred_file: str = "<pred>",
    validate: bool = True,
) -> VQ2DReport:
    """Score a challenge prediction file against VQ2D annotations, as the official scorer does.

    match: "position" (official: zip by file order, checking video/clip uids) or "uid" (by
    clip_uid / annotation_uid / query-set id). ties: "legacy" (official numpy<=1.23 tie order) or
    "stable" (equal scores in GT query order). allow_missing: score absent predictions as empty tracks
    with score 0.0 (what the official inference writer fills in) instead of failing.
    """
    if ties not in ("legacy", "stable"):
        raise InputError(f"--ties must be 'legacy' or 'stable', found {ties!r}")
    if not validate:
        return _score_files(gt, pred, match, allow_missing, ties, gt_file, pred_file, strict=False)
    # Fast path: check the structure and the type of every value the scorer reads while reading it;
    # the full schema check (slow: pydantic) runs only when something is wrong, to name every problem
    # with its JSON path. Fields the scorer never reads are left to `eagle validate`.
    try:
        _check_structure(gt, pred)
        return _score_files(gt, pred, match, allow_missing, ties, gt_file, pred_file, strict=True)
    except InputError:
        _schema_check(gt, pred, gt_file, pred_file)  # schema problems first, as the files' root cause
        raise
    except (_UncheckedError, TypeError, KeyError, AttributeError, IndexError, ValueError, OverflowError):
        _schema_check(gt, pred, gt_file, pred_file)
        # the schema accepts what the fast check refused: score without it
        return _score_files(gt, pred, match, allow_missing, ties, gt_file, pred_file, strict=False)


def _schema_check(gt: Any, pred: Any, gt_file: str, pred_file: str) -> None:
    from data_schemas import check

    check(gt, "vq2d_annotations", gt_file)
    check(pred, "vq2d_predictions", pred_file)


def _check_structure(gt: Any, pred: Any) -> None:
    """_UncheckedError unless the containers, uids, headers and query-set flags have the schema's types
    (the box values and scores are checked as they are read, in _rows / pred_rows)."""
    ok = type(gt) is dict and type(pred) is dict and type(gt.get("version")) is str
    ok = ok and type(pred.get("version")) is str and type(pred.get("challenge")) is str
    if not ok or type(gt.get("videos")) is not list or type(pred.get("results")) is not dict:
        raise _UncheckedError
    str_or_none = (str, type(None))
    for video in gt["videos"]:
        if type(video) is not dict or type(video.get("video_uid")) is not str:
            raise _UncheckedError
        for clip in video.get("clips", _MISSING):
            if type(clip) is not dict or not isinstance(clip.get("clip_uid"), str_or_none):
                raise _UncheckedError
            for ann in clip.get("annotations", _MISSING):
                if type(ann) is not dict or not isinstance(ann.get("annotation_uid"), str_or_none):
                    raise _UncheckedError
                for qs in ann.get("query_sets", _MISSING).values():
                    if type(qs) is not dict or type(qs.get("is_valid")) is not bool:
                        raise _UncheckedError
                    if qs["is_valid"] and (type(qs.get("query_frame")) is not int
                                           or type(qs.get("visual_crop")) is not dict):
                        raise _UncheckedError
    videos = pred["results"].get("videos", _MISSING)
    if type(videos) is not list:
        raise _UncheckedError
    for video in videos:
        if type(video) is not dict or type(video.get("video_uid")) is not str:
            raise _UncheckedError
        for clip in video.get("clips", _MISSING):
            if type(clip) is not dict or not isinstance(clip.get("clip_uid"), str_or_none):
                raise _UncheckedError
            for ann in clip.get("predictions", _MISSING):
                if type(ann) is not dict or not isinstance(ann.get("annotation_uid"), str_or_none):
                    raise _UncheckedError
                for qs in ann.get("query_sets", _MISSING).values():
                    if type(qs) is not dict or type(qs.get("bboxes")) is not list or "score" not in qs:
                        raise _UncheckedError


class _Missing:
    """Iterating a missing required container is a schema problem."""

    def __iter__(self):
        raise _UncheckedError

    def values(self):
        raise _UncheckedError


_MISSING = _Missing()


def _score_files(
    gt: dict[str, Any],
    pred: dict[str, Any],
    match: str,
    allow_missing: bool,
    ties: str,
    gt_file: str,
    pred_file: str,
    strict: bool,
) -> VQ2DReport:
    matching = match_predictions(
        gt, pred, match=match, allow_missing=allow_missing, gt_file=gt_file, pred_file=pred_file
    )
    queries = matching.queries
    warnings = list(matching.warnings)
    n = len(queries)
    if n == 0:
        raise InputError(f"{gt_file}: no valid query sets to score")
    probs: list[Problem] = []
    g_rows, vc_area = _gt_rows(queries, gt_file, probs, strict)
    if probs:
        raise InputError(f"{gt_file}: cannot score these GT query sets ({len(probs)} problem(s))", probs)
    p_rows, scores = pred_rows(queries, strict)
    gt_tr = tracks_from_rows(g_rows, n)
    pred_tr = tracks_from_rows(p_rows, n)
    probs = contiguity_problems(gt_tr, queries, gt_file, "GT", "boxes")
    if probs:
        raise InputError(f"{gt_file}: non-contiguous GT response tracks", probs)
    probs = contiguity_problems(pred_tr, queries, pred_file, "predicted", "boxes")
    if probs:
        raise InputError(f"{pred_file}: {len(probs)} non-contiguous predicted track(s)", probs)

    # area stratification "all": both areas in [0, 1e10); queries outside are not scored
    rt_area = np.zeros(n, dtype=np.float64)
    if gt_tr.q.size:
        np.maximum.at(rt_area, gt_tr.q, np.abs(gt_tr.x2 - gt_tr.x1) * np.abs(gt_tr.y2 - gt_tr.y1))
    lo, hi = AREA_RANGE_ALL
    keep = (lo <= vc_area) & (vc_area < hi) & (lo <= rt_area) & (rt_area < hi)
    if not keep.all():
        warnings.append(
            f"{int((~keep).sum())} query set(s) with a visual-crop or response-track area outside "
            f"[0, 1e10) are not scored (official area stratification)"
        )
        queries = [q for q, k in zip(queries, keep, strict=False) if k]
        gt_tr, pred_tr, scores = _select(gt_tr, keep), _select(pred_tr, keep), scores[keep]

    metrics, iou, order = score_tracks(pred_tr, gt_tr, scores, ties)
    bad = np.nonzero(iou.stiou_zero_union | iou.frame_zero_union)[0]
    if bad.size:
        probs = []
        for i in bad:
            qr = queries[i]
            if iou.stiou_zero_union[i]:
                probs.append(
                    Problem(
                        pred_file,
                        f"{qr.pred_path}.bboxes",
                        f"a non-zero spatio-temporal union with "
                        f"GT {qr.gt_path} (official: ZeroDivisionError)",
                        "predicted volume + GT volume - intersection = 0 (zero-area boxes)",
                    )
                )
            if iou.frame_zero_union[i]:
                probs.append(
                    Problem(
                        pred_file,
                        f"{qr.pred_path}.bboxes",
                        f"a non-zero box union with the GT box "
                        f"of the same frame in {qr.gt_path} (official: ZeroDivisionError)",
                        f"0/0 at frame {int(iou.first_bad_frame[i])} (zero-area boxes)",
                    )
                )
        raise InputError(f"{pred_file}: IoU undefined (0/0) for {bad.size} query set(s)", probs)
    rank = np.empty(len(queries), dtype=np.int64)
    rank[order] = np.arange(len(queries))
    per_query = VQ2DPerQuery(
        queries, scores, rank, iou, (pred_tr.t_start, pred_tr.t_end), (gt_tr.t_start, gt_tr.t_end)
    )
    return VQ2DReport(metrics, warnings, per_query)
