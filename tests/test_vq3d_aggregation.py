"""Lifting and multi-view aggregation against hand computations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from eagle_cli.config import VQ3DConfig
from eagle_cli.vq3d.aggregation import (
    ViewObservation,
    aggregate_views,
    geometric_confidence,
    lift_view,
    mask_probability_stats,
    semantic_confidence,
    weighted_mean_point,
)
from eagle_cli.vq3d.geometry import ClipGeometry, DenseDepth, densest_depth_window

W, H = 64, 48
K = np.array([[50.0, 0.0, 32.0], [0.0, 50.0, 24.0], [0.0, 0.0, 1.0]])


def _geometry(n: int = 4, depth: float = 2.0, unc: list[float] | None = None) -> ClipGeometry:
    c2w = np.tile(np.eye(4), (n, 1, 1))
    for i in range(n):
        c2w[i, 0, 3] = 0.1 * i  # cameras side by side along x, all looking down +z
    d = np.full((n, H, W), depth, np.float32)
    u = None if unc is None else np.stack([np.full((H, W), t, np.float32) for t in unc])
    valid = np.ones(n, bool)
    return ClipGeometry("c", "given", (W, H), np.tile(K, (n, 1, 1)), c2w, valid, DenseDepth(d, u))


def _cfg(**kw) -> VQ3DConfig:
    base = dict(depth_mode="point", center_offset=0.0, min_s_conf=0.0, min_views=1, outlier_radius=0.0)
    base.update(kw)
    return VQ3DConfig(**base)


def test_mask_probability_stats_hand_example() -> None:
    prob = np.array([[0.9, 0.5], [0.7, 0.2]])
    mask = np.array([[1, 1], [1, 0]], bool)
    p_av, p_lam, p_max = mask_probability_stats(prob, mask, lam=0.6)
    assert p_av == pytest.approx((0.9 + 0.5 + 0.7) / 3)
    assert p_lam == pytest.approx((0.9 + 0.7) / 2)
    assert p_max == pytest.approx(0.9)


def test_lift_matches_hand_computation() -> None:
    g = _geometry()
    # frame 2: camera at x = 0.2; pixel (42, 24) is 10 px right of the principal point at depth 2
    v = lift_view(g, ViewObservation(2, np.array([42.0, 24.0]), None), _cfg())
    assert v.valid and np.allclose(v.point_world, [0.2 + 10 * 2 / 50, 0.0, 2.0])
    # centre offset: push back along the ray by 0.5 x the metric box size (10 px at 2 m / f 50 = 0.4 m)
    box = np.array([27.0, 19.0, 37.0, 29.0])
    v = lift_view(g, ViewObservation(0, np.array([32.0, 24.0]), box), _cfg(center_offset=0.5))
    assert v.offset == pytest.approx(0.5 * 0.4) and np.allclose(v.point_world, [0, 0, 2.2])


def test_fw_weights_match_hand_computation() -> None:
    zeta = 1.5
    taus = [0.0, 0.5, 1.0]
    g = _geometry(3, unc=taus)
    stats = [(0.8, 0.9, 1.0), (0.6, 0.7, 0.95), (0.9, 0.9, 0.9)]
    uvs = [(32.0, 24.0), (37.0, 24.0), (27.0, 29.0)]
    obs = [ViewObservation(i, np.array(uvs[i]), None, 0.5, *stats[i]) for i in range(3)]
    agg = aggregate_views(g, obs, _cfg(zeta=zeta), weighting="fw")
    s = [sum(t) / 3 for t in stats]
    gc = [math.exp(-zeta * t) for t in taus]
    w = np.array([s[i] * gc[i] for i in range(3)])
    w /= w.sum()
    assert np.allclose([v.weight for v in agg.views], w)
    pts = np.array([[0.1 * i + (uvs[i][0] - 32) * 2 / 50, (uvs[i][1] - 24) * 2 / 50, 2.0] for i in range(3)])
    assert np.allclose(agg.point_world, w @ pts)
    # ablations on the same views
    for mode, raw in (
        ("p_av", [t[0] for t in stats]),
        ("p_lambda", [t[1] for t in stats]),
        ("p_max", [t[2] for t in stats]),
        ("s_conf", s),
        ("uniform", [1, 1, 1]),
    ):
        a = aggregate_views(g, obs, _cfg(zeta=zeta), weighting=mode)
        assert np.allclose([v.weight for v in a.views], np.array(raw) / np.sum(raw)), mode
    last = aggregate_views(g, obs, _cfg(), weighting="last")
    assert np.allclose(last.point_world, pts[2]) and [v.used for v in last.views] == [False, False, True]


def test_s_conf_and_g_conf_formulas() -> None:
    assert semantic_confidence(0.3, 0.6, 0.9) == pytest.approx(0.6)
    assert semantic_confidence(1.0, 0.0, 0.0, (0.5, 0.25, 0.25)) == pytest.approx(0.5)
    assert geometric_confidence(2.0, 0.5) == pytest.approx(math.exp(-1.0))
    assert geometric_confidence(float("nan"), 1.0) == 0.0


def test_view_selection_by_s_conf_and_min_views() -> None:
    g = _geometry(4)
    conf = [0.9, 0.3, 0.8, 0.5]
    obs = [ViewObservation(i, np.array([32.0, 24.0]), None, None, c, c, c) for i, c in enumerate(conf)]
    a = aggregate_views(g, obs, _cfg(min_s_conf=0.6, min_views=2))  # two views pass 0.6
    assert [v.used for v in a.views] == [True, False, True, False]
    b = aggregate_views(g, obs, _cfg(min_s_conf=0.6, min_views=3))  # too few pass: best three
    assert [v.used for v in b.views] == [True, False, True, True]
    c = aggregate_views(g, obs[:2], _cfg(min_s_conf=0.0, min_views=3))
    assert "fewer_than_min_views" in c.flags and all(v.used for v in c.views)


def test_box_only_predictions_fall_back_to_scores() -> None:
    g = _geometry(2)
    obs = [
        ViewObservation(0, np.array([32.0, 24.0]), None, 0.2),
        ViewObservation(1, np.array([32.0, 24.0]), None),
    ]
    a = aggregate_views(g, obs, _cfg(), track_score=0.6, weighting="s_conf")
    assert np.allclose([v.weight for v in a.views], [0.25, 0.75])


def test_invalid_views_are_skipped() -> None:
    g = _geometry(3)
    g.valid[1] = False
    obs = [ViewObservation(i, np.array([32.0, 24.0]), None) for i in range(3)] + [
        ViewObservation(0, np.array([500.0, 24.0]), None)
    ]
    a = aggregate_views(g, obs, _cfg())
    reasons = sorted(v.reason for v in a.views if not v.valid)
    assert reasons == ["lift pixel outside the image", "no valid pose"]
    none = aggregate_views(g, [ViewObservation(1, np.array([32.0, 24.0]), None)], _cfg())
    assert none.point_world is None and none.flags == ["no_valid_view"]


def test_anisotropic_mean_recovers_ray_intersection() -> None:
    # two cameras see the same point; both lifts have the wrong depth, but their rays cross at the truth
    X = np.array([0.3, 0.2, 3.0])
    c1, c2 = np.array([0.0, 0.0, 0.0]), np.array([2.0, 0.0, 0.0])
    r1, r2 = (X - c1) / np.linalg.norm(X - c1), (X - c2) / np.linalg.norm(X - c2)
    p1, p2 = X + 0.5 * r1, X - 0.4 * r2
    iso = weighted_mean_point(np.array([p1, p2]), np.array([1.0, 1.0]))
    assert np.allclose(iso, (p1 + p2) / 2)
    aniso = weighted_mean_point(np.array([p1, p2]), np.array([1.0, 1.0]), np.array([c1, c2]), 1e-9)
    assert np.allclose(aniso, X, atol=1e-6)


def test_densest_depth_window_ignores_background_and_small_occluder() -> None:
    rng = np.random.default_rng(0)
    obj = rng.uniform(2.0, 2.1, 500)
    background = rng.uniform(4.0, 6.0, 300)
    occluder = rng.uniform(1.0, 1.02, 100)
    lo, hi = densest_depth_window(np.concatenate([background, occluder, obj]), angular_size=0.1)
    assert lo == obj.min() and hi >= obj.max()
    d = np.concatenate([obj, background, occluder]).reshape(30, 30)
    g = ClipGeometry("c", "given", (30, 30), K[None], np.eye(4)[None], np.ones(1, bool), DenseDepth(d[None]))
    s = g.depth.sample(0, np.array([15.0, 15.0]), np.array([0.0, 0.0, 30.0, 30.0]), "cluster", 0.3, 0.1)
    assert 2.0 <= s.depth <= 2.1 and s.support >= 450


def test_weighted_median_and_outlier_rejection() -> None:
    from eagle_cli.vq3d.aggregation import weighted_median_point

    P = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [2.0, 2.0, 2.0], [10.0, 10.0, 10.0]])
    assert np.allclose(weighted_median_point(P, np.array([1.0, 1.0, 1.0, 1.0])), [1, 1, 1])
    assert np.allclose(weighted_median_point(P, np.array([0.1, 0.1, 0.1, 1.0])), [10, 10, 10])
    # three views agree at depth 2 m, one wrong detection lifts to 4 m: it is dropped before the mean
    g = _geometry(4)
    g.depth._depth[3] = 4.0
    obs = [ViewObservation(i, np.array([32.0, 24.0]), None) for i in range(4)]
    kept = aggregate_views(g, obs, _cfg(outlier_radius=0.5))
    assert [v.used for v in kept.views] == [True, True, True, False]
    assert np.allclose(kept.point_world, [0.1, 0.0, 2.0]) and "outlier_views_dropped:1" in kept.flags
    plain = aggregate_views(g, obs, _cfg(outlier_radius=0.0))
    assert np.allclose(plain.point_world, [0.15, 0.0, 2.5])
