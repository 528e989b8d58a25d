"""Interfaces between the 2D model's parts: backbone, localizer (EAGLE or template), runner.

Shapes and coordinates: letterboxed frames are (S, S, 3) uint8 RGB; boxes are x1y1x2y2 in
continuous pixel-corner coordinates of the letterboxed frame unless a name says `_orig`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import torch

from eagle_cli.geometry.letterbox import Letterbox


class FrameSource(Protocol):
    """What a localizer reads frames from (eagle_cli.preprocess.cache.ClipCache satisfies it)."""

    num_frames: int
    letterbox: Letterbox
    blur_flags: np.ndarray  # (num_frames,) bool

    def frame(self, i: int) -> np.ndarray: ...  # (S, S, 3) uint8 RGB

    def frames(self, idx: Sequence[int]) -> np.ndarray: ...  # (n, S, S, 3) uint8 RGB


class Backbone(Protocol):
    """Frozen dense feature extractor."""

    name: str
    stride: int  # pixels of the letterboxed frame per feature cell
    channels: int

    def __call__(self, images: torch.Tensor) -> torch.Tensor:
        """(B, 3, S, S) float32 RGB in [0, 1] -> (B, C, S // stride, S // stride) float32."""
        ...


@dataclass
class QueryInput:
    """One visual query, everything in letterboxed coordinates except `*_orig`."""

    clip_uid: str
    video_uid: str
    annotation_index: int
    qset_id: str
    query_frame: int  # search window is frames [0, query_frame)
    frames: FrameSource
    crop_frame_number: int
    crop_frame: np.ndarray  # (S, S, 3) uint8, the letterboxed frame holding the visual crop
    crop_box: np.ndarray  # (4,) xyxy letterboxed
    crop_image_orig: np.ndarray  # (h, w, 3) uint8 crop at original resolution
    crop_box_orig: np.ndarray  # (4,) xyxy original pixels


@dataclass
class LocalizationResult:
    """Per processed frame outputs of a localizer; arrays share the first dimension n."""

    frames: np.ndarray  # (n,) int64 ascending frame numbers
    scores: np.ndarray  # (n,) float64 per-frame ranking score in [0, 1] (EAGLE: cfg.fusion.score)
    boxes: np.ndarray  # (n, 4) float64 xyxy letterboxed; NaN rows where nothing was found
    centers: np.ndarray  # (n, 2) float64 mask centroid (x, y) letterboxed; NaN where none
    p_av: np.ndarray  # (n,) float64
    p_lambda: np.ndarray  # (n,) float64
    p_max: np.ndarray  # (n,) float64
    timings: dict[str, float] = field(default_factory=dict)  # seconds per stage
    s_conf: np.ndarray | None = None  # (n,) EAGLE's mask confidence (None: the localizer has none)
    verify: np.ndarray | None = None  # (n,) verification score v (NaN where not computed)
    # (n,) per-frame presence curve in [0, 1] (the crop's features matched over the whole frame,
    # model/query_match.py): EAGLE with fusion.presence="query_match" and the feature template fill it;
    # None: not computed
    presence: np.ndarray | None = None


ProgressFn = Callable[[int], None]  # called with the number of frames just processed


class Localizer(Protocol):
    def localize(self, query: QueryInput, progress: ProgressFn | None = None) -> LocalizationResult: ...
