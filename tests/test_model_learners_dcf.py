"""The GLM's DCF recovers a planted filter, and the GLM localises a planted target."""

from __future__ import annotations

import numpy as np
import torch

from eagle_cli.config import GLMConfig
from eagle_cli.model.learners.filters import apply_filter
from eagle_cli.model.learners.residuals import GLMResidual
from eagle_cli.model.learners.steepest_descent import steepest_descent
from eagle_cli.model.memories.glm import LocalisationModel

DT = torch.float64


def test_dcf_recovers_planted_filter_in_the_regression_regime() -> None:
    """Labels made by a planted filter (S = 1: pure regression, tiny lambda) -> the filter comes back."""
    g = torch.Generator().manual_seed(0)
    feats = torch.randn(4, 6, 16, 16, generator=g, dtype=DT)
    c_true = torch.randn(1, 6, 4, 4, generator=g, dtype=DT)
    labels = apply_filter(feats, c_true)
    ones = torch.ones_like(labels)
    module = GLMResidual(feats, labels, ones, ones, reg_lambda=1e-4, filter_size=4)
    res = steepest_descent(module, torch.zeros_like(c_true), 150)
    err = float((res.x - c_true).norm() / c_true.norm())
    assert err < 1e-3


def test_dcf_recovers_planted_filter_with_hinge_background() -> None:
    """Regression (S = 1) where the planted filter scores > 0, hinge (S = 0, G = 0) elsewhere: the
    planted filter's residual is 0 everywhere, so it minimises the loss up to the tiny ridge, and
    the descent must come back to it although half the cells only see the hinge."""
    g = torch.Generator().manual_seed(1)
    feats = torch.randn(6, 5, 14, 14, generator=g, dtype=DT)
    c_true = torch.randn(1, 5, 4, 4, generator=g, dtype=DT)
    h = apply_filter(feats, c_true)
    fg = (h > 0).to(DT)
    labels = h * fg
    module = GLMResidual(feats, labels, fg, torch.ones_like(fg), reg_lambda=1e-4, filter_size=4)
    assert float(module.residual(c_true).abs().max()) == 0.0
    res = steepest_descent(module, torch.zeros_like(c_true), 300)
    cos = float((res.x * c_true).sum() / (res.x.norm() * c_true.norm()))
    assert cos > 0.99


def _plant(frame: np.ndarray, patch: np.ndarray, x: int, y: int) -> None:
    frame[:, y : y + patch.shape[1], x : x + patch.shape[2]] = patch


def test_glm_localises_planted_target_in_new_frames() -> None:
    """A random-feature 'object' planted in random-feature frames: after learning from one frame the
    GLM's response peaks at the object's new location in other frames."""
    rng = np.random.default_rng(2)
    c, n, size = 8, 40, 6  # target 6x6 cells in a 40x40 map
    patch = rng.normal(size=(c, size, size)).astype(np.float32)
    cfg = GLMConfig(target_cells=4.0, scales=(1.0,), n_init=10, sample_cells=28)
    stride = 8
    glm = LocalisationModel(cfg, stride)
    train = rng.normal(size=(c, n, n)).astype(np.float32)
    _plant(train, patch, 10, 20)
    mask = np.zeros((n * stride, n * stride), np.float32)
    mask[20 * stride : 26 * stride, 10 * stride : 16 * stride] = 1
    sample = glm.make_sample(torch.from_numpy(train), mask, static=True)
    assert sample is not None
    glm.set_query([sample], query_size_cells=6.0)
    hits = 0
    for _ in range(5):
        test = rng.normal(size=(c, n, n)).astype(np.float32)
        x, y = rng.integers(2, n - size - 2, size=2)
        _plant(test, patch, int(x), int(y))
        resp = glm.respond(torch.from_numpy(test)[None])
        iy, ix = np.unravel_index(int(torch.argmax(resp.score[0])), resp.score.shape[-2:])
        cx, cy = x + size / 2, y + size / 2  # object centre in cells
        hits += abs(ix + 0.5 - cx) <= 1.5 and abs(iy + 0.5 - cy) <= 1.5
    assert hits == 5


def test_one_filter_correlation_by_taps_matches_a_brute_force_sum() -> None:
    # out[n, 0, y, x] = sum_{c, i, j} w[0, c, i, j] * pad(f)[n, c, y + i, x + j], summed by hand in float64
    from eagle_cli.model.learners.filters import correlate_by_taps

    g = torch.Generator().manual_seed(3)
    for n, c, h, w, k, p in [(1, 5, 7, 9, 4, 2), (2, 3, 6, 6, 3, 1), (1, 4, 5, 8, 2, 0), (3, 2, 4, 4, 5, 2)]:
        f = torch.randn(n, c, h, w, generator=g)
        filt = torch.randn(1, c, k, k, generator=g)
        fp = torch.nn.functional.pad(f, (p, p, p, p)).double()
        ho, wo = h + 2 * p - k + 1, w + 2 * p - k + 1
        ref = torch.zeros(n, 1, ho, wo, dtype=torch.float64)
        for i in range(k):
            for j in range(k):
                tap = filt[0, :, i, j].double()[None, :, None, None]
                ref[:, 0] += (tap * fp[:, :, i:i + ho, j:j + wo]).sum(1)
        got = correlate_by_taps(f, filt, p)
        assert got.shape == (n, 1, ho, wo)
        assert torch.allclose(got.double(), ref, rtol=1e-5, atol=1e-5)
        assert torch.equal(apply_filter(f, filt, p), got)  # the GLM's one-filter path
    # gradients flow to both the features and the filter (the unrolled training steps need them)
    f = torch.randn(1, 3, 6, 6, requires_grad=True)
    filt = torch.randn(1, 3, 4, 4, requires_grad=True)
    correlate_by_taps(f, filt, 2).square().sum().backward()
    ref_f, ref_w = f.detach().clone().requires_grad_(), filt.detach().clone().requires_grad_()
    torch.nn.functional.conv2d(ref_f, ref_w, padding=2).square().sum().backward()
    assert torch.allclose(f.grad, ref_f.grad, atol=1e-4) and torch.allclose(filt.grad, ref_w.grad, atol=1e-4)


def test_tap_maps_then_shifted_sum_is_the_correlation() -> None:
    # against the same float64 hand sum, for one and for several filters (D > 1), odd and even k
    from eagle_cli.model.learners.filters import correlate_taps, tap_maps

    g = torch.Generator().manual_seed(5)
    for n, c, h, w, d, k, p in [(1, 5, 7, 9, 1, 4, 2), (2, 3, 6, 6, 2, 3, 1), (1, 4, 5, 8, 3, 2, 0)]:
        f = torch.randn(n, c, h, w, generator=g)
        filt = torch.randn(d, c, k, k, generator=g)
        fp = torch.nn.functional.pad(f, (p, p, p, p)).double()
        ho, wo = h + 2 * p - k + 1, w + 2 * p - k + 1
        ref = torch.zeros(n, d, ho, wo, dtype=torch.float64)
        for o in range(d):
            for i in range(k):
                for j in range(k):
                    tap = filt[o, :, i, j].double()[None, :, None, None]
                    ref[:, o] += (tap * fp[:, :, i:i + ho, j:j + wo]).sum(1)
        taps = tap_maps(f, filt)
        assert taps.shape == (n, d * k * k, h, w)
        assert torch.allclose(correlate_taps(taps, k, p).double(), ref, rtol=1e-5, atol=1e-5)


def _glm_with_filter(mode: str, c: int, factor: float) -> LocalisationModel:
    glm = LocalisationModel(GLMConfig(scales=(0.75, 1.0, 1.33), response_norm=mode), stride=4)
    glm.c = torch.randn(1, c, 4, 4, generator=torch.Generator().manual_seed(11))
    glm.query_factor, glm.query_size, glm.h_ref = factor, 4.0 / factor, 1.0
    return glm


def test_glm_taps_response_is_the_resampled_correlation_with_the_taps_norm_kept() -> None:
    """response_norm=taps: at each scale the raw map is conv2d of the resampled features (no norm) times
    rms(taps) / rms(resampled taps), the taps being conv2d's per-tap channel sums; computed here with
    conv2d and F.interpolate, and compared on the native grid through the features mode, which differs
    from it only by that scalar over its own rms ratio."""
    import torch.nn.functional as F

    from eagle_cli.model.memories.glm import rms_cell_norm

    g = torch.Generator().manual_seed(7)
    x = F.avg_pool2d(torch.randn(2, 6, 30, 26, generator=g).relu(), 3, 1, 1)
    for factor in (0.5, 1.6):
        feat_mode = _glm_with_filter("features", 6, factor)
        taps_mode = _glm_with_filter("taps", 6, factor)
        a, b = feat_mode.respond(x), taps_mode.respond(x)
        # the same scale grid; per frame and scale the two responses differ by one positive scalar
        c = taps_mode.c
        taps = torch.stack([F.conv2d(x, c[:, :, i:i + 1, j:j + 1]) for i in range(4) for j in range(4)], 1)
        taps = taps[:, :, 0]
        ratios = []
        for rho in (0.75, 1.0, 1.33):
            fac = min(factor * rho, max(2.0, factor))
            size = (max(4, round(30 * fac)), max(4, round(26 * fac)))
            xr = F.interpolate(x, size=size, mode="bilinear", align_corners=False, antialias=fac < 1)
            tr = F.interpolate(taps, size=size, mode="bilinear", align_corners=False, antialias=fac < 1)
            k_feat = rms_cell_norm(x) / rms_cell_norm(xr)
            k_taps = rms_cell_norm(taps) / rms_cell_norm(tr)
            peak = F.conv2d(xr, c, padding=2).flatten(1).max(1).values
            ratios.append((k_feat * peak, k_taps * peak))
        want_a = torch.stack([r[0] for r in ratios], 1).max(1).values
        want_b = torch.stack([r[1] for r in ratios], 1).max(1).values
        assert torch.allclose(a.raw_peak, want_a, rtol=1e-4)
        assert torch.allclose(b.raw_peak, want_b, rtol=1e-4)
        assert not torch.allclose(a.raw_peak, b.raw_peak, rtol=1e-4)  # the norms do differ


def test_glm_taps_mode_equals_features_mode_without_resampling() -> None:
    # at factor 1 nothing is resampled, so neither norm applies: the two modes give the same maps
    x = torch.randn(1, 5, 20, 20, generator=torch.Generator().manual_seed(9))
    a = _glm_with_filter("features", 5, 1.0).respond(x, scales=(1.0,))
    b = _glm_with_filter("taps", 5, 1.0).respond(x, scales=(1.0,))
    assert torch.allclose(a.raw, b.raw, rtol=1e-5, atol=1e-6) and torch.equal(a.scale, b.scale)
