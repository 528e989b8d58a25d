"""Template baseline on a synthetic pasted-object sequence with a known last occurrence."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from eagle_cli.baselines.template import TemplateLocalizer
from eagle_cli.config import EagleConfig
from eagle_cli.geometry.letterbox import Letterbox, make_letterbox
from eagle_cli.model.interfaces import QueryInput
from eagle_cli.vq2d.postprocess import select_response_window

S = 448


@dataclass
class Frames:
    images: np.ndarray
    letterbox: Letterbox

    @property
    def num_frames(self) -> int:
        return len(self.images)

    @property
    def blur_flags(self) -> np.ndarray:
        return np.zeros(len(self.images), bool)

    def frame(self, i: int) -> np.ndarray:
        return self.images[i]

    def frames(self, idx) -> np.ndarray:
        return self.images[list(idx)]


def _background(rng: np.random.Generator) -> np.ndarray:
    base = rng.uniform(30, 220, size=(30, 30, 3)).astype(np.float32)
    img = cv2.resize(base, (S + 64, S + 64), interpolation=cv2.INTER_CUBIC)
    return np.clip(img + rng.normal(0, 8, img.shape), 0, 255).astype(np.uint8)


def _object() -> np.ndarray:
    obj = np.zeros((40, 56, 3), np.uint8)
    for x in range(56):
        obj[:, x] = (230, 40, 40) if (x // 7) % 2 == 0 else (250, 220, 30)
    cv2.circle(obj, (28, 20), 10, (20, 60, 220), -1)
    return obj


def make_sequence(n: int = 30, seed: int = 0):
    """Object present in frames 3..6 and 14..19 (the last occurrence) and in the crop frame 25."""
    rng = np.random.default_rng(seed)
    bg = _background(rng)
    obj = _object()
    present = set(range(3, 7)) | set(range(14, 20)) | {25}
    images, boxes = [], {}
    for i in range(n):
        ox, oy = 2 * i, i  # slow camera pan
        img = bg[oy : oy + S, ox : ox + S].copy()
        if i in present:
            scale = 1.0 + 0.02 * (i % 10)
            o = cv2.resize(obj, None, fx=scale, fy=scale, interpolation=cv2.INTER_LINEAR)
            x, y = 60 + 9 * i, 300 - 5 * i
            img[y : y + o.shape[0], x : x + o.shape[1]] = o
            boxes[i] = np.array([x, y, x + o.shape[1], y + o.shape[0]], float)
        images.append(img)
    return Frames(np.stack(images), make_letterbox(S, S)), boxes


def _iou(a, b) -> float:
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    return inter / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter)


def test_template_finds_the_last_occurrence():
    frames, boxes = make_sequence()
    q = QueryInput("c", "v", 0, "1", 25, frames, 25, frames.frame(25), boxes[25], frames.frame(25), boxes[25])
    cfg = EagleConfig(method="template")
    res = TemplateLocalizer(cfg).localize(q)
    assert res.frames.tolist() == list(range(25))
    present = [i for i in range(25) if i in boxes]
    absent = [i for i in range(25) if i not in boxes]
    assert min(res.scores[present]) > max(res.scores[absent])
    for i in present:
        assert _iou(res.boxes[i], boxes[i]) >= 0.6, i
    lo, hi, peak, _, _ = select_response_window(res.frames, res.scores, cfg.postprocess, 25)
    # the median filter needs 3 of 5 frames present: the occurrence 14..19 survives intact
    assert (res.frames[lo], res.frames[hi]) == (14, 19)
    assert 0.5 < peak <= 1.0


def test_template_progress_and_query_frame_bound():
    frames, boxes = make_sequence(n=12)
    q = QueryInput("c", "v", 0, "1", 7, frames, 5, frames.frame(5), boxes[5], frames.frame(5), boxes[5])
    seen = []
    res = TemplateLocalizer(EagleConfig(method="template")).localize(q, progress=seen.append)
    assert res.frames.tolist() == list(range(7)) and sum(seen) == 7
    assert res.scores.shape == (7,) and res.boxes.shape == (7, 4) and res.centers.shape == (7, 2)
    assert np.all((res.scores >= 0) & (res.scores <= 1))


def test_tiny_crop_still_matches_at_a_legal_size():
    frames, boxes = make_sequence(n=6)
    tiny = np.array([100.0, 100.0, 104.0, 103.0])
    q = QueryInput("c", "v", 0, "1", 6, frames, 3, frames.frame(3), tiny, frames.frame(3), tiny)
    tl = TemplateLocalizer(EagleConfig(method="template"))
    ts = tl.templates(frames.frame(3), tiny, 0.5)
    assert len(ts) == 1 and min(ts[0].shape[:2]) == 6
    res = tl.localize(q)
    assert np.isfinite(res.boxes).all()


def test_ncc_to_score_hand_checked():
    from eagle_cli.baselines.template import ncc_to_score

    assert ncc_to_score(0.75, 0.5) == 0.5
    assert ncc_to_score(0.4, 0.5) == 0.0
    assert ncc_to_score(-0.3, 0.0) == 0.0
    assert ncc_to_score(0.9, 0.0) == 0.9
    assert ncc_to_score(1.0, 0.5) == 1.0
