"""VQ2D files: annotations `vq_<split>.json` (v1, v1.0.5, v2, test-unannotated) and challenge predictions."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Discriminator, Tag

from data_schemas._types import Bool, Int, Loose, Number, Str


class Box(Loose):
    """GT box: top-left xywh in pixels at original resolution, `frame_number` = clip frame (5 fps)."""

    frame_number: Int
    x: Number
    y: Number
    width: Number
    height: Number
    rotation: Number | None = None
    original_width: Int | None = None
    original_height: Int | None = None
    video_frame_number: Int | None = None


class QuerySet(Loose):
    """A valid query set. `response_track` is absent in vq_test_unannotated.json."""

    is_valid: Bool
    query_frame: Int
    visual_crop: Box
    response_track: list[Box] | None = None
    query_video_frame: Int | None = None
    object_title: Str | None = None
    errors: list[Any] | None = None
    warnings: list[Any] | None = None


class InvalidQuerySet(Loose):
    """`is_valid: false`: the official code reads nothing else, so neither does the schema."""

    is_valid: Literal[False]


def query_set_tag(v: Any) -> str:
    """A query set (dict or model) -> "invalid" when is_valid is False, else "valid" (the union's tag)."""
    if isinstance(v, dict):
        return "invalid" if v.get("is_valid") is False else "valid"
    return "invalid" if getattr(v, "is_valid", True) is False else "valid"


AnyQuerySet = Annotated[
    Annotated[QuerySet, Tag("valid")] | Annotated[InvalidQuerySet, Tag("invalid")],
    Discriminator(query_set_tag),
]


class Annotation(Loose):
    annotation_uid: Str | None = None  # absent in v1
    query_sets: dict[str, AnyQuerySet]


class Clip(Loose):
    clip_uid: Str | None
    annotations: list[Annotation]


class Video(Loose):
    video_uid: Str
    clips: list[Clip]


class VQ2DAnnotations(Loose):
    """`vq_{train,val}.json` (v1 / v1.0.5 / v2) or `vq_test_unannotated.json`."""

    version: Str
    videos: list[Video]
    date: Str | None = None
    description: Str | None = None


class PredBox(Loose):
    """Predicted box: x1y1x2y2 pixels at original resolution, `fno` = clip frame (5 fps)."""

    fno: Int
    x1: Number
    y1: Number
    x2: Number
    y2: Number


class PredQuerySet(Loose):
    bboxes: list[PredBox]
    score: Number


class Prediction(Loose):
    annotation_uid: Str | None = None
    query_sets: dict[str, PredQuerySet]


class PredClip(Loose):
    clip_uid: Str | None
    predictions: list[Prediction]


class PredVideo(Loose):
    video_uid: Str
    clips: list[PredClip]


class PredResults(Loose):
    videos: list[PredVideo]


class VQ2DPredictions(Loose):
    """The VQ2D challenge (EvalAI) prediction file."""

    version: Str
    challenge: Str
    results: PredResults
