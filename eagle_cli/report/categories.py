"""Failure category of each VQ2D query, from its predicted and GT extents and recovered frames.

In order (the first that applies):
- "no detection": the predicted track is empty;
- "wrong occurrence": the track does not overlap the GT interval in time (tIoU = 0): another
  occurrence, or a distractor, was picked;
- "right time, wrong place": it overlaps in time, but fewer than half of the overlapping frames have
  a predicted box with IoU >= 0.5 (recovered);
- "cut short": the boxes are mostly right where the track overlaps the GT, but the overlap covers
  under half of the GT frames;
- "good": the rest.
"""

from __future__ import annotations

import numpy as np

NO_DETECTION = "no detection"
WRONG_OCCURRENCE = "wrong occurrence"
WRONG_PLACE = "right time, wrong place"
CUT_SHORT = "cut short"
GOOD = "good"
CATEGORIES = (NO_DETECTION, WRONG_OCCURRENCE, WRONG_PLACE, CUT_SHORT, GOOD)
COVER_MIN = 0.5  # share of the overlap that must be recovered, and of the GT the overlap must cover


def failure_categories(
    pred_start: np.ndarray,
    pred_end: np.ndarray,
    gt_start: np.ndarray,
    gt_end: np.ndarray,
    recovered: np.ndarray,
) -> list[str]:
    """(n,) int inclusive extents (empty prediction: end < start) and recovered GT frames -> n names."""
    ps, pe, gs, ge, rec = (np.asarray(a, dtype=np.int64) for a in (pred_start, pred_end, gt_start, gt_end,
                                                                   recovered))
    overlap = np.maximum(np.minimum(pe, ge) - np.maximum(ps, gs) + 1, 0)
    gt_len = ge - gs + 1
    out = []
    for i in range(ps.shape[0]):
        if pe[i] < ps[i]:
            out.append(NO_DETECTION)
        elif overlap[i] == 0:
            out.append(WRONG_OCCURRENCE)
        elif rec[i] < COVER_MIN * overlap[i]:
            out.append(WRONG_PLACE)
        elif overlap[i] < COVER_MIN * gt_len[i]:
            out.append(CUT_SHORT)
        else:
            out.append(GOOD)
    return out
