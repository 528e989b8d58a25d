"""FHOG + colour backbone: orientation, splatting (brute force), normalisation range, colour."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from eagle_cli.config import BackboneConfig
from eagle_cli.model.backbones import build_backbone, frames_to_tensor
from eagle_cli.model.backbones.fhog import FHOGBackbone


def _ramp(theta_deg: float, size: int = 64) -> np.ndarray:
    """(size, size, 3) float32 grey ramp whose gradient points along theta (image x right, y down)."""
    t = math.radians(theta_deg)
    y, x = np.mgrid[0:size, 0:size].astype(np.float32)
    v = 0.2 + 0.004 * (x * math.cos(t) + y * math.sin(t))
    return np.repeat(v[..., None], 3, axis=2).astype(np.float32)


@pytest.mark.parametrize(("cell", "grid"), [(None, 112), (8, 56)])
def test_build_and_shape(cell, grid):
    cfg = BackboneConfig(name="fhog") if cell is None else BackboneConfig(name="fhog", fhog_cell=cell)
    bb = build_backbone(cfg)
    assert (bb.name, bb.stride, bb.channels) == ("fhog", 448 // grid, 42)
    out = bb(torch.rand(2, 3, 448, 448))
    assert out.shape == (2, 42, grid, grid)
    assert out.dtype == torch.float32


@pytest.mark.parametrize(
    ("theta", "sens_bin", "insens_bin"), [(60, 3, 3), (240, 12, 3), (0, 0, 0), (140, 7, 7)]
)
def test_orientation_bin_of_a_ramp(theta, sens_bin, insens_bin):
    bb = FHOGBackbone(BackboneConfig(fhog_color=False))
    feats = bb(torch.from_numpy(_ramp(theta)).permute(2, 0, 1)[None])[0].numpy()
    inner = feats[:, 2:-2, 2:-2].mean(axis=(1, 2))  # away from the border cells
    assert int(np.argmax(inner[:18])) == sens_bin
    assert int(np.argmax(inner[18:27])) == insens_bin


def _brute_force_cells(img: np.ndarray, cell: int, nbins: int) -> np.ndarray:
    """Direct loops over pixels: channel with max gradient, nearest of 2B directions, bilinear splat."""
    h, w, _ = img.shape
    pad = np.pad(img, ((1, 1), (1, 1), (0, 0)), mode="edge").astype(np.float64)
    hc, wc = h // cell, w // cell
    hist = np.zeros((2 * nbins, hc, wc))
    for i in range(h):
        for j in range(w):
            gx = pad[i + 1, j + 2] - pad[i + 1, j]
            gy = pad[i + 2, j + 1] - pad[i, j + 1]
            ch = int(np.argmax(gx * gx + gy * gy))
            m = math.hypot(gx[ch], gy[ch])
            if m == 0:
                continue
            ang = math.atan2(gy[ch], gx[ch]) % (2 * math.pi)
            k = int(round(ang / (math.pi / nbins))) % (2 * nbins)
            fy, fx = (i + 0.5) / cell - 0.5, (j + 0.5) / cell - 0.5
            for cy in (math.floor(fy), math.floor(fy) + 1):
                for cx in (math.floor(fx), math.floor(fx) + 1):
                    if 0 <= cy < hc and 0 <= cx < wc:
                        hist[k, cy, cx] += m * (1 - abs(fy - cy)) * (1 - abs(fx - cx))
    return hist


@pytest.mark.parametrize("cell", [4, 8])
def test_splatting_matches_brute_force(cell):
    rng = np.random.default_rng(0)
    img = rng.random((24, 32, 3)).astype(np.float32)
    bb = FHOGBackbone(BackboneConfig(fhog_cell=cell))
    fast = bb.orientation_cells(img)
    slow = _brute_force_cells(img, cell, 9)
    # the brute force differs only where a pixel's angle sits within float error of a bin boundary
    close = np.isclose(fast, slow, rtol=1e-4, atol=1e-4)
    assert close.mean() > 0.99
    np.testing.assert_allclose(fast.sum(), slow.sum(), rtol=1e-5)


def test_feature_ranges_and_truncation():
    bb = FHOGBackbone(BackboneConfig())
    rng = np.random.default_rng(1)
    frames = (rng.random((1, 64, 64, 3)) * 255).astype(np.uint8)
    f = bb(frames_to_tensor(frames))[0].numpy()
    assert f[:27].min() >= 0 and f[:27].max() <= 4 * 0.2 * 0.5 + 1e-6
    assert f[27:31].min() >= 0 and f[27:31].max() <= 18 * 0.2 * 0.2357 + 1e-5
    assert np.isfinite(f).all()


def test_flat_image_has_no_gradient_features():
    bb = FHOGBackbone(BackboneConfig())
    f = bb(torch.full((1, 3, 32, 32), 0.5))[0].numpy()
    assert np.abs(f[:31]).max() == 0.0


def test_colour_channels_of_pure_red():
    bb = FHOGBackbone(BackboneConfig())
    red = torch.zeros(1, 3, 32, 32)
    red[:, 0] = 1.0
    f = bb(red)[0].numpy()
    lab = f[31:34].mean(axis=(1, 2)) * np.array([100, 110, 110])
    # sRGB (1, 0, 0) is Lab (53.24, 80.09, 67.20) (CIE D65; OpenCV's float Lab agrees to ~0.5)
    np.testing.assert_allclose(lab, [53.24, 80.09, 67.20], atol=1.5)
    names = f[34:42].mean(axis=(1, 2))
    assert int(np.argmax(names)) == 3  # red
    np.testing.assert_allclose(f[34:42].sum(axis=0), 1.0, atol=1e-5)


def test_rejects_bad_shapes():
    bb = FHOGBackbone(BackboneConfig())
    with pytest.raises(ValueError):
        bb(torch.rand(1, 3, 30, 32))
    with pytest.raises(ValueError):
        bb(torch.rand(3, 32, 32))
