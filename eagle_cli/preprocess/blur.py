"""Blur score (variance of the Laplacian) and the rolling-window blur rule.

Score: population variance of the 4-neighbour Laplacian (kernel [[0,1,0],[1,-4,1],[0,1,0]],
cv2 `ksize=1`, border reflect-101, unnormalised) of the grey frame. The pipeline scores the
*letterboxed content* (the resized new_w x new_h image before zero padding, BT.601 grey), i.e.
the pixels the model sees; padding is excluded because its edge would add a constant spike.

Rule: frame i is flagged when score_i < ratio * median(scores in the centred window of `window`
frames [i - window//2, i - window//2 + window), clipped to the clip) or score_i < abs_threshold.
Flags are informational: frames are never dropped from the timeline.
"""

from __future__ import annotations

import cv2
import numpy as np


def laplacian_variance(grey: np.ndarray) -> float:
    """(H, W) uint8 grey image -> population variance of its 4-neighbour Laplacian (float64).

    For uint8 input the ksize=1 Laplacian is an integer in [-1020, 1020], so the int16 output is
    exact, and so are its sum and sum of squares (integers below 2^53 up to 8192 x 8192 pixels, held
    exactly by cv2's float64 accumulators). The variance (n * sum_sq - sum^2) / n^2 is then computed in
    Python integers and rounded once: the exact variance, correctly rounded, and about 3x faster than
    cv2.meanStdDev (which is 7x faster than numpy's .var()).
    """
    if grey.dtype != np.uint8 or grey.ndim != 2:
        raise ValueError(f"expected (H, W) uint8 grey image, got {grey.shape} {grey.dtype}")
    lap = cv2.Laplacian(grey, cv2.CV_16S, ksize=1)
    n = lap.size
    total = int(cv2.sumElems(lap)[0])
    sum_sq = int(cv2.norm(lap, cv2.NORM_L2SQR))
    return (n * sum_sq - total * total) / (n * n)


_ROWS = 4096  # full windows per np.median call: bounds the temporary copy at 4096 x window floats


def rolling_median_centred(scores: np.ndarray, window: int) -> np.ndarray:
    """(n,) -> (n,) median over the centred window [i - window//2, i - window//2 + window) ∩ [0, n)."""
    s = np.asarray(scores, dtype=np.float64)
    n = s.size
    if window < 1:
        raise ValueError(f"blur window must be >= 1, got {window}")
    out = np.empty(n, dtype=np.float64)
    half = window // 2
    # frames whose window lies wholly inside the clip: one vectorised median per block of rows (a
    # Python loop of np.median calls cost about 20 us a frame); the same values, since a median
    # depends only on the window's values
    first, last = half, n - window + half  # i in [first, last] has lo = i - half >= 0, hi <= n
    for a in range(first, last + 1, _ROWS):
        b = min(last + 1, a + _ROWS)
        rows = np.lib.stride_tricks.sliding_window_view(s[a - half : b - half + window - 1], window)
        out[a:b] = np.median(rows, axis=1)
    # the clipped windows near either end (all of them when the clip is shorter than the window):
    # many share one span, so each distinct span's median is computed once
    spans: dict[tuple[int, int], float] = {}
    for i in (*range(min(first, n)), *range(max(last + 1, first, 0), n)):
        lo, hi = max(0, i - half), min(n, i - half + window)
        if (lo, hi) not in spans:
            spans[lo, hi] = float(np.median(s[lo:hi]))
        out[i] = spans[lo, hi]
    return out


def blur_flags(scores: np.ndarray, window: int, ratio: float, abs_threshold: float = 0.0) -> np.ndarray:
    """(n,) Laplacian variances -> (n,) bool, True = blurred (see module docstring for the rule)."""
    s = np.asarray(scores, dtype=np.float64)
    flags = s < ratio * rolling_median_centred(s, window)
    if abs_threshold > 0:
        flags |= s < abs_threshold
    return flags
