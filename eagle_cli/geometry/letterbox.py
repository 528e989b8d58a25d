"""Letterbox transform: scale the longer side to S, zero-pad the shorter side (centred).

Coordinates are continuous pixel-corner coordinates: pixel (i, j) covers [j, j+1) x [i, i+1),
so a box (x1, y1, x2, y2) with x2 = W covers the whole width. Under this convention the
transform is exactly affine per axis,

    x_lb = x * sx + pad_x,    y_lb = y * sy + pad_y,

with sx = new_w / W and sy = new_h / H, which is also how cv2.resize maps pixel areas. The
per-axis scales differ from S / max(W, H) only by the rounding of the resized size.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class Letterbox:
    """Forward/inverse mapping between an original W x H frame and the S x S letterboxed one."""

    src_w: int
    src_h: int
    size: int
    new_w: int
    new_h: int
    pad_x: int
    pad_y: int

    @property
    def sx(self) -> float:
        return self.new_w / self.src_w

    @property
    def sy(self) -> float:
        return self.new_h / self.src_h

    def to_dict(self) -> dict[str, int | float]:
        d: dict[str, int | float] = asdict(self)
        d["sx"] = self.sx
        d["sy"] = self.sy
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Letterbox:
        return cls(**{k: int(d[k]) for k in ("src_w", "src_h", "size", "new_w", "new_h", "pad_x", "pad_y")})


def make_letterbox(src_w: int, src_h: int, size: int = 448) -> Letterbox:
    """Letterbox for a src_w x src_h frame: longer side -> size, centred zero padding."""
    if src_w <= 0 or src_h <= 0:
        raise ValueError(f"frame size must be positive, got {src_w}x{src_h}")
    scale = size / max(src_w, src_h)
    new_w = max(1, min(size, int(round(src_w * scale))))
    new_h = max(1, min(size, int(round(src_h * scale))))
    return Letterbox(src_w, src_h, size, new_w, new_h, (size - new_w) // 2, (size - new_h) // 2)


def letterbox_image(image: np.ndarray, lb: Letterbox) -> np.ndarray:
    """(H, W, C) or (H, W) image at original size -> (S, S, ...) letterboxed, zero padded."""
    h, w = image.shape[:2]
    if (w, h) != (lb.src_w, lb.src_h):
        raise ValueError(f"image is {w}x{h}, letterbox expects {lb.src_w}x{lb.src_h}")
    interp = cv2.INTER_AREA if lb.new_w < w else cv2.INTER_LINEAR
    resized = cv2.resize(image, (lb.new_w, lb.new_h), interpolation=interp)
    out = np.zeros((lb.size, lb.size) + image.shape[2:], dtype=image.dtype)
    out[lb.pad_y : lb.pad_y + lb.new_h, lb.pad_x : lb.pad_x + lb.new_w] = resized
    return out


def points_original_to_letterbox(points_xy: np.ndarray, lb: Letterbox) -> np.ndarray:
    """(..., 2) points (x, y) in original pixels -> letterboxed pixels."""
    p = np.asarray(points_xy, dtype=np.float64)
    return np.stack([p[..., 0] * lb.sx + lb.pad_x, p[..., 1] * lb.sy + lb.pad_y], axis=-1)


def points_letterbox_to_original(points_xy: np.ndarray, lb: Letterbox) -> np.ndarray:
    """(..., 2) points (x, y) in letterboxed pixels -> original pixels (exact inverse)."""
    p = np.asarray(points_xy, dtype=np.float64)
    return np.stack([(p[..., 0] - lb.pad_x) / lb.sx, (p[..., 1] - lb.pad_y) / lb.sy], axis=-1)


def boxes_original_to_letterbox(boxes_xyxy: np.ndarray, lb: Letterbox) -> np.ndarray:
    """(..., 4) boxes x1y1x2y2 in original pixels -> letterboxed pixels."""
    b = np.asarray(boxes_xyxy, dtype=np.float64)
    lo, hi = points_original_to_letterbox(b[..., 0:2], lb), points_original_to_letterbox(b[..., 2:4], lb)
    return np.concatenate([lo, hi], axis=-1)


def boxes_letterbox_to_original(boxes_xyxy: np.ndarray, lb: Letterbox) -> np.ndarray:
    """(..., 4) boxes x1y1x2y2 in letterboxed pixels -> original pixels (exact inverse)."""
    b = np.asarray(boxes_xyxy, dtype=np.float64)
    lo, hi = points_letterbox_to_original(b[..., 0:2], lb), points_letterbox_to_original(b[..., 2:4], lb)
    return np.concatenate([lo, hi], axis=-1)


def boxes_xywh_to_xyxy(boxes: np.ndarray) -> np.ndarray:
    """(..., 4) x, y, w, h -> x1, y1, x2, y2."""
    b = np.asarray(boxes, dtype=np.float64)
    return np.concatenate([b[..., 0:2], b[..., 0:2] + b[..., 2:4]], axis=-1)

