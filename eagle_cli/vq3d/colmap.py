"""`colmap` geometry: incremental SfM with pycolmap on a subset of a clip's frames.

Per clip, one reconstruction serves all its queries:
- frames: for every query, up to `colmap.track_frames` response-track frames (evenly spaced), the query
  frame and `colmap.context_frames` frames before the track; remaining budget (`colmap.max_frames`)
  fills the gaps evenly between the first and last selected frame, so consecutive views overlap;
- SIFT features, sequential matching (frames are in time order; each pairs with the next
  `colmap.overlap` frames), incremental mapping bounded by `colmap.max_runtime_s`; the largest model wins;
- intrinsics: the sidecar K (pinhole, held fixed) when known, else a pinhole guess that COLMAP refines;
- depth (the "3D points near the pixel" option): per registered frame, the keypoints that carry a
  3D point give sparse z-depths; a view's depth is the median of those inside the central patch of
  its box (growing to the whole box when too few); uncertainty tau = robust relative spread of those
  depths + 1 / point count (see `SparseDepth`);
- registered frames have `valid = True`; the model is in COLMAP's arbitrary similarity frame, so it
  must be aligned (`align_geometry`) to benchmark coordinates.
"""

from __future__ import annotations

import shutil
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import cv2
import numpy as np

from eagle_cli.config import ColmapConfig, VQ3DConfig
from eagle_cli.errors import DependencyError, InputError
from eagle_cli.geometry.camera import closed_form_inverse_se3, scale_intrinsics
from eagle_cli.vq3d.geometry import ClipGeometry, SparseDepth, align_geometry

FrameLoader = Callable[[Sequence[int]], tuple[list[np.ndarray], tuple[int, int]]]
"""frames -> (RGB images (h, w, 3) uint8, all the same size; original (W, H) of the clip)."""


def select_sfm_frames(
    num_frames: int, queries: Sequence[tuple[Sequence[int], int]], cfg: ColmapConfig
) -> list[int]:
    """Frames for SfM from [(response-track frames, query frame), ...] of one clip (sorted, unique)."""
    must: set[int] = set()
    for track, qf in queries:
        tr = sorted(int(f) for f in track if 0 <= f < num_frames)
        if 0 <= qf < num_frames:
            must.add(int(qf))
        if tr:
            k = min(len(tr), cfg.track_frames)
            must.update(tr[int(round(i))] for i in np.linspace(0, len(tr) - 1, k))
            lo = max(0, tr[0] - cfg.context_frames)
            must.update(range(lo, tr[0]))
    if not must:
        return []
    sel = sorted(must)
    if len(sel) > cfg.max_frames:
        qfs = {int(q) for _, q in queries if 0 <= q < num_frames}
        rest = [f for f in sel if f not in qfs]
        keep = max(0, cfg.max_frames - len(qfs))
        idx = np.linspace(0, len(rest) - 1, keep).round().astype(int) if keep and rest else []
        return sorted(qfs | {rest[i] for i in idx})
    budget = cfg.max_frames - len(sel)
    # fill the largest gaps first so the chain of overlapping views is not broken
    while budget > 0:
        gaps = [(sel[i + 1] - sel[i], i) for i in range(len(sel) - 1)]
        if not gaps:
            break
        g, i = max(gaps)
        if g <= 1:
            break
        sel.insert(i + 1, sel[i] + g // 2)
        budget -= 1
    return sel


def run_sfm(
    images: list[np.ndarray],
    frames: list[int],
    original_size: tuple[int, int],
    K: np.ndarray | None,
    cfg: VQ3DConfig,
    workdir: Path | None = None,
    clip_uid: str = "clip",
    num_frames: int | None = None,
) -> list[ClipGeometry]:
    """Incremental SfM on `images` (RGB, equal size, frame numbers `frames`) -> one ClipGeometry per
    model COLMAP built, largest first (an empty, all-invalid geometry if none).

    K: (3, 3) intrinsics at original resolution if known (held fixed), else None (estimated). Returned
    poses and depths are in each reconstruction's own frame; K and keypoints at original resolution.
    """
    try:
        import pycolmap
    except ImportError as exc:  # pragma: no cover - pycolmap is a core dependency
        raise DependencyError("pycolmap is required for --geometry colmap (pip install pycolmap)") from exc
    from eagle_cli.utils.quiet import quiet_pycolmap

    quiet_pycolmap(pycolmap)
    if len(images) < 2:
        raise InputError(f"{clip_uid}: SfM needs at least 2 frames, got {len(images)}")
    W, H = original_size
    h, w = images[0].shape[:2]
    sx, sy = w / W, h / H
    n_total = num_frames if num_frames is not None else max(frames) + 1
    own = workdir is None
    work = Path(tempfile.mkdtemp(prefix=f"eagle_sfm_{clip_uid}_")) if own else Path(workdir)
    t0 = time.perf_counter()
    try:
        img_dir = work / "images"
        img_dir.mkdir(parents=True, exist_ok=True)
        names = []
        for f, im in zip(frames, images, strict=True):
            name = f"{f:06d}.png"
            cv2.imwrite(str(img_dir / name), cv2.cvtColor(im, cv2.COLOR_RGB2BGR))
            names.append(name)
        db = work / "database.db"
        if db.exists():
            db.unlink()
        reader = pycolmap.ImageReaderOptions()
        known = K is not None and cfg.colmap.known_intrinsics
        if known:
            Ks = scale_intrinsics(K, sx, sy)
            reader.camera_model = "PINHOLE"
            reader.camera_params = ",".join(f"{x:.6f}" for x in (Ks[0, 0], Ks[1, 1], Ks[0, 2], Ks[1, 2]))
        else:
            reader.camera_model = "SIMPLE_PINHOLE"
        ext = pycolmap.FeatureExtractionOptions()
        ext.sift.max_num_features = cfg.colmap.max_features
        ext.num_threads = cfg.colmap.threads
        pycolmap.extract_features(
            db,
            img_dir,
            image_names=names,
            camera_mode=pycolmap.CameraMode.SINGLE,
            reader_options=reader,
            extraction_options=ext,
            device=pycolmap.Device.cpu,
        )
        matching = pycolmap.FeatureMatchingOptions()
        matching.num_threads = cfg.colmap.threads
        if cfg.colmap.matching == "exhaustive":
            pycolmap.match_exhaustive(db, matching_options=matching, device=pycolmap.Device.cpu)
        else:
            pairing = pycolmap.SequentialPairingOptions()
            pairing.overlap = cfg.colmap.overlap
            pairing.quadratic_overlap = False
            pycolmap.match_sequential(
                db, matching_options=matching, pairing_options=pairing, device=pycolmap.Device.cpu
            )
        opts = pycolmap.IncrementalPipelineOptions()
        opts.max_runtime_seconds = int(max(1, cfg.colmap.max_runtime_s))
        opts.num_threads = cfg.colmap.threads
        opts.mapper.num_threads = cfg.colmap.threads
        opts.random_seed = 0
        opts.min_model_size = 3
        opts.mapper.init_min_num_inliers = cfg.colmap.init_min_inliers
        opts.mapper.init_min_tri_angle = cfg.colmap.init_min_tri_angle
        opts.mapper.abs_pose_min_num_inliers = cfg.colmap.abs_pose_min_inliers
        # two-view tracks add 3D points on objects seen in few frames (more sparse depth support)
        opts.triangulation.ignore_two_view_tracks = not cfg.colmap.two_view_tracks
        opts.min_num_matches = cfg.colmap.min_matches
        if known:
            opts.ba_refine_focal_length = False
            opts.ba_refine_principal_point = False
            opts.ba_refine_extra_params = False
        models = pycolmap.incremental_mapping(db, img_dir, work / "sparse", options=opts)
        elapsed = time.perf_counter() - t0
        recs = sorted(models.values(), key=lambda r: -r.num_reg_images())
        if not recs:
            return [_empty_geometry(clip_uid, original_size, n_total, K, elapsed, len(frames))]
        return [
            _geometry_from_reconstruction(
                rec,
                clip_uid,
                original_size,
                n_total,
                (sx, sy),
                K,
                elapsed,
                len(frames),
                cfg.colmap.min_support,
            )
            for rec in recs
        ]
    finally:
        if own:
            shutil.rmtree(work, ignore_errors=True)


def _fallback_K(original_size: tuple[int, int]) -> np.ndarray:
    W, H = original_size
    f = 1.2 * max(W, H)  # COLMAP's default focal guess
    return np.array([[f, 0, W / 2], [0, f, H / 2], [0, 0, 1.0]])


def _empty_geometry(
    clip_uid: str, size: tuple[int, int], n: int, K: np.ndarray | None, elapsed: float, n_in: int
) -> ClipGeometry:
    K0 = K if K is not None else _fallback_K(size)
    return ClipGeometry(
        clip_uid,
        "colmap",
        size,
        np.broadcast_to(K0, (n, 3, 3)).copy(),
        np.tile(np.eye(4), (n, 1, 1)),
        np.zeros(n, bool),
        SparseDepth({}, np.zeros((0, 3))),
        info={"seconds": elapsed, "frames_in": n_in, "registered": 0, "points3D": 0},
    )


def _geometry_from_reconstruction(
    rec,
    clip_uid: str,
    size: tuple[int, int],
    n: int,
    scale: tuple[float, float],
    K: np.ndarray | None,
    elapsed: float,
    n_in: int,
    min_support: int,
) -> ClipGeometry:
    sx, sy = scale
    c2w = np.tile(np.eye(4), (n, 1, 1))
    valid = np.zeros(n, bool)
    Ks = np.broadcast_to(K if K is not None else _fallback_K(size), (n, 3, 3)).copy()
    obs: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    point_ids: dict[int, np.ndarray] = {}
    ids = list(rec.points3D.keys())
    xyz = {pid: rec.points3D[pid].xyz for pid in ids}
    err = {pid: rec.points3D[pid].error for pid in ids}
    for image_id in rec.reg_image_ids():
        im = rec.image(image_id)
        f = int(Path(im.name).stem)
        if not 0 <= f < n:
            continue
        w2c = np.eye(4)
        w2c[:3, :4] = np.asarray(im.cam_from_world().matrix())
        c2w[f] = closed_form_inverse_se3(w2c)
        valid[f] = True
        cam = rec.cameras[im.camera_id]
        Kc = np.asarray(cam.calibration_matrix(), dtype=np.float64)
        Ks[f] = scale_intrinsics(Kc, 1.0 / sx, 1.0 / sy)
        pts = [
            (p.xy, xyz[p.point3D_id], err[p.point3D_id], p.point3D_id) for p in im.points2D if p.has_point3D()
        ]
        if pts:
            xy = np.array([p[0] for p in pts]) / np.array([sx, sy])
            P = np.array([p[1] for p in pts])
            z = P @ w2c[2, :3] + w2c[2, 3]
            obs[f] = (xy, z, np.array([p[2] for p in pts]))
            point_ids[f] = np.array([p[3] for p in pts], dtype=np.int64)
    points = np.array([xyz[i] for i in ids]) if ids else np.zeros((0, 3))
    info = {
        "seconds": elapsed,
        "frames_in": n_in,
        "registered": int(valid.sum()),
        "points3D": len(ids),
        "mean_reprojection_error": float(rec.compute_mean_reprojection_error()) if ids else float("nan"),
    }
    depth = SparseDepth(obs, points, min_support)
    depth.point_ids = point_ids
    depth.point_index = {pid: k for k, pid in enumerate(ids)}
    return ClipGeometry(clip_uid, "colmap", size, Ks, c2w, valid, depth, info=info)


def triangulate_dlt(Ps: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Linear (DLT) triangulation of one point from (V, 3, 4) projection matrices and (V, 2) pixels."""
    A = np.concatenate([xy[:, 0:1] * Ps[:, 2] - Ps[:, 0], xy[:, 1:2] * Ps[:, 2] - Ps[:, 1]], axis=0)
    _, _, Vt = np.linalg.svd(A)
    X = Vt[-1]
    return X[:3] / X[3]


def retriangulate_with_known_poses(
    model: ClipGeometry, ref_c2w: np.ndarray, ref_valid: np.ndarray, max_error_px: float = 3.0
) -> dict[int, np.ndarray]:
    """Re-triangulate an SfM model's tracks with the known (benchmark) poses of the frames that have them.

    SfM on short, mostly rotating head-camera paths gets the scale of the scene poorly (the camera-centre
    baseline is small), which biases every sparse depth. Where frames have known poses (Ego4D releases
    them for many frames; synth for all), triangulating the same 2D tracks with those poses gives metric
    points. Returns {point row index: X_world (3,)} for tracks seen in >= 2 frames with known poses,
    in front of all of them, with every reprojection error <= max_error_px.
    """
    d = model.depth
    if not isinstance(d, SparseDepth) or not getattr(d, "point_ids", None):
        return {}
    views: dict[int, list[tuple[int, np.ndarray]]] = {}
    for f, pids in d.point_ids.items():
        if f >= len(ref_valid) or not ref_valid[f]:
            continue
        xy = d.obs[f][0]
        for k, pid in enumerate(pids):
            views.setdefault(int(pid), []).append((f, xy[k]))
    P_of = {}
    out: dict[int, np.ndarray] = {}
    for pid, vs in views.items():
        if len(vs) < 2:
            continue
        for f, _ in vs:
            if f not in P_of:
                w2c = closed_form_inverse_se3(ref_c2w[f])
                P_of[f] = model.K[f] @ w2c[:3]
        Ps = np.stack([P_of[f] for f, _ in vs])
        xy = np.stack([x for _, x in vs])
        X = triangulate_dlt(Ps, xy)
        h = Ps @ np.append(X, 1.0)
        if np.any(h[:, 2] <= 0):
            continue
        if np.max(np.linalg.norm(h[:, :2] / h[:, 2:3] - xy, axis=1)) > max_error_px:
            continue
        out[d.point_index[pid]] = X
    return out


def resize_for_sfm(images: list[np.ndarray], side: int) -> list[np.ndarray]:
    """Downscale so the longer side is `side` (0 = keep)."""
    if side <= 0:
        return images
    h, w = images[0].shape[:2]
    s = side / max(h, w)
    if s >= 1:
        return images
    size = (max(1, int(round(w * s))), max(1, int(round(h * s))))
    return [cv2.resize(im, size, interpolation=cv2.INTER_AREA) for im in images]


def merge_aligned_models(
    models: list[ClipGeometry], ref_c2w: np.ndarray, ref_valid: np.ndarray, method: str, cfg: VQ3DConfig
) -> ClipGeometry:
    """Align every SfM model to the reference poses on its own and merge them into one geometry in
    benchmark coordinates (depths in benchmark units, depth_scale 1). A frame registered in several
    models keeps the pose of the larger model. Models that cannot be aligned (fewer than
    `align_min_pairs` frames with known poses, or RANSAC failure) are dropped, and so are frames whose
    aligned camera centre is farther than `align_threshold` from their known one.
    """
    base = models[0]
    n = base.num_frames
    c2w = np.tile(np.eye(4), (n, 1, 1))
    Ks = base.K.copy()
    valid = np.zeros(n, bool)
    obs: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    points = []
    reports = []
    for m in models:
        if m.valid.sum() < max(3, cfg.align_min_pairs):
            continue
        try:
            am, rep = align_geometry(
                m,
                ref_c2w,
                ref_valid,
                method,
                cfg.align_threshold,  # type: ignore[arg-type]
                cfg.align_iterations,
                cfg.align_min_pairs,
                angle_threshold_deg=cfg.align_angle_threshold_deg,
            )
        except ValueError as exc:
            reports.append({"registered": int(m.valid.sum()), "error": str(exc)})
            continue
        retri = retriangulate_with_known_poses(m, ref_c2w, ref_valid) if cfg.colmap.retriangulate else {}
        rejected = []
        for f in np.flatnonzero(am.valid):
            if valid[f]:
                continue
            if (
                f < len(ref_valid)
                and ref_valid[f]
                and np.linalg.norm(am.c2w[f][:3, 3] - ref_c2w[f][:3, 3]) > cfg.align_threshold
            ):
                rejected.append(int(f))  # pose disagrees with the known one: not trusted
                continue
            valid[f] = True
            c2w[f] = am.c2w[f]
            Ks[f] = am.K[f]
            if isinstance(m.depth, SparseDepth) and f in m.depth.obs:
                xy, z, err = m.depth.obs[f]
                z = z * am.depth_scale
                if retri:
                    rows = [m.depth.point_index[int(pid)] for pid in m.depth.point_ids[f]]
                    w2c = closed_form_inverse_se3(am.c2w[f])
                    for k, row in enumerate(rows):
                        if row in retri:
                            z[k] = retri[row] @ w2c[2, :3] + w2c[2, 3]
                obs[f] = (xy, z, err)
        reports.append({"registered": int(m.valid.sum()), "rejected_frames": rejected, **rep.to_dict()})
        if isinstance(m.depth, SparseDepth):
            pts_m = am.alignment.apply(m.depth.points) if am.alignment is not None else m.depth.points.copy()
            for row, X in retri.items():
                pts_m[row] = X
            points.append(pts_m)
        reports[-1]["retriangulated_points"] = len(retri)
    pts = np.concatenate(points) if points else np.zeros((0, 3))
    info = dict(base.info)
    info.update(
        {
            "aligned": True,
            "models": reports,
            "registered": int(valid.sum()),
            "models_used": sum("error" not in r for r in reports),
        }
    )
    return ClipGeometry(
        base.clip_uid,
        "colmap",
        base.image_size,
        Ks,
        c2w,
        valid,
        SparseDepth(obs, pts, cfg.colmap.min_support),
        info=info,
    )


def colmap_geometry(
    clip_uid: str,
    num_frames: int,
    queries: Sequence[tuple[Sequence[int], int]],
    load_frames: FrameLoader,
    K: np.ndarray | None,
    cfg: VQ3DConfig,
    ref: tuple[np.ndarray, np.ndarray] | None = None,
    align: str = "poses",
    workdir: Path | None = None,
) -> ClipGeometry:
    """Select frames, load them, run SfM; with reference poses `ref` (c2w, valid) and align != none,
    every model is aligned and merged (`merge_aligned_models`), else the largest model is returned in
    its own frame. See the module docstring."""
    frames = select_sfm_frames(num_frames, queries, cfg.colmap)
    if len(frames) < 2:
        raise InputError(f"{clip_uid}: fewer than 2 frames selected for SfM")
    images, size = load_frames(frames)
    images = resize_for_sfm(images, cfg.colmap.image_side)
    models = run_sfm(images, frames, size, K, cfg, workdir, clip_uid, num_frames)
    geom = (
        merge_aligned_models(models, ref[0], ref[1], align, cfg)
        if ref is not None and align != "none"
        else models[0]
    )
    geom.info["frames"] = frames
    geom.info["sfm_models"] = len(models)
    return geom
