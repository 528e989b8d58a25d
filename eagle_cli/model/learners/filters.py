"""Low-level filter ops shared by the AMM target model and the GLM correlation filter.

Conventions: features are (N, C, H, W) float tensors on a grid of feature cells; a filter is
(D, C, k, k). Cell j of a feature map covers the continuous interval [j, j + 1) (pixel-corner
convention in cell units). With zero padding p, output index i of `apply_filter` is the filter
window whose centre lies at continuous cell coordinate ``i + filter_output_offset(k, p)``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def default_padding(kernel_size: int) -> int:
    """'Same'-style padding k // 2 (odd k: same size; even k: one more output cell per axis, as DiMP)."""
    return kernel_size // 2


def filter_output_offset(kernel_size: int, padding: int) -> float:
    """Continuous input cell coordinate of output index 0 (k = 3, p = 1 -> 0.5: cell centres)."""
    return kernel_size / 2.0 - padding


def apply_filter(feat: torch.Tensor, filt: torch.Tensor, padding: int | None = None) -> torch.Tensor:
    """Correlate features with a filter: (N, C, H, W) x (D, C, k, k) -> (N, D, H+2p-k+1, W+2p-k+1)."""
    p = default_padding(filt.shape[-1]) if padding is None else padding
    if filt.shape[0] == 1:
        return correlate_by_taps(feat, filt, p)
    return F.conv2d(feat, filt, padding=p)


def correlate_by_taps(feat: torch.Tensor, filt: torch.Tensor, padding: int) -> torch.Tensor:
    """`F.conv2d(feat, filt, padding=padding)` as one matrix product over the channels, (D k k, C) x
    (C, H' W') for the zero-padded map, and a shifted sum of its k x k tap maps. The same correlation up
    to float rounding (about 1e-6 relative), and 4-5x faster on a CPU for one output channel (the GLM's
    filter), which the convolution kernels handle poorly; (N, C, H, W) x (D, C, k, k) -> (N, D, Ho, Wo)."""
    n, c = feat.shape[:2]
    d, _, kh, kw = filt.shape
    xp = F.pad(feat, (padding,) * 4) if padding else feat
    hp, wp = xp.shape[-2:]
    ho, wo = hp - kh + 1, wp - kw + 1
    taps = torch.matmul(filt.permute(0, 2, 3, 1).reshape(d * kh * kw, c), xp.reshape(n, c, hp * wp))
    taps = taps.view(n, d, kh, kw, hp, wp)
    out = taps[:, :, 0, 0, :ho, :wo].clone()
    for i in range(kh):
        for j in range(kw):
            if i or j:
                out = out + taps[:, :, i, j, i : i + ho, j : j + wo]
    return out


def apply_feat_transpose(
    feat: torch.Tensor, activation: torch.Tensor, kernel_size: int, padding: int | None = None
) -> torch.Tensor:
    """Adjoint of `apply_filter` in the filter: sum_n F_n *^T a_n.

    feat (N, C, H, W), activation (N, D, Ho, Wo) -> (D, C, k, k), i.e. J^T a for the linear map
    filt -> apply_filter(feat, filt). Summed over the batch.
    """
    p = default_padding(kernel_size) if padding is None else padding
    d = activation.shape[1]
    c = feat.shape[1]
    return torch.nn.grad.conv2d_weight(feat, (d, c, kernel_size, kernel_size), activation, padding=p)
