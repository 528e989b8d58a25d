"""Decode a clip video with PyAV onto the annotation timeline (clip frames at `clip_fps`, 5 fps).

Two mappings, chosen per file:
- "index": the stream's rate equals clip_fps (within 1 %), as for the 5 fps clips that the Ego4D
  VQ2D tools cut: clip frame i = the i-th decoded frame.
- "timestamp": any other rate (e.g. a 30 fps canonical clip): clip frame i is the decoded frame whose
  presentation time (relative to the first decoded frame) is nearest to i / clip_fps + time_offset_s;
  ties go to the earlier frame. Times are exact fractions (pts * time_base).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path

import av
import av.error

from eagle_cli.errors import EagleError

RATE_TOLERANCE = 0.01


class ClipError(EagleError):
    """A problem with one clip (missing/corrupt/short video); the batch goes on with the others."""


@dataclass
class VideoInfo:
    path: str
    width: int
    height: int
    stream_fps: float
    codec: str
    num_frames_hint: int  # container's frame count, 0 if unknown
    duration_s: float | None


@dataclass
class FrameMapping:
    """How clip frames were taken from the source; filled while decoding."""

    method: str  # "index" | "timestamp"
    clip_fps: float
    stream_fps: float
    time_offset_s: float = 0.0
    source_indices: list[int] = field(default_factory=list)
    max_abs_time_error_s: float = 0.0

    def to_dict(self) -> dict:
        d = {
            "method": self.method,
            "clip_fps": self.clip_fps,
            "stream_fps": self.stream_fps,
            "time_offset_s": self.time_offset_s,
            "max_abs_time_error_s": self.max_abs_time_error_s,
        }
        if self.method == "timestamp":
            d["source_indices"] = list(self.source_indices)
        return d


def open_video(path: str | Path) -> av.container.InputContainer:
    path = Path(path)
    if not path.is_file():
        raise ClipError(f"{path}: video file not found")
    try:
        container = av.open(str(path))
    except av.error.FFmpegError as exc:
        raise ClipError(f"{path}: cannot open video ({exc})") from None
    if not container.streams.video:
        container.close()
        raise ClipError(f"{path}: no video stream")
    return container


def probe(container: av.container.InputContainer, path: str | Path) -> VideoInfo:
    s = container.streams.video[0]
    rate = s.average_rate or s.guessed_rate or s.base_rate
    if not rate or s.codec_context.width <= 0:
        raise ClipError(f"{path}: video stream has no frame rate or size")
    dur = float(s.duration * s.time_base) if s.duration and s.time_base else None
    return VideoInfo(str(path), s.codec_context.width, s.codec_context.height, float(rate),
                     s.codec_context.name, int(s.frames or 0), dur)


def choose_mapping(stream_fps: float, clip_fps: float) -> str:
    return "index" if abs(stream_fps - clip_fps) <= RATE_TOLERANCE * clip_fps else "timestamp"


def iter_clip_frames(
    container: av.container.InputContainer,
    path: str | Path,
    clip_fps: float,
    last_frame: int,
    mapping: FrameMapping,
    threads: int = 1,
) -> Iterator[tuple[int, av.VideoFrame]]:
    """Yield (clip_frame_index, decoded frame) for clip frames 0..last_frame, in order, streaming.

    Stops early at the end of the file (the caller checks the count). Decoder errors become
    ClipError naming the file and the clip frame reached.
    """
    stream = container.streams.video[0]
    stream.thread_type = "AUTO"
    stream.thread_count = max(1, threads)
    i = 0
    try:
        if mapping.method == "index":
            for k, frame in enumerate(container.decode(stream)):
                if k > last_frame:
                    return
                mapping.source_indices.append(k)
                yield k, frame
            return
        period = Fraction(1) / Fraction(clip_fps)
        offset = Fraction(mapping.time_offset_s).limit_denominator(10**6)
        half_src = Fraction(1) / (2 * Fraction(mapping.stream_fps).limit_denominator(1001))
        t0: Fraction | None = None
        prev: tuple[int, av.VideoFrame, Fraction] | None = None
        for k, frame in enumerate(container.decode(stream)):
            if frame.pts is None:
                t = k / Fraction(mapping.stream_fps).limit_denominator(1001)
            else:
                t = Fraction(frame.pts) * frame.time_base
            if t0 is None:
                t0 = t
            t = t - t0 - offset  # source time s matches clip frame i when s - offset = i / clip_fps
            while i <= last_frame and i * period <= t:
                target = i * period
                use_prev = prev is not None and (target - prev[2]) <= (t - target)
                kk, ff, tt = prev if use_prev else (k, frame, t)  # type: ignore[misc]
                mapping.source_indices.append(kk)
                mapping.max_abs_time_error_s = max(mapping.max_abs_time_error_s, float(abs(tt - target)))
                yield i, ff
                i += 1
            if i > last_frame:
                return
            prev = (k, frame, t)
        # end of file: targets within half a source frame after the last frame still map to it
        while prev is not None and i <= last_frame and i * period - prev[2] <= half_src:
            mapping.source_indices.append(prev[0])
            mapping.max_abs_time_error_s = max(mapping.max_abs_time_error_s, float(i * period - prev[2]))
            yield i, prev[1]
            i += 1
    except av.error.FFmpegError as exc:
        raise ClipError(
            f"{path}: decoding failed after {len(mapping.source_indices)} clip frames ({exc})"
        ) from None
