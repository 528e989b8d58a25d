"""The interface every geometry provider returns: per-frame pose, intrinsics, depth, uncertainty, validity.

`ClipGeometry` holds one clip's geometry in the provider's own coordinates (`c2w` camera-to-world,
OpenCV camera, pixel-corner K at original resolution, z-depth). A provider also carries a `DepthSource`:
dense maps (`given`, `vggt`) or the sparse points of an SfM model (`colmap`). `align_geometry` fits the
Sim(3) that carries provider coordinates into benchmark ("pose world") coordinates and returns an
aligned copy; lifting then always works in benchmark coordinates (depth multiplied by the Sim(3) scale).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Literal, Protocol

import numpy as np

from eagle_cli.geometry.camera import camera_center
from eagle_cli.geometry.sim3 import (
    Sim3,
    pycolmap_sim3_robust,
    ransac_sim3,
    sim3_from_poses,
    sim3_residuals,
    umeyama_sim3,
)

DepthMode = Literal["point", "patch", "box", "cluster"]


@dataclass(frozen=True)
class DepthSample:
    """Depth of one view at the lift pixel, in provider units; NaN when unknown."""

    depth: float
    tau: float  # depth uncertainty (>= 0) used by g_conf = exp(-zeta tau)
    support: int  # number of depth values (pixels or 3D points) behind the estimate


class DepthSource(Protocol):
    def sample(
        self,
        frame: int,
        uv: np.ndarray,
        box: np.ndarray | None,
        mode: DepthMode,
        patch_fraction: float,
        angular_size: float = 0.0,
    ) -> DepthSample: ...

    def dense(self, frame: int) -> np.ndarray | None:
        """(H, W) z-depth map at original resolution (0 = unknown) or None for sparse sources."""
        ...


@dataclass
class ClipGeometry:
    """Geometry of one clip. Frame index = clip frame (5 fps) index."""

    clip_uid: str
    provider: str
    image_size: tuple[int, int]  # (W, H) original resolution
    K: np.ndarray  # (N, 3, 3)
    c2w: np.ndarray  # (N, 4, 4) provider coordinates
    valid: np.ndarray  # (N,) bool
    depth: DepthSource
    depth_scale: float = 1.0  # multiply provider depths by this to get benchmark units
    alignment: Sim3 | None = None  # provider -> benchmark; None = identity (already aligned)
    info: dict = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        return int(self.c2w.shape[0])

    def is_valid(self, frame: int) -> bool:
        return 0 <= frame < self.num_frames and bool(self.valid[frame])


def _median_mad(values: np.ndarray) -> tuple[float, float]:
    med = float(np.median(values))
    return med, float(1.4826 * np.median(np.abs(values - med)))


def pixel_region(
    uv: np.ndarray, box: np.ndarray | None, mode: DepthMode, patch_fraction: float, width: int, height: int
) -> tuple[int, int, int, int]:
    """Integer pixel ranges [r0, r1) x [c0, c1) covered by the depth region of a view.

    point: the pixel containing uv; patch: a box of patch_fraction x the box sides centred on uv
    (at least 1 pixel); box / cluster: the whole box. Clipped to the image; may be empty.
    """
    u, v = float(uv[0]), float(uv[1])
    if mode == "point" or box is None:
        c, r = int(np.floor(u)), int(np.floor(v))
        return max(r, 0), min(r + 1, height), max(c, 0), min(c + 1, width)
    x1, y1, x2, y2 = (float(b) for b in box)
    if mode == "patch":
        hw = max(0.5, 0.5 * patch_fraction * (x2 - x1))
        hh = max(0.5, 0.5 * patch_fraction * (y2 - y1))
        x1, x2, y1, y2 = u - hw, u + hw, v - hh, v + hh
    c0, c1 = int(np.floor(x1)), int(np.ceil(x2))
    r0, r1 = int(np.floor(y1)), int(np.ceil(y2))
    return max(r0, 0), min(r1, height), max(c0, 0), min(c1, width)


class DenseDepth:
    """Dense depth maps (N, H, W) with optional uncertainty maps, at original resolution.

    `depth(frame)` may be a lazily read array (np.load of an npz), so only touched frames are decoded.
    Depth of a region = median of its valid (> 0) pixels; tau = median uncertainty over the same pixels.
    A `point` query whose pixel is invalid falls back to the 5x5 neighbourhood.
    """

    def __init__(self, depth: np.ndarray, uncertainty: np.ndarray | None = None) -> None:
        self._depth = depth
        self._unc = uncertainty
        self._cache: dict[int, tuple[np.ndarray, np.ndarray | None]] = {}

    def _maps(self, frame: int) -> tuple[np.ndarray, np.ndarray | None]:
        if frame not in self._cache:
            d = np.asarray(self._depth[frame], dtype=np.float32)
            u = None if self._unc is None else np.asarray(self._unc[frame], dtype=np.float32)
            if len(self._cache) > 64:
                self._cache.clear()
            self._cache[frame] = (d, u)
        return self._cache[frame]

    def dense(self, frame: int) -> np.ndarray | None:
        return self._maps(frame)[0]

    def sample(
        self,
        frame: int,
        uv: np.ndarray,
        box: np.ndarray | None,
        mode: DepthMode,
        patch_fraction: float,
        angular_size: float = 0.0,
    ) -> DepthSample:
        d, unc = self._maps(frame)
        h, w = d.shape
        r0, r1, c0, c1 = pixel_region(uv, box, mode, patch_fraction, w, h)
        if mode == "point" and (r1 <= r0 or c1 <= c0 or not d[r0, c0] > 0):
            r0, r1, c0, c1 = max(r0 - 2, 0), min(r0 + 3, h), max(c0 - 2, 0), min(c0 + 3, w)
        if r1 <= r0 or c1 <= c0:
            return DepthSample(float("nan"), float("nan"), 0)
        region = d[r0:r1, c0:c1]
        ok = np.isfinite(region) & (region > 0)
        if not ok.any():
            return DepthSample(float("nan"), float("nan"), 0)
        if mode == "cluster" and angular_size > 0:
            lo, hi = densest_depth_window(region[ok], angular_size)
            ok &= (region >= lo) & (region <= hi)
        z = float(np.median(region[ok]))
        tau = 0.0 if unc is None else float(np.median(unc[r0:r1, c0:c1][ok]))
        return DepthSample(z, tau, int(ok.sum()))


def densest_depth_window(z: np.ndarray, angular_size: float) -> tuple[float, float]:
    """[lo, lo * (1 + angular_size)] holding the most depth values (ties: the nearest window).

    An object of angular size a (metric size / depth) at depth z spans about a * z in depth, so its
    pixels form the densest such window in its box, ahead of a background that fills only the
    box corners and of occluders that cover less of the box than the object.
    """
    zs = np.sort(np.asarray(z, dtype=np.float64).ravel())
    hi_idx = np.searchsorted(zs, zs * (1.0 + angular_size), side="right")
    counts = hi_idx - np.arange(zs.size)
    i = int(np.argmax(counts))  # first maximum = nearest window
    return float(zs[i]), float(zs[i] * (1.0 + angular_size))


class SparseDepth:
    """Depth from an SfM model: per registered frame, the observed keypoints that have a 3D point.

    For frame f: `xy` (M, 2) pixel positions at original resolution, `z` (M,) z-depth of their 3D point in
    that camera, `err` (M,) reprojection error in pixels. Depth of a view = median z of the points inside
    the region (patch or box; for `point`, the region is grown to a patch), tau = robust relative spread
    of those depths (1.4826 MAD / median) + 1 / support: few or disagreeing points -> low g_conf.
    """

    def __init__(
        self,
        observations: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]],
        points: np.ndarray,
        min_support: int = 3,
    ) -> None:
        self.obs = observations
        self.points = points
        self.min_support = min_support
        self.point_ids: dict[int, np.ndarray] = {}  # frame -> (M,) SfM point id of each observation
        self.point_index: dict[int, int] = {}  # SfM point id -> row of `points`

    def dense(self, frame: int) -> np.ndarray | None:
        return None

    def sample(
        self,
        frame: int,
        uv: np.ndarray,
        box: np.ndarray | None,
        mode: DepthMode,
        patch_fraction: float,
        angular_size: float = 0.0,
    ) -> DepthSample:
        if frame not in self.obs:
            return DepthSample(float("nan"), float("nan"), 0)
        xy, z, _err = self.obs[frame]
        if box is None:
            box = np.array([uv[0] - 16, uv[1] - 16, uv[0] + 16, uv[1] + 16])
        fractions = [patch_fraction, 0.6, 1.0] if mode in ("point", "patch") else [1.0]
        for frac in fractions:
            bw, bh = frac * (box[2] - box[0]), frac * (box[3] - box[1])
            cx = uv[0] if frac < 1.0 else 0.5 * (box[0] + box[2])
            cy = uv[1] if frac < 1.0 else 0.5 * (box[1] + box[3])
            inside = (np.abs(xy[:, 0] - cx) <= 0.5 * bw) & (np.abs(xy[:, 1] - cy) <= 0.5 * bh) & (z > 0)
            if inside.sum() >= self.min_support:
                zi = z[inside]
                if mode == "cluster" and angular_size > 0:
                    lo, hi = densest_depth_window(zi, angular_size)
                    zi = zi[(zi >= lo) & (zi <= hi)]
                med, mad = _median_mad(zi)
                n = int(zi.size)
                return DepthSample(med, mad / max(med, 1e-9) + 1.0 / n, n)
        return DepthSample(float("nan"), float("nan"), 0)


AlignMethod = Literal["none", "umeyama", "ransac", "pycolmap", "poses"]


@dataclass(frozen=True)
class AlignmentReport:
    method: str
    transform: Sim3
    num_pairs: int
    num_inliers: int
    rmse: float  # camera-centre residual after alignment, benchmark units (over inliers)
    residual_all: float  # RMS residual over all pairs
    angle_rmse_deg: float | None = None  # rotation residual over inliers (method "poses")

    def to_dict(self) -> dict:
        return {
            "method": self.method,
            "sim3": self.transform.to_dict(),
            "num_pairs": self.num_pairs,
            "num_inliers": self.num_inliers,
            "rmse": self.rmse,
            "residual_all": self.residual_all,
            "angle_rmse_deg": self.angle_rmse_deg,
        }


def fit_alignment(
    src: np.ndarray, dst: np.ndarray, method: AlignMethod, threshold: float, iterations: int, seed: int = 0
) -> AlignmentReport:
    """Sim(3) from provider points `src` to benchmark points `dst` ((M, 3) each)."""
    if method == "none":
        T = Sim3.identity()
        r = sim3_residuals(T, src, dst) if len(src) else np.zeros(0)
        rms = float(np.sqrt(np.mean(r**2))) if len(r) else float("nan")
        return AlignmentReport("none", T, len(src), len(src), rms, rms)
    if method == "umeyama":
        T = umeyama_sim3(src, dst)
        inl = np.ones(len(src), dtype=bool)
    elif method == "ransac":
        fit = ransac_sim3(src, dst, threshold, iterations, seed)
        T, inl = fit.transform, fit.inliers
    elif method == "pycolmap":
        fit = pycolmap_sim3_robust(src, dst, threshold)
        T, inl = fit.transform, fit.inliers
    else:
        raise ValueError(f"unknown alignment method {method!r}")
    r = sim3_residuals(T, src, dst)
    rin = r[inl] if inl.any() else r
    return AlignmentReport(
        method, T, len(src), int(inl.sum()), float(np.sqrt(np.mean(rin**2))), float(np.sqrt(np.mean(r**2)))
    )


def align_geometry(
    geom: ClipGeometry,
    ref_c2w: np.ndarray,
    ref_valid: np.ndarray,
    method: AlignMethod,
    threshold: float,
    iterations: int,
    min_pairs: int = 3,
    frames: np.ndarray | None = None,
    angle_threshold_deg: float = 5.0,
) -> tuple[ClipGeometry, AlignmentReport]:
    """Align a clip's geometry to benchmark coordinates from camera centres of frames with known poses.

    ref_c2w (N, 4, 4) / ref_valid (N,): known benchmark poses (e.g. Ego4D's released poses or a synth
    sidecar); pairs are the frames valid in both (optionally restricted to `frames`). Raises ValueError
    if fewer than `min_pairs` pairs exist. The returned geometry has c2w in benchmark coordinates,
    depth_scale multiplied by the Sim(3) scale, and `alignment` set.
    """
    n = min(geom.num_frames, ref_c2w.shape[0])
    both = np.asarray(geom.valid[:n], bool) & np.asarray(ref_valid[:n], bool)
    if frames is not None:
        keep = np.zeros(n, dtype=bool)
        f = np.asarray(frames, dtype=int)
        keep[f[(f >= 0) & (f < n)]] = True
        both &= keep
    idx = np.flatnonzero(both)
    if method != "none" and len(idx) < max(3, min_pairs):
        raise ValueError(
            f"{geom.clip_uid}: {len(idx)} frames with both a provider and a known pose; "
            f"alignment needs at least {max(3, min_pairs)}"
        )
    src = camera_center(geom.c2w[idx])
    dst = camera_center(ref_c2w[idx])
    if method == "poses":
        fit = sim3_from_poses(geom.c2w[idx], ref_c2w[idx], threshold, angle_threshold_deg, iterations)
        r = sim3_residuals(fit.transform, src, dst)
        rep = AlignmentReport(
            "poses",
            fit.transform,
            len(idx),
            int(fit.inliers.sum()),
            fit.rmse,
            float(np.sqrt(np.mean(r**2))),
            fit.angle_rmse_deg,
        )
    else:
        rep = fit_alignment(src, dst, method, threshold, iterations)
    if method == "none":
        return geom, rep
    T = rep.transform
    aligned = replace(
        geom,
        c2w=T.apply_to_c2w(geom.c2w),
        depth_scale=geom.depth_scale * T.scale,
        alignment=T if geom.alignment is None else T.compose(geom.alignment),
    )
    return aligned, rep


def scene_points(geom: ClipGeometry, frames: list[int], stride: int) -> np.ndarray:
    """(M, 3) scene points in the geometry's current (aligned) coordinates, for pictures.

    Dense sources: the depth maps of `frames` back-projected every `stride` pixels; sparse sources:
    the SfM points carried by the alignment.
    """
    from eagle_cli.geometry.camera import camera_to_world, depth_map_to_points

    if isinstance(geom.depth, SparseDepth):
        pts = geom.depth.points
        return geom.alignment.apply(pts) if geom.alignment is not None else pts.copy()
    out = []
    for f in frames:
        if not geom.is_valid(f):
            continue
        d = geom.depth.dense(f)
        if d is None:
            continue
        cam, _ = depth_map_to_points(d * geom.depth_scale, geom.K[f], stride)
        out.append(camera_to_world(geom.c2w[f], cam))
    return np.concatenate(out, axis=0) if out else np.zeros((0, 3))
