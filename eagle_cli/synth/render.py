"""Z-buffer renderer for scenes of textured planar quads: image, z-depth and object-id buffers.

For a face P(s, t) = O + s U + t V and a camera (K, world-to-camera R, t) the pixel homography is
`H = K [R U, R V, R O + t]`, so H [s, t, 1]^T = z [u, v, 1]^T. Hence `q = H^-1 [u, v, 1]^T` gives
the exact z-depth `z = 1 / q_2` and texture coordinates `(s, t) = (q_0, q_1) / q_2` at each pixel centre
(u, v) = (j + 0.5, i + 0.5). A pixel belongs to the face iff 0 <= s, t <= 1 and z > near; the z-test
keeps the nearest face. Image, depth and ids therefore agree pixel by pixel (no anti-aliasing).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from eagle_cli.synth.scene import Scene


@dataclass
class ObjectStats:
    """Per-object measurements for one frame (arrays indexed by obj_id, index 0 unused)."""

    visible_px: np.ndarray  # (n+1,) int64 pixels of the object in the id buffer
    full_area: np.ndarray  # (n+1,) float64 unoccluded projected area in px^2 (also outside the image)
    bbox: np.ndarray  # (n+1, 4) float64 x1, y1, x2, y2 of visible pixels (pixel-corner coords), nan if none


@dataclass
class RenderedFrame:
    image: np.ndarray  # (H, W, 3) uint8 RGB
    depth: np.ndarray  # (H, W) float32 z-depth, metres; 0 where nothing was hit
    ids: np.ndarray  # (H, W) int16 object id (0 = room / furniture)
    stats: ObjectStats


def _clip_polygon_near(poly: np.ndarray, near: float) -> np.ndarray:
    """Sutherland-Hodgman clip of a (n, 3) camera-frame polygon to z >= near."""
    out = []
    n = len(poly)
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        ina, inb = a[2] >= near, b[2] >= near
        if ina:
            out.append(a)
        if ina != inb:
            t = (near - a[2]) / (b[2] - a[2])
            out.append(a + t * (b - a))
    return np.array(out) if out else np.zeros((0, 3))


class Renderer:
    """Renders one scene at a fixed resolution. Face data is packed once for vectorised culling."""

    def __init__(self, scene: Scene, K: np.ndarray, width: int, height: int, near: float = 0.05) -> None:
        self.scene = scene
        self.K = np.asarray(K, np.float64)
        self.W, self.H = int(width), int(height)
        self.near = float(near)
        faces = scene.faces
        self.O = np.stack([f.origin for f in faces])
        self.U = np.stack([f.u for f in faces])
        self.V = np.stack([f.v for f in faces])
        self.N = np.cross(self.U, self.V)
        self.two_sided = np.array([f.two_sided for f in faces])
        self.obj = np.array([f.obj for f in faces], np.int64)
        # texture maps need (s * tw - 0.5, (1 - t) * th - 0.5): precompute per-face scales
        self.tex = [np.ascontiguousarray(f.texture) for f in faces]
        self.tsize = np.array([[t.shape[1], t.shape[0]] for t in self.tex], np.float64)
        # statics first: they are big and mostly behind objects, which lets objects win the z-test late
        self.order = np.argsort(self.obj > 0, kind="stable")
        self.n_obj = len(scene.objects)
        self.u = (np.arange(self.W, dtype=np.float32) + 0.5)[None, :]
        self.v = (np.arange(self.H, dtype=np.float32) + 0.5)[:, None]

    def render(self, c2w: np.ndarray) -> RenderedFrame:
        W, H, near = self.W, self.H, self.near
        c2w = np.asarray(c2w, np.float64)
        R = c2w[:3, :3].T
        t = -R @ c2w[:3, 3]
        cam = c2w[:3, 3]
        facing = ((cam - self.O) * self.N).sum(1) > 0
        facing |= self.two_sided
        Oc = self.O @ R.T + t
        Uc = self.U @ R.T
        Vc = self.V @ R.T
        corners = np.stack([Oc, Oc + Uc, Oc + Uc + Vc, Oc + Vc], 1)  # (F, 4, 3)
        zc = corners[..., 2]
        in_front = zc.max(1) > near
        image = np.zeros((H, W, 3), np.uint8)
        depth = np.full((H, W), np.inf, np.float32)
        ids = np.zeros((H, W), np.int16)
        full_area = np.zeros(self.n_obj + 1)
        roi_of_obj: dict[int, list[int]] = {}
        K = self.K
        fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
        for fi in self.order:
            if not (facing[fi] and in_front[fi]):
                continue
            poly = corners[fi]
            if zc[fi].min() < near:
                poly = _clip_polygon_near(poly, near)
                if len(poly) < 3:
                    continue
            px = fx * poly[:, 0] / poly[:, 2] + cx
            py = fy * poly[:, 1] / poly[:, 2] + cy
            ob = int(self.obj[fi])
            if ob:
                full_area[ob] += 0.5 * abs(float(np.dot(px, np.roll(py, -1)) - np.dot(py, np.roll(px, -1))))
            x0 = max(0, int(np.floor(px.min())))
            x1 = min(W, int(np.ceil(px.max())) + 1)
            y0 = max(0, int(np.floor(py.min())))
            y1 = min(H, int(np.ceil(py.max())) + 1)
            if x0 >= x1 or y0 >= y1:
                continue
            Hm = K @ np.stack([Uc[fi], Vc[fi], Oc[fi]], 1)
            try:
                Hi = np.linalg.inv(Hm).astype(np.float32)
            except np.linalg.LinAlgError:
                continue
            u = self.u[:, x0:x1]
            v = self.v[y0:y1]
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                z = Hi[2, 0] * u + (Hi[2, 1] * v + Hi[2, 2])
                np.divide(np.float32(1.0), z, out=z)
                dz = depth[y0:y1, x0:x1]
                mask = z > near
                mask &= z < dz
                if not mask.any():
                    continue
                # shrink the ROI to the rows / columns that pass the depth test before the texture work
                rows = np.flatnonzero(mask.any(1))
                cols = np.flatnonzero(mask.any(0))
                r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
                if (r1 - r0) * (c1 - c0) < 0.8 * mask.size:
                    mask, z, dz = mask[r0:r1, c0:c1], z[r0:r1, c0:c1], dz[r0:r1, c0:c1]
                    y0, y1, x0, x1 = y0 + r0, y0 + r1, x0 + c0, x0 + c1
                    u, v = u[:, c0:c1], v[r0:r1]
                s = Hi[0, 0] * u + (Hi[0, 1] * v + Hi[0, 2])
                s *= z
                tt = Hi[1, 0] * u + (Hi[1, 1] * v + Hi[1, 2])
                tt *= z
                mask &= s >= 0
                mask &= s <= 1
                mask &= tt >= 0
                mask &= tt <= 1
            if not mask.any():
                continue
            tw, th = self.tsize[fi]
            # texel maps; NaN / inf outside the face are clamped by BORDER_REPLICATE and masked out
            s *= np.float32(tw)
            s -= np.float32(0.5)
            tt *= np.float32(-th)
            tt += np.float32(th - 0.5)
            col = cv2.remap(self.tex[fi], s, tt, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            np.copyto(dz, z, where=mask)
            np.copyto(image[y0:y1, x0:x1], col, where=mask[..., None])
            np.copyto(ids[y0:y1, x0:x1], np.int16(ob), where=mask)
            if ob:
                r = roi_of_obj.setdefault(ob, [x0, y0, x1, y1])
                r[0], r[1], r[2], r[3] = min(r[0], x0), min(r[1], y0), max(r[2], x1), max(r[3], y1)
        depth[~np.isfinite(depth)] = 0.0
        visible = np.zeros(self.n_obj + 1, np.int64)
        bbox = np.full((self.n_obj + 1, 4), np.nan)
        for ob, (x0, y0, x1, y1) in roi_of_obj.items():
            m = ids[y0:y1, x0:x1] == ob
            cnt = int(m.sum())
            if cnt == 0:
                continue
            visible[ob] = cnt
            rows = np.flatnonzero(m.any(1))
            cols = np.flatnonzero(m.any(0))
            bbox[ob] = (x0 + cols[0], y0 + rows[0], x0 + cols[-1] + 1, y0 + rows[-1] + 1)
        return RenderedFrame(image, depth, ids, ObjectStats(visible, full_area, bbox))
