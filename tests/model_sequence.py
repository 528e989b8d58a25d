"""A small synthetic VQ sequence for the EAGLE tracker tests (built in memory, no files).

A textured object (two-colour stripes + a disc, elliptic alpha) is pasted on textured, slowly
panning backgrounds at varying positions and scales; it is present in some frames and absent in
others. Ground truth: per frame the object's box (xyxy, letterboxed pixels) or None, and its mask.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from eagle_cli.geometry.letterbox import Letterbox, make_letterbox
from eagle_cli.model.interfaces import QueryInput

S = 448


def _texture(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    """Smooth coloured noise plus random rectangles and ellipses, uint8 (h, w, 3)."""
    base = rng.uniform(0, 255, size=(h // 16 + 2, w // 16 + 2, 3)).astype(np.float32)
    img = cv2.resize(base, (w, h), interpolation=cv2.INTER_CUBIC)
    fine = cv2.GaussianBlur(rng.normal(0, 25, size=(h, w, 3)).astype(np.float32), (0, 0), 1.5)
    img = np.clip(img * 0.7 + 40 + fine, 0, 255).astype(np.uint8)
    for _ in range(60):
        colour = tuple(int(c) for c in rng.integers(0, 256, 3))
        x, y = int(rng.integers(0, w)), int(rng.integers(0, h))
        a, b = int(rng.integers(6, 40)), int(rng.integers(6, 40))
        if rng.random() < 0.5:
            cv2.rectangle(img, (x, y), (x + a, y + b), colour, -1)
        else:
            cv2.ellipse(img, (x, y), (a, b), float(rng.uniform(0, 180)), 0, 360, colour, -1)
    return img


def make_object(rng: np.random.Generator, w: int = 72, h: int = 56) -> tuple[np.ndarray, np.ndarray]:
    """Object RGB (h, w, 3) uint8 and alpha (h, w) float32 in {0, 1}."""
    obj = np.zeros((h, w, 3), np.uint8)
    c1, c2 = np.array([230, 40, 40]), np.array([250, 220, 30])
    for x in range(w):
        obj[:, x] = c1 if (x // 9) % 2 == 0 else c2
    cv2.circle(obj, (w // 2, h // 2), min(w, h) // 4, (20, 60, 220), -1)
    alpha = np.zeros((h, w), np.float32)
    cv2.ellipse(alpha, (w // 2, h // 2), (w // 2 - 1, h // 2 - 1), 0, 0, 360, 1.0, -1)
    return obj, alpha


@dataclass
class SyntheticSequence:
    num_frames: int
    letterbox: Letterbox
    blur_flags: np.ndarray
    images: np.ndarray  # (n, S, S, 3)
    gt_boxes: list  # per frame (4,) or None
    gt_masks: list  # per frame (S, S) or None

    def frame(self, i: int) -> np.ndarray:
        return self.images[i]

    def frames(self, idx) -> np.ndarray:
        return self.images[list(idx)]


def make_sequence(
    seed: int = 0, num_frames: int = 40, present: tuple[tuple[int, int], ...] = ((4, 14), (22, 34))
) -> SyntheticSequence:
    """Frames [0, num_frames); object present in the half-open intervals `present`."""
    rng = np.random.default_rng(seed)
    canvas = _texture(rng, 2 * S, 2 * S)
    obj, alpha = make_object(rng)
    images, boxes, masks = [], [], []
    for i in range(num_frames):
        ox = int(S * 0.5 * (1 + np.sin(0.07 * i)))
        oy = int(S * 0.5 * (1 + np.cos(0.05 * i)))
        img = canvas[oy : oy + S, ox : ox + S].copy()
        on = any(a <= i < b for a, b in present)
        if on:
            scale = float(rng.uniform(0.8, 1.25))
            ow, oh = int(round(obj.shape[1] * scale)), int(round(obj.shape[0] * scale))
            o = cv2.resize(obj, (ow, oh), interpolation=cv2.INTER_LINEAR)
            a = cv2.resize(alpha, (ow, oh), interpolation=cv2.INTER_NEAREST)
            x = int(rng.integers(10, S - ow - 10))
            y = int(rng.integers(10, S - oh - 10))
            roi = img[y : y + oh, x : x + ow]
            roi[:] = (a[..., None] * o + (1 - a[..., None]) * roi).astype(np.uint8)
            m = np.zeros((S, S), np.float32)
            m[y : y + oh, x : x + ow] = a
            ys, xs = np.nonzero(m)
            boxes.append(np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], np.float64))
            masks.append(m)
        else:
            boxes.append(None)
            masks.append(None)
        images.append(img)
    return SyntheticSequence(
        num_frames, make_letterbox(S, S, S), np.zeros(num_frames, bool), np.stack(images), boxes, masks
    )


def make_query(seq: SyntheticSequence, crop_frame: int, query_frame: int) -> QueryInput:
    box = seq.gt_boxes[crop_frame]
    assert box is not None
    x1, y1, x2, y2 = box.astype(int)
    return QueryInput(
        clip_uid="synthetic",
        video_uid="synthetic",
        annotation_index=0,
        qset_id="1",
        query_frame=query_frame,
        frames=seq,
        crop_frame_number=crop_frame,
        crop_frame=seq.images[crop_frame],
        crop_box=box.copy(),
        crop_image_orig=seq.images[crop_frame][y1:y2, x1:x2].copy(),
        crop_box_orig=box.copy(),
    )


def box_iou(a: np.ndarray, b: np.ndarray) -> float:
    iw = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    ih = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = iw * ih
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0
