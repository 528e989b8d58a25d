"""A second real-imagery VQ2D benchmark, from the shipped tracking sequences with per-frame boxes.

The DAVIS set (real_splice.py) has large, salient objects that never really leave the view. This one has
small objects and real absences, from two kinds of clips:

- **Leave and return** (`ltmu_yamaha`, an onboard camera behind a motorbike): windows of the sequence's
  own frames, where the target really leaves the view and comes back (`nan` boxes). No splice.
- **Splices** of the OTB sequences (targets 0.5-2.7 % of the frame), cut as the DAVIS set is:

      [A a0..a1) [B b0..b1) [A a1..a2) [B b1..b2)       (k-th frames of each sequence's 5 fps timeline)

  B is another tracking sequence that never shows A's category (`TARGET_CATEGORIES`, `SCENE_CATEGORIES`),
  centre-cropped and resized to A's frame size (`real_splice.fit_to_size`).

Every clip is sampled to about 5 fps: every `STEPS[sequence]`-th shipped frame. The same rule makes the
queries of both kinds (`query_slots`): a query at every absent run of at least `MIN_RUN` clip frames that
follows a visible run of at least `MIN_RUN` frames (the response track: that whole run, contiguous, ending
where the target leaves) that itself follows an absent run of at least `MIN_RUN` frames; the query frame
is drawn (seed) among the absent run's frames at least `QUERY_GAP` after the track's end; the visual crop
(seed) among the `CROP_CANDIDATES` largest boxes clear of the image border (`CROP_MARGIN`) in the
*earlier* visible runs, so finding an earlier occurrence instead of the last one is wrong. A clip with
several such runs has several query sets (one annotation, query sets "1", "2", ... in time order).

Boxes are the ground truth exactly: `x,y,w,h` (top-left, 0-based) -> pixel-corner [x, y, x + w, y + h],
clipped to the image (the LTMU boxes run past the border near the camera).

Written layout (as real_splice.py):

    OUT/clips/<clip_uid>.mp4     H.264 yuv420p, `fps` frames/s (each 5 fps clip frame written fps/5 times)
    OUT/vq_val.json              Ego4D VQ2D annotations (version "1.0.5"), validated before writing
    OUT/frame_truth.json         per query set, presence and box in every clip frame, and the absent
                                 frames with the target partly in view (`LTMU_IN_VIEW`;
                                 data_schemas/frame_truth.py)
    OUT/dataset.json             provenance: per clip, the source image of every clip frame, the segments and
                                 per query set the response-track interval, query frame and crop frame
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from data_schemas.frame_truth import frame_truth_key
from eagle_cli.datasets.real_splice import (
    ANNOTATION_DATE,
    CLIP_FPS,
    CROP_CANDIDATES,
    SPLIT,
    VQ2D_VERSION,
    X264_PRESET,
    check_fps,
    clip_record,
    fit_to_size,
    query_set_record,
    seeded_uuid,
    select_plans,
    write_real_dataset,
)
from eagle_cli.errors import InputError, Problem
from eagle_cli.utils.io import refuse_overwrite

LTMU = "ltmu_yamaha"
# Every STEPS[s]-th shipped frame: 5 fps (the sources are 30 fps; ltmu_yamaha and otb_lemming ship every
# 3rd frame, info.json "step"), except where that leaves a target under 24 clip frames, too few for a few
# plans of two occurrences: then the largest divisor of the 5 fps step that does not (otb_crossing: 20 ->
# 40 frames, otb_deer: 12 -> 24, both at 10 fps).
STEPS: dict[str, int] = {
    LTMU: 2,
    "otb_lemming": 2,
    "otb_coke": 6,
    "otb_mountainbike": 6,
    "otb_human3": 6,
    "otb_crossing": 3,
    "otb_deer": 3,
}
SEQUENCES: tuple[str, ...] = tuple(STEPS)

# What each target is, and what each sequence shows (checked by eye on frames across each sequence); a
# distractor B may show none of the target's categories. The lemming desk holds a tin can (so never a
# distractor for the Coke can); the Coke can is held by a person's arm; the LTMU frames show riders.
TARGET_CATEGORIES: dict[str, frozenset[str]] = {
    LTMU: frozenset({"motorbike", "person"}),
    "otb_lemming": frozenset({"toy"}),
    "otb_coke": frozenset({"can"}),
    "otb_mountainbike": frozenset({"bicycle", "person"}),
    "otb_human3": frozenset({"person"}),
    "otb_crossing": frozenset({"person"}),
    "otb_deer": frozenset({"deer"}),
}
SCENE_CATEGORIES: dict[str, frozenset[str]] = {
    LTMU: frozenset({"motorbike", "person"}),
    "otb_lemming": frozenset({"toy", "can"}),
    "otb_coke": frozenset({"can", "person", "plant"}),
    "otb_mountainbike": frozenset({"bicycle", "person"}),
    "otb_human3": frozenset({"person", "car"}),
    "otb_crossing": frozenset({"person", "car"}),
    "otb_deer": frozenset({"deer"}),
}

MIN_RUN = 3  # clip frames: the response track and the absent runs before and after it
QUERY_GAP = 3  # query_frame >= track end + this (at 5 fps the LTMU absences last 3-4 clip frames)
# a visual-crop box keeps this share of the frame's width / height from every border: a box at the edge
# holds a cut-off object (the LTMU boxes at x = 1 show half a motorbike)
CROP_MARGIN = 0.02

# ltmu_yamaha is split by source frame (positions of frames/%05d.jpg): [0, 522) is dev, [522, 1048)
# held-out; each set has two clip windows. Every cut lies where a visible run starts, so no run spans two
# clips (or the two sets) and each window ends with a whole absent run.
LTMU_SPLIT = 522
LTMU_DEV_WINDOWS: tuple[tuple[int, int], ...] = ((0, 272), (272, LTMU_SPLIT))
LTMU_HELDOUT_WINDOWS: tuple[tuple[int, int], ...] = ((LTMU_SPLIT, 798), (798, 1048))
# ltmu_yamaha positions whose box is nan (absent) although part of the motorbike or its rider is in view:
# it leaves and re-enters across the frame border, and the annotation calls it absent while half of it (at
# times nearly all of it) is still visible. Checked by eye on every nan frame of the dev and held-out
# windows (the even positions the clips use), at 240 x 180 or larger; a sliver too small to recognise stays
# absent. They stay absent for every official number; frame truth marks them `in_view`, and the diagnostics
# report what changes when they are left out (docs/real-data.md).
LTMU_IN_VIEW: frozenset[int] = frozenset({
    214, 216, 218, 220, 314, 342, 344, 364, 390, 414, 416, 418, 420, 470, 490, 492, 494, 496, 520,  # dev
    564, 590, 592, 594, 596, 616, 618, 620, 640, 642, 644, 646, 714, 720, 740, 742, 744, 746,  # held-out
    846, 870, 880, 882, 890, 892, 894, 896, 914, 916, 918, 920, 946, 994, 996, 1014, 1016, 1018, 1020,
    1040, 1042, 1044, 1046,
})
DEV_SEQUENCES: tuple[str, ...] = ("otb_lemming", "otb_coke", "otb_mountainbike")
HELDOUT_SEQUENCES: tuple[str, ...] = ("otb_human3", "otb_crossing", "otb_deer")


@dataclass(frozen=True)
class TrackSegment:
    """Shipped frames range(start, stop, step) (positions of frames/%05d.jpg) of one sequence; `target`:
    the target sequence (visible where its box is not nan), else a distractor (target absent)."""

    sequence: str
    start: int
    stop: int
    step: int
    target: bool

    @property
    def positions(self) -> range:
        return range(self.start, self.stop, self.step)


@dataclass(frozen=True)
class TrackPlan:
    name: str
    object_title: str
    segments: tuple[TrackSegment, ...]

    @property
    def target(self) -> str:
        return next(s.sequence for s in self.segments if s.target)


def _window(start: int, stop: int) -> TrackPlan:
    seg = TrackSegment(LTMU, start, stop, STEPS[LTMU], True)
    return TrackPlan(f"{LTMU}_{start:04d}-{stop - 1:04d}", "motorbike", (seg,))


def _splice(
    a: str, title: str, b: str, a_cuts: tuple[int, int, int], b_cuts: tuple[int, int, int]
) -> TrackPlan:
    """Cuts in clip frames of each sequence's own timeline (k-th frame = position k * STEPS[sequence])."""
    sa, sb = STEPS[a], STEPS[b]
    (a0, a1, a2), (b0, b1, b2) = a_cuts, b_cuts
    segs = (
        TrackSegment(a, a0 * sa, a1 * sa, sa, True),
        TrackSegment(b, b0 * sb, b1 * sb, sb, False),
        TrackSegment(a, a1 * sa, a2 * sa, sa, True),
        TrackSegment(b, b1 * sb, b2 * sb, sb, False),
    )
    return TrackPlan(f"{a}__{b}_{a1}", title, segs)


# Dev: three OTB targets, each with distractors of another category from the dev sequences (the ltmu ones
# from positions < LTMU_SPLIT); different A cut points where a pair repeats.
DEV_SPLICES: tuple[TrackPlan, ...] = (
    _splice("otb_lemming", "toy", "otb_coke", (0, 25, 60), (0, 15, 30)),
    _splice("otb_lemming", "toy", "otb_mountainbike", (75, 100, 135), (0, 15, 30)),
    _splice("otb_lemming", "toy", LTMU, (150, 175, 210), (100, 115, 130)),
    _splice("otb_coke", "can", "otb_mountainbike", (0, 20, 49), (10, 25, 38)),
    _splice("otb_coke", "can", LTMU, (0, 15, 40), (150, 165, 180)),
    _splice("otb_coke", "can", LTMU, (10, 30, 49), (200, 215, 230)),
    _splice("otb_mountainbike", "mountain biker", "otb_lemming", (0, 15, 38), (0, 15, 30)),
    _splice("otb_mountainbike", "mountain biker", "otb_lemming", (0, 23, 38), (120, 135, 150)),
)
# Held-out: distractors from held-out sequences only (the ltmu ones from positions >= LTMU_SPLIT). The
# two pedestrians can take only the deer (each other, and the LTMU riders, are people).
HELDOUT_SPLICES: tuple[TrackPlan, ...] = (
    _splice("otb_human3", "person", "otb_deer", (0, 10, 34), (0, 8, 16)),
    _splice("otb_human3", "person", "otb_deer", (0, 14, 34), (8, 16, 24)),
    _splice("otb_human3", "person", "otb_deer", (0, 18, 34), (0, 10, 20)),
    _splice("otb_human3", "person", "otb_deer", (0, 22, 34), (4, 14, 24)),
    _splice("otb_crossing", "person", "otb_deer", (0, 12, 40), (0, 8, 16)),
    _splice("otb_crossing", "person", "otb_deer", (0, 18, 40), (8, 16, 24)),
    _splice("otb_crossing", "person", "otb_deer", (0, 24, 40), (0, 10, 20)),
    _splice("otb_crossing", "person", "otb_deer", (0, 30, 40), (4, 14, 24)),
    _splice("otb_deer", "deer", "otb_human3", (0, 8, 24), (0, 10, 20)),
    _splice("otb_deer", "deer", "otb_human3", (0, 12, 24), (14, 24, 34)),
    _splice("otb_deer", "deer", "otb_crossing", (0, 8, 24), (0, 10, 20)),
    _splice("otb_deer", "deer", "otb_crossing", (0, 12, 24), (20, 30, 40)),
    _splice("otb_deer", "deer", LTMU, (0, 8, 24), (270, 280, 290)),
    _splice("otb_deer", "deer", LTMU, (0, 12, 24), (400, 410, 420)),
)
DEV_PLANS: tuple[TrackPlan, ...] = tuple(_window(*w) for w in LTMU_DEV_WINDOWS) + DEV_SPLICES
HELDOUT_PLANS: tuple[TrackPlan, ...] = tuple(_window(*w) for w in LTMU_HELDOUT_WINDOWS) + HELDOUT_SPLICES
PLAN_SETS: dict[str, tuple[TrackPlan, ...]] = {"dev": DEV_PLANS, "heldout": HELDOUT_PLANS}


# ------------------------------------------------------------------------------------------- sources
class TrackingSources:
    """Frames, sizes and boxes of the tracking sequences in `root` (the shared data/real folder)."""

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root)
        if not self.root.is_dir():
            want = ", ".join(SEQUENCES)
            raise InputError(f"{self.root}: not the shared real-data folder (expected {want} in it)")
        self._info: dict[str, dict[str, Any]] = {}
        self._gt: dict[str, np.ndarray] = {}

    def info(self, sequence: str) -> dict[str, Any]:
        if sequence not in self._info:
            path = self.root / sequence / "info.json"
            if not path.is_file():
                raise InputError(f"{path}: file not found (the tracking sequence {sequence!r})")
            try:
                info = json.loads(path.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise InputError(f"{path}: cannot read it as JSON ({exc})") from None
            if not isinstance(info, dict):
                raise InputError(f"{path}: expected a JSON object, found {type(info).__name__}")
            probs = [
                Problem(str(path), k, "a positive integer", repr(info.get(k)))
                for k in ("width", "height", "frames", "step")
                if not isinstance(info.get(k), int) or isinstance(info[k], bool) or info[k] <= 0
            ]
            if probs:
                raise InputError(f"{path}: not a tracking-sequence info file", probs)
            self._info[sequence] = info
        return self._info[sequence]

    def size(self, sequence: str) -> tuple[int, int]:
        info = self.info(sequence)
        return int(info["width"]), int(info["height"])

    def num_frames(self, sequence: str) -> int:
        return int(self.info(sequence)["frames"])

    def groundtruth(self, sequence: str) -> np.ndarray:
        """(num_frames, 4) float64 x, y, w, h per shipped frame; a row of nan where the target is absent."""
        if sequence not in self._gt:
            path = self.root / sequence / "groundtruth.txt"
            try:
                lines = path.read_text(encoding="utf-8").splitlines()
            except OSError as exc:
                raise InputError(f"{path}: cannot read the ground truth ({exc.strerror or exc})") from None
            lines = [ln.strip() for ln in lines if ln.strip()]
            want = "x,y,w,h (4 comma-separated numbers, w and h > 0) or nan,nan,nan,nan"
            rows, probs = [], []
            for i, ln in enumerate(lines):
                try:
                    v = [float(t) for t in ln.split(",")]
                except ValueError:
                    v = []
                nan = len(v) == 4 and all(math.isnan(t) for t in v)
                ok = len(v) == 4 and all(math.isfinite(t) for t in v) and v[2] > 0 and v[3] > 0
                if not (nan or ok):
                    probs.append(Problem(str(path), f"line {i + 1}", want, repr(ln)))
                rows.append(v if (nan or ok) else [math.nan] * 4)
            n = self.num_frames(sequence)
            if len(lines) != n:
                probs.append(Problem(str(path), "", f"{n} lines (info.json frames)", f"{len(lines)} lines"))
            if probs:
                raise InputError(f"{path}: bad tracking ground truth ({len(probs)} problem(s))", probs)
            self._gt[sequence] = np.array(rows, dtype=np.float64).reshape(-1, 4)
        return self._gt[sequence]

    def box(self, sequence: str, position: int) -> tuple[np.ndarray | None, bool]:
        """(xyxy (4,) float64 clipped to the image, or None where absent; whether the box keeps CROP_MARGIN
        of the frame from every border, so the object is not cut off: a visual-crop candidate)."""
        gt = self.groundtruth(sequence)
        if not 0 <= position < len(gt):
            raise InputError(
                f"{self.root / sequence / 'groundtruth.txt'}: no line for frame position {position}"
            )
        x, y, w, h = gt[position]
        if math.isnan(x):
            return None, False
        W, H = self.size(sequence)
        mx, my = CROP_MARGIN * W, CROP_MARGIN * H
        inside = x >= mx and y >= my and x + w <= W - mx and y + h <= H - my
        box = np.array([np.clip(x, 0, W), np.clip(y, 0, H), np.clip(x + w, 0, W), np.clip(y + h, 0, H)])
        if box[2] <= box[0] or box[3] <= box[1]:  # wholly outside the image
            return None, False
        return box, bool(inside)

    def image_relpath(self, sequence: str, position: int) -> str:
        return f"{sequence}/frames/{position:05d}.jpg"

    def image(self, sequence: str, position: int) -> np.ndarray:
        """(H, W, 3) uint8 RGB shipped frame, of the size info.json gives."""
        path = self.root / self.image_relpath(sequence, position)
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise InputError(f"{path}: missing or unreadable frame of sequence {sequence!r}")
        w, h = self.size(sequence)
        if bgr.shape[:2] != (h, w):
            raise InputError(
                f"{path}: expected a {w}x{h} frame (info.json), found {bgr.shape[1]}x{bgr.shape[0]}"
            )
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def check_plan(plan: TrackPlan, sources: TrackingSources) -> None:
    """Segments inside their sequences, sampled at STEPS, one target sequence that continues in order, and
    distractors that show none of the target's categories."""
    segs = plan.segments
    targets = [s for s in segs if s.target]
    tpos = [p for s in targets for p in s.positions]
    problems = []
    if not targets or len({s.sequence for s in targets}) != 1:
        problems.append("expected one target sequence")
    elif tpos != sorted(set(tpos)):
        problems.append("the target's frames must go forward without repeats")
    for s in segs:
        if s.step != STEPS.get(s.sequence):
            problems.append(f"{s.sequence!r} is sampled every {STEPS.get(s.sequence)} frames, not {s.step}")
        elif not s.positions:
            problems.append(f"empty segment {s}")
        else:
            n = sources.num_frames(s.sequence)
            if s.start < 0 or s.positions[-1] >= n:
                problems.append(f"needs frames {s.start}..{s.positions[-1]} of {s.sequence!r}, which has {n}")
    if targets:
        cats = TARGET_CATEGORIES[targets[0].sequence]
        for s in segs:
            if not s.target and SCENE_CATEGORIES[s.sequence] & cats:
                problems.append(f"distractor {s.sequence!r} shows the target's category {sorted(cats)}")
    if problems:
        raise InputError(f"{sources.root}: tracking plan {plan.name!r}: " + "; ".join(problems))


# ------------------------------------------------------------------------------------------- queries
def runs(flags: Sequence[bool]) -> list[tuple[bool, int, int]]:
    """Maximal runs of equal values: (value, first, last) with inclusive ends, in order."""
    out: list[tuple[bool, int, int]] = []
    for i, f in enumerate(flags):
        if out and out[-1][0] == bool(f):
            out[-1] = (out[-1][0], out[-1][1], i)
        else:
            out.append((bool(f), i, i))
    return out


def query_slots(visible: Sequence[bool], crop_ok: Sequence[bool]) -> list[tuple[int, int, int, int]]:
    """(track first, track last, first and last allowed query frame) per query the module docstring's rule
    allows; `crop_ok[f]`: frame f has a box clear of the border (a visual-crop candidate)."""
    r = runs(visible)
    out = []
    for k in range(1, len(r) - 1):
        v, s, e = r[k]
        (_, ps, pe), (_, ns, ne) = r[k - 1], r[k + 1]
        if not v or min(e - s, pe - ps, ne - ns) + 1 < MIN_RUN or e + QUERY_GAP > ne:
            continue
        if any(crop_ok[:s]):
            out.append((s, e, e + QUERY_GAP, ne))
    return out


# ------------------------------------------------------------------------------------------- builder
def build_tracking_dataset(
    shared_real_dir: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    plan_set: str = "dev",
    seed: int = 0,
    fps: float = 5.0,
    clips: Sequence[str] | None = None,
    overwrite: bool = False,
) -> dict[str, Any]:
    """Write the tracking-sequence VQ2D benchmark into `out_dir`; returns the annotations (vq_val.json).

    Args:
        shared_real_dir: the shared `data/real` folder (ltmu_yamaha/, otb_*/).
        plan_set: "dev" (DEV_PLANS) or "heldout" (HELDOUT_PLANS).
        seed: picks each query frame and visual-crop frame, and the clip / video / annotation UUIDs.
        fps: frame rate of the written video, a positive multiple of 5 (each clip frame written fps/5 times).
        clips: plan names to build (default: all of the set).
        overwrite: replace an existing `out_dir/vq_val.json`.
    """
    repeat_n = check_fps(fps)
    plans = select_plans(PLAN_SETS, plan_set, clips, "tracking")
    sources = TrackingSources(shared_real_dir)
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
        frames_src = [(s.sequence, p, s.target) for s in plan.segments for p in s.positions]
        n = len(frames_src)
        clip_size = sources.size(plan.target)
        boxes: list[np.ndarray | None] = []
        crop_ok: list[bool] = []
        for seq, p, is_target in frames_src:
            box, inside = sources.box(seq, p) if is_target else (None, False)
            boxes.append(box)
            crop_ok.append(inside)
        visible = [b is not None for b in boxes]
        in_view = [int(t and seq == LTMU and p in LTMU_IN_VIEW and not v)
                   for (seq, p, t), v in zip(frames_src, visible, strict=True)]
        slots = query_slots(visible, crop_ok)
        if not slots:
            raise InputError(f"tracking plan {plan.name!r}: no query fits its frames (module docstring rule)")

        with ClipWriter(out / "clips" / f"{clip_uid}.mp4", *clip_size, fps, preset=X264_PRESET) as writer:
            for seq, p, is_target in frames_src:
                img = sources.image(seq, p)
                if not is_target:
                    img = fit_to_size(img, clip_size)
                for _ in range(repeat_n):
                    writer.write(img)

        area = [0.0 if b is None else float((b[2] - b[0]) * (b[3] - b[1])) for b in boxes]
        qsets: dict[str, Any] = {}
        qprov = []
        for k, (s, e, q0, q1) in enumerate(slots):
            query_frame = int(rng.integers(q0, q1 + 1))
            cand = [f for f in range(s) if crop_ok[f]]
            best = sorted(cand, key=lambda f: -area[f])[:CROP_CANDIDATES]  # stable: earlier first on ties
            crop_frame = best[int(rng.integers(len(best)))]
            qid = str(k + 1)
            qsets[qid] = query_set_record(query_frame, plan.object_title, boxes[crop_frame], crop_frame,
                                          [(f, boxes[f]) for f in range(s, e + 1)], clip_size)
            truth[frame_truth_key(clip_uid, 0, qid)] = {
                "present": [int(v) for v in visible],
                "boxes": [None if b is None else [float(v) for v in b] for b in boxes],
                "in_view": in_view,
            }
            qprov.append(
                {"qset_id": qid, "response_track": [s, e], "query_frame": query_frame,
                 "visual_crop_frame": crop_frame}
            )
        annotation = {"annotation_uid": ann_uid, "warnings": [], "query_sets": qsets}
        clip = clip_record(clip_uid, n, annotation)
        videos.append({"video_uid": video_uid, "split": SPLIT, "clips": [clip]})
        provenance[clip_uid] = {
            "name": plan.name,
            "object_title": plan.object_title,
            "target": plan.target,
            "segments": [asdict(s) for s in plan.segments],
            "original_size": list(clip_size),
            "num_frames": n,
            "queries": qprov,
            "frames": [
                {"sequence": seq, "position": p, "target": t, "visible": v,
                 "image": sources.image_relpath(seq, p)}
                for (seq, p, t), v in zip(frames_src, visible, strict=True)
            ],
        }

    annotations = {
        "version": VQ2D_VERSION,
        "date": ANNOTATION_DATE,
        "description": f"eagle-vq real-imagery VQ2D benchmark, LTMU / OTB tracking sequences ({plan_set})",
        "manifest": f"eagle-real-tracking://{plan_set}/manifest.csv",
        "videos": videos,
    }
    meta = {
        "generator": "eagle_cli.datasets.real_tracking",
        "plan_set": plan_set,
        "seed": seed,
        "fps": fps,
        "clip_fps": CLIP_FPS,
        "steps": STEPS,
        "source": str(Path(shared_real_dir).resolve()),
        "clips": provenance,
    }
    write_real_dataset(out, ann_path, annotations, meta, truth)
    return annotations
