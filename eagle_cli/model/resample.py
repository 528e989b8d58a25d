"""Bilinear resampling of feature maps as banded matrix products.

The weights are those of `F.interpolate(mode="bilinear", align_corners=False)`, with or without its
`antialias` triangle filter, in closed form. Resampling is separable: a (B, C, H, W) map goes through
(w, W) weights along W, then (h, H) weights along H (the order PyTorch's kernel uses, so the two agree
to float32 rounding). Each output index reads only a few neighbouring inputs, so every pass runs as
products of small blocks of the band instead of one dense matrix: on one CPU thread about twice as fast
as PyTorch's antialiased kernel at the GLM's sizes (56 channels, 112 -> 42-101 cells;
bench/bench_resample.py). CPU tensors only, and no autograd (the products write into one output buffer):
the GLM falls back to F.interpolate otherwise.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import torch

# output indices per block: measured fastest for 28-112 outputs of 112 inputs on one thread
BLOCK = 16


def bilinear_weights(n_in: int, n_out: int, antialias: bool) -> np.ndarray:
    """(n_out, n_in) float32 row-stochastic weights of 1-D bilinear resampling, align_corners=False.

    Output cell i is centred at input coordinate c = s (i + 0.5), s = n_in / n_out, in pixel-edge units.
    - `antialias`: the triangle filter of half-width r = max(s, 1), w_j ~ max(0, 1 - |j + 0.5 - c| / r)
      over the inputs j with |j + 0.5 - c| < r, normalised to sum 1 (rows cut by the border renormalise);
      when enlarging (r = 1) that is bilinear interpolation again;
    - otherwise: plain bilinear at source index c - 0.5, clamped at 0, between its two neighbours.
    Evaluated in float32 arithmetic, as PyTorch's kernels evaluate them for float32 maps: in float64 the
    weights would differ from theirs by up to 1e-5 relative, and so would every resampled value.
    """
    if n_in < 1 or n_out < 1:
        raise ValueError(f"bilinear_weights: sizes must be >= 1, got n_in={n_in}, n_out={n_out}")
    f = np.float32
    s = f(n_in) / f(n_out)
    w = np.zeros((n_out, n_in), dtype=f)
    for i in range(n_out):
        c = s * f(i + 0.5)
        if antialias:
            r = max(s, f(1.0))
            lo = max(int(c - r + f(0.5)), 0)
            hi = min(int(c + r + f(0.5)), n_in)
            inv = f(1.0) / r if s >= 1.0 else f(1.0)
            d = (np.arange(lo, hi).astype(f) - c + f(0.5)) * inv
            row = np.maximum(f(0.0), f(1.0) - np.abs(d))
            total = f(0.0)
            for v in row:  # the kernel's running sum, in order
                total = f(total + v)
            w[i, lo:hi] = row / total if total != 0 else row
        else:
            # s (i + 0.5) - 0.5 rounded once, as the kernel's fused multiply-add does
            src = max(f(float(s) * (i + 0.5) - 0.5), f(0.0))
            i0 = min(int(src), n_in - 1)
            i1 = min(i0 + 1, n_in - 1)
            lam = f(src - f(i0))
            w[i, i0] += f(1.0) - lam
            w[i, i1] += lam
    return w


@lru_cache(maxsize=256)
def _bands(n_in: int, n_out: int, antialias: bool) -> tuple[tuple[int, int, torch.Tensor], ...]:
    """Per block of BLOCK outputs: (first input, end input, (inputs, outputs) float32 weights)."""
    w = bilinear_weights(n_in, n_out, antialias).T  # (n_in, n_out)
    out = []
    for j0 in range(0, n_out, BLOCK):
        cols = w[:, j0 : j0 + BLOCK]
        rows = np.flatnonzero((cols != 0).any(axis=1))
        lo, hi = int(rows[0]), int(rows[-1]) + 1
        out.append((lo, hi, torch.from_numpy(np.ascontiguousarray(cols[lo:hi]))))
    return tuple(out)


def _pass_to_rows(z: torch.Tensor, n_out: int, antialias: bool) -> torch.Tensor:
    """(N, n_in) -> (n_out, N): z resampled along its last axis, written transposed, so that each block of
    outputs is a contiguous run of rows (no concatenation) and the next pass reads it as (.., n_in)."""
    out = torch.empty((n_out, z.shape[0]), dtype=z.dtype)
    j0 = 0
    for lo, hi, wb in _bands(z.shape[1], n_out, antialias):
        j1 = j0 + wb.shape[1]
        torch.matmul(wb.T.to(z.dtype), z[:, lo:hi].T, out=out[j0:j1])
        j0 = j1
    return out


def resample_bilinear_hwc(x: torch.Tensor, size: tuple[int, int], antialias: bool) -> torch.Tensor:
    """(B, C, H, W) float on the CPU -> (B, h, w, C), size = (h, w): `resample_bilinear` with the channels
    last (the layout its two passes leave; a view, contiguous for B = 1). No autograd (`out=` products)."""
    if x.ndim != 4:
        raise ValueError(f"resample_bilinear: expected (B, C, H, W), got {tuple(x.shape)}")
    b, c, hi, wi = x.shape
    h, w = int(size[0]), int(size[1])
    y = _pass_to_rows(x.reshape(b * c * hi, wi), w, antialias)  # (w, B C H): along W first, as PyTorch
    o = _pass_to_rows(y.view(w * b * c, hi), h, antialias)  # (h, w B C)
    return o.view(h, w, b, c).permute(2, 0, 1, 3)


def resample_bilinear(x: torch.Tensor, size: tuple[int, int], antialias: bool) -> torch.Tensor:
    """(B, C, H, W) float on the CPU -> (B, C, h, w), size = (h, w): bilinear, align_corners=False,
    antialiased when shrinking if `antialias`; the values of F.interpolate(x, size, mode="bilinear",
    align_corners=False, antialias=antialias) to float32 rounding (a few 1e-7 relative)."""
    return resample_bilinear_hwc(x, size, antialias).permute(0, 3, 1, 2).contiguous()
