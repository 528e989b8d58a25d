"""End to end: EAGLE (default MobileNetV2 backbone, GrabCut initial mask) on small synthetic sequences.

The object (see tests/model_sequence.py) is present in frames [4, 14) and [22, 34) of 40 and
pasted at random positions and scales 0.8-1.25 on a panning textured background.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from eagle_cli.config import EagleConfig
from eagle_cli.model.localizer import EagleLocalizer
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


def test_a_scan_without_any_box_is_rescanned_with_the_lower_floor(monkeypatch) -> None:
    """A query whose calibrated GLM map is 0 everywhere at a 0.4 floor (forced here) gets no box in any
    frame; the rescan at `glm.rescan_floor` finds the object, and turning it off keeps the empty answer.
    The floor shapes the weight-free fusion only (the trained decoder reads the raw map): checkpoint none."""
    from eagle_cli.model.memories import glm

    real = glm.LocalisationModel.calibrate

    def silent_at_default_floor(self, h):
        return torch.zeros_like(h) if self.cfg.response_floor == 0.4 else real(self, h)

    monkeypatch.setattr(glm.LocalisationModel, "calibrate", silent_at_default_floor)
    seq = make_sequence(seed=0)
    query = make_query(seq, crop_frame=8, query_frame=40)
    floor = ["glm.response_floor=0.4", "fusion.checkpoint=none"]
    off = EagleLocalizer(EagleConfig().with_overrides([*floor, "glm.rescan_floor=0.4"])).localize(query)
    assert not np.isfinite(off.boxes).any() and off.timings["rescan"] == 0.0
    on = EagleLocalizer(EagleConfig().with_overrides([*floor, "glm.rescan_floor=0.0"])).localize(query)
    assert on.timings["rescan"] == 1.0 and on.timings["total"] > 0
    ious = [
        box_iou(b, seq.gt_boxes[f]) if np.isfinite(b).all() else 0.0
        for f, b in zip(on.frames, on.boxes, strict=True)
        if seq.gt_boxes[f] is not None
    ]
    assert np.mean(np.array(ious) >= 0.5) >= 0.5, np.round(ious, 2)
