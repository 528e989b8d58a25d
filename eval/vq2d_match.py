"""Pair VQ2D ground-truth query sets with challenge predictions, collecting every problem.

Official `evaluate_vq.py` zips videos, clips and annotations by position and asserts on the first
mismatch. Here the same rules are checked (position mode) or predictions are looked up by
(clip_uid, annotation_uid, query-set id) (uid mode), and all problems are reported at once.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from eagle_cli.errors import InputError, Problem
from eval.constants import CHALLENGE

EMPTY_PREDICTION: dict[str, Any] = {"bboxes": [], "score": 0.0}  # what the official writer fills in


@dataclass
class Query:
    """One valid GT query set and its prediction (None when missing)."""

    index: int
    video_index: int
    clip_index: int
    video_uid: str
    clip_uid: str | None
    annotation_index: int
    annotation_uid: str | None
    qset_id: str
    gt_path: str
    gt: dict[str, Any]
    pred_path: str | None = None
    pred: dict[str, Any] | None = None
    missing: bool = False


@dataclass
class Matching:
    queries: list[Query]
    warnings: list[str] = field(default_factory=list)


def qset_path(prefix: str, v: int, c: int, a: int, leaf: str, q: str) -> str:
    return f'{prefix}videos[{v}].clips[{c}].{leaf}[{a}].query_sets["{q}"]'


def _valid_gt_queries(gt: dict[str, Any]) -> list[Query]:
    out: list[Query] = []
    for v, video in enumerate(gt.get("videos", [])):
        for c, clip in enumerate(video.get("clips", [])):
            for a, ann in enumerate(clip.get("annotations", [])):
                for q, qs in ann.get("query_sets", {}).items():
                    if not qs.get("is_valid", False):
                        continue
                    out.append(
                        Query(
                            len(out),
                            v,
                            c,
                            video.get("video_uid"),
                            clip.get("clip_uid"),
                            a,
                            ann.get("annotation_uid"),
                            q,
                            qset_path("", v, c, a, "annotations", q),
                            qs,
                        )
                    )
    return out


def _header_problems(gt: dict, pred: dict, gt_file: str, pred_file: str) -> list[Problem]:
    probs = []
    if pred.get("challenge") != CHALLENGE:
        probs.append(Problem(pred_file, "challenge", f'"{CHALLENGE}"', repr(pred.get("challenge"))))
    if pred.get("version") != gt.get("version"):
        probs.append(
            Problem(
                pred_file,
                "version",
                f"the GT version {gt.get('version')!r} (from {gt_file})",
                repr(pred.get("version")),
            )
        )
    return probs


def _match_position(
    gt: dict, pred: dict, gt_file: str, pred_file: str, probs: list[Problem]
) -> dict[tuple[int, int, int], tuple[str, dict]]:
    """-> {(v, c, a): (pred annotation path, pred annotation)} for positionally aligned annotations."""
    aligned: dict[tuple[int, int, int], tuple[str, dict]] = {}
    gv, pv = gt.get("videos", []), pred.get("results", {}).get("videos", [])
    if len(gv) != len(pv):
        probs.append(
            Problem(
                pred_file,
                "results.videos",
                f"{len(gv)} videos in GT order (as in {gt_file})",
                f"{len(pv)} videos",
            )
        )
    for v, (gvid, pvid) in enumerate(zip(gv, pv, strict=False)):
        if gvid.get("video_uid") != pvid.get("video_uid"):
            probs.append(
                Problem(
                    pred_file,
                    f"results.videos[{v}].video_uid",
                    repr(gvid.get("video_uid")),
                    repr(pvid.get("video_uid")),
                )
            )
            continue
        gc, pc = gvid.get("clips", []), pvid.get("clips", [])
        if len(gc) != len(pc):
            probs.append(
                Problem(pred_file, f"results.videos[{v}].clips", f"{len(gc)} clips", f"{len(pc)} clips")
            )
        for c, (gclip, pclip) in enumerate(zip(gc, pc, strict=False)):
            if gclip.get("clip_uid") != pclip.get("clip_uid"):
                probs.append(
                    Problem(
                        pred_file,
                        f"results.videos[{v}].clips[{c}].clip_uid",
                        repr(gclip.get("clip_uid")),
                        repr(pclip.get("clip_uid")),
                    )
                )
                continue
            ga, pa = gclip.get("annotations", []), pclip.get("predictions", [])
            if len(ga) != len(pa):
                probs.append(
                    Problem(
                        pred_file,
                        f"results.videos[{v}].clips[{c}].predictions",
                        f"{len(ga)} predictions (one per GT annotation)",
                        f"{len(pa)}",
                    )
                )
                continue
            for a, pann in enumerate(pa):
                aligned[(v, c, a)] = (f"results.videos[{v}].clips[{c}].predictions[{a}]", pann)
    return aligned


def _match_uid(
    gt: dict, pred: dict, gt_file: str, pred_file: str, probs: list[Problem]
) -> dict[tuple[str | None, str | None, str], tuple[str, dict]]:
    """-> {(clip_uid, annotation_uid, qset_id): (pred query-set path, pred query set)}."""
    index: dict[tuple[str | None, str | None, str], tuple[str, dict]] = {}
    for v, pvid in enumerate(pred.get("results", {}).get("videos", [])):
        for c, pclip in enumerate(pvid.get("clips", [])):
            for a, pann in enumerate(pclip.get("predictions", [])):
                apath = f"results.videos[{v}].clips[{c}].predictions[{a}]"
                auid = pann.get("annotation_uid")
                if auid is None:
                    probs.append(
                        Problem(
                            pred_file,
                            f"{apath}.annotation_uid",
                            "an annotation_uid (required by --match uid)",
                            "none",
                        )
                    )
                    continue
                for q, pqs in pann.get("query_sets", {}).items():
                    key = (pclip.get("clip_uid"), auid, q)
                    path = f'{apath}.query_sets["{q}"]'
                    if key in index:
                        probs.append(
                            Problem(
                                pred_file,
                                path,
                                "one prediction per query set",
                                f"a second one (first at {index[key][0]})",
                            )
                        )
                        continue
                    index[key] = (path, pqs)
    return index


def _pair_by_position(
    gt: dict, pred: dict, queries: list[Query], gt_file: str, pred_file: str, probs: list[Problem]
) -> list[Problem]:
    """Official pairing: zip by file position (uids checked). Sets qr.pred; -> missing-prediction problems."""
    missing: list[Problem] = []
    aligned = _match_position(gt, pred, gt_file, pred_file, probs)
    for v, video in enumerate(gt.get("videos", [])):
        for c, clip in enumerate(video.get("clips", [])):
            for a, ann in enumerate(clip.get("annotations", [])):
                got = aligned.get((v, c, a))
                if got is None:
                    continue
                apath, pann = got
                gq = ann.get("query_sets", {})
                for q in pann.get("query_sets", {}):
                    if q not in gq:
                        probs.append(
                            Problem(
                                pred_file,
                                f'{apath}.query_sets["{q}"]',
                                f"a query-set id of GT annotation {list(gq)}",
                                repr(q),
                            )
                        )
    by_pos = {}
    for (v, c, a), (apath, pann) in aligned.items():
        for q, pqs in pann.get("query_sets", {}).items():
            by_pos[(v, c, a, q)] = (f'{apath}.query_sets["{q}"]', pqs)
    for qr in queries:
        v, c = qr.video_index, qr.clip_index
        got = by_pos.get((v, c, qr.annotation_index, qr.qset_id))
        if got is None and (v, c, qr.annotation_index) in aligned:
            missing.append(
                Problem(
                    pred_file,
                    qset_path("results.", v, c, qr.annotation_index, "predictions", qr.qset_id),
                    f"a prediction for valid GT query set {qr.gt_path} "
                    f"(clip {qr.clip_uid}, annotation {qr.annotation_uid})",
                    "none",
                )
            )
        if got is not None:
            qr.pred_path, qr.pred = got
    return missing


def _pair_by_uid(
    gt: dict, pred: dict, queries: list[Query], gt_file: str, pred_file: str, probs: list[Problem]
) -> list[Problem]:
    """Pairing by (clip_uid, annotation_uid, query-set id). Sets qr.pred; -> missing-prediction problems."""
    missing: list[Problem] = []
    index = _match_uid(gt, pred, gt_file, pred_file, probs)
    gt_keys = {}
    for v, video in enumerate(gt.get("videos", [])):
        for c, clip in enumerate(video.get("clips", [])):
            for a, ann in enumerate(clip.get("annotations", [])):
                auid = ann.get("annotation_uid")
                if auid is None and any(qs.get("is_valid") for qs in ann.get("query_sets", {}).values()):
                    probs.append(
                        Problem(
                            gt_file,
                            f"videos[{v}].clips[{c}].annotations[{a}].annotation_uid",
                            "an annotation_uid (--match uid; v1 files have none: use --match position)",
                            "none",
                        )
                    )
                for q in ann.get("query_sets", {}):
                    gt_keys[(clip.get("clip_uid"), auid, q)] = True
    for key, (path, _) in index.items():
        if key not in gt_keys:
            probs.append(
                Problem(
                    pred_file,
                    path,
                    "a query set present in the GT (clip_uid, annotation_uid, id)",
                    f"clip {key[0]}, annotation {key[1]}, query set {key[2]!r}",
                )
            )
    for qr in queries:
        got = index.get((qr.clip_uid, qr.annotation_uid, qr.qset_id))
        if got is None:
            missing.append(
                Problem(
                    pred_file,
                    "results",
                    f"a prediction for valid GT query set {qr.gt_path} "
                    f"(clip {qr.clip_uid}, annotation {qr.annotation_uid}, "
                    f"query set {qr.qset_id!r})",
                    "none",
                )
            )
        else:
            qr.pred_path, qr.pred = got
    return missing


def match_predictions(
    gt: dict[str, Any],
    pred: dict[str, Any],
    *,
    match: str = "position",
    allow_missing: bool = False,
    gt_file: str = "<gt>",
    pred_file: str = "<pred>",
) -> Matching:
    """Valid GT query sets (GT order: videos, clips, annotations, query_sets key order) with their
    predictions. Raises InputError listing every structural problem or missing prediction."""
    if match not in ("position", "uid"):
        raise InputError(f"--match must be 'position' or 'uid', found {match!r}")
    probs = _header_problems(gt, pred, gt_file, pred_file)
    queries = _valid_gt_queries(gt)
    pair = _pair_by_position if match == "position" else _pair_by_uid
    missing = pair(gt, pred, queries, gt_file, pred_file, probs)
    if probs:
        raise InputError(f"{pred_file}: predictions do not match {gt_file} ({len(probs)} problem(s))", probs)
    warnings: list[str] = []
    unmatched = [qr for qr in queries if qr.pred is None]
    if unmatched and not allow_missing:
        raise InputError(
            f"{pred_file}: {len(unmatched)} valid query set(s) have no prediction "
            "(pass --allow-missing to score them as empty tracks with score 0.0)",
            missing,
        )
    for qr in unmatched:
        qr.pred = dict(EMPTY_PREDICTION, bboxes=[])
        qr.missing = True
    if unmatched:
        warnings.append(f"{len(unmatched)} missing prediction(s) scored as empty tracks with score 0.0")
    return Matching(queries, warnings)
