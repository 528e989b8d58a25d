"""Conversions between VQ2D files."""

from __future__ import annotations

from typing import Any

CHALLENGE = "ego4d_vq2d_challenge"


def gt_box_to_pred_box(b: dict[str, Any]) -> dict[str, Any]:
    """GT box {frame_number, x, y, width, height} (xywh) -> prediction box {fno, x1, y1, x2, y2}."""
    return {
        "fno": b["frame_number"],
        "x1": b["x"],
        "y1": b["y"],
        "x2": b["x"] + b["width"],
        "y2": b["y"] + b["height"],
    }


def annotations_to_predictions(gt: dict[str, Any], score: float = 1.0) -> dict[str, Any]:
    """Challenge-format predictions that repeat the GT response track of every valid query set.

    Same videos / clips / annotations order as the GT (the official scorer matches by position),
    `version` copied from the GT like the official writer; invalid query sets are left out.
    """
    videos = []
    for video in gt["videos"]:
        clips = []
        for clip in video["clips"]:
            preds = []
            for ann in clip["annotations"]:
                qsets = {}
                for q, qs in ann.get("query_sets", {}).items():
                    if qs.get("is_valid") and qs.get("response_track") is not None:
                        qsets[q] = {
                            "bboxes": [gt_box_to_pred_box(b) for b in qs["response_track"]],
                            "score": score,
                        }
                pred = {"query_sets": qsets}
                if ann.get("annotation_uid") is not None:
                    pred = {"annotation_uid": ann["annotation_uid"], **pred}
                preds.append(pred)
            clips.append({"clip_uid": clip["clip_uid"], "predictions": preds})
        videos.append({"video_uid": video["video_uid"], "clips": clips})
    return {"version": gt["version"], "challenge": CHALLENGE, "results": {"videos": videos}}
