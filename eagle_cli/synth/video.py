"""H.264 clip writer (PyAV / libx264), written atomically.

Deterministic: the same frames give the same bytes in any process and any order of clips. Three
things make libx264 reproducible here (each one was seen to change the output without it):
- no encoder helper threads (its lookahead thread is timing-dependent);
- the coded picture is padded to a multiple of 16 with replicated edges and cropped back in the SPS
  (`crop-rect`), so x264 never reads uninitialised rows below a 540-row picture;
- glibc's malloc fills new blocks with a fixed byte (`mallopt(M_PERTURB)`), because the encoder
  stack reads some uninitialised heap bytes: without it the output depended on what the process
  had freed before (first clip vs later clips, one worker vs two).
"""

from __future__ import annotations

import io
import os
from fractions import Fraction
from pathlib import Path
from types import TracebackType

import av
import cv2
import numpy as np

from eagle_cli.utils.io import atomic_path


class ClipWriter:
    """`with ClipWriter(path, W, H, fps) as w: w.write(rgb)`; the file appears only on success."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        width: int,
        height: int,
        fps: float = 5.0,
        crf: int = 20,
        preset: str = "veryfast",
    ) -> None:
        if width % 2 or height % 2:
            raise ValueError("H.264 yuv420p needs even width and height")
        self.path = Path(path)
        self.width, self.height = width, height
        self.fps = Fraction(fps).limit_denominator(1000)
        self.crf, self.preset = crf, preset
        self._ctx = None
        self._n = 0
        self._pw = (width + 15) // 16 * 16 - width
        self._ph = (height + 15) // 16 * 16 - height

    def __enter__(self) -> ClipWriter:
        _fixed_malloc_fill()
        self._ctx = atomic_path(self.path, suffix=".mp4")
        tmp = self._ctx.__enter__()
        self._open(str(tmp))
        return self

    def _open(self, target: str | io.BytesIO) -> None:
        self._container = av.open(target, mode="w", format="mp4")
        s = self._container.add_stream("libx264", rate=self.fps)
        s.width, s.height, s.pix_fmt = self.width + self._pw, self.height + self._ph, "yuv420p"
        s.time_base = 1 / self.fps
        # x264 is only reproducible with every helper thread off (its lookahead thread is not)
        s.options = {
            "crf": str(self.crf),
            "preset": self.preset,
            "tune": "film",
            "threads": "1",
            "x264-params": "threads=1:lookahead-threads=1:sliced-threads=0:sync-lookahead=0"
            + f":crop-rect=0,0,{self._pw},{self._ph}",
        }
        s.codec_context.thread_count = 1
        self._stream = s

    def write(self, rgb: np.ndarray) -> None:
        if rgb.shape != (self.height, self.width, 3):
            raise ValueError(f"frame shape {rgb.shape} != {(self.height, self.width, 3)}")
        if self._pw or self._ph:
            rgb = cv2.copyMakeBorder(rgb, 0, self._ph, 0, self._pw, cv2.BORDER_REPLICATE)
        frame = av.VideoFrame.from_ndarray(rgb_to_i420(rgb), format="yuv420p")
        frame.pts = self._n
        self._n += 1
        for packet in self._stream.encode(frame):
            self._container.mux(packet)

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        try:
            if exc_type is None:
                for packet in self._stream.encode():
                    self._container.mux(packet)
        finally:
            self._container.close()
        if self._ctx is not None:
            self._ctx.__exit__(exc_type, exc, tb)


_PERTURB_SET = False


def _fixed_malloc_fill() -> None:
    """Make freshly malloc'ed bytes a fixed pattern for the rest of the process (glibc only)."""
    global _PERTURB_SET
    if _PERTURB_SET:
        return
    _PERTURB_SET = True
    try:
        import ctypes

        libc = ctypes.CDLL(None)
        libc.mallopt(-6, 0x55)  # M_PERTURB
    except (OSError, AttributeError):  # not glibc: output may then differ between processes
        pass


def rgb_to_i420(rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> (3H/2, W) planar I420, BT.601 limited range (what H.264 decoders assume)."""
    return cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2YUV_I420)


def read_clip_frames(path: str | os.PathLike[str]) -> np.ndarray:
    """Decode every frame of a clip: (N, H, W, 3) uint8 RGB."""
    with av.open(str(path)) as c:
        return np.stack([f.to_ndarray(format="rgb24") for f in c.decode(video=0)])
