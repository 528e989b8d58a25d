"""Per-query records + GT response tracks + frame truth -> eval.diagnostics' arrays (bench and report).

`frame_truth.json` (data_schemas/frame_truth.py) says per clip frame whether a query's target is present;
this module pairs each query's entry with its record (PRED.json.queries/...) and GT query set, checks that
the entry covers every frame they name, and calls eval.diagnostics.diagnose_query. The maths is there.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from eagle_cli.errors import InputError, Problem
from eagle_cli.vq2d.queries import iter_query_specs
from eagle_cli.vq2d.records import record_path
from eval.diagnostics import QueryDiagnosis, diagnose_query

XYWH = ("x", "y", "width", "height")


def frame_area(qs: Mapping[str, Any]) -> np.ndarray:
    """(g,) frame pixels (original_width x original_height) per GT response-track box: the box's own
    size fields, else the visual crop's; NaN where neither has them."""
    vc = qs.get("visual_crop") or {}
    out = []
    for b in qs.get("response_track") or []:
        w = b.get("original_width", vc.get("original_width"))
        h = b.get("original_height", vc.get("original_height"))
        out.append(float(w) * float(h) if w is not None and h is not None else np.nan)
    return np.asarray(out, dtype=np.float64)


def truth_problems(key: str, entry: Mapping[str, Any] | None, record: Mapping[str, Any],
                   qs: Mapping[str, Any], source: str) -> list[Problem]:
    """What makes a frame-truth entry unusable for this query: missing, or shorter than the frames its
    record and GT track name."""
    path = f'queries["{key}"]'
    if entry is None:
        return [Problem(source, path, "an entry for every query set of the annotations", "none")]
    named = [*record.get("frames", []), *(b["fno"] for b in record["response_track"]["bboxes"]),
             *(b["frame_number"] for b in qs.get("response_track") or [])]
    n = len(entry["present"])
    last = max((int(f) for f in named), default=-1)
    if last >= n:
        return [Problem(source, f"{path}.present", f"a value per clip frame up to frame {last} (the record "
                        "and the GT track name it)", f"{n} frames")]
    return []


def diagnose_record(record: Mapping[str, Any], qs: Mapping[str, Any], present: Any, in_view: Any = None
                    ) -> QueryDiagnosis:
    """One query: its record (frames, scores or presence, boxes, response_track), its GT query set, its
    presence list (one 0/1 per clip frame, long enough: truth_problems) and, when the frame truth has one,
    its in_view list (absent frames that show part of the target)."""
    boxes = np.asarray([[np.nan] * 4 if b is None else b for b in record["boxes"]], dtype=np.float64)
    bb = record["response_track"]["bboxes"]
    window = [int(b["fno"]) for b in bb]
    wboxes = np.asarray([[b["x1"], b["y1"], b["x2"], b["y2"]] for b in bb], dtype=np.float64)
    rt = qs.get("response_track") or []
    gt_frames = [int(b["frame_number"]) for b in rt]
    xywh = np.asarray([[float(b[k]) for k in XYWH] for b in rt], dtype=np.float64).reshape(-1, 4)
    gt_boxes = np.concatenate([xywh[:, :2], xywh[:, :2] + xywh[:, 2:]], axis=1)
    # the presence AUC is of the curve the window rule reads: a run's presence curve when it has one
    curve = record["presence"] if record.get("presence") is not None else record["scores"]
    scores = [np.nan if v is None else float(v) for v in curve]
    return diagnose_query(record["frames"], np.nan_to_num(scores, nan=0.0), boxes, window, wboxes,
                          gt_frames, gt_boxes, np.asarray(present, dtype=bool), frame_area(qs),
                          None if in_view is None else np.asarray(in_view, dtype=bool))


def diagnose_run(annotations: Mapping[str, Any], out: str | Path, truth: Mapping[str, Mapping[str, Any]],
                 source: str, tracks: Mapping[str, Mapping[str, Any]] | None = None
                 ) -> dict[str, QueryDiagnosis]:
    """QuerySpec.key -> QueryDiagnosis for every valid query set with a GT track, from the records of the
    prediction file `out` and `truth` (frame_truth.json's "queries", read from `source`); `tracks`
    (QuerySpec.key -> response track {bboxes, score}) replaces the records' own windows, for a run's
    records post-processed again. One InputError lists every entry that is missing or too short."""
    qsets = {}
    for video in annotations["videos"]:
        for clip in video["clips"]:
            for ai, a in enumerate(clip["annotations"]):
                for qid, qs in a["query_sets"].items():
                    qsets[f"{clip['clip_uid']}/{ai}_{qid}"] = qs
    found, problems = {}, []
    for spec in iter_query_specs(annotations):
        qs = qsets[spec.key]
        if not qs.get("response_track"):
            continue
        record = json.loads(record_path(out, spec).read_text(encoding="utf-8"))
        if tracks is not None:
            record["response_track"] = tracks[spec.key]
        entry = truth.get(spec.key)
        bad = truth_problems(spec.key, entry, record, qs, source)
        problems += bad
        if not bad:
            found[spec.key] = diagnose_record(record, qs, entry["present"], entry.get("in_view"))
    if problems:
        raise InputError(f"{source}: frame truth does not cover the queries", problems)
    return found
