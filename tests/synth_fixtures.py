"""Shared tiny synthetic datasets for the synth tests (generated once per test session)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from eagle_cli.synth.generate import generate_dataset

TINY = {
    "clips": 2,
    "queries_per_clip": 3,
    "resolution": (192, 108),
    "num_frames": (40, 50),
    "seed": 7,
    "clips_per_video": 2,
}


def make_tiny(root: Path, name: str = "a", **kw: object) -> Path:
    out = root / name
    generate_dataset(out, **{**TINY, **kw})
    return out


def yaw_rotation(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def box_corners(center: np.ndarray, size: np.ndarray, yaw: float) -> np.ndarray:
    """(8, 3) world corners of a yawed box, derived independently of the generator."""
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    return np.asarray(center) + (signs * np.asarray(size) / 2) @ yaw_rotation(yaw).T


def ray_box_depth(
    K: np.ndarray,
    c2w: np.ndarray,
    u: np.ndarray,
    v: np.ndarray,
    center: np.ndarray,
    size: np.ndarray,
    yaw: float,
) -> np.ndarray:
    """z-depth of the first hit of pixel rays (u, v) with a yawed box (slab method); inf on a miss."""
    d_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    R = c2w[:3, :3]
    o = c2w[:3, 3]
    Rb = yaw_rotation(yaw)
    d_box = (d_cam @ R.T) @ Rb  # ray direction in box coordinates (z component of d_cam is 1)
    o_box = (o - np.asarray(center)) @ Rb
    half = np.asarray(size) / 2
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-half - o_box) / d_box
        t2 = (half - o_box) / d_box
    tmin = np.nanmax(np.minimum(t1, t2), axis=-1)
    tmax = np.nanmin(np.maximum(t1, t2), axis=-1)
    hit = (tmax >= tmin) & (tmax > 0)
    return np.where(hit, tmin, np.inf)  # t is z-depth because d_cam has unit z
