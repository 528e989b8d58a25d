"""Fast validation of the large VQ2D files: TypedDict mirrors of the models in `vq2d.py`.

pydantic builds no model instances for TypedDicts, which makes checking a 4.7k-query file several
times faster (the scorer runs this on every call). The constraints are the same as the models'
(tests/test_schemas_fast.py compares the problems both report); `validate()` still returns models.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import Discriminator, Tag, TypeAdapter
from typing_extensions import NotRequired, TypedDict

from data_schemas._types import Bool, Int, Number, Str
from data_schemas.vq2d import query_set_tag


class BoxTD(TypedDict):
    frame_number: Int
    x: Number
    y: Number
    width: Number
    height: Number
    rotation: NotRequired[Number | None]
    original_width: NotRequired[Int | None]
    original_height: NotRequired[Int | None]
    video_frame_number: NotRequired[Int | None]


class QuerySetTD(TypedDict):
    is_valid: Bool
    query_frame: Int
    visual_crop: BoxTD
    response_track: NotRequired[list[BoxTD] | None]
    query_video_frame: NotRequired[Int | None]
    object_title: NotRequired[Str | None]
    errors: NotRequired[list[Any] | None]
    warnings: NotRequired[list[Any] | None]


class InvalidQuerySetTD(TypedDict):
    is_valid: Literal[False]


AnyQuerySetTD = Annotated[
    Annotated[QuerySetTD, Tag("valid")] | Annotated[InvalidQuerySetTD, Tag("invalid")],
    Discriminator(query_set_tag),
]


class AnnotationTD(TypedDict):
    annotation_uid: NotRequired[Str | None]
    query_sets: dict[str, AnyQuerySetTD]


class ClipTD(TypedDict):
    clip_uid: Str | None
    annotations: list[AnnotationTD]


class VideoTD(TypedDict):
    video_uid: Str
    clips: list[ClipTD]


class VQ2DAnnotationsTD(TypedDict):
    version: Str
    videos: list[VideoTD]
    date: NotRequired[Str | None]
    description: NotRequired[Str | None]


class PredBoxTD(TypedDict):
    fno: Int
    x1: Number
    y1: Number
    x2: Number
    y2: Number


class PredQuerySetTD(TypedDict):
    bboxes: list[PredBoxTD]
    score: Number


class PredictionTD(TypedDict):
    annotation_uid: NotRequired[Str | None]
    query_sets: dict[str, PredQuerySetTD]


class PredClipTD(TypedDict):
    clip_uid: Str | None
    predictions: list[PredictionTD]


class PredVideoTD(TypedDict):
    video_uid: Str
    clips: list[PredClipTD]


class PredResultsTD(TypedDict):
    videos: list[PredVideoTD]


class VQ2DPredictionsTD(TypedDict):
    version: Str
    challenge: Str
    results: PredResultsTD


_ADAPTERS: dict[str, TypeAdapter] = {}
_TYPES = {"vq2d_annotations": VQ2DAnnotationsTD, "vq2d_predictions": VQ2DPredictionsTD}


def fast_adapter(kind: str) -> TypeAdapter | None:
    if kind not in _TYPES:
        return None
    if kind not in _ADAPTERS:
        _ADAPTERS[kind] = TypeAdapter(_TYPES[kind])
    return _ADAPTERS[kind]
