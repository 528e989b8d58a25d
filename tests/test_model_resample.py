"""Banded bilinear resampling (eagle_cli/model/resample.py) against hand-worked weights and PyTorch."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from eagle_cli.model.resample import bilinear_weights, resample_bilinear, resample_bilinear_hwc


def _torch_weights(n_in: int, n_out: int, antialias: bool) -> np.ndarray:
    """(n_out, n_in): F.interpolate applied to each basis vector along W."""
    eye = torch.eye(n_in)[None, None]
    out = F.interpolate(eye, size=(n_in, n_out), mode="bilinear", align_corners=False, antialias=antialias)
    return out[0, 0].T.numpy()


def test_antialiased_weights_hand_worked_halving() -> None:
    # 4 -> 2: s = 2, centres at 1 and 3, triangle of half-width 2; output 0 covers inputs 0-2 at distances
    # 0.5, 0.5, 1.5 -> 0.75, 0.75, 0.25 -> / 1.75 = 3/7, 3/7, 1/7, output 1 the mirror image
    w = bilinear_weights(4, 2, antialias=True)
    want = np.array([[3, 3, 1, 0], [0, 1, 3, 3]]) / 7
    np.testing.assert_allclose(w, want, atol=1e-7)


def test_plain_bilinear_weights_hand_worked_doubling() -> None:
    # 2 -> 4: s = 0.5, source index s (i + 0.5) - 0.5 = -0.25 (clamped to 0), 0.25, 0.75, 1.25 (last input)
    w = bilinear_weights(2, 4, antialias=False)
    want = np.array([[1, 0], [0.75, 0.25], [0.25, 0.75], [0, 1]])
    np.testing.assert_allclose(w, want, atol=1e-7)


@pytest.mark.parametrize("antialias", [True, False])
def test_weights_are_pytorchs_and_row_stochastic(antialias: bool) -> None:
    for n_in in (1, 2, 5, 17, 56, 112):
        for n_out in (1, 2, 3, 7, 16, 28, 45, 101, 112, 149, 224):
            w = bilinear_weights(n_in, n_out, antialias)
            assert w.shape == (n_out, n_in) and (w >= 0).all()
            np.testing.assert_allclose(w.sum(1), 1.0, atol=1e-6)
            np.testing.assert_allclose(w, _torch_weights(n_in, n_out, antialias), atol=1e-7)


def test_weights_reject_empty_sides() -> None:
    with pytest.raises(ValueError, match="n_out=0"):
        bilinear_weights(4, 0, antialias=True)


@pytest.mark.parametrize("antialias", [True, False])
def test_resampling_matches_f_interpolate(antialias: bool) -> None:
    x = torch.randn(2, 3, 37, 23, generator=torch.Generator().manual_seed(3))
    for size in [(9, 6), (18, 12), (30, 20), (37, 23), (37, 10), (50, 31), (74, 46)]:
        ref = F.interpolate(x, size=size, mode="bilinear", align_corners=False, antialias=antialias)
        got = resample_bilinear(x, size, antialias)
        assert got.shape == ref.shape and got.is_contiguous()
        assert float((got - ref).abs().max()) <= 1e-6 * float(ref.abs().max())
        hwc = resample_bilinear_hwc(x, size, antialias)
        assert hwc.shape == (2, *size, 3) and torch.equal(hwc.permute(0, 3, 1, 2), got)


def test_resampling_a_constant_map_keeps_it_and_a_ramp_stays_linear_inside() -> None:
    # row-stochastic weights keep constants. Halving, each output centre c = 2 j + 1 (pixel-edge units)
    # sees inputs at c +- 0.5 and c +- 1.5 with mirror-image weights, so away from the border a linear
    # ramp (value k at input k) gives exactly the ramp at the centre's index c - 0.5 = 2 j + 0.5
    const = torch.full((1, 2, 40, 40), 2.5)
    got = resample_bilinear(const, (13, 17), True)
    assert torch.allclose(got, torch.full((1, 2, 13, 17), 2.5), atol=1e-6)
    ramp = torch.arange(40, dtype=torch.float32).expand(1, 1, 40, 40).contiguous()
    out = resample_bilinear(ramp, (40, 20), True)[0, 0, 0].numpy()
    np.testing.assert_allclose(out[1:19], 2 * np.arange(1, 19) + 0.5, atol=1e-5)
    assert out[0] != 0.5  # the border output's window is cut (inputs 0-2), so it renormalises off the ramp


def test_glm_response_on_the_channels_last_path_equals_the_generic_one(monkeypatch) -> None:
    """The GLM's raw maps at every scale: the banded channels-last path against F.interpolate, then the
    norm, then the correlation (the path taken on a GPU or under autograd)."""
    import eagle_cli.model.memories.glm as glm_mod
    from eagle_cli.config import GLMConfig

    g = torch.Generator().manual_seed(12)
    x = F.avg_pool2d(torch.randn(2, 7, 44, 36, generator=g).relu(), 3, 1, 1)
    for factor in (0.3, 0.55, 0.9):
        glm = glm_mod.LocalisationModel(GLMConfig(scales=(0.75, 1.0, 1.33)), stride=4)
        glm.c = torch.randn(1, 7, 4, 4, generator=g)
        glm.query_factor, glm.query_size, glm.h_ref = factor, 4.0 / factor, 1.0
        fast = glm.respond(x)
        with monkeypatch.context() as m:
            m.setattr(glm_mod, "banded_resample_applies", lambda feat, f: False)
            ref = glm.respond(x)
        scale = float(ref.raw.abs().max())
        assert float((fast.raw - ref.raw).abs().max()) <= 1e-5 * scale
        assert torch.equal(fast.scale, ref.scale)
        assert torch.allclose(fast.raw_peak, ref.raw_peak, rtol=1e-5)
