"""Verification score (eagle_cli/model/verify.py) on frames with a planted query patch."""

from __future__ import annotations

import cv2
import numpy as np

from eagle_cli.model.verify import crop_patch, verify_detection


def _scene(seed: int = 0, size: int = 160):
    rng = np.random.default_rng(seed)
    # smooth random background (noise blurred), a textured 24x16 query patch planted at (60, 50)
    bg = cv2.GaussianBlur(rng.uniform(0, 255, (size, size, 3)).astype(np.float32), (0, 0), 3)
    patch = rng.uniform(0, 255, (16, 24, 3)).astype(np.float32)
    patch = cv2.GaussianBlur(patch, (0, 0), 1.0)
    frame = bg.copy()
    frame[50:66, 60:84] = patch
    return np.clip(frame, 0, 255).astype(np.uint8), np.clip(patch, 0, 255).astype(np.uint8).astype(np.float32)


def test_planted_patch_scores_one_and_background_scores_low():
    frame, patch = _scene()
    assert verify_detection(frame, np.array([60, 50, 84, 66]), patch, (1.0,)) > 0.99
    # a box shifted by a third of its size: the search region still holds the patch
    assert verify_detection(frame, np.array([68, 55, 92, 71]), patch, (1.0,)) > 0.99
    # a box on background only: the blurred noise does not look like the sharp patch
    assert verify_detection(frame, np.array([5, 100, 29, 116]), patch, (1.0,)) < 0.6


def test_scale_search_recovers_a_larger_instance():
    rng = np.random.default_rng(1)
    frame = np.full((200, 200, 3), 128, np.uint8)
    patch = rng.uniform(0, 255, (20, 20, 3)).astype(np.float32)
    patch = cv2.GaussianBlur(patch, (0, 0), 2.0)
    big = cv2.resize(patch, (25, 25), interpolation=cv2.INTER_LINEAR)  # the object at 1.25x
    frame[80:105, 80:105] = np.clip(big, 0, 255).astype(np.uint8)
    box = np.array([82.5, 82.5, 102.5, 102.5])  # a detection at 0.8x the object's size
    only_1 = verify_detection(frame, box, patch, (1.0,))
    with_scales = verify_detection(frame, box, patch, (1.0, 1.25))
    assert with_scales > 0.97 and with_scales >= only_1


def test_no_box_or_degenerate_box_gives_zero():
    frame, patch = _scene()
    assert verify_detection(frame, np.full(4, np.nan), patch) == 0.0
    assert verify_detection(frame, np.array([10, 10, 10, 30]), patch) == 0.0
    # a template larger than the whole frame fits nowhere: 0, not an error
    assert verify_detection(frame[:20, :20], np.array([0, 0, 20, 20]), patch, (2.0,), search=0.0) == 0.0


def test_crop_patch_pixels_and_clipping():
    img = np.arange(10 * 10 * 3, dtype=np.uint8).reshape(10, 10, 3)
    p = crop_patch(img, np.array([2.5, 1.0, 5.0, 3.2]))  # floor/ceil: columns 2..4, rows 1..3
    assert p.shape == (3, 3, 3) and p.dtype == np.float32
    assert np.array_equal(p, img[1:4, 2:5].astype(np.float32))
    assert crop_patch(img, np.array([-5, -5, 0.2, 0.2])).shape == (1, 1, 3)
