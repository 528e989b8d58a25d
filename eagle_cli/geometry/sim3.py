"""Similarity transforms Sim(3): x -> s R x + t.

`umeyama_sim3` is the closed-form least-squares fit of Umeyama (1991): with centred point sets and
the SVD of their cross-covariance, R = U diag(1, 1, det(U V^T)) V^T, s = trace(D S) / var(src),
t = mu_dst - s R mu_src. `ransac_sim3` makes it robust: minimal 3-point samples, inliers by residual
threshold, Umeyama refit on the largest inlier set (and iterate the refit until the set is stable).
`pycolmap_sim3_robust` wraps pycolmap's LO-RANSAC estimator (`pycolmap.estimate_sim3d_robust`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class Sim3:
    """x_dst = scale * R @ x_src + t."""

    scale: float = 1.0
    R: np.ndarray = field(default_factory=lambda: np.eye(3))
    t: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @staticmethod
    def identity() -> Sim3:
        return Sim3()

    def matrix(self) -> np.ndarray:
        """4x4 homogeneous matrix [sR, t; 0, 1]."""
        M = np.eye(4)
        M[:3, :3] = self.scale * np.asarray(self.R)
        M[:3, 3] = self.t
        return M

    @staticmethod
    def from_matrix(M: np.ndarray) -> Sim3:
        M = np.asarray(M, dtype=np.float64)
        A = M[:3, :3]
        s = float(np.cbrt(np.linalg.det(A)))
        return Sim3(s, A / s, M[:3, 3].copy())

    def apply(self, points: np.ndarray) -> np.ndarray:
        """(..., 3) points -> transformed points."""
        p = np.asarray(points, dtype=np.float64)
        return self.scale * p @ np.asarray(self.R).T + self.t

    def inverse(self) -> Sim3:
        Rt = np.asarray(self.R).T
        return Sim3(1.0 / self.scale, Rt, -(Rt @ self.t) / self.scale)

    def compose(self, other: Sim3) -> Sim3:
        """self o other: x -> self(other(x))."""
        return Sim3(self.scale * other.scale, self.R @ other.R, self.scale * self.R @ other.t + self.t)

    def apply_to_c2w(self, c2w: np.ndarray) -> np.ndarray:
        """Carry camera-to-world pose(s) (4,4) or (N,4,4) into the target frame.

        The camera centre is transformed as a point and the rotation is pre-multiplied by R;
        the result stays rigid (the scale goes into the world, not into the camera), so depths
        measured in the source units must be multiplied by `scale` before lifting.
        """
        T = np.array(c2w, dtype=np.float64, copy=True)
        T[..., :3, :3] = np.asarray(self.R) @ T[..., :3, :3]
        T[..., :3, 3] = self.apply(T[..., :3, 3])
        return T

    def to_dict(self) -> dict:
        return {
            "scale": float(self.scale),
            "R": np.asarray(self.R).tolist(),
            "t": np.asarray(self.t).tolist(),
        }

    @staticmethod
    def from_dict(d: dict) -> Sim3:
        return Sim3(
            float(d["scale"]), np.asarray(d["R"], dtype=np.float64), np.asarray(d["t"], dtype=np.float64)
        )


def _check_pairs(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    if src.ndim != 2 or src.shape[1] != 3 or src.shape != dst.shape:
        raise ValueError(f"expected two (M, 3) arrays of equal shape, got {src.shape} and {dst.shape}")
    return src, dst


def umeyama_sim3(
    src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None, with_scale: bool = True
) -> Sim3:
    """Least-squares Sim(3) with dst ~ s R src + t, from (M, 3) correspondences (M >= 3, non-collinear).

    Optional per-pair non-negative `weights`. `with_scale=False` fits a rigid SE(3) (s = 1).
    Raises ValueError for degenerate input (fewer than 3 points, zero variance).
    """
    src, dst = _check_pairs(src, dst)
    if src.shape[0] < 3:
        raise ValueError(f"Umeyama needs at least 3 point pairs, got {src.shape[0]}")
    w = np.ones(src.shape[0]) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.sum() <= 0:
        raise ValueError("Umeyama: weights sum to zero")
    w = w / w.sum()
    mu_s = w @ src
    mu_d = w @ dst
    xs = src - mu_s
    xd = dst - mu_d
    var_s = float(w @ np.sum(xs * xs, axis=1))
    if var_s <= 1e-15:
        raise ValueError("Umeyama: source points have zero spread")
    cov = (xd * w[:, None]).T @ xs  # (3, 3) = sum_i w_i xd_i xs_i^T
    U, D, Vt = np.linalg.svd(cov)
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[2, 2] = -1.0
    R = U @ S @ Vt
    s = float(np.sum(D * np.diag(S)) / var_s) if with_scale else 1.0
    t = mu_d - s * R @ mu_s
    return Sim3(s, R, t)


def sim3_residuals(T: Sim3, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """(M,) Euclidean residuals ||T(src) - dst||."""
    src, dst = _check_pairs(src, dst)
    return np.linalg.norm(T.apply(src) - dst, axis=1)


@dataclass(frozen=True)
class RobustFit:
    transform: Sim3
    inliers: np.ndarray  # (M,) bool
    rmse: float  # over inliers, in dst units


def ransac_sim3(
    src: np.ndarray,
    dst: np.ndarray,
    threshold: float,
    iterations: int = 500,
    seed: int = 0,
    min_inliers: int = 3,
) -> RobustFit:
    """Robust Sim(3): RANSAC over minimal 3-point samples, Umeyama refit on the inliers.

    `threshold` is the inlier residual in dst units. The best hypothesis (most inliers, then lowest
    error) is refit on its inliers, and the refit is repeated while the inlier set grows.
    """
    src, dst = _check_pairs(src, dst)
    m = src.shape[0]
    if m < 3:
        raise ValueError(f"RANSAC Sim(3) needs at least 3 point pairs, got {m}")
    rng = np.random.default_rng(seed)
    best_count, best_err, best_mask = -1, np.inf, None
    for _ in range(iterations if m > 3 else 1):
        idx = rng.choice(m, size=3, replace=False)
        a, b, c = src[idx]
        if np.linalg.norm(np.cross(b - a, c - a)) < 1e-12:
            continue  # collinear sample
        try:
            T = umeyama_sim3(src[idx], dst[idx])
        except ValueError:
            continue
        r = sim3_residuals(T, src, dst)
        mask = r < threshold
        count = int(mask.sum())
        err = float(np.sum(np.minimum(r, threshold)))
        if count > best_count or (count == best_count and err < best_err):
            best_count, best_err, best_mask = count, err, mask
    if best_mask is None or best_count < min_inliers:
        raise ValueError(f"RANSAC Sim(3): no hypothesis with >= {min_inliers} inliers")
    mask = best_mask
    T = umeyama_sim3(src[mask], dst[mask])
    for _ in range(10):
        new_mask = sim3_residuals(T, src, dst) < threshold
        if new_mask.sum() < 3 or np.array_equal(new_mask, mask):
            break
        mask = new_mask
        T = umeyama_sim3(src[mask], dst[mask])
    r = sim3_residuals(T, src, dst)[mask]
    return RobustFit(T, mask, float(np.sqrt(np.mean(r**2))))


def pycolmap_sim3_robust(src: np.ndarray, dst: np.ndarray, threshold: float) -> RobustFit:
    """pycolmap's LO-RANSAC Sim(3) (`estimate_sim3d_robust`, tgt_from_src); ValueError if it fails."""
    import pycolmap

    src, dst = _check_pairs(src, dst)
    opts = pycolmap.RANSACOptions()
    opts.max_error = float(threshold)
    res = pycolmap.estimate_sim3d_robust(src, dst, opts)
    if res is None:
        raise ValueError("pycolmap.estimate_sim3d_robust found no transform")
    sim = res["tgt_from_src"] if isinstance(res, dict) else res
    M = np.asarray(sim.matrix(), dtype=np.float64)
    T = Sim3.from_matrix(np.vstack([M[:3], [0, 0, 0, 1]]))
    r = sim3_residuals(T, src, dst)
    mask = r < threshold
    rr = r[mask] if mask.any() else r
    return RobustFit(T, mask, float(np.sqrt(np.mean(rr**2))))


def rotation_chordal_mean(Rs: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """The rotation closest (Frobenius) to the weighted sum of (M, 3, 3) rotations (SVD projection)."""
    w = np.ones(len(Rs)) if weights is None else np.asarray(weights, dtype=np.float64)
    A = np.einsum("i,ijk->jk", w, np.asarray(Rs, dtype=np.float64))
    U, _, Vt = np.linalg.svd(A)
    S = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    return U @ S @ Vt


def _scale_translation(R: np.ndarray, src: np.ndarray, dst: np.ndarray) -> tuple[float, np.ndarray]:
    """Least-squares s, t with dst ~ s R src + t for a fixed rotation R."""
    ms, md = src.mean(axis=0), dst.mean(axis=0)
    a = (src - ms) @ R.T
    den = float(np.sum(a * a))
    s = float(np.sum(a * (dst - md)) / den) if den > 1e-15 else 1.0
    return s, md - s * R @ ms


@dataclass(frozen=True)
class PoseFit:
    transform: Sim3
    inliers: np.ndarray  # (M,) bool
    rmse: float  # camera-centre residual over inliers (dst units)
    angle_rmse_deg: float  # rotation residual over inliers


def sim3_from_poses(
    src_c2w: np.ndarray,
    dst_c2w: np.ndarray,
    threshold: float,
    angle_threshold_deg: float = 5.0,
    iterations: int = 300,
    seed: int = 0,
) -> PoseFit:
    """Robust Sim(3) from camera poses known in both frames (M >= 2), using rotations and centres.

    Camera centres alone leave the rotation unconstrained about the path when the path is short or
    straight (typical head-mounted video: mostly turning on the spot). Each pose pair also fixes the
    rotation, R = R_dst_i R_src_i^T. RANSAC over 2-frame samples: R = chordal mean of the two, then
    s, t by least squares on the centres with R fixed; inliers: centre residual < threshold and
    rotation residual < angle_threshold_deg; refit on the largest inlier set.
    """
    src_c2w = np.asarray(src_c2w, dtype=np.float64)
    dst_c2w = np.asarray(dst_c2w, dtype=np.float64)
    m = src_c2w.shape[0]
    if m < 2 or dst_c2w.shape[0] != m:
        raise ValueError(
            f"pose alignment needs at least 2 pose pairs of equal count, got {m} and {dst_c2w.shape[0]}"
        )
    Rrel = dst_c2w[:, :3, :3] @ np.swapaxes(src_c2w[:, :3, :3], 1, 2)
    cs, cd = src_c2w[:, :3, 3], dst_c2w[:, :3, 3]
    cos_thr = np.cos(np.deg2rad(angle_threshold_deg))

    def score(R: np.ndarray, s: float, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r = np.linalg.norm(s * cs @ R.T + t - cd, axis=1)
        # angle between R and each R_rel: trace(R^T R_rel) = 1 + 2 cos(angle)
        cosang = np.clip((np.einsum("ij,kij->k", R, Rrel) - 1.0) / 2.0, -1.0, 1.0)
        return (r < threshold) & (cosang > cos_thr), r, cosang

    rng = np.random.default_rng(seed)
    best, best_key = None, (-1, np.inf)
    for _ in range(iterations if m > 2 else 1):
        i, j = rng.choice(m, size=2, replace=False)
        R = rotation_chordal_mean(Rrel[[i, j]])
        s, t = _scale_translation(R, cs[[i, j]], cd[[i, j]])
        if not s > 0:
            continue
        mask, r, _ = score(R, s, t)
        key = (int(mask.sum()), float(np.sum(np.minimum(r, threshold))))
        if key[0] > best_key[0] or (key[0] == best_key[0] and key[1] < best_key[1]):
            best, best_key = mask, key
    if best is None or best.sum() < 2:
        raise ValueError("pose alignment: no consistent pair of poses")
    mask = best
    for _ in range(10):
        R = rotation_chordal_mean(Rrel[mask])
        s, t = _scale_translation(R, cs[mask], cd[mask])
        new_mask, r, cosang = score(R, s, t)
        if new_mask.sum() < 2 or np.array_equal(new_mask, mask):
            break
        mask = new_mask
    _, r, cosang = score(R, s, t)
    ang = np.degrees(np.arccos(cosang[mask]))
    return PoseFit(
        Sim3(s, R, t), mask, float(np.sqrt(np.mean(r[mask] ** 2))), float(np.sqrt(np.mean(ang**2)))
    )
