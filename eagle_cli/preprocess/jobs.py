"""Turn a VQ2D annotation file into one preprocessing job per clip.

What a clip needs: every *valid* query set (`is_valid` false sets are never read by the official
tools) contributes its query frame, its response-track frames and its visual-crop frame. Frames
0..`required_last` must exist in the video (else the clip fails); decoding continues up to
`needed_last` = max(required_last, max query_frame) when the video has those frames, since the
search window of a query is [0, query_frame) and the query frame itself is optional.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from eagle_cli.errors import InputError, Problem
from eagle_cli.preprocess.cache import crop_key
from eagle_cli.utils.names import plain_name_problems

VIDEO_EXTENSIONS = (".mp4", ".MP4", ".mkv", ".MKV", ".mov", ".MOV", ".webm", ".avi")


@dataclass
class CropSpec:
    key: str  # "<annotation_index>_<qset_id>"
    annotation_index: int
    qset_id: str
    frame_number: int
    box_xyxy: list[float]  # original pixels
    rotation: float
    object_title: str | None


@dataclass
class ClipJob:
    clip_uid: str
    video_uid: str
    clip_fps: float
    required_last: int  # -1 when no valid query set
    needed_last: int
    original_size: tuple[int, int] | None  # (W, H) from the annotations
    crops: list[CropSpec] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)  # annotation problems that fail this clip

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def clip_jobs_from_annotations(ann: dict[str, Any], source: str) -> list[ClipJob]:
    """Validated VQ2D annotations -> jobs in file order (one per clip_uid; None uids skipped)."""
    _validate(ann, source)
    problems = _check_fields(ann, source)
    if problems:
        raise InputError(f"{source}: annotations cannot be preprocessed", problems)
    jobs: dict[str, ClipJob] = {}
    for vi, video in enumerate(ann["videos"]):
        for ci, clip in enumerate(video.get("clips", [])):
            uid = clip.get("clip_uid")
            if uid is None:
                continue  # the official clip extraction skips these too
            path = f"videos[{vi}].clips[{ci}]"
            if uid in jobs:
                problems.append(Problem(source, f"{path}.clip_uid", "clip_uid unique in the file", repr(uid)))
                continue
            jobs[uid] = _clip_job(uid, video.get("video_uid", ""), clip, path)
    if problems:
        raise InputError(f"{source}: annotations cannot be preprocessed", problems)
    return list(jobs.values())


def _validate(ann: Any, source: str) -> None:
    """Full schema check by data_schemas (owner: data_schemas/), when that package provides it."""
    try:
        from data_schemas import validate
    except ImportError:  # data_schemas not installed/complete: the field checks below still run
        return
    validate(ann, "vq2d_annotations", source)


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_box(box: Any, path: str, source: str, out: list[Problem]) -> None:
    if not isinstance(box, dict):
        out.append(Problem(source, path, "a box object", type(box).__name__))
        return
    for k in ("frame_number", "original_width", "original_height"):
        if not _is_int(box.get(k)) or box[k] < (0 if k == "frame_number" else 1):
            out.append(Problem(source, f"{path}.{k}", "a non-negative integer" if k == "frame_number"
                               else "a positive integer", repr(box.get(k))))
    for k in ("x", "y", "width", "height"):
        if not _is_num(box.get(k)):
            out.append(Problem(source, f"{path}.{k}", "a number", repr(box.get(k))))


def _check_fields(ann: Any, source: str) -> list[Problem]:
    """The fields this stage reads, with JSON paths (independent of data_schemas)."""
    out: list[Problem] = []
    if not isinstance(ann, dict) or not isinstance(ann.get("videos"), list):
        return [Problem(source, "videos", "a list of videos (Ego4D VQ2D annotation file)",
                        type(ann.get("videos") if isinstance(ann, dict) else ann).__name__)]
    for vi, video in enumerate(ann["videos"]):
        for ci, clip in enumerate(video.get("clips") or [] if isinstance(video, dict) else []):
            cp = f"videos[{vi}].clips[{ci}]"
            if not isinstance(clip, dict):
                out.append(Problem(source, cp, "a clip object", type(clip).__name__))
                continue
            if clip.get("clip_uid") is None:
                continue
            # it names the cache folder CACHE/<clip_uid>: the one plain-name rule of every command
            out += plain_name_problems(source, f"{cp}.clip_uid", clip["clip_uid"])
            fps = clip.get("clip_fps", 5.0)
            if fps is not None and (not _is_num(fps) or fps <= 0):
                out.append(Problem(source, f"{cp}.clip_fps", "a positive number", repr(fps)))
            for ai, a in enumerate(clip.get("annotations") or []):
                for qid, qs in ((a or {}).get("query_sets") or {}).items():
                    qp = f'{cp}.annotations[{ai}].query_sets["{qid}"]'
                    if not isinstance(qs, dict) or not qs.get("is_valid", True):
                        continue
                    if not _is_int(qs.get("query_frame")) or qs["query_frame"] < 0:
                        out.append(Problem(source, f"{qp}.query_frame", "a non-negative integer",
                                           repr(qs.get("query_frame"))))
                    _check_box(qs.get("visual_crop"), f"{qp}.visual_crop", source, out)
                    track = qs.get("response_track", [])
                    if not isinstance(track, list):
                        out.append(Problem(source, f"{qp}.response_track", "a list", type(track).__name__))
                        continue
                    for k, b in enumerate(track):
                        _check_box(b, f"{qp}.response_track[{k}]", source, out)
    return out


def _clip_job(uid: str, video_uid: str, clip: dict[str, Any], path: str) -> ClipJob:
    fps = float(clip.get("clip_fps") or 5.0)
    required, qmax = -1, -1
    sizes: set[tuple[int, int]] = set()
    crops: list[CropSpec] = []
    for ai, annotation in enumerate(clip.get("annotations", [])):
        for qid, qs in (annotation.get("query_sets") or {}).items():
            if not qs.get("is_valid", True):
                continue
            qf = int(qs["query_frame"])
            qmax = max(qmax, qf)
            required = max(required, qf - 1)
            for box in qs.get("response_track") or []:
                required = max(required, int(box["frame_number"]))
                sizes.add((int(box["original_width"]), int(box["original_height"])))
            vc = qs["visual_crop"]
            fno = int(vc["frame_number"])
            required = max(required, fno)
            sizes.add((int(vc["original_width"]), int(vc["original_height"])))
            x, y, w, h = (float(vc[k]) for k in ("x", "y", "width", "height"))
            crops.append(
                CropSpec(crop_key(ai, qid), ai, str(qid), fno, [x, y, x + w, y + h],
                         float(vc.get("rotation") or 0.0), qs.get("object_title"))
            )
    problems = []
    if len(sizes) > 1:
        problems.append(f"{path}: boxes disagree on original_width/original_height: {sorted(sizes)}")
    return ClipJob(uid, video_uid, fps, required, max(required, qmax), next(iter(sizes)) if len(sizes) == 1
                   else None, crops, problems)


def find_clip_video(clips_dir: Path, clip_uid: str) -> Path | None:
    """DIR/<clip_uid>.mp4, or another common video extension if that is what exists."""
    for ext in VIDEO_EXTENSIONS:
        p = clips_dir / f"{clip_uid}{ext}"
        if p.is_file():
            return p
    return None
