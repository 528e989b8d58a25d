"""Pinhole camera maths: poses, projection and back-projection.

Conventions (docs/CONTRACTS.md, "Camera and world conventions"):
- camera frame is OpenCV: x right, y down, z forward;
- `c2w` is a 4x4 camera-to-world matrix, `X_world = c2w @ [X_cam, 1]`; `w2c = inv(c2w)`;
- intrinsics `K` (3x3) in continuous pixel-corner coordinates: the centre of pixel (column j, row i)
  is (u, v) = (j + 0.5, i + 0.5). COLMAP uses the same convention;
- depth is z-depth (along the optical axis), not the length of the ray.
"""

from __future__ import annotations

import numpy as np


def closed_form_inverse_se3(T: np.ndarray) -> np.ndarray:
    """Invert rigid transforms without a general matrix inverse.

    T: (4, 4) or (N, 4, 4) with an orthonormal rotation block. Returns the same shape,
    `[R^T, -R^T t; 0, 1]`.
    """
    T = np.asarray(T, dtype=np.float64)
    R = T[..., :3, :3]
    t = T[..., :3, 3:]
    Rt = np.swapaxes(R, -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = Rt
    out[..., :3, 3:] = -Rt @ t
    out[..., 3, 3] = 1.0
    return out


def transform_points(T: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 (or 3x4) affine transform to (..., 3) points."""
    T = np.asarray(T, dtype=np.float64)
    p = np.asarray(points, dtype=np.float64)
    return p @ T[:3, :3].T + T[:3, 3]


def camera_to_world(c2w: np.ndarray, points_cam: np.ndarray) -> np.ndarray:
    """(..., 3) camera-frame points -> world points with the 4x4 camera-to-world pose."""
    return transform_points(c2w, points_cam)


def world_to_camera(c2w: np.ndarray, points_world: np.ndarray) -> np.ndarray:
    """(..., 3) world points -> camera-frame points, given the camera-to-world pose `c2w`."""
    return transform_points(closed_form_inverse_se3(c2w), points_world)


def camera_center(c2w: np.ndarray) -> np.ndarray:
    """Camera centre(s) in world coordinates: (4, 4) -> (3,), (N, 4, 4) -> (N, 3)."""
    return np.asarray(c2w, dtype=np.float64)[..., :3, 3].copy()


def unproject_pixels(u: np.ndarray, v: np.ndarray, depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Back-project pixels with z-depth into the camera frame.

    u, v, depth: broadcastable arrays (pixel-corner coordinates, metres). Returns (..., 3):
    `depth * K^-1 [u, v, 1]^T`, i.e. X = (u - cx) z / fx + skew term, Y = (v - cy) z / fy, Z = z.
    """
    K = np.asarray(K, dtype=np.float64)
    u, v, z = np.broadcast_arrays(
        np.asarray(u, np.float64), np.asarray(v, np.float64), np.asarray(depth, np.float64)
    )
    rays = np.stack([u, v, np.ones_like(u)], axis=-1) @ np.linalg.inv(K).T
    return rays * z[..., None]


def project_points(points_cam: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Project (..., 3) camera-frame points. Returns (uv (..., 2), z (...)); uv is NaN where z <= 0."""
    p = np.asarray(points_cam, dtype=np.float64)
    K = np.asarray(K, dtype=np.float64)
    z = p[..., 2]
    h = p @ K.T
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = h[..., :2] / h[..., 2:3]
    uv = np.where((z > 0)[..., None], uv, np.nan)
    return uv, z


def project_world_points(
    points_world: np.ndarray, c2w: np.ndarray, K: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World points -> (uv, z-depth) in the camera with pose `c2w`."""
    return project_points(world_to_camera(c2w, points_world), K)


def depth_map_to_points(depth: np.ndarray, K: np.ndarray, stride: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(H, W) z-depth map -> (M, 3) camera points of pixels with depth > 0 and their (M, 2) pixel centres.

    `stride` subsamples rows and columns (every stride-th pixel).
    """
    d = np.asarray(depth, dtype=np.float64)
    ii, jj = np.mgrid[0 : d.shape[0] : stride, 0 : d.shape[1] : stride]
    z = d[ii, jj]
    keep = np.isfinite(z) & (z > 0)
    u = jj[keep] + 0.5
    v = ii[keep] + 0.5
    return unproject_pixels(u, v, z[keep], K), np.stack([u, v], axis=-1)


def scale_intrinsics(K: np.ndarray, sx: float, sy: float) -> np.ndarray:
    """Intrinsics of the same camera after resizing the image by (sx, sy) (pixel-corner convention,
    so the principal point scales with the image and no half-pixel shift is needed)."""
    S = np.diag([sx, sy, 1.0])
    return S @ np.asarray(K, dtype=np.float64)


def rotation_about_axis(axis: np.ndarray, angle: float) -> np.ndarray:
    """3x3 rotation by `angle` radians about `axis` (Rodrigues)."""
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    Kx = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(angle) * Kx + (1.0 - np.cos(angle)) * (Kx @ Kx)


def rz_90() -> np.ndarray:
    """The 4x4 Ego4D Rz_90 (rotation by -pi/2 about z), built with np.cos/np.sin as the official code."""
    a = -np.pi / 2
    return np.array(
        [
            [np.cos(a), -np.sin(a), 0.0, 0.0],
            [np.sin(a), np.cos(a), 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """Uniformly random 3x3 rotation (QR of a Gaussian matrix, sign-fixed, det +1)."""
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def look_at_c2w(eye: np.ndarray, target: np.ndarray, up: np.ndarray = (0.0, 0.0, 1.0)) -> np.ndarray:
    """OpenCV camera-to-world pose at `eye` looking at `target`; image 'up' (-y) follows `up`."""
    eye = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=np.float64))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("look_at_c2w: viewing direction parallel to up")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], axis=1)
    T[:3, 3] = eye
    return T

