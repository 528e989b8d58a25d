"""Procedural textures (uint8 RGB, row 0 = top of the face) for synthetic rooms and objects.

All generators take a seeded `np.random.Generator`, so a scene is a pure function of its seed.
"""

from __future__ import annotations

import cv2
import numpy as np

Color = tuple[int, int, int]


def random_color(
    rng: np.random.Generator,
    sat: tuple[float, float] = (0.3, 0.9),
    val: tuple[float, float] = (0.35, 0.95),
    hue: float | None = None,
) -> Color:
    """An RGB colour from HSV ranges (hue in [0, 1))."""
    h = rng.uniform(0.0, 1.0) if hue is None else hue % 1.0
    s = rng.uniform(*sat)
    v = rng.uniform(*val)
    return hsv_to_rgb(h, s, v)


def hsv_to_rgb(h: float, s: float, v: float) -> Color:
    hsv = np.array([[[h * 180.0, s * 255.0, v * 255.0]]], dtype=np.float32).clip(0, 255).astype(np.uint8)
    rgb = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0]
    return int(rgb[0]), int(rgb[1]), int(rgb[2])


def value_noise(rng: np.random.Generator, h: int, w: int, cells: int, octaves: int = 3) -> np.ndarray:
    """Smooth fractal noise in [0, 1], (h, w) float32: bicubic-upsampled random grids."""
    out = np.zeros((h, w), np.float32)
    amp, total = 1.0, 0.0
    for o in range(octaves):
        c = max(2, cells * (2**o))
        grid = rng.random((max(2, c * h // max(w, 1)) + 1, c + 1)).astype(np.float32)
        out += amp * cv2.resize(grid, (w, h), interpolation=cv2.INTER_CUBIC)
        total += amp
        amp *= 0.5
    out /= total
    lo, hi = float(out.min()), float(out.max())
    return (out - lo) / max(hi - lo, 1e-6)


def _tint(base: Color, shade: np.ndarray) -> np.ndarray:
    """(h, w) multiplicative shade around 1 -> (h, w, 3) uint8."""
    rgb = np.asarray(base, np.float32)[None, None, :] * shade[..., None]
    return rgb.clip(0, 255).astype(np.uint8)


def wood(rng: np.random.Generator, h: int, w: int, base: Color) -> np.ndarray:
    """Wood planks: grain stripes along x, plank seams, colour variation per plank."""
    n = value_noise(rng, h, w, 4)
    yy = np.arange(h, dtype=np.float32)[:, None]
    freq = rng.uniform(0.15, 0.4)
    grain = 0.5 + 0.5 * np.sin(yy * freq + 6.0 * n)
    shade = 0.8 + 0.25 * grain + 0.1 * (n - 0.5)
    plank = max(8, int(h / rng.integers(4, 9)))
    for k, y0 in enumerate(range(0, h, plank)):
        shade[y0 : y0 + plank] *= 0.9 + 0.2 * ((k * 7919 + int(rng.integers(100))) % 10) / 10.0
        shade[y0 : y0 + 2] *= 0.55
    return _tint(base, shade)


def tiles(rng: np.random.Generator, h: int, w: int, base: Color, alt: Color, tile: int) -> np.ndarray:
    """Square tiles (checker of two colours with noise) with dark grout lines."""
    n = value_noise(rng, h, w, 6)
    yy, xx = np.mgrid[0:h, 0:w]
    check = ((yy // tile + xx // tile) % 2).astype(bool)
    img = np.where(check[..., None], np.asarray(base, np.uint8), np.asarray(alt, np.uint8)).astype(np.float32)
    img *= (0.9 + 0.2 * n)[..., None]
    grout = ((yy % tile) < 2) | ((xx % tile) < 2)
    img[grout] *= 0.45
    return img.clip(0, 255).astype(np.uint8)


def plaster(rng: np.random.Generator, h: int, w: int, base: Color) -> np.ndarray:
    """Painted wall: low-contrast blotchy noise plus fine grain."""
    n = value_noise(rng, h, w, 3, octaves=4)
    grain = rng.random((h, w)).astype(np.float32)
    return _tint(base, 0.88 + 0.18 * n + 0.05 * grain)


def fabric(rng: np.random.Generator, h: int, w: int, base: Color) -> np.ndarray:
    """Woven fabric: fine cross-hatch on noise."""
    n = value_noise(rng, h, w, 5)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    weave = 0.5 + 0.25 * np.sin(xx * 1.3) + 0.25 * np.sin(yy * 1.3)
    return _tint(base, 0.8 + 0.15 * weave + 0.15 * n)


def stripes(
    rng: np.random.Generator, h: int, w: int, c1: Color, c2: Color, width: int, diagonal: bool = False
) -> np.ndarray:
    yy, xx = np.mgrid[0:h, 0:w]
    coord = (xx + yy) if diagonal else xx
    sel = ((coord // max(width, 1)) % 2).astype(bool)
    return np.where(sel[..., None], np.asarray(c1, np.uint8), np.asarray(c2, np.uint8)).astype(np.uint8)


def dots(rng: np.random.Generator, h: int, w: int, bg: Color, fg: Color, spacing: int) -> np.ndarray:
    img = np.empty((h, w, 3), np.uint8)
    img[:] = bg
    r = max(1, spacing // 4)
    for y in range(spacing // 2, h, spacing):
        off = (y // spacing) % 2 * spacing // 2
        for x in range(spacing // 2 + off, w, spacing):
            cv2.circle(img, (x, y), r, fg, -1, lineType=cv2.LINE_AA)
    return img


def logo(rng: np.random.Generator, img: np.ndarray, palette: list[Color], n_shapes: int) -> np.ndarray:
    """Draw a random 'brand label' (shapes and text-like bars) into the middle of `img`, in place."""
    h, w = img.shape[:2]
    cx, cy = w / 2, h / 2
    for _ in range(n_shapes):
        col = palette[int(rng.integers(len(palette)))]
        kind = int(rng.integers(4))
        x = int(cx + rng.uniform(-0.3, 0.3) * w)
        y = int(cy + rng.uniform(-0.3, 0.3) * h)
        s = int(max(2, rng.uniform(0.08, 0.25) * min(w, h)))
        if kind == 0:
            cv2.circle(img, (x, y), s, col, -1, lineType=cv2.LINE_AA)
        elif kind == 1:
            cv2.rectangle(img, (x - s, y - s // 2), (x + s, y + s // 2), col, -1)
        elif kind == 2:
            pts = np.array(
                [[x + s * np.cos(a), y + s * np.sin(a)] for a in rng.uniform(0, 2 * np.pi, 3)], np.int32
            )
            cv2.fillConvexPoly(img, pts, col, lineType=cv2.LINE_AA)
        else:  # a few lines of "text"
            th = max(1, s // 4)
            for k in range(3):
                L = int(rng.uniform(0.3, 0.7) * w)
                yk = y + k * 2 * th
                cv2.rectangle(img, (int(cx - L / 2), yk), (int(cx + L / 2), yk + th), col, -1)
    return img


def shade_texture(tex: np.ndarray, factor: float) -> np.ndarray:
    """Scale a texture's brightness (baked Lambert shading of a flat face)."""
    return (tex.astype(np.float32) * factor).clip(0, 255).astype(np.uint8)


def vertical_gradient(tex: np.ndarray, top: float, bottom: float) -> np.ndarray:
    """Multiply rows by a linear ramp (row 0 = top): soft ambient occlusion near floors."""
    h = tex.shape[0]
    ramp = np.linspace(top, bottom, h, dtype=np.float32)[:, None, None]
    return (tex.astype(np.float32) * ramp).clip(0, 255).astype(np.uint8)
