"""Letterbox transform: hand-worked cases and exact round trips of the box/point mapping pair."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from eagle_cli.geometry.letterbox import (
    boxes_letterbox_to_original,
    boxes_original_to_letterbox,
    letterbox_image,
    make_letterbox,
    points_letterbox_to_original,
    points_original_to_letterbox,
)


def test_hand_worked_1080p() -> None:
    lb = make_letterbox(1920, 1080, 448)
    # 448 / 1920 * 1080 = 252 exactly, pad (448 - 252) / 2 = 98
    assert (lb.new_w, lb.new_h, lb.pad_x, lb.pad_y) == (448, 252, 0, 98)
    np.testing.assert_allclose(boxes_original_to_letterbox([0, 0, 1920, 1080], lb), [0, 98, 448, 350])
    np.testing.assert_allclose(points_original_to_letterbox([960, 540], lb), [224, 224])
    np.testing.assert_allclose(boxes_letterbox_to_original([112, 98, 224, 161], lb), [480, 0, 960, 270])


def test_hand_worked_portrait() -> None:
    lb = make_letterbox(1080, 1440, 448)  # 448 * 1080 / 1440 = 336, pad 56
    assert (lb.new_w, lb.new_h, lb.pad_x, lb.pad_y) == (336, 448, 56, 0)
    np.testing.assert_allclose(
        points_letterbox_to_original([[56, 0], [392, 448]], lb), [[0, 0], [1080, 1440]]
    )


sizes = st.tuples(st.integers(16, 4000), st.integers(16, 4000))


@settings(max_examples=300, deadline=None)
@given(
    size=sizes,
    kind=st.sampled_from(["landscape", "portrait", "square"]),
    s=st.sampled_from([224, 448, 518]),
    seed=st.integers(0, 2**31),
)
def test_round_trip_exact_random(size: tuple[int, int], kind: str, s: int, seed: int) -> None:
    a, b = max(size), min(size)
    w, h = {"landscape": (a, b), "portrait": (b, a), "square": (a, a)}[kind]
    lb = make_letterbox(w, h, s)
    assert max(lb.new_w, lb.new_h) == s and lb.pad_x >= 0 and lb.pad_y >= 0
    rng = np.random.default_rng(seed)
    p1 = rng.uniform(0, [w, h], size=(50, 2))
    p2 = rng.uniform(0, [w, h], size=(50, 2))
    boxes = np.concatenate([np.minimum(p1, p2), np.maximum(p1, p2)], axis=1)
    fwd = boxes_original_to_letterbox(boxes, lb)
    assert np.all(fwd >= -1e-9) and np.all(fwd <= s + 1e-9)  # inside the S x S frame
    np.testing.assert_allclose(boxes_letterbox_to_original(fwd, lb), boxes, rtol=0, atol=1e-9 * max(w, h))
    back = boxes_letterbox_to_original(boxes * (s / max(w, h)), lb)
    np.testing.assert_allclose(boxes_original_to_letterbox(back, lb), boxes * (s / max(w, h)), atol=1e-9 * s)
    pts = rng.uniform(0, [w, h], size=(7, 3, 2))  # any leading shape
    np.testing.assert_allclose(
        points_letterbox_to_original(points_original_to_letterbox(pts, lb), lb), pts, atol=1e-9 * max(w, h)
    )
    # frame corners map onto the content rectangle exactly
    np.testing.assert_allclose(
        boxes_original_to_letterbox([0, 0, w, h], lb),
        [lb.pad_x, lb.pad_y, lb.pad_x + lb.new_w, lb.pad_y + lb.new_h],
        atol=1e-9,
    )


def test_mapping_agrees_with_pixels() -> None:
    # a white rectangle in the original lands where the box mapping says (within the resampling blur)
    for w, h in [(640, 360), (360, 640), (500, 500)]:
        img = np.zeros((h, w), np.uint8)
        box = np.array([0.3 * w, 0.2 * h, 0.7 * w, 0.6 * h]).round()
        img[int(box[1]) : int(box[3]), int(box[0]) : int(box[2])] = 255
        lb = make_letterbox(w, h, 448)
        out = letterbox_image(img, lb)
        ys, xs = np.nonzero(out > 127)
        found = np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], dtype=float)
        np.testing.assert_allclose(found, boxes_original_to_letterbox(box, lb), atol=1.0)
