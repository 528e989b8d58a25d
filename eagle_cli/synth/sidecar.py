"""Geometry sidecar `geometry/<clip_uid>.npz` (docs/CONTRACTS.md), written as a streamed npz.

Depth is appended frame by frame into the zip member, so a clip's depth never sits in memory whole.
Zip entries carry a fixed timestamp, so equal arrays give byte-identical files. The result is a
plain `.npz` that `np.load` reads.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path
from types import TracebackType

import numpy as np

from eagle_cli.utils.io import atomic_path

_FIXED_TIME = (1980, 1, 1, 0, 0, 0)


def _npy_header(dtype: np.dtype, shape: tuple[int, ...]) -> bytes:
    import io

    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        buf, {"descr": np.lib.format.dtype_to_descr(np.dtype(dtype)), "fortran_order": False, "shape": shape}
    )
    return buf.getvalue()


class SidecarWriter:
    """`with SidecarWriter(path, n, (W, H)) as sc: sc.add_depth(d); ...; sc.finish(K, c2w, valid)`."""

    def __init__(
        self, path: str | os.PathLike[str], num_frames: int, image_size: tuple[int, int], level: int = 1
    ) -> None:
        self.path = Path(path)
        self.n = int(num_frames)
        self.W, self.H = int(image_size[0]), int(image_size[1])
        self.level = level
        self._written = 0
        self._finished = False

    def _info(self, name: str) -> zipfile.ZipInfo:
        zi = zipfile.ZipInfo(name, date_time=_FIXED_TIME)
        zi.compress_type = zipfile.ZIP_DEFLATED
        zi._compresslevel = self.level  # type: ignore[attr-defined]  # honoured by ZipFile.open('w')
        zi.external_attr = 0o644 << 16
        return zi

    def __enter__(self) -> SidecarWriter:
        self._ctx = atomic_path(self.path, suffix=".npz")
        tmp = self._ctx.__enter__()
        self._zip = zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=self.level)
        self._depth = self._zip.open(self._info("depth.npy"), "w", force_zip64=True)
        self._depth.write(_npy_header(np.dtype("<f2"), (self.n, self.H, self.W)))
        return self

    def add_depth(self, depth: np.ndarray) -> None:
        """Append one (H, W) z-depth frame (metres, 0 = unknown), stored as float16."""
        if depth.shape != (self.H, self.W):
            raise ValueError(f"depth frame shape {depth.shape} != {(self.H, self.W)}")
        self._depth.write(np.ascontiguousarray(depth, dtype="<f2").tobytes())
        self._written += 1

    def _put(self, name: str, arr: np.ndarray) -> None:
        with self._zip.open(self._info(name + ".npy"), "w", force_zip64=True) as fh:
            np.lib.format.write_array(fh, np.ascontiguousarray(arr), allow_pickle=False)

    def finish(self, K: np.ndarray, c2w: np.ndarray, valid: np.ndarray) -> None:
        if self._written != self.n:
            raise ValueError(f"sidecar got {self._written} depth frames, expected {self.n}")
        self._depth.close()
        self._put("K", np.asarray(K, np.float64))
        self._put("c2w", np.asarray(c2w, np.float64))
        self._put("valid", np.asarray(valid, bool))
        self._put("image_size", np.array([self.W, self.H], np.int64))
        self._finished = True

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        if not self._finished and exc_type is None:
            exc_type = RuntimeError
            exc = RuntimeError("SidecarWriter closed without finish()")
        try:
            if not self._depth.closed:
                self._depth.close()
            self._zip.close()
        finally:
            self._ctx.__exit__(exc_type, exc, tb)
        if exc is not None and exc_type is RuntimeError and not self._finished:
            raise exc


def load_sidecar(path: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """Read every array of a sidecar into memory."""
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}
