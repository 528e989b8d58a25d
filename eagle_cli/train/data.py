"""Training sequences (letterboxed frames with per-frame target masks) and the episode sampler.

Three sources, one interface (`TrainSequence`: frames, masks, `present` flags, all letterboxed S x S):

- `synth_sequences`: an `eagle synth --masks` dataset preprocessed into a frame cache. Each query set
  gives one sequence: the clip's frames and the exact mask of the query's object from the renderer's
  id buffers (`DIR/masks/<clip_uid>.npz`, object ids from `DIR/dataset.json`). Frames without the object
  (it left the view, or is occluded) have empty masks; look-alike distractors are in the frames.
- `davis_sequences`: the DAVIS-2016 sequences of the shared real-data folder with their masks, minus
  the held-out ones (`train.heldout_sequences`).
- `box_sequences`: box-only annotations (Ego4D): the response-track frames, with pseudo-masks from the
  initial-mask method (SAM or GrabCut) on each box; no frame outside the track is used (the object may be
  visible there without a box).

An episode (`sample_episode`) is a function of (seed, iteration) alone, so a resumed run draws the same
episodes: a reference frame with the target, then N - 1 later frames of the same sequence on one side of it
within `max_span` (sorted away from it, as a scan runs), each replaced with probability `absent_prob` by a
frame without the target: of another DAVIS sequence, or a synth sequence's own frames where it is not seen.
"""

from __future__ import annotations

import hashlib
import zipfile
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from eagle_cli.config import MaskConfig, TrainConfig
from eagle_cli.errors import InputError, Problem
from eagle_cli.geometry.letterbox import Letterbox, letterbox_image, make_letterbox

MIN_MASK_PX = 16  # letterboxed pixels for a target to count as present


def letterbox_mask(mask: np.ndarray, lb: Letterbox) -> np.ndarray:
    """(H, W) bool/float mask at original size -> (S, S) float32 in [0, 1] (area-averaged)."""
    return letterbox_image(mask.astype(np.float32), lb)


class TrainSequence:
    """Frames and target masks of one sequence, letterboxed. Subclasses implement `_frame`, `_mask`."""

    name: str
    num_frames: int
    letterbox: Letterbox
    blur_flags: np.ndarray
    present: np.ndarray  # (num_frames,) bool

    def __init__(self, max_cached: int = 256) -> None:
        self._frames: OrderedDict[int, np.ndarray] = OrderedDict()
        self._max_cached = max_cached

    def frame(self, i: int) -> np.ndarray:
        hit = self._frames.get(i)
        if hit is None:
            hit = self._frame(i)
            self._frames[i] = hit
            if len(self._frames) > self._max_cached:
                self._frames.popitem(last=False)
        return hit

    def frames(self, idx: Sequence[int]) -> np.ndarray:
        return np.stack([self.frame(int(i)) for i in idx])

    def mask(self, i: int) -> np.ndarray:
        """(S, S) float32 in [0, 1]; zeros where the target is absent."""
        return self._mask(i)

    def _frame(self, i: int) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def _mask(self, i: int) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError


class DavisSequence(TrainSequence):
    def __init__(self, root: Path, name: str, size: int) -> None:
        super().__init__()
        self.root = root / "davis2016" / name
        self.name = f"davis/{name}"
        self.files = sorted((self.root / "frames").glob("*.jpg"))
        if not self.files:
            raise InputError(f"{self.root}/frames: no JPEG frames")
        self.num_frames = len(self.files)
        # every frame's mask is there before any work (a missing one would fail mid-run)
        missing = [f.name for f in self.files if not self.mask_path(f).is_file()]
        if missing:
            more = f" and {len(missing) - 3} more" if len(missing) > 3 else ""
            raise InputError(
                f"{self.root}/masks: no mask for {len(missing)} of {self.num_frames} frame(s) "
                f"({', '.join(missing[:3])}{more}; expected masks/<frame>.png for each frames/<frame>.jpg)"
            )
        first = cv2.imread(str(self.files[0]))
        if first is None:
            raise InputError(f"{self.files[0]}: unreadable frame")
        self.letterbox = make_letterbox(first.shape[1], first.shape[0], size)
        self.blur_flags = np.zeros(self.num_frames, bool)
        self.present = np.ones(self.num_frames, bool)  # DAVIS-2016: one object, in every frame

    def _frame(self, i: int) -> np.ndarray:
        bgr = cv2.imread(str(self.files[i]))
        if bgr is None:
            raise InputError(f"{self.files[i]}: unreadable frame")
        return letterbox_image(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), self.letterbox)

    def mask_path(self, frame: Path) -> Path:
        return self.root / "masks" / frame.with_suffix(".png").name

    def _mask(self, i: int) -> np.ndarray:
        path = self.mask_path(self.files[i])
        m = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if m is None:
            raise InputError(f"{path}: missing or unreadable mask")
        return letterbox_mask(m > 127, self.letterbox)


def davis_sequences(real_dir: Path, cfg: TrainConfig, size: int) -> list[TrainSequence]:
    """Every DAVIS-2016 sequence of `real_dir` except the held-out ones, in name order."""
    root = Path(real_dir) / "davis2016"
    if not root.is_dir():
        raise InputError(f"{real_dir}: no davis2016/ folder (expected the shared real-data layout)")
    names = sorted(p.name for p in root.iterdir() if p.is_dir() and not p.name.startswith("."))
    names = [n for n in names if n not in cfg.heldout_sequences]
    no_masks = [n for n in names if (root / n / "frames").is_dir() and not (root / n / "masks").is_dir()]
    if no_masks:
        raise InputError(
            f"{root}: {len(no_masks)} training sequence(s) have frames/ but no masks/ folder: "
            f"{', '.join(no_masks)} (DAVIS-2016 gives each frame's mask as masks/<frame>.png)"
        )
    return [DavisSequence(Path(real_dir), n, size) for n in names if (root / n / "masks").is_dir()]


def _digest(h: Any, path: Path) -> None:
    try:
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror or exc})") from None


def annotations_fingerprint(annotations_path: Path) -> str:
    """sha256 (16 hex) of the training annotations: the annotation file, and the `eagle synth --masks`
    files next to it (dataset.json, masks/*.npz) when there."""
    h = hashlib.sha256()
    root = Path(annotations_path).parent
    files = [Path(annotations_path), root / "dataset.json", *sorted((root / "masks").glob("*.npz"))]
    for f in files:
        if f.is_file():
            h.update(f"\0{f.relative_to(root)}\0".encode())
            _digest(h, f)
    return h.hexdigest()[:16]


def cache_fingerprint(sequences: list[TrainSequence]) -> str | None:
    """sha256 (16 hex) of the frame-cache clips the sequences read (each clip's own fingerprint)."""
    clips = sorted({(s.cache.clip_uid, s.cache.fingerprint) for s in sequences
                    if isinstance(s, CacheSequence)})
    if not clips:
        return None
    return hashlib.sha256(repr(clips).encode()).hexdigest()[:16]


def real_fingerprint(sequences: list[TrainSequence]) -> str | None:
    """sha256 (16 hex) of the DAVIS sequences trained on: names, frame and mask bytes."""
    davis = [s for s in sequences if isinstance(s, DavisSequence)]
    if not davis:
        return None
    h = hashlib.sha256()
    for s in davis:
        for f in s.files:
            for path in (f, s.mask_path(f)):
                h.update(f"\0{s.name}/{path.parent.name}/{path.name}\0".encode())
                _digest(h, path)
    return h.hexdigest()[:16]


class CacheSequence(TrainSequence):
    """Frames from a preprocess cache clip; masks from the synth id buffers or from box pseudo-masks."""

    def __init__(self, cache: Any, name: str) -> None:
        super().__init__()
        self.cache = cache
        self.name = name
        self.num_frames = int(cache.num_frames)
        self.letterbox = cache.letterbox
        self.blur_flags = np.asarray(cache.blur_flags, bool)

    def _frame(self, i: int) -> np.ndarray:
        return self.cache.frame(i)


class SynthMaskSequence(CacheSequence):
    def __init__(self, cache: Any, name: str, ids: np.ndarray, object_id: int) -> None:
        super().__init__(cache, name)
        if ids.shape[0] < self.num_frames:
            raise InputError(
                f"{name}: the id buffers hold {ids.shape[0]} frames, the cache {self.num_frames}"
            )
        self.ids = ids
        self.object_id = object_id
        self.present = np.array([(ids[i] == object_id).sum() >= MIN_MASK_PX for i in range(self.num_frames)])

    def _mask(self, i: int) -> np.ndarray:
        return letterbox_mask(self.ids[i] == self.object_id, self.letterbox)


class BoxSequence(CacheSequence):
    """Box-only annotations: frames of the response track with initial-mask pseudo-masks of their boxes."""

    def __init__(self, cache: Any, name: str, boxes_lb: dict[int, np.ndarray], mask_cfg: MaskConfig) -> None:
        super().__init__(cache, name)
        self.boxes = boxes_lb
        self.mask_cfg = mask_cfg
        self.present = np.zeros(self.num_frames, bool)
        self.present[[f for f in boxes_lb if 0 <= f < self.num_frames]] = True
        self._masks: dict[int, np.ndarray] = {}

    def _mask(self, i: int) -> np.ndarray:
        if i not in self.boxes:
            return np.zeros((self.letterbox.size,) * 2, np.float32)
        if i not in self._masks:
            from eagle_cli.model.initial_mask import initial_query_mask

            self._masks[i] = np.asarray(
                initial_query_mask(self.frame(i), self.boxes[i], self.mask_cfg), np.float32
            )
        return self._masks[i]


def _read_ids(path: Path) -> np.ndarray:
    """The (T, H, W) integer id buffers of an `eagle synth --masks` clip; InputError naming the file."""
    try:
        z = np.load(path)
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise ValueError(f"a single {type(z).__name__}, not an .npz archive")
        with z:
            ids = np.asarray(z["ids"])
    except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise InputError(
            f"{path}: cannot read the synth id buffers (expected an .npz with 'ids' from `eagle synth "
            f"--masks`; {type(exc).__name__}: {exc})"
        ) from None
    if ids.ndim != 3 or ids.dtype.kind not in "iu":
        raise InputError(f"{path}: 'ids': expected (frames, height, width) integers, found {ids.dtype} "
                         f"{tuple(ids.shape)}")
    return ids


def _read_objects(ds_path: Path) -> dict[tuple[str, int, str], int]:
    """(clip_uid, annotation_index, qset_id) -> object id from `eagle synth --masks`'s dataset.json."""
    from eagle_cli.utils.io import read_json

    ds = read_json(ds_path)
    src = str(ds_path)
    clips = ds.get("clips") if isinstance(ds, dict) else None
    if not isinstance(clips, list):
        found = type(clips).__name__ if isinstance(ds, dict) else type(ds).__name__
        raise InputError(f"{src}: not an `eagle synth` dataset.json",
                         [Problem(src, "clips", "a list of clips", found)])
    out: dict[tuple[str, int, str], int] = {}
    problems: list[Problem] = []
    for ci, clip in enumerate(clips):
        queries = clip.get("queries", []) if isinstance(clip, dict) else None
        uid = clip.get("clip_uid") if isinstance(clip, dict) else None
        if not isinstance(uid, str) or not isinstance(queries, list):
            problems.append(Problem(src, f"clips[{ci}]", "an object with clip_uid (string) and queries "
                                    "(list)", repr(clip)[:80]))
            continue
        for qi, q in enumerate(queries):
            if not isinstance(q, dict):
                problems.append(Problem(src, f"clips[{ci}].queries[{qi}]", "an object", repr(q)[:80]))
                continue
            ok = True
            for key, kinds in (("annotation_index", (int,)), ("qset_id", (str, int)), ("object_id", (int,))):
                v = q.get(key)
                if not isinstance(v, kinds) or isinstance(v, bool):
                    names = " or ".join("integer" if k is int else "string" for k in kinds)
                    problems.append(Problem(src, f"clips[{ci}].queries[{qi}].{key}", names, repr(v)[:80]))
                    ok = False
            if ok:
                out[(uid, int(q["annotation_index"]), str(q["qset_id"]))] = int(q["object_id"])
    if problems:
        raise InputError(f"{src}: {len(problems)} problem(s) in the synth dataset file", problems)
    return out


def annotation_sequences(
    annotations_path: Path, cache_dir: Path, mask_cfg: MaskConfig
) -> list[TrainSequence]:
    """One sequence per valid query set of a VQ2D annotation file, on its clip's frame cache.

    With `masks/<clip_uid>.npz` and `dataset.json` next to the annotations (`eagle synth --masks`), the
    masks are exact; otherwise the response-track boxes give pseudo-masks (`BoxSequence`)."""
    import data_schemas
    from eagle_cli.geometry.letterbox import boxes_original_to_letterbox
    from eagle_cli.preprocess.cache import ClipCache
    from eagle_cli.utils.io import read_json
    from eagle_cli.vq2d.queries import iter_query_specs

    ann = read_json(annotations_path)
    data_schemas.check(ann, "vq2d_annotations", str(annotations_path))
    root = annotations_path.parent
    objects: dict[tuple[str, int, str], int] = {}
    ds_path = root / "dataset.json"
    if ds_path.is_file():
        objects = _read_objects(ds_path)
    tracks: dict[tuple[str, int, str], list[dict]] = {}
    for v in ann["videos"]:
        for c in v["clips"]:
            for ai, a in enumerate(c["annotations"]):
                for qid, qs in a["query_sets"].items():
                    tracks[(c["clip_uid"], ai, str(qid))] = qs.get("response_track") or []
    out: list[TrainSequence] = []
    caches: dict[str, Any] = {}
    ids_by_clip: dict[str, np.ndarray | None] = {}
    for spec in iter_query_specs(ann):
        key = (spec.clip_uid, spec.annotation_index, spec.qset_id)
        if spec.clip_uid not in caches:
            caches[spec.clip_uid] = ClipCache.open(cache_dir, spec.clip_uid)
            mpath = root / "masks" / f"{spec.clip_uid}.npz"
            ids_by_clip[spec.clip_uid] = _read_ids(mpath) if mpath.is_file() else None
        cache = caches[spec.clip_uid]
        name = spec.key
        ids = ids_by_clip[spec.clip_uid]
        if ids is not None and key in objects:
            lb = cache.letterbox
            if tuple(ids.shape[1:]) != (lb.src_h, lb.src_w):
                raise InputError(
                    f"{root / 'masks' / (spec.clip_uid + '.npz')}: 'ids' frames are "
                    f"{ids.shape[2]}x{ids.shape[1]}, the clip's frames {lb.src_w}x{lb.src_h} (masks of "
                    "another clip?)"
                )
            seq: TrainSequence = SynthMaskSequence(cache, name, ids, objects[key])
        else:
            boxes = {}
            for b in tracks[key]:
                xyxy = np.array([b["x"], b["y"], b["x"] + b["width"], b["y"] + b["height"]], np.float64)
                boxes[int(b["frame_number"])] = boxes_original_to_letterbox(xyxy, cache.letterbox)
            seq = BoxSequence(cache, name, boxes, mask_cfg)
        if seq.present.sum() >= 2:
            out.append(seq)
    return out


@dataclass
class Episode:
    sequence: TrainSequence
    reference: int
    later: list[tuple[TrainSequence, int]]  # (sequence, frame); another sequence = target absent


def sample_episode(
    synth: list[TrainSequence], real: list[TrainSequence], cfg: TrainConfig, iteration: int
) -> Episode:
    """The episode of `iteration` (deterministic in cfg.seed and iteration; see the module docstring)."""
    rng = np.random.default_rng([cfg.seed, iteration])
    pools = [p for p in (synth, real) if p]
    if not pools:
        raise InputError("no training sequences: give --annotations/--cache and/or --real")
    if len(pools) == 2:
        pool = real if rng.random() < cfg.real_fraction else synth
    else:
        pool = pools[0]
    seq = pool[int(rng.integers(len(pool)))]
    present = np.flatnonzero(seq.present)
    ref = int(present[int(rng.integers(len(present)))])
    n_later = cfg.frames_per_episode - 1
    def side(direction: int) -> np.ndarray:
        """Frames within max_span after (direction > 0) or before the reference."""
        if direction > 0:
            return np.arange(ref + 1, min(seq.num_frames, ref + cfg.max_span + 1))
        return np.arange(max(0, ref - cfg.max_span), ref)

    direction = 1 if rng.random() < 0.5 else -1
    span = side(direction)
    if span.size < n_later:  # too close to the sequence's end: the other side
        span = side(-direction)
    picks = rng.choice(span, size=min(n_later, span.size), replace=False) if span.size else np.array([], int)
    picks = sorted(picks.tolist(), key=lambda f: abs(f - ref))
    later: list[tuple[TrainSequence, int]] = []
    # absent frames: another DAVIS sequence shows another object; synth clips of one scene share objects,
    # so a synth sequence's absent frames are its own frames without the target
    others = [s for s in pool if s is not seq] if isinstance(seq, DavisSequence) else []
    own_absent = np.flatnonzero(~seq.present)
    for f in picks:
        if rng.random() < cfg.absent_prob and (others or own_absent.size):
            if others:
                o = others[int(rng.integers(len(others)))]
                later.append((o, int(rng.integers(o.num_frames))))
            else:
                later.append((seq, int(own_absent[int(rng.integers(own_absent.size))])))
        else:
            later.append((seq, int(f)))
    return Episode(seq, ref, later)
