"""The VQ2D challenge prediction file: the one builder of its layout, and its integer boxes.

Layout (the official writer's): `version` copied from the annotations, `challenge`
"ego4d_vq2d_challenge", videos / clips / annotations in the annotations' order (the official scorer
matches positionally), one {bboxes, score} per *valid* query set, boxes x1y1x2y2 as ints at original
resolution; a valid query set with no track gets the empty track, score 0.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from eval.constants import CHALLENGE


def empty_track() -> dict[str, Any]:
    """The official writer's track of a query set with no prediction (a new dict each call)."""
    return {"bboxes": [], "score": 0.0}


def clip_boxes_to_frame(boxes: np.ndarray, w: int, h: int) -> np.ndarray:
    """(n, 4) xyxy -> a copy with x clipped to [0, w] and y to [0, h]."""
    out = boxes.copy()
    out[:, [0, 2]] = np.clip(out[:, [0, 2]], 0, w)
    out[:, [1, 3]] = np.clip(out[:, [1, 3]], 0, h)
    return out


def boxes_to_challenge_ints(boxes: np.ndarray, w: int, h: int) -> np.ndarray:
    """(n, 4) float xyxy original pixels -> (n, 4) int64, rounded, clipped, at least 1 px wide and high."""
    b = np.rint(clip_boxes_to_frame(boxes, w, h)).astype(np.int64)
    b[:, 2] = np.maximum(b[:, 2], np.minimum(b[:, 0] + 1, w))
    b[:, 3] = np.maximum(b[:, 3], np.minimum(b[:, 1] + 1, h))
    b[:, 0] = np.minimum(b[:, 0], b[:, 2] - 1)
    b[:, 1] = np.minimum(b[:, 1], b[:, 3] - 1)
    return b


def build_predictions(
    annotations: dict[str, Any], tracks: dict[str, dict[str, Any]], clips_only: set[str] | None = None
) -> dict[str, Any]:
    """Challenge file mirroring `annotations`; `tracks` maps QuerySpec.key -> {bboxes, score}.

    `clips_only` (a shard's part file): only these clips, and only the videos that hold one."""
    videos = []
    for video in annotations.get("videos", []):
        clips = []
        for clip in video.get("clips", []):
            if clips_only is not None and clip.get("clip_uid") not in clips_only:
                continue
            preds = []
            for ai, ann in enumerate(clip.get("annotations", [])):
                qsets = {}
                for qid, qs in ann.get("query_sets", {}).items():
                    if not qs.get("is_valid", False):
                        continue
                    key = f"{clip.get('clip_uid')}/{ai}_{qid}"
                    qsets[str(qid)] = tracks[key] if key in tracks else empty_track()
                pred: dict[str, Any] = {"query_sets": qsets}
                if "annotation_uid" in ann:
                    pred = {"annotation_uid": ann["annotation_uid"], **pred}
                preds.append(pred)
            clips.append({"clip_uid": clip.get("clip_uid"), "predictions": preds})
        if clips_only is None or clips:
            videos.append({"video_uid": video["video_uid"], "clips": clips})
    return {"version": annotations.get("version"), "challenge": CHALLENGE, "results": {"videos": videos}}


def gt_box_to_pred_box(b: dict[str, Any]) -> dict[str, Any]:
    """GT box {frame_number, x, y, width, height} (xywh) -> prediction box {fno, x1, y1, x2, y2}."""
    return {"fno": b["frame_number"], "x1": b["x"], "y1": b["y"], "x2": b["x"] + b["width"],
            "y2": b["y"] + b["height"]}


def annotations_to_predictions(gt: dict[str, Any], score: float = 1.0) -> dict[str, Any]:
    """The challenge file (`build_predictions`) whose track for every valid query set is its GT
    response track with score `score`: the perfect prediction, for tests and sanity checks."""
    tracks: dict[str, dict[str, Any]] = {}
    for video in gt.get("videos", []):
        for clip in video.get("clips", []):
            for ai, ann in enumerate(clip.get("annotations", [])):
                for qid, qs in ann.get("query_sets", {}).items():
                    if qs.get("is_valid", False) and qs.get("response_track") is not None:
                        bboxes = [gt_box_to_pred_box(b) for b in qs["response_track"]]
                        tracks[f"{clip.get('clip_uid')}/{ai}_{qid}"] = {"bboxes": bboxes, "score": score}
    return build_predictions(gt, tracks)
