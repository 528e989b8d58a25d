"""Turn per-frame object visibility into Ego4D-format VQ2D / VQ3D annotations.

Conventions (docs/CONTRACTS.md): boxes are top-left xywh in original pixels (pixel-corner coordinates),
frame numbers are 5 fps clip frames, `video_frame_number` = canonical 30 fps frame
(`video_start_frame + 6 * frame_number`). VQ3D positions are in "scan" coordinates:
`position = Rz_90^T @ p_world`, so that the official `Rz_90 @ position` lands in the pose world.
"""

from __future__ import annotations

import uuid
from dataclasses import dataclass

import numpy as np

from eagle_cli.geometry.camera import rz_90 as rz_90_homogeneous
from eagle_cli.synth.scene import SceneObject

VQ2D_VERSION = "1.0.5"
ANNOTATION_DATE = "261201"
CANONICAL_FPS = 30
CLIP_FPS = 5.0


def rz_90() -> np.ndarray:
    """The evaluation's Rz_90 (rotation by -pi/2 about z) as a 3x3 matrix."""
    return rz_90_homogeneous()[:3, :3]


def world_to_scan(p_world: np.ndarray) -> np.ndarray:
    """Pose-world point -> Ego4D scan coordinates (inverse of the evaluation's Rz_90)."""
    return rz_90().T @ np.asarray(p_world, np.float64)


def seeded_uuid(rng: np.random.Generator) -> str:
    """A version-4 UUID string drawn from a seeded generator (reproducible, real-looking)."""
    return str(uuid.UUID(bytes=rng.bytes(16), version=4))


@dataclass
class Visibility:
    """Per-clip visibility of every object: arrays (N, n_obj + 1), column 0 unused."""

    visible_px: np.ndarray  # int64
    full_area: np.ndarray  # float64
    bbox: np.ndarray  # (N, n+1, 4) float64 x1 y1 x2 y2, nan where not visible
    motion: np.ndarray  # (N,) float64 image-space motion in px per frame (for choosing sharp crops)

    def visible(self, min_fraction: float, min_px: int) -> np.ndarray:
        """(N, n+1) bool: enough of the object is in view and unoccluded to count as present."""
        with np.errstate(divide="ignore", invalid="ignore"):
            frac = np.where(self.full_area > 0, self.visible_px / self.full_area, 0.0)
        return (frac >= min_fraction) & (self.visible_px >= min_px)

    def fraction(self) -> np.ndarray:
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self.full_area > 0, self.visible_px / self.full_area, 0.0)


def runs_of(mask: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs of True as inclusive (start, end) frame pairs."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    starts = np.flatnonzero(d == 1)
    ends = np.flatnonzero(d == -1) - 1
    return list(zip(starts.tolist(), ends.tolist(), strict=True))


@dataclass(frozen=True)
class QueryParams:
    min_fraction: float = 0.3  # visible / unoccluded projected area for a frame to count as present
    min_px: int = 60  # minimum visible pixels (scaled with resolution by the caller)
    min_track: int = 2  # shortest response track
    max_gap: int = 40  # most frames between the track's end and query_frame
    crop_min_fraction: float = 0.6  # a visual crop shows at least this much of the object


@dataclass
class Query:
    obj_id: int
    query_frame: int
    track: tuple[int, int]  # inclusive frames of the response track
    crop_frame: int


def select_query(vis: Visibility, obj_id: int, qp: QueryParams, rng: np.random.Generator) -> Query | None:
    """Pick a query for one object: a response track (a maximal visible run of at least `min_track`
    frames, preferring runs preceded by an earlier sighting), a query frame after it with the object
    absent in between (at most `max_gap` frames later), and a visual-crop frame outside the track
    where the object is well visible and sharp. None if the object offers no such configuration."""
    present = vis.visible(qp.min_fraction, qp.min_px)[:, obj_id]
    n = len(present)
    runs = runs_of(present)
    frac = vis.fraction()[:, obj_id]
    area = vis.visible_px[:, obj_id].astype(np.float64)
    sharp = 1.0 / (1.0 + vis.motion / 20.0)
    quality = np.where(present, frac * np.sqrt(area) * sharp, -1.0)
    candidates = []
    for ri in range(len(runs)):
        s, e = runs[ri]
        if e - s + 1 < qp.min_track:
            continue
        q_lo = e + 1
        q_hi = min(n - 1, runs[ri + 1][0] if ri + 1 < len(runs) else n - 1, e + qp.max_gap)
        if q_lo > q_hi:
            continue
        outside = quality.copy()
        outside[s : e + 1] = -1.0
        if not (outside >= 0).any():
            continue
        candidates.append((ri, s, e, q_lo, q_hi, outside))
    if not candidates:
        return None
    # prefer tracks that follow an earlier sighting (then "the last occurrence" is what is asked),
    # otherwise any; the query frame is then anywhere in the gap after the track
    later = [c for c in candidates if c[0] > 0]
    pool_c = later or candidates
    ri, s, e, q_lo, q_hi, outside = pool_c[int(rng.integers(len(pool_c)))]
    good = outside >= 0
    strong = good & (frac >= qp.crop_min_fraction)
    pool = np.flatnonzero(strong) if strong.any() else np.flatnonzero(good)
    # the best few frames by quality, then one at random (annotators do not pick the optimum)
    best = pool[np.argsort(-outside[pool], kind="stable")[: max(1, min(5, len(pool)))]]
    crop = int(best[int(rng.integers(len(best)))])
    qf = int(rng.integers(q_lo, q_hi + 1))
    return Query(obj_id, qf, (s, e), crop)


def box_record(bbox: np.ndarray, frame: int, size: tuple[int, int], video_start_frame: int) -> dict:
    x1, y1, x2, y2 = (float(v) for v in bbox)
    return {
        "frame_number": int(frame),
        "x": x1,
        "y": y1,
        "width": x2 - x1,
        "height": y2 - y1,
        "rotation": 0,
        "original_width": int(size[0]),
        "original_height": int(size[1]),
        "video_frame_number": int(video_start_frame + 6 * frame),
    }


def query_set_record(
    q: Query, vis: Visibility, obj: SceneObject, size: tuple[int, int], video_start_frame: int
) -> dict:
    s, e = q.track
    return {
        "is_valid": True,
        "errors": [],
        "warnings": [],
        "query_frame": int(q.query_frame),
        "query_video_frame": int(video_start_frame + 6 * q.query_frame),
        "object_title": obj.title,
        "visual_crop": box_record(vis.bbox[q.crop_frame, q.obj_id], q.crop_frame, size, video_start_frame),
        "response_track": [
            box_record(vis.bbox[f, q.obj_id], f, size, video_start_frame) for f in range(s, e + 1)
        ],
    }


def annotation_3d(
    obj: SceneObject, rng: np.random.Generator, pos_sigma: float, dim_sigma: float, yaw_sigma: float
) -> dict:
    """One annotator's 3D box in scan coordinates: the exact box plus small annotator noise."""
    p = world_to_scan(obj.center + rng.normal(0.0, pos_sigma, 3))
    dim = obj.size * (1.0 + rng.normal(0.0, dim_sigma, 3))
    yaw_scan = float(obj.yaw + np.pi / 2 + rng.normal(0.0, yaw_sigma))  # Rz_90^T adds +pi/2 of yaw
    yaw_scan = (yaw_scan + np.pi) % (2 * np.pi) - np.pi
    return {
        "position": {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])},
        "rotation": {"x": 0.0, "y": 0.0, "z": yaw_scan},
        "dimension": {"x": float(dim[0]), "y": float(dim[1]), "z": float(dim[2])},
    }


def clip_record(
    clip_uid: str, source_clip_uid: str, num_frames: int, video_start_sec: float, annotations: list[dict]
) -> dict:
    dur = num_frames / CLIP_FPS
    vsf = int(round(video_start_sec * CANONICAL_FPS))
    return {
        "clip_uid": clip_uid,
        "video_start_sec": float(video_start_sec),
        "video_end_sec": float(video_start_sec + dur),
        "video_start_frame": vsf,
        "video_end_frame": vsf + int(round(dur * CANONICAL_FPS)),
        "clip_start_sec": 0.0,
        "clip_end_sec": float(dur),
        "clip_start_frame": 0,
        "clip_end_frame": int(round(dur * CANONICAL_FPS)),
        "clip_fps": CLIP_FPS,
        "annotation_complete": True,
        "source_clip_uid": source_clip_uid,
        "annotations": annotations,
    }


def vq2d_file(videos: list[dict], split: str) -> dict:
    return {
        "version": VQ2D_VERSION,
        "date": ANNOTATION_DATE,
        "description": f"eagle-vq synthetic VQ2D annotations ({split})",
        "manifest": f"eagle-synth://{split}/manifest.csv",
        "videos": videos,
    }


def vq3d_file(videos: list[dict], split: str) -> dict:
    return {
        "version": "1",
        "date": ANNOTATION_DATE,
        "description": f"eagle-vq synthetic VQ3D annotations ({split})",
        "manifest": f"eagle-synth://{split}/manifest.csv",
        "videos": videos,
    }
