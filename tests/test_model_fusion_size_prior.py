"""The optional size priors of the weight-free mask read-out (fusion.window_factor / spread_factor),
checked on hand-built probability maps whose areas are worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest

from eagle_cli.model.fusion import mask_from_probability


def test_spread_gate_scales_s_conf_by_the_excess_area() -> None:
    # a 40 x 50 px plateau at 0.9 (2000 px); expected target 10 x 10 px -> gate = 2 * 100 / 2000 = 0.1
    prob = np.zeros((100, 100), np.float32)
    prob[10:50, 20:70] = 0.9
    out = mask_from_probability(prob, 0.5, 0.6, expected_wh=np.array([10.0, 10.0]), spread_factor=2.0)
    assert abs(out.p_av - 0.9) < 1e-5  # float32 mean
    assert abs(out.s_conf - 0.9 * 0.1) < 1e-5
    # a mask no larger than twice the expected area keeps s_conf = P_av
    small = np.zeros((100, 100), np.float32)
    small[40:50, 40:50] = 0.8
    out = mask_from_probability(small, 0.5, 0.6, expected_wh=np.array([10.0, 10.0]), spread_factor=2.0)
    assert out.s_conf == out.p_av and abs(out.p_av - 0.8) < 1e-5


def test_window_cuts_the_mask_around_the_peak() -> None:
    # plateau 0.6 over rows 0-99, cols 0-99 with a peak 1.0 at (row 50, col 30); window 2 x (10 x 20)
    prob = np.full((100, 100), 0.6, np.float32)
    prob[50, 30] = 1.0
    out = mask_from_probability(prob, 0.5, 0.6, expected_wh=np.array([10.0, 20.0]), window_factor=2.0)
    # half sizes 10 (x) and 20 (y) around the peak pixel centre (30.5, 50.5): cols 20..40, rows 30..70
    assert out.box.tolist() == [20.0, 30.0, 41.0, 71.0]
    # off (factor 0): the whole plateau
    out = mask_from_probability(prob, 0.5, 0.6, expected_wh=np.array([10.0, 20.0]))
    assert out.box.tolist() == [0.0, 0.0, 100.0, 100.0]


def test_window_of_a_candidate_is_centred_on_its_own_peak() -> None:
    # the same plateau with the global peak at (50, 30) and a candidate peak 0.9 at (row 20, col 80)
    prob = np.full((100, 100), 0.6, np.float32)
    prob[50, 30] = 1.0
    prob[20, 80] = 0.9
    out = mask_from_probability(
        prob, 0.5, 0.6, expected_wh=np.array([10.0, 20.0]), window_factor=2.0, peak_yx=(20, 80)
    )
    # around the candidate's pixel centre (80.5, 20.5): cols 70..90, rows 0..40 (clipped at the top)
    assert out.box.tolist() == [70.0, 0.0, 91.0, 41.0]


def _reference_mask(prob: np.ndarray, t: float, glm_box, peak_yx) -> tuple[np.ndarray, np.ndarray]:
    """The mask rule worked out with scipy's labelling on the whole frame: the 8-connected component of
    prob > t at the peak (the candidate's pixel, else the strongest foreground pixel) plus every
    component whose bounding box overlaps the GLM box; its box [x0, y0, x1 + 1, y1 + 1]."""
    from scipy import ndimage

    labels, n = ndimage.label(prob > t, structure=np.ones((3, 3)))
    if peak_yx is not None and labels[peak_yx]:
        keep = {labels[peak_yx]}
    else:
        keep = {labels.flat[int(np.argmax(np.where(labels > 0, prob, -1.0)))]}
    for lab, sl in enumerate(ndimage.find_objects(labels), start=1):
        ys, xs = sl
        if xs.start < glm_box[2] and xs.stop > glm_box[0] and ys.start < glm_box[3] and ys.stop > glm_box[1]:
            keep.add(lab)
    mask = np.isin(labels, sorted(keep))
    ys, xs = np.nonzero(mask)
    return mask, np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], float)


def test_mask_components_match_whole_frame_labelling_on_random_blobs() -> None:
    # components are labelled inside the box of the foreground pixels only: the result must not change
    rng = np.random.default_rng(5)
    for trial in range(40):
        prob = np.zeros((96, 128), np.float32)
        for _ in range(rng.integers(1, 6)):  # a few blobs of random size, place and strength
            cy, cx = rng.integers(0, 96), rng.integers(0, 128)
            yy, xx = np.mgrid[:96, :128]
            sig = rng.uniform(2, 9)
            blob = np.exp(-((yy - cy) ** 2 + (xx - cx) ** 2) / sig**2)
            prob = np.maximum(prob, rng.uniform(0.3, 1.0) * blob)
        prob += rng.uniform(0, 0.05, prob.shape).astype(np.float32)
        glm_box = np.array([rng.uniform(0, 100), rng.uniform(0, 70), 0, 0])
        glm_box[2:] = glm_box[:2] + rng.uniform(5, 30, 2)
        peak = None if trial % 2 else (int(rng.integers(0, 96)), int(rng.integers(0, 128)))
        got = mask_from_probability(prob, 0.25, 0.5, glm_box, peak_yx=peak)
        ref_mask, ref_box = _reference_mask(prob, 0.25, glm_box, peak)
        assert got.mask.shape == prob.shape and np.array_equal(got.mask, ref_mask), trial
        assert np.array_equal(got.box, ref_box)
        ys, xs = np.nonzero(ref_mask)
        assert got.p_av == pytest.approx(float(prob[ys, xs].mean()), rel=1e-6)
