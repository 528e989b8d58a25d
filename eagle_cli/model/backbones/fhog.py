"""FHOG + colour: the weight-free dense descriptor (the classic DCF feature).

Felzenszwalb et al. (PAMI 2010, "Object detection with discriminatively trained part-based models"):
1. per pixel, centred gradients [-1, 0, 1] in x and y for each RGB channel; keep the channel with the
   largest magnitude;
2. contrast-sensitive orientation, hard-assigned to one of 2*B bins over [0, 2 pi) (B = 9);
3. magnitude-weighted histograms per cell of side `cell` (8), each pixel spread bilinearly over the
   four nearest cell centres (x: a weighted bincount into columns; y: a 3-tap row combination);
4. cell energy N = ||contrast-insensitive histogram||^2 (sensitive bins k and k+B summed); four
   normalisers per cell from the 2x2 cell blocks around it, n_d = (sum of N over block d)^(-1/2);
5. features: 2B contrast-sensitive + B insensitive channels = 0.5 * sum_d min(h * n_d, 0.2), and 4
   texture channels = 0.2357 * sum_bins min(h_sensitive * n_d, 0.2) (one per normaliser).
Total 3B + 4 = 31 channels for B = 9; values lie in [0, 0.4] (texture in [0, ~0.85]).
Colour (optional, 11 channels): per-cell means of CIE Lab (L/100, a/110, b/110) and of 8 soft
"colour name" memberships (softmax over distances to 8 Lab prototypes: black, grey, white, red,
yellow, green, blue, brown; read from a 32^3 RGB lookup table), so colour and gradient channels
share a [0, 1]-ish range.
Output (B, C, S/cell, S/cell), C = 31 (+ 11 with colour). Per-pixel work is OpenCV/numpy (fast on
one core); the block normalisation is batched torch.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from eagle_cli.config import BackboneConfig

# Lab prototypes (L, a, b) of 8 basic colour terms (approximate sRGB focal colours converted to Lab).
_PROTOTYPES = np.array(
    [
        [0.0, 0.0, 0.0],  # black
        [53.6, 0.0, 0.0],  # grey
        [100.0, 0.0, 0.0],  # white
        [53.2, 80.1, 67.2],  # red
        [97.1, -21.6, 94.5],  # yellow
        [46.2, -51.7, 49.9],  # green
        [32.3, 79.2, -107.9],  # blue
        [37.5, 26.4, 40.9],  # brown
    ],
    dtype=np.float32,
)
_LAB_SCALE = np.array([1 / 100, 1 / 110, 1 / 110], dtype=np.float32)
_NAME_TEMPERATURE = 20.0  # Lab distance scale of the soft membership


class FHOGBackbone:
    """api.Backbone: (B, 3, S, S) RGB in [0, 1] -> (B, 31 [+11], S/cell, S/cell)."""

    def __init__(self, cfg: BackboneConfig) -> None:
        self.cell = int(cfg.fhog_cell)
        self.bins = int(cfg.fhog_bins)
        self.trunc = float(cfg.fhog_truncation)
        self.color = bool(cfg.fhog_color)
        self.color_weight = float(cfg.fhog_color_weight)
        self.name = "fhog"
        self.stride = self.cell
        self.channels = 3 * self.bins + 4 + (11 if self.color else 0)
        self.device = torch.device(cfg.device)
        self._tables: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}

    def _splat_tables(self, h: int, w: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Bilinear splatting tables for an h x w frame, cached per size.

        Pixel centre (j + 0.5) sits at cell coordinate (j + 0.5) / cell - 0.5 and splits between its two
        nearest cell centres with weights 1 - distance (the padded grid has one extra cell per side).
        Returns x indexes (2, W) into the padded columns, x weights (2, W), and y weights (cell, 3): the
        weight a row at offset r inside its cell gives to the cells above, at, and below it.
        """
        key = (h, w)
        if key not in self._tables:
            c = self.cell
            f = (np.arange(w, dtype=np.float64) + 0.5) / c - 0.5
            x0 = np.floor(f)
            wx = f - x0
            x_idx = np.stack([x0 + 1, x0 + 2]).astype(np.int64)  # +1: padded grid
            x_wts = np.stack([1 - wx, wx]).astype(np.float32)
            r = np.arange(c, dtype=np.float64)
            fy = (r + 0.5) / c - 0.5  # offset of the row centre from its own cell centre, in cells
            y_wts = np.stack([np.clip(-fy, 0, 1), 1 - np.abs(fy), np.clip(fy, 0, 1)], axis=1)
            self._tables[key] = (x_idx, x_wts, y_wts.astype(np.float32))
        return self._tables[key]

    def _bin_offsets(self, stride: int) -> np.ndarray:
        """(256,) int64 lookup: uint8 bin -> bin * stride (bin 2B wraps to 0)."""
        return (np.arange(256, dtype=np.int64) % (2 * self.bins)) * stride

    def orientation_cells(self, img: np.ndarray) -> np.ndarray:
        """(H, W, 3) float32 RGB in [0, 1] -> (2B, H/cell, W/cell) bilinearly splatted gradient histograms."""
        h, w = img.shape[:2]
        c = self.cell
        hc, wc = h // c, w // c
        nb = 2 * self.bins
        best = None
        # Per pixel, the colour channel with the largest gradient (in-place selection on contiguous planes).
        for plane in cv2.split(img):
            gx = cv2.Sobel(plane, cv2.CV_32F, 1, 0, ksize=1, borderType=cv2.BORDER_REPLICATE)
            gy = cv2.Sobel(plane, cv2.CV_32F, 0, 1, ksize=1, borderType=cv2.BORDER_REPLICATE)
            # numpy, not cv2.magnitude: with torch loaded, cv2.magnitude gave last-bit different
            # results from run to run on the same frame, and the thresholds downstream amplify that
            m2 = np.sqrt(gx * gx + gy * gy)
            if best is None:
                best = [gx, gy, m2]
            else:
                pick = cv2.compare(m2, best[2], cv2.CMP_GT)  # uint8 mask; numpy masked copies are slow
                best = [cv2.copyTo(src, pick, dst) for dst, src in zip(best, (gx, gy, m2), strict=True)]
        bgx, bgy, mag = best  # type: ignore[misc]
        ang = cv2.phase(bgx, bgy)  # [0, 2 pi)
        # Hard orientation: the nearest of the 2B directions (= Felzenszwalb's largest dot product).
        bins = cv2.convertScaleAbs(ang, alpha=self.bins / math.pi)  # uint8, rounded to nearest: 0..2B
        x_idx, x_wts, y_wts = self._splat_tables(h, w)
        gw = wc + 2
        # Pass 1 (x): scatter magnitudes into (row, bin, padded column) with the two x weights.
        row_base = (np.arange(h, dtype=np.int64) * (nb * gw))[:, None]
        base = np.take(self._bin_offsets(gw), bins) + row_base  # (H, W)
        flat = (base[None] + x_idx[:, None, :]).ravel()
        weights = (mag[None] * x_wts[:, None, :]).ravel()
        rows = np.bincount(flat, weights=weights, minlength=h * nb * gw).reshape(hc, c, nb * gw)
        # Pass 2 (y): each row gives weights to the cell above / at / below its own.
        part = np.matmul(y_wts.T.astype(np.float64)[None], rows)  # (hc, 3, nb * gw)
        cells = part[:, 1].copy()
        cells[1:] += part[:-1, 2]
        cells[:-1] += part[1:, 0]
        cells = cells.reshape(hc, nb, gw)[:, :, 1:-1]
        return np.ascontiguousarray(cells.transpose(1, 0, 2), dtype=np.float32)

    @torch.no_grad()
    def __call__(self, images: torch.Tensor) -> torch.Tensor:
        if images.ndim != 4 or images.shape[1] != 3:
            raise ValueError(f"expected (B, 3, S, S) images, got {tuple(images.shape)}")
        b, _, h, w = images.shape
        if h % self.cell or w % self.cell:
            raise ValueError(f"image side {h}x{w} is not a multiple of the cell size {self.cell}")
        arr = images.detach().to("cpu", torch.float32).permute(0, 2, 3, 1).contiguous().numpy()
        cells = torch.from_numpy(np.stack([self.orientation_cells(a) for a in arr]))
        feats = self._normalise(cells)
        if self.color:
            colour = torch.from_numpy(np.stack([self._colour(a) for a in arr]))
            feats = torch.cat([feats, self.color_weight * colour], dim=1)
        return feats.to(self.device)

    def _normalise(self, cells: torch.Tensor) -> torch.Tensor:
        """(B, 2B, hc, wc) histograms -> (B, 3B + 4, hc, wc) truncated block-normalised FHOG features."""
        sens = cells
        insens = cells[:, : self.bins] + cells[:, self.bins :]
        energy = (insens * insens).sum(dim=1, keepdim=True)  # (B, 1, hc, wc)
        ep = F.pad(energy, (1, 1, 1, 1), mode="replicate")
        # 2x2 block sums; block (i, j) covers cells (i..i+1, j..j+1) of the padded grid.
        blocks = ep[:, :, :-1, :-1] + ep[:, :, 1:, :-1] + ep[:, :, :-1, 1:] + ep[:, :, 1:, 1:]
        eps = 1e-4
        hc, wc = energy.shape[-2:]
        norms = [
            1.0 / torch.sqrt(blocks[:, :, dy : dy + hc, dx : dx + wc] + eps) for dy in (0, 1) for dx in (0, 1)
        ]
        t = self.trunc
        f_sens = sum(torch.clamp(sens * n, max=t) for n in norms) * 0.5
        f_ins = sum(torch.clamp(insens * n, max=t) for n in norms) * 0.5
        texture = torch.cat(
            [torch.clamp(sens * n, max=t).sum(dim=1, keepdim=True) * 0.2357 for n in norms], 1
        )
        return torch.cat([f_sens, f_ins, texture], dim=1)

    def _colour(self, img: np.ndarray) -> np.ndarray:
        """(H, W, 3) float32 RGB -> (11, H/cell, W/cell): Lab means and soft colour-name memberships.

        Colour is smooth, so it is computed on a 4-samples-per-cell (area) downscale, through a
        32x32x32 RGB lookup table (32 levels per channel) of the 11 per-pixel values.
        """
        h, w = img.shape[:2]
        c = self.cell
        hc, wc = h // c, w // c
        small = cv2.resize(img, (2 * wc, 2 * hc), interpolation=cv2.INTER_AREA)
        q = np.clip(small * 31.0 + 0.5, 0, 31).astype(np.int32)  # nearest of 32 levels k / 31
        idx = (q[..., 0] << 10) | (q[..., 1] << 5) | q[..., 2]
        per_px = np.take(_colour_table(), idx, axis=0)  # (2hc, 2wc, 11)
        cells = cv2.resize(per_px, (wc, hc), interpolation=cv2.INTER_AREA)  # exact 2x2 means
        return np.ascontiguousarray(cells.transpose(2, 0, 1), dtype=np.float32)


_TABLE: list[np.ndarray] = []


def _colour_table() -> np.ndarray:
    """(32768, 11) float32 per RGB level triple (k / 31): scaled Lab (3), colour-name memberships (8)."""
    if not _TABLE:
        v = np.arange(32, dtype=np.float32) / 31.0
        rgb = np.stack(np.meshgrid(v, v, v, indexing="ij"), axis=-1).reshape(-1, 1, 3)  # r-major
        lab = cv2.cvtColor(rgb, cv2.COLOR_RGB2Lab).reshape(-1, 3)  # float input: L 0..100, a/b ~ +-110
        d2 = ((lab[:, None, :] - _PROTOTYPES[None]) ** 2).sum(-1)
        logits = -d2 / np.float32(2 * _NAME_TEMPERATURE**2)
        logits -= logits.max(axis=1, keepdims=True)
        names = np.exp(logits)
        names /= names.sum(axis=1, keepdims=True)
        _TABLE.append(np.concatenate([lab * _LAB_SCALE, names], axis=1).astype(np.float32))
    return _TABLE[0]
