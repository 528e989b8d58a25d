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
    """`F.conv2d(feat, filt, padding=padding)` as one matrix product over the channels (`tap_maps`) and a
    shifted sum of the k x k tap maps (`correlate_taps`). The same correlation up to float rounding (about
    1e-6 relative), and 4-5x faster on a CPU for one output channel (the GLM's filter, the AMM's read-out
    channel), which the convolution kernels handle poorly; (N, C, H, W) x (D, C, kh, kw) -> (N, D, Ho, Wo).
    The zero padding goes on the D kh kw tap maps, not the C channels: the taps of zeros are zeros."""
    return correlate_taps(tap_maps(feat, filt), tuple(filt.shape[-2:]), padding)


def tap_maps(feat: torch.Tensor, filt: torch.Tensor) -> torch.Tensor:
    """(N, C, H, W) x (D, C, kh, kw) -> (N, D kh kw, H, W): the map of each filter tap summed over the
    channels, one matrix product. The channel sum commutes with any spatial linear map, so the taps of a
    resampled map are the resampled taps."""
    n, c, h, w = feat.shape
    d, _, kh, kw = filt.shape
    taps = torch.matmul(filt.permute(0, 2, 3, 1).reshape(d * kh * kw, c), feat.reshape(n, c, h * w))
    return taps.view(n, d * kh * kw, h, w)


def tap_maps_channels_last(feat: torch.Tensor, filt: torch.Tensor) -> torch.Tensor:
    """(N, H, W, C) channels-last features x (D, C, kh, kw) -> (N, D kh kw, H, W): `tap_maps` of the same
    features, as one product that reads each cell's channels contiguously."""
    n, h, w, c = feat.shape
    d, _, kh, kw = filt.shape
    taps = torch.matmul(feat.reshape(n, h * w, c), filt.permute(1, 0, 2, 3).reshape(c, d * kh * kw))
    return taps.transpose(1, 2).reshape(n, d * kh * kw, h, w)


def correlate_taps(taps: torch.Tensor, kernel: int | tuple[int, int], padding: int) -> torch.Tensor:
    """(N, D kh kw, H, W) tap maps (`tap_maps`) -> (N, D, H+2p-kh+1, W+2p-kw+1): the zero-padded shifted
    sum, i.e. the correlation of the features the taps came from with the filter."""
    kh, kw = (kernel, kernel) if isinstance(kernel, int) else kernel
    n, dkk, h, w = taps.shape
    xp = F.pad(taps, (padding,) * 4) if padding else taps
    hp, wp = h + 2 * padding, w + 2 * padding
    xp = xp.view(n, dkk // (kh * kw), kh, kw, hp, wp)
    ho, wo = hp - kh + 1, wp - kw + 1
    out = xp[:, :, 0, 0, :ho, :wo].clone()
    for i in range(kh):
        for j in range(kw):
            if i or j:
                out = out + xp[:, :, i, j, i : i + ho, j : j + wo]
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
