"""VQ3D files: annotations `vq3d_<split>.json`, the merged results file, and the VQ2D->VQ3D mapping."""

from __future__ import annotations

from pydantic import Field, RootModel, model_validator

from data_schemas._types import Int, Loose, Number, Str, Vec3


class XYZ(Loose):
    x: Number
    y: Number
    z: Number


class Box3D(Loose):
    """`3d_annotation_k`: centre `position` (scan coordinates), `rotation` (radians), `dimension` (metres)."""

    position: XYZ
    dimension: XYZ
    rotation: XYZ | None = None


class QuerySet3D(Loose):
    """The test template has empty query sets, so the 3-D boxes are optional in annotation files."""

    object_title: Str | None = None
    annotation_1: Box3D | None = Field(None, alias="3d_annotation_1")
    annotation_2: Box3D | None = Field(None, alias="3d_annotation_2")


class Annotation3D(Loose):
    """`{}` entries exist (5 in val, 7 in test): they are skipped but keep their index."""

    annotation_uid: Str | None = None
    query_sets: dict[str, QuerySet3D] | None = None


class Clip3D(Loose):
    clip_uid: Str | None
    annotations: list[Annotation3D]


class Video3D(Loose):
    video_uid: Str
    clips: list[Clip3D]
    split: Str | None = None
    scan_uid: Str | None = None


class VQ3DAnnotations(Loose):
    videos: list[Video3D]
    version: Str | None = None
    date: Str | None = None
    description: Str | None = None


class ResultQuerySet(QuerySet3D):
    """A query set of the merged results file; queries without predictions stay (they count in total)."""

    gt_3d_vec_world_1: Vec3 | None = None
    gt_3d_vec_world_2: Vec3 | None = None
    gt_3d_vec_1: Vec3 | None = None
    gt_3d_vec_2: Vec3 | None = None
    pred_3d_vec_world: Vec3 | None = None
    pred_3d_vec: Vec3 | None = None

    @model_validator(mode="after")
    def _needed_for_scoring(self) -> ResultQuerySet:
        need = []
        if self.pred_3d_vec_world is not None:
            for name, val in (
                ("3d_annotation_1", self.annotation_1),
                ("3d_annotation_2", self.annotation_2),
                ("gt_3d_vec_world_1", self.gt_3d_vec_world_1),
            ):
                if val is None:
                    need.append(name)
        if self.pred_3d_vec is not None and self.gt_3d_vec_1 is None:
            need.append("gt_3d_vec_1")
        if need:
            raise ValueError(f"fields needed to score this prediction: {', '.join(need)}")
        return self


class ResultAnnotation(Annotation3D):
    query_sets: dict[str, ResultQuerySet] | None = None


class ResultClip(Clip3D):
    annotations: list[ResultAnnotation]


class ResultVideo(Video3D):
    clips: list[ResultClip]


class VQ3DResults(VQ3DAnnotations):
    """Official merged layout: `vq3d_<split>.json` plus `gt_3d_vec*` and `pred_3d_vec*` per query set."""

    videos: list[ResultVideo]


class MappingEntry(Loose):
    ai: Int  # VQ2D annotation index in the same clip of vq_<split>.json
    qset_id: Str


class VQ2DToVQ3DMapping(RootModel[dict[str, dict[str, dict[str, dict[str, MappingEntry]]]]]):
    """`{video_uid: {clip_uid: {str(ai_vq3d): {qid_vq3d: {"ai": int, "qset_id": str}}}}}`."""
