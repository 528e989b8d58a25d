"""A clip's geometry for the VQ3D job: built by the job's provider and aligned to benchmark coordinates.

`build_clip_geometry` asks the provider (`given` sidecars, `colmap` SfM or `vggt`, with the clip's
frames from the cache or its video) for the clip's geometry in the provider's own coordinates;
`prepare_clip_geometry` aligns it (Sim(3) from camera centres of frames with known reference poses)
unless the provider is already in benchmark coordinates or aligned its models itself;
`aligned_clip_geometry` does both for one clip of the job and reports how it went.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from eagle_cli.config import VQ3DConfig
from eagle_cli.errors import EagleError, InputError
from eagle_cli.vq3d.geometry import ClipGeometry, align_geometry
from eagle_cli.vq3d.job import VQ3DJob, resolve_align
from eagle_cli.vq3d.tasks import QueryTask


def _frame_loader(job: VQ3DJob, clip_uid: str):
    from eagle_cli.vq3d.frames import cache_frame_loader, video_frame_loader

    if job.cache is not None and (Path(job.cache) / clip_uid).is_dir():
        return cache_frame_loader(job.cache, clip_uid)[0]
    if job.clips_dir is not None:
        return video_frame_loader(Path(job.clips_dir) / f"{clip_uid}.mp4")
    raise InputError(
        f"{clip_uid}: --geometry {job.geometry} needs frames: clip not in --cache "
        f"{job.cache} and no --clips folder given"
    )


def _clip_num_frames(
    job: VQ3DJob, clip_uid: str, ref: tuple[np.ndarray, np.ndarray] | None, tasks: list[QueryTask]
) -> int:
    if ref is not None:
        return int(ref[0].shape[0])
    if job.cache is not None and (Path(job.cache) / clip_uid).is_dir():
        from eagle_cli.preprocess.cache import ClipCache

        return ClipCache.open(job.cache, clip_uid).num_frames
    return 1 + max([t.query_frame or 0 for t in tasks] + [o.frame for t in tasks for o in t.observations])


def build_clip_geometry(job: VQ3DJob, clip_uid: str, tasks: list[QueryTask]) -> ClipGeometry:
    """The clip's geometry from the job's provider, in the provider's coordinates (`colmap` with
    reference poses: already aligned and merged, see eagle_cli/vq3d/colmap.py)."""
    from eagle_cli.vq3d import given

    cfg = job.cfg.vq3d
    if job.geometry == "given":
        if job.geometry_dir is None:
            raise InputError("--geometry given needs --geometry-dir DIR with <clip_uid>.npz sidecars")
        return given.given_geometry(job.geometry_dir, clip_uid)
    ref_dir = job.ref_dir
    ref = given.reference_poses(ref_dir, clip_uid)
    K = given.load_sidecar(ref_dir, clip_uid).K if ref is not None else None
    n = _clip_num_frames(job, clip_uid, ref, tasks)
    queries = [
        ([o.frame for o in t.observations], t.query_frame if t.query_frame is not None else -1)
        for t in tasks
        if not t.problem
    ]
    loader = _frame_loader(job, clip_uid)
    if job.geometry == "colmap":
        from eagle_cli.vq3d.colmap import colmap_geometry

        return colmap_geometry(clip_uid, n, queries, loader, K, cfg, ref, resolve_align(cfg, "colmap"))
    if job.geometry == "vggt":
        from eagle_cli.vq3d.vggt import vggt_geometry

        return vggt_geometry(clip_uid, n, queries, loader, job.vggt_weights, cfg, job.cfg.backbone.device)
    raise InputError(f"--geometry {job.geometry!r}: expected given, colmap or vggt")


def prepare_clip_geometry(
    geom: ClipGeometry, ref: tuple[np.ndarray, np.ndarray] | None, align: str, cfg: VQ3DConfig
) -> tuple[ClipGeometry | None, dict]:
    """Align a provider's clip geometry; returns (aligned geometry or None, alignment info)."""
    if align == "none":
        return geom, {"method": "none"}
    if geom.info.get("aligned"):  # the provider aligned (and merged) its models itself
        return geom, {"method": align, "models": geom.info.get("models", [])}
    if ref is None:
        return None, {"method": align, "error": "no reference poses for this clip (need --poses-dir)"}
    try:
        aligned, rep = align_geometry(
            geom,
            ref[0],
            ref[1],
            align,
            cfg.align_threshold,  # type: ignore[arg-type]
            cfg.align_iterations,
            cfg.align_min_pairs,
            angle_threshold_deg=cfg.align_angle_threshold_deg,
        )
    except ValueError as exc:
        return None, {"method": align, "error": str(exc)}
    return aligned, rep.to_dict()


def aligned_clip_geometry(
    job: VQ3DJob, clip_uid: str, tasks: list[QueryTask], align: str
) -> tuple[ClipGeometry | None, dict[str, Any]]:
    """Build and align the clip's geometry -> (aligned geometry or None, info: `provider_info`,
    `sfm_frames`, `alignment`, or `error` when the provider failed: SfM / model failures must not stop
    the batch, their queries are left without geometry)."""
    from eagle_cli.vq3d import given

    info: dict[str, Any] = {}
    geom = None
    try:
        raw = build_clip_geometry(job, clip_uid, tasks)
        info["provider_info"] = {k: v for k, v in raw.info.items() if k != "frames"}
        info["sfm_frames"] = raw.info.get("frames")
        ref = given.reference_poses(job.ref_dir, clip_uid) if align != "none" else None
        geom, info["alignment"] = prepare_clip_geometry(raw, ref, align, job.cfg.vq3d)
    except EagleError:
        raise
    except Exception as exc:  # noqa: BLE001 - SfM / model failures must not stop the batch
        info["error"] = f"{type(exc).__name__}: {exc}"
    return geom, info
