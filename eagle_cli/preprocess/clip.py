"""Preprocess one clip: hash the source, decode onto the 5 fps timeline, letterbox, score blur,
cut the visual crops and write the cache folder atomically."""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from eagle_cli.errors import EagleError
from eagle_cli.geometry.letterbox import make_letterbox
from eagle_cli.preprocess import cache as cache_mod
from eagle_cli.preprocess.blur import blur_flags, laplacian_variance
from eagle_cli.preprocess.crops import cut_crop
from eagle_cli.preprocess.decode import (
    ClipError,
    FrameMapping,
    choose_mapping,
    iter_clip_frames,
    open_video,
    probe,
)
from eagle_cli.preprocess.hashing import bytes_hash, file_hash
from eagle_cli.preprocess.jobs import ClipJob

if TYPE_CHECKING:  # workers get the settings as plain fields: no pydantic import in a worker process
    from eagle_cli.config import PreprocessConfig

ASPECT_TOLERANCE = 0.01
PROGRESS_EVERY = 16


@dataclass
class ClipResult:
    clip_uid: str
    status: str  # done | skipped | failed | empty | interrupted
    frames: int = 0
    seconds: float = 0.0
    cpu_seconds: float = 0.0
    mapping: str = ""
    bytes: int = 0
    message: str = ""
    extra: dict[str, Any] = field(default_factory=dict)


def limit_opencv_threads(threads: int) -> None:
    """Give OpenCV the worker's share of the CPUs (the decoder's `threads`). Left at its default (every
    CPU), OpenCV's pool threads spin in sched_yield after each parallel cvtColor / Laplacian: with one
    worker per CPU that spinning took CPU from the other workers (about 5 % of a 540p run here)."""
    threads = max(1, int(threads))
    if cv2.getNumThreads() != threads:
        cv2.setNumThreads(threads)


def job_params(job: ClipJob, cfg: PreprocessConfig, time_offset_s: float) -> dict[str, Any]:
    """Everything besides the source bytes that the cached result depends on (resume key)."""
    # every crop field meta.json records (title and rotation too), so a resumed clip equals a fresh one
    crops = [asdict(c) for c in job.crops]
    return {
        "video_uid": job.video_uid,
        "format_version": cache_mod.FORMAT_VERSION,
        "size": cfg.size,
        "jpeg_quality": cfg.jpeg_quality,
        "blur_window": cfg.blur_window,
        "blur_ratio": cfg.blur_ratio,
        "blur_abs_threshold": cfg.blur_abs_threshold,
        "clip_fps": job.clip_fps,
        "needed_last": job.needed_last,
        "required_last": job.required_last,
        "time_offset_s": time_offset_s,
        "original_size": list(job.original_size) if job.original_size else None,
        "crops_digest": bytes_hash(json.dumps(crops, default=str).encode()),
    }


def remove_stale_partials(cache_dir: Path, clip_uid: str, found: list[Path] | None = None) -> None:
    """Drop temp folders of this clip left by processes that no longer run (`found`: the clip's entry of
    cache.leftover_dirs, when the caller has scanned the folder already)."""
    if found is None:
        found = cache_mod.partial_dirs(cache_dir, clip_uid, ("partial", "old"))
    for p in found:
        if ".old-" in p.name[len(clip_uid) + 1 :]:
            shutil.rmtree(p, ignore_errors=True)
            continue
        try:
            pid = int(p.name.rsplit("-", 1)[1])
        except ValueError:
            pid = -1
        if pid != os.getpid():
            # imported only when a crashed run left a folder: it adds ~20 ms to every worker's start
            import psutil

            if psutil.pid_exists(pid):
                continue
        shutil.rmtree(p, ignore_errors=True)


def cached_state(cache_dir: Path, clip_uid: str, source_hash: str, params: dict[str, Any]) -> tuple[int, str]:
    """(num_frames, "") if the cached clip is intact and was made from this source with these settings,
    else (-1, why not): a damaged clip (meta.json, index, frames or crops) is rebuilt like a stale one."""
    if not (Path(cache_dir) / clip_uid).exists():
        return -1, ""
    try:
        with cache_mod.ClipCache.open(cache_dir, clip_uid) as c:
            if c.meta["source"]["hash"] != source_hash:
                return -1, "source video changed"
            if c.meta["params"] != params:
                return -1, "annotations or settings changed"
            damage = c.verify()
            return (-1, f"damaged: {damage[0]}") if damage else (c.num_frames, "")
    except EagleError as exc:
        return -1, f"damaged: {exc.message}"
    except (OSError, ValueError) as exc:
        return -1, f"damaged: {exc}"


def process_clip(
    job: ClipJob,
    video: Path | None,
    cache_dir: Path,
    cfg: PreprocessConfig,
    threads: int = 1,
    time_offset_s: float = 0.0,
    progress: Callable[[int], None] | None = None,
    commit: bool = True,
) -> ClipResult:
    """Preprocess one clip; errors of this clip come back as a `failed` result, never raised.

    `commit=False` leaves the complete clip in its partial folder, unsynced: the result's status is
    `written`, with the folder in `extra["partial_dir"]`; `commit_written` finishes it (the process
    pool's driver does, while this worker goes on with its next clip)."""
    t_wall, t_cpu = time.perf_counter(), time.process_time()
    res = ClipResult(job.clip_uid, "failed")
    try:
        remove_stale_partials(cache_dir, job.clip_uid)
        if job.problems:
            raise ClipError("; ".join(job.problems))
        if job.required_last < 0:
            res.status, res.message = "empty", "no valid query set"
            return res
        if video is None:
            raise ClipError(f"clip {job.clip_uid}: no video file <clips>/{job.clip_uid}.mp4 (or .mkv, ...)")
        src_hash = file_hash(video)
        params = job_params(job, cfg, time_offset_s)
        n, why = cached_state(cache_dir, job.clip_uid, src_hash, params)
        if n >= 0:
            res.status, res.message, res.frames = "skipped", "cached, source hash matches", n
            return res
        try:
            _write_clip(job, video, cache_dir, cfg, threads, time_offset_s, src_hash, params, res, progress,
                        commit)
        except BaseException:
            if why:  # the cached clip no longer matches its video or settings: never leave it to be used
                _drop(cache_dir / job.clip_uid)
            raise
        res.status = "done" if commit else "written"
        if not commit and why:
            res.extra["replaces_stale"] = True
        if why:
            res.message = f"rebuilt ({why})"
    except ClipError as exc:
        res.message = exc.render()
    except (OSError, ValueError, RuntimeError) as exc:  # e.g. disk full, undecodable frame data
        res.message = f"{type(exc).__name__}: {exc}"
    finally:
        res.seconds = time.perf_counter() - t_wall
        res.cpu_seconds = time.process_time() - t_cpu
    return res


def _write_clip(
    job: ClipJob,
    video: Path,
    cache_dir: Path,
    cfg: PreprocessConfig,
    threads: int,
    time_offset_s: float,
    src_hash: str,
    params: dict[str, Any],
    res: ClipResult,
    progress: Callable[[int], None] | None,
    commit: bool = True,
) -> None:
    container = open_video(video)
    writer: cache_mod.ClipCacheWriter | None = None
    try:
        info = probe(container, video)
        vw, vh = info.width, info.height
        ow, oh = job.original_size or (vw, vh)
        if abs((vw / vh) / (ow / oh) - 1) > ASPECT_TOLERANCE:
            raise ClipError(
                f"{video}: video is {vw}x{vh} but the annotations' original size is {ow}x{oh} "
                "(different aspect ratio)"
            )
        lb = make_letterbox(ow, oh, cfg.size)
        mapping = FrameMapping(choose_mapping(info.stream_fps, job.clip_fps), job.clip_fps, info.stream_fps,
                               time_offset_s)
        crops_by_frame: dict[int, list] = {}
        for c in job.crops:
            crops_by_frame.setdefault(c.frame_number, []).append(c)
        writer = cache_mod.ClipCacheWriter(cache_dir, job.clip_uid, cfg.jpeg_quality)
        canvas = np.zeros((lb.size, lb.size, 3), dtype=np.uint8)
        content = canvas[lb.pad_y : lb.pad_y + lb.new_h, lb.pad_x : lb.pad_x + lb.new_w]
        scores: list[float] = []
        crop_meta: dict[str, dict[str, Any]] = {}
        since = 0
        for i, frame in iter_clip_frames(container, video, job.clip_fps, job.needed_last, mapping, threads):
            # swscale resizes and converts in one pass (2x faster than rgb24 + cv2.resize at 1080p)
            small = frame.reformat(width=lb.new_w, height=lb.new_h, format="bgr24", interpolation="AREA")
            content[...] = small.to_ndarray()
            scores.append(laplacian_variance(cv2.cvtColor(content, cv2.COLOR_BGR2GRAY)))
            writer.add_frame_bgr(canvas)
            for c in crops_by_frame.get(i, ()):
                if (vw, vh) == (ow, oh):
                    full = frame.to_ndarray(format="rgb24")
                else:
                    full = frame.reformat(width=ow, height=oh, format="rgb24").to_ndarray()
                crop, origin = cut_crop(full, c.box_xyxy)
                if crop is None:
                    raise ClipError(
                        f"clip {job.clip_uid}: visual crop {c.key} box {c.box_xyxy} lies outside the "
                        f"{ow}x{oh} frame {i}"
                    )
                crop_meta[c.key] = {
                    "file": writer.add_crop_rgb(c.key, crop),
                    "annotation_index": c.annotation_index,
                    "qset_id": c.qset_id,
                    "frame_number": c.frame_number,
                    "box_xyxy": c.box_xyxy,
                    "crop_origin_xy": list(origin),
                    "crop_size": [int(crop.shape[1]), int(crop.shape[0])],
                    "rotation": c.rotation,
                    "object_title": c.object_title,
                }
            since += 1
            if progress is not None and since >= PROGRESS_EVERY:
                progress(since)
                since = 0
        if progress is not None and since:
            progress(since)
        n = writer.num_frames
        if n < job.required_last + 1:
            raise ClipError(
                f"{video}: clip has {n} frames on the {job.clip_fps:g} fps timeline (mapping "
                f"{mapping.method}, source {info.stream_fps:g} fps) but the annotations need frames "
                f"0..{job.required_last}; truncated video or wrong clip?"
            )
        missing = sorted(c.key for c in job.crops if c.key not in crop_meta)
        if missing:  # pragma: no cover - crop frames are <= required_last, so this means a logic error
            raise ClipError(f"clip {job.clip_uid}: visual crops not found: {missing}")
        s = np.asarray(scores)
        flags = blur_flags(s, cfg.blur_window, cfg.blur_ratio, cfg.blur_abs_threshold)
        st = video.stat()
        meta = {
            "clip_uid": job.clip_uid,
            "video_uid": job.video_uid,
            "source": {"path": str(video.resolve()), "size": st.st_size, "mtime_ns": st.st_mtime_ns,
                       "hash": src_hash},
            "video": {"width": vw, "height": vh, "stream_fps": info.stream_fps, "codec": info.codec,
                      "num_frames_hint": info.num_frames_hint, "duration_s": info.duration_s},
            "fps": job.clip_fps,
            "original_size": [ow, oh],
            "letterbox": lb.to_dict(),
            "frame_mapping": mapping.to_dict(),
            "required_frames": job.required_last + 1,
            "blur": {
                "method": "variance of the 4-neighbour Laplacian (cv2 ksize=1) of the BT.601 grey "
                          "letterboxed content (new_w x new_h, no padding)",
                "rule": "score < ratio * median(centred window) or score < abs_threshold",
                "window": cfg.blur_window, "ratio": cfg.blur_ratio, "abs_threshold": cfg.blur_abs_threshold,
                "scores": [float(v) for v in s],
                "flags": [bool(v) for v in flags],
                "num_flagged": int(flags.sum()),
            },
            "visual_crops": crop_meta,
            "params": params,
            "created_unix": time.time(),
        }
        container.close()
        where = writer.finish(meta, commit=commit)
        res.frames, res.mapping = n, mapping.method
        res.bytes = writer.bytes_written
        res.extra = {"num_flagged": int(flags.sum()), "max_abs_time_error_s": mapping.max_abs_time_error_s}
        if not commit:
            res.extra["partial_dir"] = str(where)
    except BaseException:
        if writer is not None:
            writer.abort()
        raise
    finally:
        container.close()


def commit_written(res: ClipResult, cache_dir: Path) -> ClipResult:
    """Finish a `written` result of `process_clip(commit=False)`: sync and rename its folder (status
    `done`), or on a disk error drop it, and the stale clip it was to replace (status `failed`)."""
    if res.status != "written":
        return res
    tmp = Path(res.extra.pop("partial_dir"))
    stale = res.extra.pop("replaces_stale", False)
    t0 = time.perf_counter()
    try:
        cache_mod.commit_clip_dir(tmp, cache_dir, res.clip_uid)
        res.status = "done"
    except OSError as exc:  # e.g. the disk filled up or went away between writing and syncing
        res.status, res.message = "failed", f"{type(exc).__name__}: {exc}"
        _drop(tmp)
        if stale:
            _drop(Path(cache_dir) / res.clip_uid)
    res.seconds += time.perf_counter() - t0
    return res


def _drop(p: Path) -> None:
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p, ignore_errors=True)
    elif p.exists() or p.is_symlink():
        p.unlink()
