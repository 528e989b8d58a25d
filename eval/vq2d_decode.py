"""Typed msgspec decoding of VQ2D files for the scorer's fast paths, and their position pairing.

Only the fields the scorer reads are decoded (msgspec skips the rest without building objects). Box
coordinates are decoded as float: a JSON integer becomes the nearest double, as `np.array(values,
float64)` turns the reference's Python ints into floats (tests/test_eval_vq2d_pure.py checks big ones).
The visual crop keeps JSON ints as ints, since the reference adds x + width in Python before converting.
Used by eval.vq2d_fast (numpy columns) and eval.vq2d_pure (no numpy); neither module is imported here.
"""

from __future__ import annotations

import os

import msgspec

from eval.constants import CHALLENGE

Number = int | float  # JSON number (msgspec keeps the int / float distinction, refuses bools)


class GBox(msgspec.Struct, gc=False):
    frame_number: int
    x: float
    y: float
    width: float
    height: float


class GCrop(msgspec.Struct, gc=False):
    frame_number: int
    x: Number
    y: Number
    width: Number
    height: Number


class GQuerySet(msgspec.Struct, gc=False):
    is_valid: bool
    query_frame: int | None = None
    visual_crop: GCrop | None = None
    response_track: list[GBox] | None = None


class _GAnnotation(msgspec.Struct, gc=False):
    query_sets: dict[str, GQuerySet]
    annotation_uid: str | None = None


class _GClip(msgspec.Struct, gc=False):
    annotations: list[_GAnnotation]
    clip_uid: str | None = None


class _GVideo(msgspec.Struct, gc=False):
    video_uid: str
    clips: list[_GClip]


class GT(msgspec.Struct, gc=False):
    version: str
    videos: list[_GVideo]


class PBox(msgspec.Struct, gc=False):
    fno: int
    x1: float
    y1: float
    x2: float
    y2: float


class PQuerySet(msgspec.Struct, gc=False):
    bboxes: list[PBox]
    score: Number


class _PAnnotation(msgspec.Struct, gc=False):
    query_sets: dict[str, PQuerySet]
    annotation_uid: str | None = None


class _PClip(msgspec.Struct, gc=False):
    predictions: list[_PAnnotation]
    clip_uid: str | None = None


class _PVideo(msgspec.Struct, gc=False):
    video_uid: str
    clips: list[_PClip]


class _PResults(msgspec.Struct, gc=False):
    videos: list[_PVideo]


class Pred(msgspec.Struct, gc=False):
    version: str
    challenge: str
    results: _PResults


_GT_DECODER = msgspec.json.Decoder(GT)
_PRED_DECODER = msgspec.json.Decoder(Pred)


def decode(gt_path: str | os.PathLike[str], pred_path: str | os.PathLike[str]) -> tuple[GT, Pred] | None:
    """Both files decoded into the typed structs, or None (unreadable, not JSON, NaN literals, a number
    beyond a double's range, another type than the fast paths take): the caller then reads them with the
    reference reader."""
    try:
        with open(gt_path, "rb") as fh:
            gt = _GT_DECODER.decode(fh.read())
        with open(pred_path, "rb") as fh:
            pred = _PRED_DECODER.decode(fh.read())
    except (OSError, msgspec.DecodeError):  # ValidationError is a DecodeError
        return None
    return gt, pred


def pair(
    gt: GT, pred: Pred, with_keys: bool = True
) -> tuple[list[tuple], list[GQuerySet], list[PQuerySet]] | None:
    """Position matching of eval.vq2d_match when it finds no problem and no missing prediction; else None.
    -> (query keys (v, c, video_uid, clip_uid, a, annotation_uid, qset id), GT query sets, predicted
    query sets), in GT order; the keys list stays empty unless with_keys (only per-query output needs it).
    """
    if pred.challenge != CHALLENGE or pred.version != gt.version:
        return None
    gv, pv = gt.videos, pred.results.videos
    if len(gv) != len(pv):
        return None
    keys: list[tuple] = []
    gqs: list[GQuerySet] = []
    pqs: list[PQuerySet] = []
    for v, (gvid, pvid) in enumerate(zip(gv, pv, strict=True)):
        vuid = gvid.video_uid
        if vuid != pvid.video_uid or len(gvid.clips) != len(pvid.clips):
            return None
        for c, (gclip, pclip) in enumerate(zip(gvid.clips, pvid.clips, strict=True)):
            cuid = gclip.clip_uid
            if cuid != pclip.clip_uid or len(gclip.annotations) != len(pclip.predictions):
                return None
            for a, (gann, pann) in enumerate(zip(gclip.annotations, pclip.predictions, strict=True)):
                gq, pq = gann.query_sets, pann.query_sets
                if not pq.keys() <= gq.keys():
                    return None
                for q, qs in gq.items():
                    if qs.is_valid:
                        p = pq.get(q)
                        if p is None:
                            return None
                        if with_keys:
                            keys.append((v, c, vuid, cuid, a, gann.annotation_uid, q))
                        gqs.append(qs)
                        pqs.append(p)
    return keys, gqs, pqs
