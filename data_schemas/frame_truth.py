"""The per-frame truth file the real-imagery builders write beside their annotations (`frame_truth.json`).

A VQ2D annotation holds only the response track (the last occurrence before the query frame); this file
says, for every valid query set, where its object is in *every* clip frame (earlier occurrences and the
frames after the query frame included), so that detections outside the response track can be judged too:

    {"version": 1,
     "queries": {"<clip_uid>/<annotation_index>_<qset_id>": {
         "present": [0 | 1, ...],                      # one per clip frame (5 fps), 0..num_frames-1
         "boxes": [[x1, y1, x2, y2] | null, ...],      # same length; a box exactly where present is 1
         "in_view": [0 | 1, ...]}}}                    # optional, same length; 1 only where present is 0

`in_view` marks frames the source annotation calls absent although part of the target can be seen (a
motorbike half out of the view): they stay absent for every official number, and the diagnostics can also
leave them out (eval/diagnostics.py).

Boxes are at original resolution in continuous pixel-corner coordinates, the convention of the
annotations (x2 = x + width). The key is the one `eagle_cli.vq2d.queries.QuerySpec.key` builds.

May import: eagle_cli.errors and eagle_cli.utils only.
"""

from __future__ import annotations

import math
import os
from typing import Any

from eagle_cli.errors import InputError, Problem

FRAME_TRUTH_VERSION = 1
FRAME_TRUTH_FILE = "frame_truth.json"


def frame_truth_key(clip_uid: str, annotation_index: int, qset_id: str) -> str:
    return f"{clip_uid}/{int(annotation_index)}_{qset_id}"


def _short(v: Any) -> str:
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _entry_problems(src: str, path: str, entry: Any) -> list[Problem]:
    if not isinstance(entry, dict):
        return [Problem(src, path, 'an object {"present": [...], "boxes": [...]}', type(entry).__name__)]
    probs = [
        Problem(src, f"{path}.{k}", "a list", "nothing" if k not in entry else type(entry[k]).__name__)
        for k in ("present", "boxes")
        if not isinstance(entry.get(k), list)
    ]
    extra = sorted(set(entry) - {"present", "boxes", "in_view"})
    if extra:
        probs.append(Problem(src, path, "only the keys present, boxes, in_view", f"also {extra}"))
    if "in_view" in entry and not isinstance(entry["in_view"], list):
        probs.append(Problem(src, f"{path}.in_view", "a list", type(entry["in_view"]).__name__))
    if probs:
        return probs
    present, boxes = entry["present"], entry["boxes"]
    if len(present) != len(boxes):
        want = f"{len(present)} entries (one per clip frame, as present)"
        return [Problem(src, f"{path}.boxes", want, str(len(boxes)))]
    for i, (p, b) in enumerate(zip(present, boxes, strict=True)):
        if p not in (0, 1) or isinstance(p, bool):
            probs.append(Problem(src, f"{path}.present[{i}]", "0 or 1", _short(p)))
            continue
        if b is None:
            if p == 1:
                probs.append(Problem(src, f"{path}.boxes[{i}]", "a box [x1, y1, x2, y2] (present 1)", "null"))
            continue
        if p == 0:
            probs.append(Problem(src, f"{path}.boxes[{i}]", "null (present is 0)", _short(b)))
        elif not (isinstance(b, list) and len(b) == 4 and all(_is_number(v) for v in b)):
            probs.append(Problem(src, f"{path}.boxes[{i}]", "4 finite numbers [x1, y1, x2, y2]", _short(b)))
        elif not (b[0] < b[2] and b[1] < b[3]):
            probs.append(Problem(src, f"{path}.boxes[{i}]", "x1 < x2 and y1 < y2", _short(b)))
    in_view = entry.get("in_view")
    if isinstance(in_view, list):
        if len(in_view) != len(present):
            want = f"{len(present)} entries (one per clip frame, as present)"
            return [*probs, Problem(src, f"{path}.in_view", want, str(len(in_view)))]
        for i, (p, v) in enumerate(zip(present, in_view, strict=True)):
            if v not in (0, 1) or isinstance(v, bool):
                probs.append(Problem(src, f"{path}.in_view[{i}]", "0 or 1", _short(v)))
            elif v == 1 and p == 1:
                probs.append(Problem(src, f"{path}.in_view[{i}]", "0 where present is 1", "1"))
    return probs


def check_frame_truth(obj: Any, source: str = "<memory>") -> None:
    """InputError listing every problem of a parsed frame-truth file (see the module docstring)."""
    if not isinstance(obj, dict):
        raise InputError(
            f"{source}: not a frame-truth file",
            [Problem(source, "", 'an object {"version": 1, "queries": {...}}', type(obj).__name__)],
        )
    probs: list[Problem] = []
    if obj.get("version") != FRAME_TRUTH_VERSION or isinstance(obj.get("version"), bool):
        probs.append(Problem(source, "version", str(FRAME_TRUTH_VERSION), _short(obj.get("version"))))
    queries = obj.get("queries")
    if not isinstance(queries, dict):
        found = "nothing" if "queries" not in obj else type(queries).__name__
        want = "an object keyed <clip_uid>/<annotation_index>_<qset_id>"
        probs.append(Problem(source, "queries", want, found))
        queries = {}
    for key, entry in queries.items():
        path = f'queries["{key}"]'
        clip, _, rest = str(key).rpartition("/")
        ai, sep, qid = rest.partition("_")
        if not (clip and sep and qid and ai.isdigit()):
            probs.append(Problem(source, path, "a key <clip_uid>/<annotation_index>_<qset_id>", _short(key)))
        probs += _entry_problems(source, path, entry)
    if probs:
        raise InputError(f"{source}: not a valid frame-truth file ({len(probs)} problem(s))", probs)


def read_frame_truth(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Load and check a frame-truth file -> the parsed dict ({"version": 1, "queries": {...}})."""
    from eagle_cli.utils.io import read_json

    obj = read_json(path)
    check_frame_truth(obj, str(path))
    return obj


def write_frame_truth(path: str | os.PathLike[str], queries: dict[str, dict[str, list[Any]]]) -> None:
    """Check, then write atomically, a frame-truth file with these entries."""
    from eagle_cli.utils.io import atomic_write_json

    obj = {"version": FRAME_TRUTH_VERSION, "queries": queries}
    check_frame_truth(obj, str(path))
    atomic_write_json(path, obj)
