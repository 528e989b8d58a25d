"""A tiny ray-cast test scene for the VQ3D tests: a textured room with a textured cube in it.

Independent of the code under test: it renders RGB, z-depth and the cube's mask for given OpenCV
camera-to-world poses and pinhole K (pixel centres at j + 0.5, i + 0.5), by intersecting each pixel's
ray with the room's six planes and the cube (slab method).
"""

from __future__ import annotations

import numpy as np

ROOM_LO = np.array([-3.0, -3.0, 0.0])
ROOM_HI = np.array([3.0, 3.0, 2.6])
CUBE_CENTER = np.array([1.2, 0.6, 0.5])
CUBE_HALF = np.array([0.2, 0.2, 0.2])


def _texture(a: np.ndarray, b: np.ndarray, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    out = np.zeros(a.shape + (3,))
    for cell, amp in ((0.5, 0.5), (0.12, 0.35), (0.04, 0.25)):
        table = rng.uniform(0, 1, size=(97, 89, 3))
        ia = np.floor(a / cell).astype(np.int64) % 97
        ib = np.floor(b / cell).astype(np.int64) % 89
        out += amp * table[ia, ib]
    return np.clip(out / 1.1, 0, 1)


def _slab(
    o: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (lo - o) / d
        t2 = (hi - o) / d
    tmin = np.minimum(t1, t2)
    tmax = np.maximum(t1, t2)
    return np.nanmax(tmin, axis=-1), np.nanmin(tmax, axis=-1), np.argmin(tmax, axis=-1)


def render(
    c2w: np.ndarray, K: np.ndarray, width: int, height: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """-> (rgb (H, W, 3) uint8, z-depth (H, W) float64, cube mask (H, W) bool)."""
    jj, ii = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    rays_cam = np.stack([jj, ii, np.ones_like(jj)], -1) @ np.linalg.inv(K).T  # z = 1
    d = rays_cam @ c2w[:3, :3].T
    o = np.broadcast_to(c2w[:3, 3], d.shape)
    _, t_room, axis = _slab(o, d, ROOM_LO, ROOM_HI)  # exit point of the room box
    t_in, t_out, _ = _slab(o, d, CUBE_CENTER - CUBE_HALF, CUBE_CENTER + CUBE_HALF)
    cube = (t_in <= t_out) & (t_in > 1e-6) & (t_in < t_room)
    t = np.where(cube, t_in, t_room)
    P = o + t[..., None] * d
    rgb = np.zeros(d.shape)
    for ax in range(3):
        m = (~cube) & (axis == ax)
        u_ax, v_ax = [k for k in range(3) if k != ax]
        rgb[m] = _texture(P[m][:, u_ax], P[m][:, v_ax], seed=ax)
    if cube.any():
        Pc = P[cube] - CUBE_CENTER
        face = np.argmax(np.abs(Pc) / CUBE_HALF, axis=1)
        tex = np.zeros((Pc.shape[0], 3))
        for ax in range(3):
            m = face == ax
            u_ax, v_ax = [k for k in range(3) if k != ax]
            tex[m] = _texture(Pc[m][:, u_ax] + 5, Pc[m][:, v_ax] + 5, seed=10 + ax)
        rgb[cube] = 0.3 + 0.7 * tex * np.array([1.0, 0.4, 0.3])
    depth = t  # rays have camera z = 1, so the ray parameter is the z-depth
    return (np.clip(rgb, 0, 1) * 255).astype(np.uint8), depth, cube


def camera_path(n: int, seed: int = 0) -> np.ndarray:
    """(n, 4, 4) c2w poses walking an arc in the room, looking towards the cube with some jitter."""
    from eagle_cli.geometry.camera import look_at_c2w  # pose builder; the renderer is independent of it

    rng = np.random.default_rng(seed)
    poses = []
    for k in range(n):
        a = -0.9 + 1.3 * k / max(n - 1, 1)
        eye = np.array([-0.8 + 1.6 * np.cos(a) * 0.5, -1.6 + 1.2 * np.sin(a) * 0.5 + 0.04 * k, 1.5])
        target = (
            CUBE_CENTER + np.array([0.3 * np.sin(k / 3), 0.2 * np.cos(k / 4), 0.0]) + rng.normal(0, 0.05, 3)
        )
        poses.append(look_at_c2w(eye, target))
    return np.stack(poses)


def cube_box(mask: np.ndarray) -> np.ndarray | None:
    """Tight pixel-corner box (x1, y1, x2, y2) of a mask, or None if empty."""
    ys, xs = np.nonzero(mask)
    if xs.size == 0:
        return None
    return np.array([xs.min(), ys.min(), xs.max() + 1.0, ys.max() + 1.0])
