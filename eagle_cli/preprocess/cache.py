"""The per-clip frame cache: reader (`ClipCache`) and streaming writer (`ClipCacheWriter`).

Layout of one finished clip, `CACHE/<clip_uid>/`:

    meta.json          self-description (see `ClipCacheWriter.finish`), `format_version`, and
                       `fingerprint`: one hash of the source bytes, the settings and the stored data,
                       which every consumer's resume key includes
    frames.bin         the letterboxed S x S frames as baseline JPEGs, concatenated in frame order
    frames.idx.npy     (num_frames + 1,) int64 byte offsets: frame i = frames.bin[idx[i]:idx[i+1]]
    crops/<ai>_<qset_id>.png   visual crops at original resolution (lossless)

A clip is written into `CACHE/.<clip_uid>.partial-<pid>/` and renamed onto `CACHE/<clip_uid>/` only
once complete, so a folder under the final name is always a finished clip.
"""

from __future__ import annotations

import json
import mmap
import os
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any, BinaryIO

import cv2
import numpy as np

from eagle_cli.errors import InputError
from eagle_cli.geometry.letterbox import Letterbox
from eagle_cli.preprocess.hashing import bytes_hash, hash_string_of, new_hasher

FORMAT_NAME = "eagle-frame-cache"
FORMAT_VERSION = 3  # 2: meta.json has the fingerprint and the hashes of frames.bin and the crops; 3: xxh3-128
META = "meta.json"
FRAMES = "frames.bin"
INDEX = "frames.idx.npy"
CROPS = "crops"
REPAIR = "rerun `eagle preprocess` to rebuild it"


def fingerprint_of(meta: dict[str, Any]) -> str:
    """Identity of a finished clip: the whole meta.json, i.e. what it was made from (source hash,
    settings), how (letterbox, frame mapping, blur) and what it holds (hashes of frames.bin and crops).
    Where and when it was built (source path and mtime, build time) are left out: an identical rebuild,
    or one from a moved copy of the same video, keeps the identity (and the records made on it)."""
    rest = {k: v for k, v in meta.items() if k not in ("fingerprint", "created_unix")}
    if isinstance(rest.get("source"), dict):
        rest["source"] = {k: v for k, v in rest["source"].items() if k not in ("path", "mtime_ns")}
    return bytes_hash(json.dumps(rest, sort_keys=True, default=str).encode())


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_num(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def meta_problems(meta: Any) -> list[str]:
    """What is wrong with the shape of a meta.json (empty list: readable by `ClipCache`)."""
    if not isinstance(meta, dict):
        return [f"expected a JSON object, found {type(meta).__name__}"]
    if meta.get("format") != FORMAT_NAME or meta.get("format_version") != FORMAT_VERSION:
        return [f"expected {FORMAT_NAME} format_version {FORMAT_VERSION}, found {meta.get('format')!r} "
                f"version {meta.get('format_version')!r}"]
    out: list[str] = []
    n = meta.get("num_frames")
    checks = {
        "clip_uid": isinstance(meta.get("clip_uid"), str),
        "num_frames": _is_int(n) and n >= 0,
        "fps": _is_num(meta.get("fps")) and meta["fps"] > 0,
        "original_size": isinstance(meta.get("original_size"), list) and len(meta["original_size"]) == 2
        and all(_is_int(v) and v > 0 for v in meta["original_size"]),
        "fingerprint": isinstance(meta.get("fingerprint"), str),
        "source.hash": isinstance(meta.get("source"), dict) and isinstance(meta["source"].get("hash"), str),
        "params": isinstance(meta.get("params"), dict),
        "frames.hash": isinstance(meta.get("frames"), dict) and isinstance(meta["frames"].get("hash"), str),
    }
    out += [f"{k}: missing or of the wrong type" for k, ok in checks.items() if not ok]
    lb = meta.get("letterbox")
    try:
        Letterbox.from_dict(lb)  # type: ignore[arg-type]
    except (TypeError, KeyError, ValueError):
        out.append("letterbox: missing or incomplete")
    blur = meta.get("blur")
    for k in ("scores", "flags"):
        v = blur.get(k) if isinstance(blur, dict) else None
        if not isinstance(v, list) or (_is_int(n) and len(v) != n):
            out.append(f"blur.{k}: expected a list of num_frames values")
    crops = meta.get("visual_crops")
    if not isinstance(crops, dict):
        out.append("visual_crops: expected an object")
        return out
    for key, c in crops.items():
        ok = (
            isinstance(c, dict) and isinstance(c.get("file"), str) and isinstance(c.get("hash"), str)
            and _is_int(c.get("frame_number")) and isinstance(c.get("box_xyxy"), list)
            and len(c["box_xyxy"]) == 4 and all(_is_num(v) for v in c["box_xyxy"])
            and isinstance(c.get("crop_origin_xy"), list)
        )
        if not ok:
            out.append(f"visual_crops[{key!r}]: missing file, hash, frame_number or box_xyxy")
    if not out and meta["fingerprint"] != fingerprint_of(meta):
        out.append("fingerprint: does not match the recorded hashes and settings")
    return out


def crop_key(annotation_index: int, qset_id: str | int) -> str:
    """Key of a visual crop in meta.json and its file name: '<annotation_index>_<qset_id>'."""
    return f"{int(annotation_index)}_{qset_id}"


def partial_dir(cache_dir: Path, clip_uid: str, pid: int | None = None) -> Path:
    return Path(cache_dir) / f".{clip_uid}.partial-{os.getpid() if pid is None else pid}"


def partial_dirs(cache_dir: Path, clip_uid: str, kinds: tuple[str, ...] = ("partial",)) -> list[Path]:
    """Leftover temp folders of `clip_uid` (from crashed or interrupted runs; kind "old": swapped-out
    clips). One pass over the folder with a prefix test, not a glob pattern (a clip_uid may hold glob
    characters)."""
    prefixes = tuple(f".{clip_uid}.{k}-" for k in kinds)
    try:
        with os.scandir(cache_dir) as it:
            return sorted(Path(e.path) for e in it if e.name.startswith(prefixes))
    except FileNotFoundError:
        return []


def leftover_dirs(cache_dir: Path) -> dict[str, list[Path]]:
    """clip_uid -> its partial and old temp folders, from one pass over the cache folder (a run over N
    clips looks once, not N times: with 10^4 clips, N scans of the folder would cost minutes)."""
    out: dict[str, list[Path]] = {}
    try:
        with os.scandir(cache_dir) as it:
            for e in it:
                name = e.name
                if not name.startswith("."):
                    continue
                for kind in (".partial-", ".old-"):
                    k = name.rfind(kind)
                    if k > 1:
                        out.setdefault(name[1:k], []).append(Path(e.path))
                        break
    except FileNotFoundError:
        pass
    return out


class ClipCache:
    """Read-only view of one finished clip. Frames are decoded on demand from a memory map.

    Attributes (see docs/CONTRACTS.md "Frame cache"):
        num_frames: frames 0..num_frames-1 on the clip timeline (5 fps clip frames).
        fps: frame rate of the stored timeline (the annotation's clip_fps, 5.0).
        original_size: (W, H) of the annotation pixel space (boxes use it).
        letterbox: transform between original pixels and the S x S frames.
        blur_scores: (num_frames,) float64 Laplacian variance; blur_flags: (num_frames,) bool.
        meta: the whole meta.json.
    """

    def __init__(self, root: Path, meta: dict[str, Any], offsets: np.ndarray) -> None:
        self.root = root
        self.meta = meta
        self.clip_uid: str = meta["clip_uid"]
        self.num_frames: int = int(meta["num_frames"])
        self.fps: float = float(meta["fps"])
        w, h = meta["original_size"]
        self.original_size: tuple[int, int] = (int(w), int(h))
        self.letterbox: Letterbox = Letterbox.from_dict(meta["letterbox"])
        self.blur_scores: np.ndarray = np.asarray(meta["blur"]["scores"], dtype=np.float64)
        self.blur_flags: np.ndarray = np.asarray(meta["blur"]["flags"], dtype=bool)
        self._offsets = offsets
        self._fh: BinaryIO | None = None
        self._mm: mmap.mmap | None = None

    # ---------------------------------------------------------------- opening
    @classmethod
    def open(cls, cache_dir: str | os.PathLike[str], clip_uid: str) -> ClipCache:
        """Open `cache_dir/clip_uid`; InputError if it is missing, partial or inconsistent."""
        cache_dir = Path(cache_dir)
        root = cache_dir / clip_uid
        if not root.is_dir():
            hint = ""
            if partial_dirs(cache_dir, clip_uid):
                hint = " (only an unfinished partial folder exists: rerun `eagle preprocess`)"
            elif not cache_dir.is_dir():
                hint = f" (cache folder {cache_dir} does not exist)"
            raise InputError(f"{root}: clip {clip_uid!r} is not in the frame cache{hint}")
        meta_path = root / META
        if not meta_path.is_file():
            raise InputError(f"{root}: no {META}; not a finished frame-cache clip (rerun `eagle preprocess`)")
        try:
            meta = json.loads(meta_path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError, OSError) as exc:
            raise InputError(f"{meta_path}: clip {clip_uid!r}: corrupt meta.json ({exc}); {REPAIR}") from None
        problems = meta_problems(meta)
        if not problems and meta["clip_uid"] != clip_uid:
            problems = [f"clip_uid: expected {clip_uid!r}, found {meta['clip_uid']!r}"]
        if problems:
            old = isinstance(meta, dict) and meta.get("format") == FORMAT_NAME
            v = meta.get("format_version") if old else None
            if old and _is_int(v) and v < FORMAT_VERSION:
                raise InputError(f"{meta_path}: clip {clip_uid!r}: made by an older eagle-vq (format_version "
                                 f"{v}; this version reads {FORMAT_VERSION}); {REPAIR}")
            raise InputError(
                f"{meta_path}: clip {clip_uid!r}: damaged meta.json ({'; '.join(problems[:5])}); {REPAIR}"
            )
        n = int(meta["num_frames"])
        try:
            offsets = np.load(root / INDEX, allow_pickle=False)
        except (OSError, ValueError, EOFError) as exc:
            raise InputError(f"{root / INDEX}: clip {clip_uid!r}: cannot read the frame index ({exc}); "
                             f"{REPAIR}") from None
        size = (root / FRAMES).stat().st_size if (root / FRAMES).is_file() else -1
        ok = (offsets.dtype.kind in "iu" and offsets.shape == (n + 1,) and offsets[0] == 0
              and offsets[-1] == size and meta["frames"].get("bytes", size) == size)
        if not ok or np.any(np.diff(offsets) <= 0):
            raise InputError(
                f"{root}: clip {clip_uid!r}: frame store inconsistent (expected {n} frames and {FRAMES} of "
                f"{meta['frames'].get('bytes', '?')} bytes, found index shape {offsets.shape} and "
                f"{size} bytes); {REPAIR}"
            )
        return cls(root, meta, offsets.astype(np.int64))

    @property
    def fingerprint(self) -> str:
        return str(self.meta["fingerprint"])

    def verify(self) -> list[str]:
        """Compare frames.bin and every crop file with the hashes in meta.json (empty list: intact)."""
        out = []
        data = self._buffer() if self.num_frames else b""  # an empty file cannot be memory-mapped
        if bytes_hash(data) != self.meta["frames"]["hash"]:
            out.append(f"{FRAMES}: contents differ from the hash recorded at preprocess time")
        for key, c in sorted(self.meta["visual_crops"].items()):
            path = self.root / c["file"]
            try:
                data = path.read_bytes()
            except OSError:
                out.append(f"{c['file']}: crop {key} missing or unreadable")
                continue
            if bytes_hash(data) != c["hash"]:
                out.append(f"{c['file']}: crop {key} differs from the hash recorded at preprocess time")
        return out

    def close(self) -> None:
        if self._mm is not None:
            self._mm.close()
            self._mm = None
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def __enter__(self) -> ClipCache:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __len__(self) -> int:
        return self.num_frames

    def __getstate__(self) -> dict[str, Any]:  # picklable for worker processes: reopen the map lazily
        state = self.__dict__.copy()
        state["_fh"] = state["_mm"] = None
        return state

    # ---------------------------------------------------------------- frames
    def _buffer(self) -> mmap.mmap:
        if self._mm is None:
            self._fh = open(self.root / FRAMES, "rb")  # noqa: SIM115 - lives as long as the map
            self._mm = mmap.mmap(self._fh.fileno(), 0, access=mmap.ACCESS_READ)
        return self._mm

    def frame_bytes(self, i: int) -> bytes:
        """The stored JPEG of frame i."""
        i = self._check_index(i)
        return self._buffer()[int(self._offsets[i]) : int(self._offsets[i + 1])]

    def frame(self, i: int) -> np.ndarray:
        """(S, S, 3) uint8 RGB letterboxed frame i."""
        data = np.frombuffer(self.frame_bytes(i), dtype=np.uint8)
        bgr = cv2.imdecode(data, cv2.IMREAD_COLOR)
        if bgr is None:
            raise InputError(f"{self.root / FRAMES}: clip {self.clip_uid!r}: frame {i} is not a decodable "
                             f"JPEG (cache damaged); {REPAIR}")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)

    def frames(self, idx: Sequence[int]) -> np.ndarray:
        """(n, S, S, 3) uint8 RGB letterboxed frames, in the order given."""
        s = self.letterbox.size
        out = np.empty((len(idx), s, s, 3), dtype=np.uint8)
        for k, i in enumerate(idx):
            out[k] = self.frame(int(i))
        return out

    def _check_index(self, i: int) -> int:
        i = int(i)
        if not 0 <= i < self.num_frames:
            raise IndexError(f"clip {self.clip_uid}: frame {i} out of range 0..{self.num_frames - 1}")
        return i

    # ---------------------------------------------------------------- crops
    def visual_crop_info(self, annotation_index: int, qset_id: str | int) -> dict[str, Any]:
        """The meta.json record of a crop: frame_number, box_xyxy, crop_origin_xy, file, ..."""
        key = crop_key(annotation_index, qset_id)
        crops = self.meta.get("visual_crops", {})
        if key not in crops:
            raise InputError(
                f"{self.root / META}: no visual crop for annotation {annotation_index} query set {qset_id!r} "
                f"(have {', '.join(sorted(crops)) or 'none'})"
            )
        return dict(crops[key])

    def visual_crop(self, annotation_index: int, qset_id: str | int) -> tuple[np.ndarray, np.ndarray]:
        """(crop (h, w, 3) uint8 RGB at original resolution, box xyxy (4,) float64 in original pixels).

        The crop covers the integer pixels [floor(x1), ceil(x2)) x [floor(y1), ceil(y2)) of the
        visual-crop frame, clipped to the frame; its top-left corner in original pixels is
        `visual_crop_info(...)["crop_origin_xy"]`.
        """
        info = self.visual_crop_info(annotation_index, qset_id)
        path = self.root / info["file"]
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise InputError(f"{path}: clip {self.clip_uid!r}: visual crop image missing or unreadable "
                             f"(cache damaged); {REPAIR}")
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), np.asarray(info["box_xyxy"], dtype=np.float64)


class ClipCacheWriter:
    """Streams one clip into a partial folder; `finish` writes meta.json and renames it into place.

    Memory use is constant in clip length: each frame is JPEG-encoded and appended to frames.bin
    at once; only offsets and blur scores are kept.
    """

    def __init__(self, cache_dir: str | os.PathLike[str], clip_uid: str, jpeg_quality: int) -> None:
        self.cache_dir = Path(cache_dir)
        self.clip_uid = clip_uid
        self.jpeg_quality = int(jpeg_quality)
        self.tmp = partial_dir(self.cache_dir, clip_uid)
        if self.tmp.exists():
            shutil.rmtree(self.tmp)
        (self.tmp / CROPS).mkdir(parents=True)
        # a 1 MiB buffer: a frame's JPEG (tens of kB) is larger than the default buffer, so each frame
        # would be its own write() call (0.04 against 0.02 ms a frame here)
        self._fh: BinaryIO | None = open(self.tmp / FRAMES, "wb", buffering=1 << 20)  # noqa: SIM115 - closed in finish/abort
        self._offsets: list[int] = [0]
        self._hash = new_hasher()
        self._crop_hashes: dict[str, str] = {}
        self._params = [int(cv2.IMWRITE_JPEG_QUALITY), self.jpeg_quality]
        self.bytes_written = 0  # every file of the clip folder, once `finish` has run

    @property
    def num_frames(self) -> int:
        return len(self._offsets) - 1

    def add_frame_bgr(self, frame_bgr: np.ndarray) -> int:
        """Append one (S, S, 3) uint8 BGR letterboxed frame; returns its encoded size in bytes."""
        ok, buf = cv2.imencode(".jpg", frame_bgr, self._params)
        if not ok:  # pragma: no cover - cv2 fails only on invalid arrays
            raise RuntimeError("JPEG encoding failed")
        assert self._fh is not None
        self._fh.write(buf.data)
        self._hash.update(buf.data)
        self._offsets.append(self._offsets[-1] + len(buf))
        return len(buf)

    def add_crop_rgb(self, key: str, crop_rgb: np.ndarray) -> str:
        """Write a visual crop (lossless PNG); returns its path relative to the clip folder."""
        rel = f"{CROPS}/{key}.png"
        ok, buf = cv2.imencode(".png", cv2.cvtColor(crop_rgb, cv2.COLOR_RGB2BGR))
        if not ok:  # pragma: no cover - cv2 fails only on invalid arrays
            raise RuntimeError(f"cannot encode {self.tmp / rel}")
        (self.tmp / rel).write_bytes(buf.tobytes())
        self._crop_hashes[key] = bytes_hash(buf.tobytes())
        self.bytes_written += len(buf)
        return rel

    def finish(self, meta: dict[str, Any], commit: bool = True) -> Path:
        """Write index + meta.json; with `commit`, fsync and atomically move the folder to
        CACHE/<clip_uid>/ (returns it). Without, the partial folder is complete but neither synced nor
        renamed (returns the partial folder): the caller hands it to `commit_clip_dir`, which may run in
        another process, so that a worker can start its next clip while the disk catches up."""
        assert self._fh is not None
        self._fh.flush()
        if commit:
            os.fsync(self._fh.fileno())
        self._fh.close()
        self._fh = None
        index = np.asarray(self._offsets, dtype=np.int64)
        np.save(self.tmp / INDEX, index)
        meta = {"format": FORMAT_NAME, "format_version": FORMAT_VERSION, **meta}
        meta["clip_uid"] = self.clip_uid
        meta["num_frames"] = self.num_frames
        meta["frames"] = {
            "store": "jpeg-concat",
            "file": FRAMES,
            "index": INDEX,
            "jpeg_quality": self.jpeg_quality,
            "bytes": self._offsets[-1],
            "hash": hash_string_of(self._hash),
        }
        for key, c in meta.get("visual_crops", {}).items():
            c["hash"] = self._crop_hashes[key]
        meta["fingerprint"] = fingerprint_of(meta)
        # straight into the partial folder: nobody reads it before the folder is renamed, so a temp
        # file and a rename of its own would add nothing; the fsync makes it durable before that rename
        text = (json.dumps(meta, indent=1, allow_nan=True) + "\n").encode("utf-8")
        with open(self.tmp / META, "wb") as fh:
            fh.write(text)
            if commit:
                fh.flush()
                os.fsync(fh.fileno())
        self.bytes_written += self._offsets[-1] + (self.tmp / INDEX).stat().st_size + len(text)
        if not commit:
            return self.tmp
        return _move_into_place(self.tmp, self.cache_dir, self.clip_uid)

    def abort(self) -> None:
        """Drop the partial folder (after an error in this clip)."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None
        shutil.rmtree(self.tmp, ignore_errors=True)


def _move_into_place(tmp: Path, cache_dir: Path, clip_uid: str) -> Path:
    final = cache_dir / clip_uid
    if final.exists() or final.is_symlink():  # redo of a changed or damaged clip: swap, drop the old
        old = cache_dir / f".{clip_uid}.old-{os.getpid()}"
        os.replace(final, old)
        os.replace(tmp, final)
        if old.is_dir() and not old.is_symlink():
            shutil.rmtree(old, ignore_errors=True)
        else:
            old.unlink()
    else:
        os.replace(tmp, final)
    return final


def commit_clip_dir(tmp: str | os.PathLike[str], cache_dir: str | os.PathLike[str], clip_uid: str) -> Path:
    """Make a partial folder written by `ClipCacheWriter.finish(commit=False)` durable (fsync of
    frames.bin and meta.json, as `finish` does) and move it atomically to CACHE/<clip_uid>/. Any
    process may do this: fsync flushes the file, whoever wrote it."""
    tmp = Path(tmp)
    for name in (FRAMES, META):
        with open(tmp / name, "rb") as fh:
            os.fsync(fh.fileno())
    return _move_into_place(tmp, Path(cache_dir), clip_uid)
