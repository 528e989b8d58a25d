"""Frame loading for SfM / VGGT: from the frame cache (letterboxed frames, padding cropped off) or by
decoding the clip video with PyAV (the video must be at the clip frame rate, as `eagle synth` writes)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from eagle_cli.errors import InputError


def cache_frame_loader(cache_dir: str | Path, clip_uid: str):
    """Loader reading letterboxed cache frames and cropping the padding: images at (new_w, new_h)."""
    from eagle_cli.preprocess.cache import ClipCache

    cache = ClipCache.open(cache_dir, clip_uid)
    lb = cache.letterbox

    def load(frames: Sequence[int]) -> tuple[list[np.ndarray], tuple[int, int]]:
        ims = [
            np.ascontiguousarray(
                cache.frame(int(f))[lb.pad_y : lb.pad_y + lb.new_h, lb.pad_x : lb.pad_x + lb.new_w]
            )
            for f in frames
        ]
        return ims, cache.original_size

    return load, cache.num_frames


def video_frame_loader(video: str | Path):
    """Loader decoding `video` (frame k of the stream = clip frame k) at original resolution."""
    import av

    video = Path(video)
    if not video.exists():
        raise InputError(f"{video}: clip video not found")

    def load(frames: Sequence[int]) -> tuple[list[np.ndarray], tuple[int, int]]:
        want = sorted({int(f) for f in frames})
        got: dict[int, np.ndarray] = {}
        with av.open(str(video)) as container:
            for k, fr in enumerate(container.decode(video=0)):
                if k in want:
                    got[k] = fr.to_ndarray(format="rgb24")
                if k >= want[-1]:
                    break
        missing = [f for f in want if f not in got]
        if missing:
            raise InputError(f"{video}: frames {missing[:5]} are past the end of the video")
        ims = [got[int(f)] for f in frames]
        h, w = ims[0].shape[:2]
        return ims, (w, h)

    return load
