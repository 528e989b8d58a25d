"""The per-query records `eagle report` draws from (PRED.json.queries/<clip>/<ai>_<q>.json), checked.

A missing record is allowed (a bare challenge file: the page has the tables but no curve); a record that
is there but unreadable, of the wrong shape or of another query is an input error naming the file, the
JSON path, what was expected and what was found.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from eagle_cli.errors import Problem
from eagle_cli.utils.names import describe as _describe
from eagle_cli.utils.names import is_plain_name, plain_name_problems


def _is_int(v: Any) -> bool:
    return type(v) is int


def _is_num(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _list_problems(rec: dict[str, Any], key: str, n: int | None, ok: Any, want: str, src: str,
                   required: bool = True) -> list[Problem]:
    """rec[key] must be a list (of length n when given) whose items pass `ok`."""
    if key not in rec:
        return [Problem(src, key, f"a list of {want}", "nothing")] if required else []
    v = rec[key]
    if not isinstance(v, list):
        return [Problem(src, key, f"a list of {want}", _describe(v))]
    if n is not None and len(v) != n:
        return [Problem(src, key, f"{n} values (one per entry of frames)", f"{len(v)}")]
    for i, x in enumerate(v):
        if not ok(x):
            return [Problem(src, f"{key}[{i}]", want, _describe(x))]
    return []


def _box(x: Any) -> bool:
    return x is None or (isinstance(x, list) and len(x) == 4 and all(_is_num(c) for c in x))


def record_problems(rec: Any, src: str, query: Any) -> list[Problem]:
    """What makes a per-query record unusable for the report: the fields the page reads (frames, scores,
    smoothed, boxes, presence, query_frame, response_track, postprocess, method) and the query it is of
    (clip_uid, annotation_index, qset_id must be those of `query`, an eval.vq2d_match.Query)."""
    if not isinstance(rec, dict):
        return [Problem(src, "(top level)", "a per-query record (a JSON object)", _describe(rec))]
    probs: list[Problem] = []
    for key, want, ok in (("clip_uid", query.clip_uid, lambda v: v == query.clip_uid),
                          ("annotation_index", query.annotation_index,
                           lambda v: _is_int(v) and v == query.annotation_index),
                          ("qset_id", str(query.qset_id), lambda v: str(v) == str(query.qset_id))):
        if not ok(rec.get(key)):
            probs.append(Problem(src, key, f"{json.dumps(want)} (the record of this query)",
                                 _describe(rec.get(key)) if key in rec else "nothing"))
    if not isinstance(rec.get("method"), str):
        probs.append(Problem(src, "method", "a string", _describe(rec.get("method"))))
    qf = rec.get("query_frame")
    if not _is_int(qf) or qf < 0:
        probs.append(Problem(src, "query_frame", "a frame number >= 0", _describe(qf)))
    frames = rec.get("frames")
    fp = _list_problems(rec, "frames", None, lambda x: _is_int(x) and x >= 0, "frame numbers >= 0", src)
    probs += fp
    n = len(frames) if not fp else None
    probs += _list_problems(rec, "scores", n, lambda x: _is_num(x) and x == x, "numbers", src)
    probs += _list_problems(rec, "smoothed", n, lambda x: x is None or _is_num(x), "numbers or null", src)
    probs += _list_problems(rec, "boxes", n, _box, "[x1, y1, x2, y2] boxes or null", src)
    if rec.get("presence") is not None:
        probs += _list_problems(rec, "presence", n, lambda x: x is None or _is_num(x), "numbers or null", src)
    rt = rec.get("response_track")
    if not isinstance(rt, dict):
        probs.append(Problem(src, "response_track", "an object with bboxes and score", _describe(rt)))
    else:
        if not _is_num(rt.get("score")):
            probs.append(Problem(src, "response_track.score", "a number", _describe(rt.get("score"))))
        bb = rt.get("bboxes")
        if not isinstance(bb, list):
            probs.append(Problem(src, "response_track.bboxes", "a list of boxes", _describe(bb)))
        else:
            for i, b in enumerate(bb):
                ok = isinstance(b, dict) and _is_int(b.get("fno")) and b["fno"] >= 0 and all(
                    _is_num(b.get(k)) for k in ("x1", "y1", "x2", "y2"))
                if not ok:
                    probs.append(Problem(src, f"response_track.bboxes[{i}]",
                                         "a box {fno >= 0, x1, y1, x2, y2} of numbers", _describe(b)))
                    break
    post = rec.get("postprocess")
    if post is not None:
        if not isinstance(post, dict):
            probs.append(Problem(src, "postprocess", "an object (fallback, peak_idx, window_idx)",
                                 _describe(post)))
        else:
            peak = post.get("peak_idx")
            if peak is not None and n is not None and (not _is_int(peak) or not 0 <= peak < n):
                probs.append(Problem(src, "postprocess.peak_idx",
                                     f"null or an index into frames (0..{(n or 0) - 1})", _describe(peak)))
    return probs


def read_record(path: Path, query: Any) -> tuple[dict[str, Any] | None, list[Problem]]:
    """(record, []) for a good record, (None, []) when there is none, (None, problems) for a bad one."""
    if not path.exists():
        return None, []
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        return None, [Problem(str(path), f"line {exc.lineno} column {exc.colno}", "a JSON per-query record",
                              f"invalid JSON ({exc.msg})")]
    except UnicodeDecodeError as exc:
        return None, [Problem(str(path), "", "a JSON per-query record (UTF-8 text)", f"bytes ({exc.reason})")]
    except OSError as exc:
        what = "a folder" if path.is_dir() else f"an unreadable file ({exc.strerror or exc})"
        return None, [Problem(str(path), "", "a JSON per-query record", what)]
    probs = record_problems(rec, str(path), query)
    return (None, probs) if probs else (rec, [])


def clip_uid_problems(query: Any, gt_file: str) -> list[Problem]:
    """A GT clip uid names the folders of its records and cache: it must be a plain name (None: no clip)."""
    if query.clip_uid is None or is_plain_name(query.clip_uid):
        return []
    return plain_name_problems(gt_file, f"videos[{query.video_index}].clips[{query.clip_index}].clip_uid",
                               query.clip_uid)
