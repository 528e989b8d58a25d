"""Visual crops at original resolution."""

from __future__ import annotations

import math

import numpy as np


def crop_pixel_bounds(
    box_xyxy: list[float] | np.ndarray, width: int, height: int
) -> tuple[int, int, int, int]:
    """Integer pixel range [c0, c1) x [r0, r1) covering a continuous box, clipped to the frame."""
    x1, y1, x2, y2 = (float(v) for v in box_xyxy)
    c0, r0 = max(0, math.floor(x1)), max(0, math.floor(y1))
    c1, r1 = min(width, math.ceil(x2)), min(height, math.ceil(y2))
    return c0, r0, c1, r1


def cut_crop(
    frame: np.ndarray, box_xyxy: list[float] | np.ndarray
) -> tuple[np.ndarray | None, tuple[int, int]]:
    """(H, W, C) frame, box x1y1x2y2 in its pixels -> (copy of the covered pixels or None if empty,
    (c0, r0) top-left of the crop in the frame)."""
    h, w = frame.shape[:2]
    c0, r0, c1, r1 = crop_pixel_bounds(box_xyxy, w, h)
    if c1 <= c0 or r1 <= r0:
        return None, (c0, r0)
    return np.ascontiguousarray(frame[r0:r1, c0:c1]), (c0, r0)
