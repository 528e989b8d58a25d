"""The query sets of a VQ2D annotation file, and the model input built for one of them.

`QuerySpec` is one valid query set in the order the official scorer walks the file (video, clip,
annotation, query-set key); `build_query` turns it and its clip's frame cache into the model's
`QueryInput` (visual crop box mapped to letterbox pixels).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from eagle_cli.errors import InputError, Problem
from eagle_cli.geometry.letterbox import Letterbox, boxes_original_to_letterbox
from eagle_cli.model.interfaces import QueryInput


@dataclass(frozen=True)
class QuerySpec:
    """One valid query set, in annotation order (video, clip, annotation, query-set key order)."""

    video_uid: str
    clip_uid: str
    annotation_index: int
    qset_id: str
    query_frame: int
    visual_crop: dict[str, Any]
    path: str  # JSON path, for error messages

    @property
    def key(self) -> str:
        return f"{self.clip_uid}/{self.annotation_index}_{self.qset_id}"


def iter_query_specs(annotations: dict[str, Any]) -> Iterator[QuerySpec]:
    """Valid query sets of clips that have a clip_uid, in the order the official scorer walks them."""
    for vi, video in enumerate(annotations.get("videos", [])):
        for ci, clip in enumerate(video.get("clips", [])):
            if clip.get("clip_uid") is None:
                continue
            for ai, ann in enumerate(clip.get("annotations", [])):
                for qid, qs in ann.get("query_sets", {}).items():
                    if not qs.get("is_valid", False):
                        continue
                    yield QuerySpec(
                        video_uid=str(video["video_uid"]),
                        clip_uid=str(clip["clip_uid"]),
                        annotation_index=ai,
                        qset_id=str(qid),
                        query_frame=int(qs["query_frame"]),
                        visual_crop=dict(qs["visual_crop"]),
                        path=f'videos[{vi}].clips[{ci}].annotations[{ai}].query_sets["{qid}"]',
                    )


def build_query(spec: QuerySpec, cache: Any, source: str) -> QueryInput:
    """QueryInput from an annotation's query set and its clip's ClipCache (crop box -> letterbox)."""
    crop_img, crop_box_orig = cache.visual_crop(spec.annotation_index, spec.qset_id)
    vc = spec.visual_crop
    fno = int(
        vc.get("frame_number", cache.visual_crop_info(spec.annotation_index, spec.qset_id)["frame_number"])
    )
    if not 0 <= fno < cache.num_frames:
        raise InputError(
            f"{source}: visual crop outside the cached clip",
            [
                Problem(
                    source, f"{spec.path}.visual_crop.frame_number", f"0..{cache.num_frames - 1}", str(fno)
                )
            ],
        )
    lb: Letterbox = cache.letterbox
    return QueryInput(
        clip_uid=spec.clip_uid,
        video_uid=spec.video_uid,
        annotation_index=spec.annotation_index,
        qset_id=spec.qset_id,
        query_frame=spec.query_frame,
        frames=cache,
        crop_frame_number=fno,
        crop_frame=cache.frame(fno),
        crop_box=boxes_original_to_letterbox(crop_box_orig, lb),
        crop_image_orig=crop_img,
        crop_box_orig=np.asarray(crop_box_orig, dtype=np.float64),
    )


def crop_frame_of(spec: QuerySpec) -> int | None:
    """The visual crop's frame number (None when the annotation lacks it)."""
    fno = spec.visual_crop.get("frame_number")
    return None if fno is None else int(fno)
