"""Weight-free label encoders, fusion, mask -> box / s_conf statistics, checkpoint errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from eagle_cli.model.fusion import candidate_peaks, mask_from_probability, max_filter, weight_free_fusion
from eagle_cli.model.memories.label_encoder import (
    LearnedMaskEncoder,
    WeightFreeLabelEncoder,
    WeightFreeWeightEncoder,
)


def test_weight_free_label_channels() -> None:
    m = torch.zeros(1, 1, 9, 9)
    m[0, 0, 2:7, 2:7] = 1  # 5x5 target centred at cell (4, 4)
    p = WeightFreeLabelEncoder(True)(m)
    assert p.shape == (1, 3, 9, 9)
    assert torch.equal(p[0, 0], m[0, 0])
    assert p[0, 1, 4, 4] > 0 and p[0, 1, 0, 0] < 0  # interior positive inside, negative outside
    assert p[0, 2, 4, 4] == pytest.approx(1.0)  # centre-ness peaks at the centroid
    assert p[0, 2, 4, 4] > p[0, 2, 2, 2] > p[0, 2, 0, 0]
    assert torch.equal(WeightFreeLabelEncoder(False)(m), m)  # 'w/o P' ablation: the mask only


def test_weight_free_class_balance() -> None:
    m = torch.zeros(1, 1, 10, 10)
    m[0, 0, :2, :5] = 1  # p_fg = 0.1
    w = WeightFreeWeightEncoder(True)(m)
    assert w[0, 0, 0, 0] == pytest.approx(np.sqrt(0.5 / 0.1))
    assert w[0, 0, 9, 9] == pytest.approx(np.sqrt(0.5 / 0.9))
    # equal total squared weight per class (the point of the balance)
    assert float((w**2 * m).sum()) == pytest.approx(float((w**2 * (1 - m)).sum()))
    assert torch.equal(WeightFreeWeightEncoder(False)(m), torch.ones_like(m))  # 'w/o W'


def test_learned_weight_encoder_starts_at_one() -> None:
    w = LearnedMaskEncoder(16, role="weight")(torch.rand(2, 1, 7, 7))
    assert torch.allclose(w, torch.ones_like(w))


def test_product_fusion_needs_both_branches() -> None:
    a = torch.zeros(1, 9, 9)
    a[0, 1:4, 1:4] = 1.0  # AMM target-like region at top-left
    a[0, 5:8, 5:8] = 1.0  # and a look-alike at bottom-right
    j = torch.zeros(1, 9, 9)
    j[0, 6, 6] = 1.0  # GLM peak only at the bottom-right one
    p = weight_free_fusion(a, j, torch.tensor([3.0]), "product")
    assert torch.equal(p[0, 5:8, 5:8], torch.ones(3, 3))  # spread by a 3x3 max filter
    assert float(p[0, 1:4, 1:4].max()) == 0.0
    s = weight_free_fusion(a, j, torch.tensor([3.0]), "sum", 0.5)
    assert float(s[0, 2, 2]) == pytest.approx(0.5) and float(s[0, 6, 6]) == pytest.approx(1.0)


def test_mask_box_picks_the_peak_component_and_reports_stats() -> None:
    prob = np.zeros((100, 100), np.float32)
    prob[10:20, 10:30] = 0.9  # component A (peak 0.95 inside)
    prob[15, 15] = 0.95
    prob[60:70, 60:65] = 0.7  # component B, far away
    out = mask_from_probability(prob, threshold=0.5, lam=0.8)
    assert out.box.tolist() == [10, 10, 30, 20]
    vals = prob[10:20, 10:30]
    assert out.s_conf == pytest.approx(float(vals.mean()))
    assert out.p_av == out.s_conf
    assert out.p_lambda == pytest.approx(float(vals[vals > 0.8].mean()))
    assert out.p_max == pytest.approx(0.95)
    # a component overlapping the GLM box joins: box = union rectangle
    out2 = mask_from_probability(prob, 0.5, 0.8, glm_box=np.array([58.0, 58.0, 62.0, 62.0]))
    assert out2.box.tolist() == [10, 10, 65, 70]


def test_empty_mask_gives_nan_box_and_max_probability() -> None:
    prob = np.full((50, 50), 0.2, np.float32)
    prob[3, 4] = 0.45
    out = mask_from_probability(prob, 0.5, 0.6)
    assert np.isnan(out.box).all() and np.isnan(out.center).all()
    assert out.s_conf == pytest.approx(0.45) and out.p_max == pytest.approx(0.45) and out.p_lambda == 0.0


def _window_max_brute(a: np.ndarray, k: int) -> np.ndarray:
    """The max over rows i - k // 2 .. i - k // 2 + k - 1 (and the same for columns), inside the map."""
    h, w = a.shape
    out = np.empty_like(a)
    for i in range(h):
        for j in range(w):
            r0, c0 = max(0, i - k // 2), max(0, j - k // 2)
            out[i, j] = a[r0 : i - k // 2 + k, c0 : j - k // 2 + k].max()
    return out


@pytest.mark.parametrize("k", [1, 2, 3, 4, 5, 9, 16, 23])
def test_max_filter_is_the_window_max(k: int) -> None:
    rng = np.random.default_rng(k)
    for shape in [(7, 11), (23, 5), (1, 9)]:
        a = rng.random(shape).astype(np.float32)
        a[0, 0] = a.max()  # a tie with the window's max elsewhere
        want = _window_max_brute(a, k)
        got = max_filter(torch.from_numpy(a), k)
        assert got.shape == a.shape and got.dtype == torch.float32
        np.testing.assert_array_equal(got.numpy(), want)
        # the autograd path (max pooling) gives the same values, negative maps included
        neg = torch.from_numpy(-a).requires_grad_(True)
        np.testing.assert_array_equal(max_filter(neg, k).detach().numpy(), _window_max_brute(-a, k))
        np.testing.assert_array_equal(max_filter(torch.from_numpy(-a), k).numpy(), _window_max_brute(-a, k))


def test_candidate_peaks_are_the_local_maxima_strongest_first() -> None:
    p = np.zeros((20, 20), np.float32)
    p[3, 4], p[3, 5] = 0.9, 0.5  # (3, 5) is inside (3, 4)'s 5x5 window: not a maximum
    p[15, 15] = 0.7
    p[10, 2] = 0.3
    p[18, 1] = 0.05  # below min_value
    c = candidate_peaks(p, k=5, nms=5, min_value=0.1)
    assert c.tolist() == [[3, 4], [15, 15], [10, 2]]
    assert candidate_peaks(p, k=2, nms=5).tolist() == [[3, 4], [15, 15]]
    # (3, 5) borders (3, 4) in a 3x3 window as well
    assert [3, 5] not in candidate_peaks(p, k=9, nms=3).tolist()
    assert candidate_peaks(np.zeros((4, 4), np.float32), 3).shape == (0, 2)


def test_mask_around_a_given_peak_uses_its_own_level_and_component() -> None:
    prob = np.zeros((100, 100), np.float32)
    prob[10:20, 10:30] = 0.9
    prob[60:70, 60:65] = 0.3  # weaker component: below 0.5 x 0.9, so invisible to the global mask
    prob[62:66, 61:64] = 0.4
    glob = mask_from_probability(prob, 1.0, 0.8, relative=0.5, min_peak=0.1)
    assert glob.box.tolist() == [10, 10, 30, 20]
    # around (63, 62): threshold 0.5 x 0.4 = 0.2 keeps the whole 0.3 block, and only that block
    cand = mask_from_probability(prob, 1.0, 0.8, relative=0.5, min_peak=0.1, peak_yx=(63, 62))
    assert cand.box.tolist() == [60, 60, 65, 70]
    assert cand.s_conf == pytest.approx(float(prob[60:70, 60:65].mean()))
    # a relative threshold above the block level keeps only the 0.4 core
    core = mask_from_probability(prob, 1.0, 0.8, relative=0.8, min_peak=0.1, peak_yx=(63, 62))
    assert core.box.tolist() == [61, 62, 64, 66]
