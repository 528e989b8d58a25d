"""A small real-imagery VQ2D benchmark spliced from the shipped DAVIS-2016 and VOT sequences.

Each clip shows the target sequence A, cuts to a distractor sequence B (where the target is absent),
comes back to A (continuing where it left off) and cuts to B again:

    [A a0..a1) [B b0..b1) [A a1..a2) [B b1..b2)            (source frames, 0-based positions)

The query frame lies in the last B segment, so the response track is the *second* A segment (the last
occurrence) and the visual crop is taken from the *first* A segment: a method that finds the earlier
occurrence instead of the last one is scored as wrong, as in Ego4D.

Boxes come from the ground truth exactly, in continuous pixel-corner coordinates at the written
resolution: DAVIS masks (0/255 PNG) give x1 = min foreground column, x2 = max column + 1 (same for rows);
VOT rotated boxes give the min / max of the four corners, clipped to the image.

Written layout (same as `eagle synth`, docs/CONTRACTS.md):

    OUT/clips/<clip_uid>.mp4     H.264 yuv420p, `fps` frames/s (each 5 fps clip frame written fps/5 times)
    OUT/vq_val.json              Ego4D VQ2D annotations (version "1.0.5"), validated before writing
    OUT/dataset.json             provenance: per clip, the source image of every clip frame, the segments,
                                 the response-track interval, the visual-crop frame
    OUT/frame_truth.json         per query set, the object's presence and box in every clip frame
                                 (data_schemas/frame_truth.py)
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from data_schemas.frame_truth import FRAME_TRUTH_FILE, frame_truth_key, write_frame_truth
from eagle_cli.errors import InputError
from eagle_cli.synth.annotate import box_record as synth_box_record
from eagle_cli.utils.io import atomic_write_json, refuse_overwrite

VQ2D_VERSION = "1.0.5"
ANNOTATION_DATE = "261213"
CLIP_FPS = 5.0
CANONICAL_FPS = 30  # Ego4D canonical video rate: video_frame_number = video_start_frame + 6 * frame_number
SPLIT = "val"
VOT_SEQUENCE = "vot_bag"


@dataclass(frozen=True)
class Segment:
    """Source frames [start, stop) (0-based positions) of one sequence; `target` marks sequence A."""

    sequence: str  # a DAVIS sequence name, or "vot_bag"
    start: int
    stop: int
    target: bool


@dataclass(frozen=True)
class SplicePlan:
    name: str
    object_title: str
    segments: tuple[Segment, ...]

    @property
    def target(self) -> str:
        return next(s.sequence for s in self.segments if s.target)


def _plan(
    name: str, title: str, a: str, b: str, a_cuts: tuple[int, int, int], b_cuts: tuple[int, int, int]
) -> SplicePlan:
    a0, a1, a2 = a_cuts
    b0, b1, b2 = b_cuts
    segs = (
        Segment(a, a0, a1, True),
        Segment(b, b0, b1, False),
        Segment(a, a1, a2, True),
        Segment(b, b1, b2, False),
    )
    return SplicePlan(name, title, segs)


# Target / distractor pairs never put two objects of the same category together (dog and libby are both
# dogs), so "absent" really means absent. All DAVIS sequences are 854x480.
DEFAULT_PLANS: tuple[SplicePlan, ...] = (
    _plan("blackswan__car-shadow", "black swan", "blackswan", "car-shadow", (0, 20, 45), (0, 20, 35)),
    _plan("car-shadow__blackswan", "car", "car-shadow", "blackswan", (0, 15, 35), (0, 20, 35)),
    _plan("dog__soapbox", "dog", "dog", "soapbox", (0, 20, 50), (0, 25, 40)),
    _plan("libby__bmx-trees", "dog", "libby", "bmx-trees", (0, 15, 40), (0, 20, 35)),
    _plan("bmx-trees__dog", "bmx rider", "bmx-trees", "dog", (0, 25, 55), (0, 15, 30)),
    _plan("soapbox__libby", "soapbox cart", "soapbox", "libby", (0, 30, 60), (0, 20, 35)),
    # VOT bag is 480x360: the DAVIS distractor is centre-cropped to 4:3 and resized
    _plan("vot_bag__car-shadow", "plastic bag", VOT_SEQUENCE, "car-shadow", (0, 30, 60), (0, 15, 30)),
)
PLAN_NAMES: tuple[str, ...] = tuple(p.name for p in DEFAULT_PLANS)

# Sequences the model is tuned on (the default plans above) and the held-out ones: a number measured on
# the held-out plans comes from DAVIS sequences no setting was chosen on.
DEV_SEQUENCES: tuple[str, ...] = (
    "blackswan", "car-shadow", "dog", "soapbox", "libby", "bmx-trees", VOT_SEQUENCE
)
HELDOUT_LENGTHS: dict[str, int] = {
    "cows": 104, "dance-twirl": 90, "drift-chicane": 52, "drift-straight": 50, "goat": 90,
    "horsejump-high": 50, "kite-surf": 50, "motocross-jump": 40, "paragliding-launch": 80, "parkour": 100,
    "scooter-black": 43,
}


def _heldout_plan(a: str, b: str, title: str, lengths: dict[str, int] = HELDOUT_LENGTHS) -> SplicePlan:
    """A shown for its first 40 %, B for its first 40 %, A to its end, then 15 more frames of B."""
    la, lb = lengths[a], lengths[b]
    a1, b1 = round(0.4 * la), round(0.4 * lb)
    return _plan(f"{a}__{b}", title, a, b, (0, a1, la), (0, b1, min(lb, b1 + 15)))


# Two distractors per held-out target, never of the target's category (people, animals and vehicles kept
# apart where the target carries a rider).
HELDOUT_PLANS: tuple[SplicePlan, ...] = tuple(
    _heldout_plan(a, b, t)
    for a, t, bs in (
        ("cows", "cow", ("drift-straight", "kite-surf")),
        ("dance-twirl", "person", ("goat", "drift-chicane")),
        ("drift-chicane", "car", ("cows", "paragliding-launch")),
        ("drift-straight", "car", ("goat", "dance-twirl")),
        ("goat", "goat", ("scooter-black", "parkour")),
        ("horsejump-high", "horse", ("drift-chicane", "cows")),
        ("kite-surf", "kite surfer", ("goat", "drift-straight")),
        ("motocross-jump", "motorbike", ("cows", "goat")),
        ("paragliding-launch", "paraglider", ("cows", "drift-straight")),
        ("parkour", "person", ("goat", "drift-chicane")),
        ("scooter-black", "scooter", ("cows", "goat")),
    )
    for b in bs
)

# A validation split of the *training* sequences, for choosing training settings on real video the model
# has not seen: the dev plans' sequences are trained on, so a trained model's dev-set number is in-sample.
# Train with these excluded (`train.heldout_sequences` plus VAL_SEQUENCES, docs/training.md) and score on
# the "val" plans; the held-out plans stay untouched by any choice. Each target's two distractors are the
# other two val sequences (an animal, a car and a person: never the target's category).
VAL_LENGTHS: dict[str, int] = {"camel": 90, "car-roundabout": 75, "breakdance": 84}
VAL_SEQUENCES: tuple[str, ...] = tuple(VAL_LENGTHS)
VAL_PLANS: tuple[SplicePlan, ...] = tuple(
    _heldout_plan(a, b, t, VAL_LENGTHS)
    for a, t in (("camel", "camel"), ("car-roundabout", "car"), ("breakdance", "person"))
    for b in VAL_SEQUENCES
    if b != a
)
PLAN_SETS: dict[str, tuple[SplicePlan, ...]] = {
    "dev": DEFAULT_PLANS, "heldout": HELDOUT_PLANS, "val": VAL_PLANS
}

MIN_QUERY_GAP = 4  # query_frame >= track end + this (the object has been gone a while)
# the visual crop is drawn among the frames of largest object area in the first occurrence
CROP_CANDIDATES = 5
# x264 "superfast" keeps B-frames (decode order != display order, as in real clips) at half the
# encoding time of "veryfast"
X264_PRESET = "superfast"


# ------------------------------------------------------------------------------------------- boxes
def mask_to_box_xyxy(mask: np.ndarray) -> np.ndarray | None:
    """(H, W) bool mask -> (4,) float64 [x1, y1, x2, y2] bounding box in pixel-corner coordinates
    (x1 = min foreground column, x2 = max column + 1), or None for an empty mask."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        return None
    return np.array([cols[0], rows[0], cols[-1] + 1, rows[-1] + 1], dtype=np.float64)


def polygon_to_box_xyxy(poly: np.ndarray, width: int, height: int) -> np.ndarray:
    """(8,) corners x1,y1,...,x4,y4 -> (4,) float64 axis-aligned [min x, min y, max x, max y],
    clipped to the image [0, width] x [0, height]."""
    p = np.asarray(poly, dtype=np.float64).reshape(4, 2)
    lo, hi = p.min(axis=0), p.max(axis=0)
    return np.array(
        [
            np.clip(lo[0], 0, width),
            np.clip(lo[1], 0, height),
            np.clip(hi[0], 0, width),
            np.clip(hi[1], 0, height),
        ]
    )


# ------------------------------------------------------------------------------------------- sources
class RealSources:
    """Reads frames and ground-truth boxes from `shared_real_dir` (the layout of its README.md)."""

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root)
        if not (self.root / "davis2016").is_dir():
            raise InputError(
                f"{self.root}: not the shared real-data folder (expected davis2016/ and vot_bag/ in it)"
            )
        self._vot_gt: np.ndarray | None = None

    def image_relpath(self, sequence: str, i: int) -> str:
        if sequence == VOT_SEQUENCE:
            return f"{VOT_SEQUENCE}/{i + 1:08d}.jpg"  # VOT files are 1-based
        return f"davis2016/{sequence}/frames/{i:05d}.jpg"

    def mask_relpath(self, sequence: str, i: int) -> str | None:
        return None if sequence == VOT_SEQUENCE else f"davis2016/{sequence}/masks/{i:05d}.png"

    def num_frames(self, sequence: str) -> int:
        if sequence == VOT_SEQUENCE:
            return len(list((self.root / VOT_SEQUENCE).glob("*.jpg")))
        return len(list((self.root / "davis2016" / sequence / "frames").glob("*.jpg")))

    def image(self, sequence: str, i: int) -> np.ndarray:
        """(H, W, 3) uint8 RGB source frame."""
        path = self.root / self.image_relpath(sequence, i)
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise InputError(f"{path}: missing or unreadable frame of sequence {sequence!r} (position {i})")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)

    def mask(self, sequence: str, i: int) -> np.ndarray:
        """(H, W) bool ground-truth mask of a DAVIS frame (PNG values 0 / 255)."""
        rel = self.mask_relpath(sequence, i)
        assert rel is not None
        path = self.root / rel
        m = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if m is None:
            raise InputError(f"{path}: missing or unreadable mask of sequence {sequence!r} (frame {i})")
        return m > 127

    def vot_polygon(self, i: int) -> np.ndarray:
        """(8,) float64 rotated box of VOT frame position i (groundtruth.txt line i + 1)."""
        if self._vot_gt is None:
            path = self.root / VOT_SEQUENCE / "groundtruth.txt"
            try:
                rows = [
                    line.strip() for line in path.read_text(encoding="utf-8").splitlines() if line.strip()
                ]
                gt = np.array([[float(v) for v in r.split(",")] for r in rows], dtype=np.float64)
            except (OSError, ValueError) as exc:
                raise InputError(f"{path}: cannot read VOT ground truth ({exc})") from None
            if gt.ndim != 2 or gt.shape[1] != 8:
                raise InputError(
                    f"{path}: expected 8 comma-separated numbers per line, found shape {gt.shape}"
                )
            self._vot_gt = gt
        if not 0 <= i < len(self._vot_gt):
            raise InputError(
                f"{self.root / VOT_SEQUENCE / 'groundtruth.txt'}: no line for frame position {i}"
            )
        return self._vot_gt[i]

    def target_frame(
        self, sequence: str, i: int, size: tuple[int, int] | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Target frame (H, W, 3) RGB and its box xyxy (4,) at the written resolution."""
        img = self.image(sequence, i)
        h0, w0 = img.shape[:2]
        w, h = size or (w0, h0)
        if sequence == VOT_SEQUENCE:
            box = polygon_to_box_xyxy(self.vot_polygon(i), w0, h0)
        else:
            box = mask_to_box_xyxy(self.mask(sequence, i))
            if box is None:
                raise InputError(
                    f"{self.root}/{self.mask_relpath(sequence, i)}: empty mask (the target must be visible)"
                )
        box = box * np.array([w / w0, h / h0, w / w0, h / h0])  # exact box scaling, as between resolutions
        if (w, h) != (w0, h0):
            img = cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)
        return img, box

    def distractor_frame(self, sequence: str, i: int, size: tuple[int, int]) -> np.ndarray:
        """Distractor frame at `size` = (W, H): centre-cropped to that aspect ratio, then resized."""
        return fit_to_size(self.image(sequence, i), size)


def fit_to_size(img: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(H0, W0, 3) image -> (H, W, 3) for `size` = (W, H): centre-cropped to that aspect ratio, then resized
    (INTER_AREA); returned unchanged when it already has that size."""
    h0, w0 = img.shape[:2]
    w, h = size
    if (w0, h0) == (w, h):
        return img
    if w0 * h > h0 * w:  # too wide: crop columns
        cw = int(round(h0 * w / h))
        x0 = (w0 - cw) // 2
        img = img[:, x0 : x0 + cw]
    else:
        ch = int(round(w0 * h / w))
        y0 = (h0 - ch) // 2
        img = img[y0 : y0 + ch]
    return cv2.resize(img, (w, h), interpolation=cv2.INTER_AREA)


# ------------------------------------------------------------------------------------------- records
def check_fps(fps: float) -> int:
    """The written video's frame rate, a positive multiple of 5 -> how often each clip frame is written."""
    repeat = fps / CLIP_FPS
    if fps <= 0 or abs(repeat - round(repeat)) > 1e-9:
        raise InputError(f"fps: expected a positive multiple of {CLIP_FPS:g}, found {fps!r}")
    return int(round(repeat))


def seeded_uuid(rng: np.random.Generator) -> str:
    import uuid

    return str(uuid.UUID(bytes=rng.bytes(16), version=4))


def box_record(box_xyxy: np.ndarray, frame: int, size: tuple[int, int]) -> dict[str, Any]:
    """Ego4D BOX: top-left xywh at original resolution, 5 fps frame number, 30 fps video frame."""
    return synth_box_record(np.asarray(box_xyxy, float), frame, size, video_start_frame=0)


def clip_record(clip_uid: str, num_frames: int, annotation: dict[str, Any]) -> dict[str, Any]:
    dur = num_frames / CLIP_FPS
    return {
        "clip_uid": clip_uid,
        "video_start_sec": 0.0,
        "video_end_sec": dur,
        "video_start_frame": 0,
        "video_end_frame": int(round(dur * CANONICAL_FPS)),
        "clip_start_sec": 0.0,
        "clip_end_sec": dur,
        "clip_start_frame": 0,
        "clip_end_frame": int(round(dur * CANONICAL_FPS)),
        "clip_fps": CLIP_FPS,
        "annotation_complete": True,
        "source_clip_uid": clip_uid,
        "annotations": [annotation],
    }


def select_plans(plan_sets: dict[str, Sequence[Any]], plan_set: str, clips: Sequence[str] | None,
                 kind: str) -> list[Any]:
    """The plans of `plan_set` (all, or those named in `clips`, in the set's order); InputError for an
    unknown set or name. `kind` names the plans in the message ("splice", "tracking")."""
    if plan_set not in plan_sets:
        raise InputError(f"plan_set: expected one of {sorted(plan_sets)}, found {plan_set!r}")
    plans = list(plan_sets[plan_set])
    if clips is not None:
        names = [p.name for p in plans]
        unknown = [c for c in clips if c not in names]
        if unknown:
            raise InputError(f"clips: unknown {kind} plan(s) {unknown}; expected names from {names}")
        plans = [p for p in plans if p.name in set(clips)]
    return plans


def query_set_record(query_frame: int, object_title: str, crop_box: np.ndarray, crop_frame: int,
                     track: Sequence[tuple[int, np.ndarray]], size: tuple[int, int]) -> dict[str, Any]:
    """One valid Ego4D query set: its query frame, the visual crop (box xyxy on `crop_frame`) and the
    response track [(frame, box xyxy)], boxes at original resolution `size` (W, H)."""
    return {
        "is_valid": True,
        "errors": [],
        "warnings": [],
        "query_frame": query_frame,
        "query_video_frame": int(CANONICAL_FPS / CLIP_FPS) * query_frame,
        "object_title": object_title,
        "visual_crop": box_record(crop_box, crop_frame, size),
        "response_track": [box_record(b, f, size) for f, b in track],
    }


def write_real_dataset(out: Path, ann_path: Path, annotations: dict[str, Any], meta: dict[str, Any],
                       truth: dict[str, dict[str, list[Any]]]) -> None:
    """Validate the annotations, then write dataset.json (`meta`), frame_truth.json and, last, the
    annotations, whose presence marks a finished set."""
    from data_schemas import validate

    validate(annotations, "vq2d_annotations", str(ann_path))
    atomic_write_json(out / "dataset.json", meta, indent=1)
    write_frame_truth(out / FRAME_TRUTH_FILE, truth)
    atomic_write_json(ann_path, annotations)


def check_plan(plan: SplicePlan, sources: RealSources) -> None:
    """A plan must be A, B, A, B with A continuing where it left off, inside the sequences' frame ranges."""
    segs = plan.segments
    ok = (
        len(segs) == 4
        and [s.target for s in segs] == [True, False, True, False]
        and segs[0].stop == segs[2].start
        and segs[0].sequence == segs[2].sequence
        and segs[2].stop - segs[2].start >= 2
        and segs[3].stop - segs[3].start > MIN_QUERY_GAP
    )
    if not ok:
        raise InputError(
            f"splice plan {plan.name!r}: expected segments A, B, A (continuing), B; found {segs}"
        )
    for s in segs:
        n = sources.num_frames(s.sequence)
        if not 0 <= s.start < s.stop <= n:
            raise InputError(
                f"{sources.root}: splice plan {plan.name!r} needs frames {s.start}..{s.stop - 1} of "
                f"{s.sequence!r}, which has {n}"
            )


# ------------------------------------------------------------------------------------------- builder
def build_spliced_dataset(
    shared_real_dir: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    seed: int = 0,
    fps: float = 5.0,
    size: tuple[int, int] | None = None,
    clips: Sequence[str] | None = None,
    overwrite: bool = False,
    plan_set: str = "dev",
) -> dict[str, Any]:
    """Write the spliced real VQ2D benchmark into `out_dir`; returns the annotations (vq_val.json) dict.

    Args:
        shared_real_dir: the shared `data/real` folder (davis2016/, vot_bag/).
        seed: picks the query frame (in the last distractor segment) and the visual-crop frame (among the
            largest-object frames of the first occurrence), and the clip / video / annotation UUIDs.
        fps: frame rate of the written video, a positive multiple of 5; each 5 fps clip frame is written
            fps/5 times (e.g. 30 to exercise timestamp mapping). The annotations stay at 5 fps.
        size: (W, H) to resize every clip to (boxes = the native-resolution boxes scaled by W / W0, H / H0);
            None keeps each target sequence's native resolution (DAVIS 854x480, VOT 480x360).
        clips: names from `PLAN_NAMES` to build (default: all).
        overwrite: replace an existing `out_dir/vq_val.json`.
        plan_set: "dev" (the 7 default plans, on the sequences the model was tuned on), "heldout"
            (22 plans on the 11 DAVIS sequences kept out of all tuning) or "val" (6 plans on 3 training
            sequences, for models trained without them).
    """
    repeat_n = check_fps(fps)
    if size is not None and (len(size) != 2 or any(int(v) <= 0 or int(v) % 2 for v in size)):
        raise InputError(f"size: expected (W, H) with positive even sides (H.264 yuv420p), found {size!r}")
    size = None if size is None else (int(size[0]), int(size[1]))
    plans = select_plans(PLAN_SETS, plan_set, clips, "splice")
    sources = RealSources(shared_real_dir)
    for plan in plans:
        check_plan(plan, sources)

    from eagle_cli.synth.video import ClipWriter

    out = Path(out_dir)
    ann_path = out / f"vq_{SPLIT}.json"
    refuse_overwrite(ann_path, overwrite)
    (out / "clips").mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    videos: list[dict[str, Any]] = []
    provenance: dict[str, Any] = {}
    truth: dict[str, dict[str, list[Any]]] = {}
    for plan in plans:
        clip_uid, video_uid, ann_uid = seeded_uuid(rng), seeded_uuid(rng), seeded_uuid(rng)
        frames_src: list[tuple[str, int, bool]] = [
            (s.sequence, i, s.target) for s in plan.segments for i in range(s.start, s.stop)
        ]
        n = len(frames_src)
        seg_first = np.cumsum([0] + [s.stop - s.start for s in plan.segments])
        first = (int(seg_first[0]), int(seg_first[1]) - 1)  # first occurrence, inclusive clip frames
        track = (int(seg_first[2]), int(seg_first[3]) - 1)  # last occurrence before the query
        query_frame = int(rng.integers(track[1] + MIN_QUERY_GAP, n))

        seq0, i0, _ = frames_src[0]  # a plan starts with the target: it fixes the clip size
        h0, w0 = sources.target_frame(seq0, i0, size)[0].shape[:2]
        clip_size = (w0, h0)
        boxes: dict[int, np.ndarray] = {}
        with ClipWriter(out / "clips" / f"{clip_uid}.mp4", w0, h0, fps, preset=X264_PRESET) as writer:
            for f, (seq, i, is_target) in enumerate(frames_src):
                if is_target:
                    img, boxes[f] = sources.target_frame(seq, i, size)
                else:
                    img = sources.distractor_frame(seq, i, clip_size)
                for _ in range(repeat_n):
                    writer.write(img)

        areas = np.array([np.prod(boxes[f][2:] - boxes[f][:2]) for f in range(first[0], first[1] + 1)])
        best = np.argsort(-areas, kind="stable")[: min(CROP_CANDIDATES, len(areas))]
        crop_frame = first[0] + int(best[int(rng.integers(len(best)))])
        qset = query_set_record(query_frame, plan.object_title, boxes[crop_frame], crop_frame,
                                [(f, boxes[f]) for f in range(track[0], track[1] + 1)], clip_size)
        annotation = {"annotation_uid": ann_uid, "warnings": [], "query_sets": {"1": qset}}
        videos.append(
            {"video_uid": video_uid, "split": SPLIT, "clips": [clip_record(clip_uid, n, annotation)]}
        )
        truth[frame_truth_key(clip_uid, 0, "1")] = {
            "present": [int(f in boxes) for f in range(n)],
            "boxes": [[float(v) for v in boxes[f]] if f in boxes else None for f in range(n)],
        }
        provenance[clip_uid] = {
            "name": plan.name,
            "object_title": plan.object_title,
            "target": plan.target,
            "segments": [asdict(s) for s in plan.segments],
            "original_size": list(clip_size),
            "num_frames": n,
            "first_occurrence": list(first),
            "response_track": list(track),
            "query_frame": query_frame,
            "visual_crop_frame": crop_frame,
            "frames": [
                {
                    "sequence": seq,
                    "position": i,
                    "target": tgt,
                    "image": sources.image_relpath(seq, i),
                    "mask": sources.mask_relpath(seq, i) if tgt else None,
                }
                for seq, i, tgt in frames_src
            ],
        }

    annotations = {
        "version": VQ2D_VERSION,
        "date": ANNOTATION_DATE,
        "description": "eagle-vq real-imagery VQ2D benchmark spliced from DAVIS-2016 and VOT (val)",
        "manifest": "eagle-real-splice://val/manifest.csv",
        "videos": videos,
    }
    meta = {
        "generator": "eagle_cli.datasets.real_splice",
        "seed": seed,
        "fps": fps,
        "clip_fps": CLIP_FPS,
        "size": list(size) if size else None,
        "source": str(Path(shared_real_dir).resolve()),
        "clips": provenance,
    }
    write_real_dataset(out, ann_path, annotations, meta, truth)
    return annotations
