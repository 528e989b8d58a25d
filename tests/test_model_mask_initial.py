"""Initial query mask: GrabCut on real DAVIS-2016 frames, prompts, fallback, SAM dependency error."""

from __future__ import annotations

import importlib.util

import cv2
import numpy as np
import pytest

from eagle_cli.config import MaskConfig
from eagle_cli.errors import DependencyError
from eagle_cli.geometry.letterbox import boxes_original_to_letterbox, letterbox_image, make_letterbox
from eagle_cli.model.initial_mask import ellipse_mask, grabcut_mask, initial_query_mask, prompt_box

SEQUENCES = ["blackswan", "bmx-trees", "car-shadow", "dog", "libby", "soapbox"]


def _davis(shared, seq: str, fi: int):
    d = shared / "data" / "real" / "davis2016" / seq
    img = np.ascontiguousarray(cv2.imread(str(d / "frames" / f"{fi:05d}.jpg"))[:, :, ::-1])
    gt = cv2.imread(str(d / "masks" / f"{fi:05d}.png"), cv2.IMREAD_GRAYSCALE) > 127
    lb = make_letterbox(img.shape[1], img.shape[0])
    ys, xs = np.nonzero(gt)
    box = boxes_original_to_letterbox(np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]), lb)
    return letterbox_image(img, lb), letterbox_image(gt.astype(np.uint8), lb) > 0, box


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / (a | b).sum())


def test_grabcut_on_real_frames(shared):
    """Measured on this data (2 frames x 6 sequences): mean IoU 0.63, worst 0.37 (bmx-trees: thin
    bike and rider behind trees). The ellipse prior alone scores 0.43 mean, so GrabCut must beat it."""
    ious, ellipse_ious = [], []
    for seq in SEQUENCES:
        for fi in (0, 20):
            frame, gt, box = _davis(shared, seq, fi)
            mask = initial_query_mask(frame, box, MaskConfig())
            assert mask.shape == gt.shape and mask.dtype == np.float32
            assert set(np.unique(mask)) <= {0.0, 1.0}
            ious.append(_iou(mask > 0, gt))
            ellipse_ious.append(_iou(ellipse_mask(gt.shape, prompt_box(box, 2 / 3)) > 0, gt))
    assert np.mean(ious) >= 0.55
    assert min(ious) >= 0.3
    assert np.mean(ious) > np.mean(ellipse_ious) + 0.08


def test_mask_stays_inside_crop_box_and_holds_the_centre(shared):
    frame, _, box = _davis(shared, "dog", 0)
    mask = initial_query_mask(frame, box, MaskConfig())
    ys, xs = np.nonzero(mask)
    assert xs.min() + 0.5 >= box[0] and xs.max() + 0.5 <= box[2]
    assert ys.min() + 0.5 >= box[1] and ys.max() + 0.5 <= box[3]
    cx, cy = int((box[0] + box[2]) / 2), int((box[1] + box[3]) / 2)
    assert mask[cy, cx] == 1.0  # the centre disc is sure foreground


def test_prompt_box_is_two_thirds_and_centred():
    np.testing.assert_allclose(prompt_box(np.array([10, 20, 40, 80]), 2 / 3), [15, 30, 35, 70])


def test_ellipse_mask_hand_checked():
    m = ellipse_mask((5, 5), np.array([0.0, 0.0, 5.0, 5.0]))
    # radius 2.5 around (2.5, 2.5): the corner pixel centres (0.5, 0.5) are at distance 2.83 > 2.5
    assert m[2, 2] == 1 and m[0, 2] == 1 and m[0, 0] == 0 and m.sum() == 21


def test_textureless_frame_falls_back_to_the_ellipse():
    frame = np.full((64, 64, 3), 128, np.uint8)
    box = np.array([16.0, 16.0, 48.0, 48.0])
    mask, kind = grabcut_mask(frame, box, MaskConfig())
    if kind == "grabcut":  # GrabCut may keep the prompt: it must then still sit inside the crop box
        assert mask[:16].sum() == 0 and mask[48:].sum() == 0
    else:
        np.testing.assert_array_equal(mask, ellipse_mask((64, 64), prompt_box(box, 2 / 3)))


def test_collapse_thresholds_trigger_the_fallback():
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 255, (64, 64, 3), dtype=np.uint8)
    box = np.array([16.0, 16.0, 48.0, 48.0])
    mask, kind = grabcut_mask(frame, box, MaskConfig(min_area_ratio=2.0))  # nothing can pass
    assert kind == "ellipse"
    np.testing.assert_array_equal(mask, ellipse_mask((64, 64), prompt_box(box, 2 / 3)))


def test_sam_weights_without_package_is_a_dependency_error(tmp_path):
    assert importlib.util.find_spec("segment_anything") is None  # not a project dependency
    weights = tmp_path / "sam_vit_b_01ec64.pth"
    weights.write_bytes(b"x")
    with pytest.raises(DependencyError, match="segment_anything"):
        initial_query_mask(
            np.zeros((32, 32, 3), np.uint8), np.array([8, 8, 24, 24.0]), MaskConfig(sam_weights=str(weights))
        )
