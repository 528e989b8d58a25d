"""Camera effects applied to the rendered image only (depth and id buffers stay exact):
motion blur along the image-space motion, auto-exposure drift, vignetting and sensor noise."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class EffectParams:
    blur_scale: float = 1.0  # blur length = scale * (5 fps image motion) * exposure / frame interval
    exposure_fraction: float = 1.0 / 6.0  # exposure time / 5 fps frame interval (1/30 s shutter)
    min_blur_px: float = 1.5
    max_blur_taps: int = 9
    exposure_sigma: float = 0.06  # std of the log-gain random walk per frame
    noise_sigma: float = 3.0  # sensor noise std in 8-bit levels
    vignette: float = 0.25  # brightness loss at the corners


def image_motion(K: np.ndarray, c2w_prev: np.ndarray, c2w: np.ndarray, depth_m: float = 2.0) -> np.ndarray:
    """(2,) pixel displacement of the image centre between two poses, for a point `depth_m` ahead."""
    p_world = c2w[:3, :3] @ np.array([0.0, 0.0, depth_m]) + c2w[:3, 3]
    R = c2w_prev[:3, :3].T
    pc = R @ (p_world - c2w_prev[:3, 3])
    if pc[2] <= 1e-3:
        return np.zeros(2)
    uv_prev = (K @ (pc / pc[2]))[:2]
    return np.array([K[0, 2], K[1, 2]]) - uv_prev


def motion_blur(img: np.ndarray, motion: np.ndarray, max_taps: int) -> np.ndarray:
    """Average copies of `img` shifted along `motion` (pixels, total blur length).

    Taps are whole-pixel shifts of an edge-replicated copy (sub-pixel offsets are invisible once
    averaged), summed in uint16 (numpy is faster than cv2.add for mixed types here).
    """
    length = float(np.hypot(*motion))
    taps = int(min(max_taps, max(2, np.ceil(length / 2.0) + 1)))
    offs = np.rint([(k / (taps - 1) - 0.5) * motion for k in range(taps)]).astype(int)
    p = int(np.abs(offs).max())
    h, w = img.shape[:2]
    big = cv2.copyMakeBorder(img, p, p, p, p, cv2.BORDER_REPLICATE)
    acc = np.zeros(img.shape, np.uint16)
    for dx, dy in offs:
        np.add(acc, big[p - dy : p - dy + h, p - dx : p - dx + w], out=acc, casting="unsafe")
    return cv2.convertScaleAbs(acc, alpha=1.0 / taps)


def vignette_map(width: int, height: int, strength: float) -> np.ndarray:
    """(H, W, 3) uint8 gain map (255 = 1.0) falling off towards the corners."""
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    r2 = ((xx + 0.5 - width / 2) / (width / 2)) ** 2 + ((yy + 0.5 - height / 2) / (height / 2)) ** 2
    g = 1.0 - strength * (r2 / 2.0)
    return np.repeat((g * 255).clip(0, 255).astype(np.uint8)[..., None], 3, axis=2)


def gain_lut(gain: float, gamma: float = 1.0) -> np.ndarray:
    x = np.arange(256, dtype=np.float64) / 255.0
    return (255.0 * np.clip(gain * x**gamma, 0, 1) + 0.5).astype(np.uint8)


class CameraEffects:
    """Stateful per clip: exposure drifts smoothly; noise comes from a seeded per-clip noise bank."""

    def __init__(self, width: int, height: int, params: EffectParams, rng: np.random.Generator) -> None:
        self.p = params
        self.rng = rng
        self.vig = vignette_map(width, height, params.vignette) if params.vignette > 0 else None
        pad = 16
        noise = (
            rng.standard_normal((height + pad, width + pad, 3), dtype=np.float32) * params.noise_sigma
        ).round()
        # positive and negative parts, so the per-frame add is two saturating uint8 operations
        self.noise_pos = noise.clip(0, 255).astype(np.uint8)
        self.noise_neg = (-noise).clip(0, 255).astype(np.uint8)
        self.log_gain = 0.0
        self.w, self.h, self.pad = width, height, pad

    def apply(self, img: np.ndarray, motion: np.ndarray) -> np.ndarray:
        p = self.p
        blur = motion * p.blur_scale * p.exposure_fraction
        if np.hypot(*blur) >= p.min_blur_px:
            img = motion_blur(img, blur, p.max_blur_taps)
        self.log_gain = 0.9 * self.log_gain + self.rng.normal(0.0, p.exposure_sigma)
        img = cv2.LUT(img, gain_lut(float(np.exp(self.log_gain)), gamma=float(np.exp(-0.5 * self.log_gain))))
        if self.vig is not None:
            img = cv2.multiply(img, self.vig, scale=1.0 / 255.0)
        if p.noise_sigma > 0:
            dy, dx = (int(x) for x in self.rng.integers(0, self.pad, 2))
            img = cv2.add(img, self.noise_pos[dy : dy + self.h, dx : dx + self.w])
            img = cv2.subtract(img, self.noise_neg[dy : dy + self.h, dx : dx + self.w])
        return img
