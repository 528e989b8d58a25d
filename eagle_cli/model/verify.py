"""Appearance verification of a detection against the visual query (the per-frame ranking score).

Why: with the weight-free parts (FHOG features, filters learned in a few steepest-descent steps)
the mask confidence s_conf says *where* the target most likely is in a frame but separates frames
that show the target from frames that do not poorly (present/absent AUC ~0.6 on synth). The paper's
trained decoder learns that confidence; until a checkpoint exists, the score the temporal
post-processing ranks is a check of the detected region against the query crop:

    v = max over scales s and shifts inside the search region of NCC(T_s, frame patch)

T_s = the query crop (letterboxed crop frame, crop box) resized to the detection's size times s,
keeping the query's aspect ratio; the search region is the detection box grown by `search` x its
size per side; NCC = OpenCV TM_CCOEFF_NORMED on RGB. v = clip(max NCC, 0, 1); 0 without a box.
EAGLE proposes *where* (its candidate boxes); the check only re-scores those places (the tracker
keeps the best-scored candidate), so it never moves a box.
"""

from __future__ import annotations

import cv2
import numpy as np


def crop_patch(frame: np.ndarray, box: np.ndarray) -> np.ndarray:
    """(S, S, 3) uint8 frame, (4,) xyxy box -> the float32 pixels [floor x1, ceil x2) x [floor y1, ceil y2)
    clipped to the frame (at least 1 x 1)."""
    h, w = frame.shape[:2]
    x1, y1, x2, y2 = np.asarray(box, dtype=np.float64)
    c0, r0 = int(np.clip(np.floor(x1), 0, w - 1)), int(np.clip(np.floor(y1), 0, h - 1))
    c1, r1 = int(np.clip(np.ceil(x2), c0 + 1, w)), int(np.clip(np.ceil(y2), r0 + 1, h))
    return np.ascontiguousarray(frame[r0:r1, c0:c1]).astype(np.float32)


def verify_detection(
    frame: np.ndarray,
    box: np.ndarray,
    query_patch: np.ndarray,
    scales: tuple[float, ...] = (0.8, 1.0, 1.25),
    search: float = 0.5,
    min_side: int = 4,
) -> float:
    """frame (S, S, 3) uint8, box (4,) xyxy in its pixels, query_patch (h, w, 3) float32 -> v in [0, 1].

    The template side is sqrt(box area) x s, split by the query's aspect ratio; scales whose template
    does not fit the search region (clipped to the frame) are skipped; 0 when none fits or the box is NaN.
    """
    b = np.asarray(box, dtype=np.float64)
    if not np.all(np.isfinite(b)) or b[2] <= b[0] or b[3] <= b[1]:
        return 0.0
    bw, bh = b[2] - b[0], b[3] - b[1]
    aspect = query_patch.shape[1] / max(1, query_patch.shape[0])
    region_box = np.array([b[0] - search * bw, b[1] - search * bh, b[2] + search * bw, b[3] + search * bh])
    region = crop_patch(frame, region_box)
    best = -1.0
    for s in scales:
        side = np.sqrt(bw * bh) * s
        tw = max(min_side, int(round(side * np.sqrt(aspect))))
        th = max(min_side, int(round(side / np.sqrt(aspect))))
        if tw > region.shape[1] or th > region.shape[0]:
            continue
        interp = cv2.INTER_AREA if tw < query_patch.shape[1] else cv2.INTER_LINEAR
        t = cv2.resize(query_patch, (tw, th), interpolation=interp)
        r = cv2.matchTemplate(region, t, cv2.TM_CCOEFF_NORMED)
        r = np.nan_to_num(r, nan=-1.0, posinf=-1.0, neginf=-1.0)  # flat windows give 0/0
        best = max(best, float(r.max()))
    return float(np.clip(best, 0.0, 1.0))
