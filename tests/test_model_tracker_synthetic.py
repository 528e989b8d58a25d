"""End to end: EAGLE (weight-free fhog backbone, GrabCut initial mask) on small synthetic sequences.

The object (see tests/model_sequence.py) is present in frames [4, 14) and [22, 34) of 40 and
pasted at random positions and scales 0.8-1.25 on a panning textured background.
"""

from __future__ import annotations

import numpy as np
import pytest

from eagle_cli.config import EagleConfig
from eagle_cli.model.tracker import EagleLocalizer
from tests.model_sequence import box_iou, make_query, make_sequence


def _run(seed: int, scan: str):
    seq = make_sequence(seed=seed)
    cfg = EagleConfig().with_overrides([f"schedule.scan={scan}"])
    result = EagleLocalizer(cfg).localize(make_query(seq, crop_frame=8, query_frame=40))
    return seq, result


@pytest.mark.parametrize(("seed", "scan"), [(0, "backward"), (3, "backward"), (1, "forward")])
def test_object_found_and_scores_separate_presence(seed: int, scan: str) -> None:
    seq, r = _run(seed, scan)
    assert r.frames.tolist() == list(range(40))
    ious, present, absent = [], [], []
    for f, s, b in zip(r.frames, r.scores, r.boxes, strict=True):
        gt = seq.gt_boxes[f]
        if gt is None:
            absent.append(s)
        else:
            present.append(s)
            ious.append(box_iou(b, gt) if np.isfinite(b).all() else 0.0)
    ious = np.array(ious)
    assert np.mean(ious >= 0.5) >= 0.8, ious.round(2)
    assert np.mean(present) > np.mean(absent) + 0.3
    assert np.median(present) > np.percentile(absent, 90)
    assert np.all((r.scores >= 0) & (r.scores <= 1))
    assert {"backbone", "amm", "glm", "fusion", "mask_box", "update", "total"} <= set(r.timings)
