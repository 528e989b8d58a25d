"""Synthetic videos with the frame index burnt into the pixels (for tests and benchmarks).

The index is written as `bits` big black/white cells in the top-left `code_rows x code_cols`
grid of the frame (MSB first, row-major), over moving textured content, so it survives H.264
and letterboxing. `read_frame_code` reads it back from any image of the same field of view.
"""

from __future__ import annotations

from fractions import Fraction
from pathlib import Path

import av
import numpy as np

CODE_ROWS = 3
CODE_COLS = 4


def _cell(width: int, height: int) -> int:
    return max(4, min(width, height) // 8)


def code_cell_centres(width: int, height: int) -> np.ndarray:
    """(CODE_ROWS * CODE_COLS, 2) centres (x, y) of the code cells in a width x height frame."""
    c = _cell(width, height)
    ys, xs = np.mgrid[0:CODE_ROWS, 0:CODE_COLS]
    return np.stack([(xs.ravel() + 0.5) * c, (ys.ravel() + 0.5) * c], axis=-1).astype(np.float64)


def pattern_frame(index: int, width: int, height: int, texture: np.ndarray | None = None) -> np.ndarray:
    """(H, W, 3) uint8 RGB frame showing `index` in binary cells; texture scrolls with the index."""
    if texture is None:
        img = np.full((height, width, 3), 128, dtype=np.uint8)
    else:
        shift = (index * 7) % texture.shape[1]
        img = np.roll(texture, shift, axis=1)[:height, :width].copy()
    c = _cell(width, height)
    nbits = CODE_ROWS * CODE_COLS
    if index >= 2**nbits:
        raise ValueError(f"index {index} does not fit in {nbits} bits")
    for b in range(nbits):
        r, k = divmod(b, CODE_COLS)
        on = (index >> (nbits - 1 - b)) & 1
        img[r * c : (r + 1) * c, k * c : (k + 1) * c] = 255 if on else 0
    return img


def read_frame_code(image_rgb: np.ndarray, centres_xy: np.ndarray) -> int:
    """Read the index back by thresholding the grey level at the cell centres (x, y)."""
    grey = image_rgb.astype(np.float64).mean(axis=-1)
    value = 0
    for x, y in centres_xy:
        value = (value << 1) | int(grey[int(y), int(x)] > 127.5)
    return value


def make_texture(width: int, height: int, seed: int = 0) -> np.ndarray:
    """Smooth random texture (RGB uint8) twice as wide as the frame, to scroll through."""
    import cv2

    rng = np.random.default_rng(seed)
    small = rng.integers(0, 256, size=(height // 8 + 1, width // 4 + 1, 3), dtype=np.uint8)
    big = cv2.resize(small, (2 * width, height), interpolation=cv2.INTER_CUBIC)
    noise = rng.integers(-4, 5, size=big.shape, dtype=np.int16)
    return np.clip(big.astype(np.int16) + noise, 0, 255).astype(np.uint8)


def write_pattern_video(
    path: str | Path,
    num_frames: int,
    fps: float,
    width: int,
    height: int,
    textured: bool = True,
    crf: int = 23,
    seed: int = 0,
) -> Path:
    """Encode an H.264 yuv420p mp4 whose frame k shows index k (see `pattern_frame`)."""
    path = Path(path)
    texture = make_texture(width, height, seed) if textured else None
    with av.open(str(path), "w") as out:
        stream = out.add_stream("libx264", rate=Fraction(fps).limit_denominator(1001))
        stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
        stream.options = {"crf": str(crf), "preset": "veryfast"}
        for k in range(num_frames):
            frame = av.VideoFrame.from_ndarray(pattern_frame(k, width, height, texture), format="rgb24")
            for packet in stream.encode(frame):
                out.mux(packet)
        for packet in stream.encode():
            out.mux(packet)
    return path


def vq2d_annotations_for_clips(
    clips: dict[str, dict], version: str = "1.0.5", clip_fps: float = 5.0
) -> dict:
    """Minimal Ego4D VQ2D annotation file (official schema) for test clips.

    `clips` maps clip_uid -> {"width", "height", "query_frame", "crop_frame", "crop_box" (x, y, w, h),
    "track": (first, last)}; one video per clip, one annotation with query set "1".
    """
    videos = []
    for n, (uid, c) in enumerate(clips.items()):
        w, h = c["width"], c["height"]
        x, y, bw, bh = c.get("crop_box", (w * 0.25, h * 0.25, w * 0.5, h * 0.5))

        def box(fno: int, x: float = x, y: float = y, bw: float = bw, bh: float = bh, w: int = w,
                h: int = h) -> dict:
            return {"frame_number": fno, "x": x, "y": y, "width": bw, "height": bh, "rotation": 0,
                    "original_width": w, "original_height": h, "video_frame_number": 6 * fno}

        first, last = c.get("track", (1, 2))
        qs = {"is_valid": True, "errors": [], "warnings": [], "query_frame": c["query_frame"],
              "query_video_frame": 6 * c["query_frame"], "object_title": "thing",
              "visual_crop": box(c["crop_frame"]), "response_track": [box(f) for f in range(first, last + 1)]}
        end_s = (c["query_frame"] + 1) / clip_fps
        videos.append({"video_uid": f"video-{n}", "split": "val", "clips": [{
            "clip_uid": uid, "video_start_sec": 0.0, "video_end_sec": end_s, "video_start_frame": 0,
            "video_end_frame": int(end_s * 30), "clip_start_sec": 0.0, "clip_end_sec": end_s,
            "clip_start_frame": 0, "clip_end_frame": int(end_s * 30), "clip_fps": clip_fps,
            "annotation_complete": True, "source_clip_uid": uid,
            "annotations": [{"annotation_uid": f"ann-{n}", "warnings": [], "query_sets": {"1": qs}}]}]})
    return {"version": version, "date": "260101", "description": "VQ Annotations (val) test",
            "manifest": "", "videos": videos}
