"""The memory bank shared by the AMM and the GLM, its admission rule and the sample crop.

Bank rules (paper: Inference, appendix "Memory bank capacity" / "Crop ratio settings"):
- at most `capacity` samples;
- permanent samples (the query and its augmented copies) are never evicted;
- when full, a new sample evicts the oldest non-permanent one (FIFO);
- a frame's result is admitted only if s_conf >= the admission threshold and the frame is not
  blur-flagged.

Crop rule: a square centred on the mask centroid whose side is sqrt(area_ratio) times the
longer side of the mask's bounding box (so the square holds the box); area ratios are tried in
order (2.25 -> 1.44 -> 1.0) and one is dropped when the part of the square outside the valid
image area (the letterbox content) exceeds `max_pad_fraction` of the square; the last ratio is
used regardless. Coordinates: continuous pixel-corner coordinates of the letterboxed frame.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Generic, TypeVar

import numpy as np

T = TypeVar("T")


@dataclass
class BankEntry(Generic[T]):
    sample: T
    frame: int  # frame number the sample came from (-1 for the query crop frame copies)
    permanent: bool


@dataclass
class MemoryBank(Generic[T]):
    """Fixed-capacity bank with permanent entries and FIFO replacement of the others."""

    capacity: int
    entries: list[BankEntry[T]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if self.capacity < 1:
            raise ValueError(f"memory capacity must be >= 1, got {self.capacity}")

    def __len__(self) -> int:
        return len(self.entries)

    @property
    def samples(self) -> list[T]:
        return [e.sample for e in self.entries]

    @property
    def frames(self) -> list[int]:
        return [e.frame for e in self.entries]

    def add(self, sample: T, frame: int, permanent: bool = False) -> BankEntry[T] | None:
        """Insert a sample; returns the evicted entry (None if none). A full bank of permanent
        entries refuses the new one (returned as the 'evicted' entry itself)."""
        entry = BankEntry(sample, frame, permanent)
        if len(self.entries) < self.capacity:
            self.entries.append(entry)
            return None
        for i, e in enumerate(self.entries):
            if not e.permanent:
                evicted = self.entries.pop(i)
                self.entries.append(entry)
                return evicted
        return entry

    def reset_to_permanent(self) -> None:
        self.entries = [e for e in self.entries if e.permanent]

    @property
    def newest(self) -> BankEntry[T] | None:
        return self.entries[-1] if self.entries else None


def admits(s_conf: float, blurred: bool, threshold: float) -> bool:
    """Admission rule: confident (s_conf >= threshold) and not blur-flagged."""
    return (not blurred) and bool(np.isfinite(s_conf)) and s_conf >= threshold


def mask_bbox(mask: np.ndarray) -> np.ndarray | None:
    """(H, W) bool/0-1 mask -> (4,) xyxy float64 box in pixel-corner coordinates, None if empty."""
    ys, xs = np.nonzero(mask > 0.5)
    if xs.size == 0:
        return None
    return np.array([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1], dtype=np.float64)


def mask_centroid(mask: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray | None:
    """(H, W) mask -> (2,) (x, y) centroid of pixel centres (optionally weighted), None if empty."""
    m = mask > 0.5
    if not m.any():
        return None
    ys, xs = np.nonzero(m)
    w = np.ones(xs.size) if weights is None else weights[ys, xs].astype(np.float64)
    if w.sum() <= 0:
        w = np.ones(xs.size)
    return np.array([np.average(xs + 0.5, weights=w), np.average(ys + 0.5, weights=w)])


def pad_fraction(square: Sequence[float], valid_rect: Sequence[float]) -> float:
    """Fraction of the square (x1, y1, x2, y2) lying outside valid_rect (x1, y1, x2, y2)."""
    x1, y1, x2, y2 = square
    vx1, vy1, vx2, vy2 = valid_rect
    iw = max(0.0, min(x2, vx2) - max(x1, vx1))
    ih = max(0.0, min(y2, vy2) - max(y1, vy1))
    area = (x2 - x1) * (y2 - y1)
    return 1.0 - iw * ih / area if area > 0 else 1.0


@dataclass(frozen=True)
class CropChoice:
    square: tuple[float, float, float, float]  # xyxy, pixel-corner coordinates
    area_ratio: float
    pad_fraction: float


def choose_sample_crop(
    center: Sequence[float],
    box: Sequence[float],
    valid_rect: Sequence[float],
    area_ratios: Sequence[float] = (2.25, 1.44, 1.0),
    max_pad_fraction: float = 0.5,
) -> CropChoice:
    """The paper's crop with fallback: first ratio whose square pads <= max_pad_fraction, else the last."""
    side0 = max(box[2] - box[0], box[3] - box[1])
    choice: CropChoice | None = None
    for ratio in area_ratios:
        half = 0.5 * math.sqrt(ratio) * side0
        sq = (center[0] - half, center[1] - half, center[0] + half, center[1] + half)
        frac = pad_fraction(sq, valid_rect)
        choice = CropChoice(sq, float(ratio), frac)
        if frac <= max_pad_fraction:
            return choice
    assert choice is not None, "area_ratios must not be empty"
    return choice
