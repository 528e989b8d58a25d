"""`given` geometry: poses, intrinsics and depth read from a per-clip sidecar file.

File `DIR/<clip_uid>.npz` (written by `eagle synth`; users can write the same from their data):
- `K` (3, 3) float64: intrinsics at original resolution, pixel-corner convention (pixel (j, i) centre
  at (j + 0.5, i + 0.5));
- `c2w` (N, 4, 4) float64: camera-to-world, OpenCV camera (x right, y down, z forward), one per 5 fps
  clip frame; the world is the benchmark "pose world" (Ego4D: gt_3d_vec_world = Rz_90 @ position);
- `depth` (N, H, W) float16/32: metric z-depth in metres, 0 = unknown. Optional: a poses-only
  file can still serve as the alignment reference for the `colmap` / `vggt` providers;
- `depth_uncertainty` (N, H, W), optional, >= 0 (0 when absent);
- `valid` (N,) bool: valid-pose mask;
- `image_size` (2,) int64 = (W, H).

Ego4D's released VQ3D poses convert directly (`eagle geometry ego4d`, eagle_cli/vq3d/ego4d_poses.py):
the per-clip `egovideo/superglue_track/poses/cameras_pnp_triangulation.npy` (N, 3, 4) is used by the
official baseline as camera-to-world (despite its name `Ci_T_G`) and `good_pose_reprojection.npy` (N,)
is the valid mask; K comes from the clip's `intrinsics.txt`.
The official baseline takes depth from a monocular network (DPT, millimetres / 1000); any metric
z-depth map per frame can fill `depth`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from eagle_cli.errors import InputError, Problem
from eagle_cli.utils.io import atomic_save_npz
from eagle_cli.vq3d.geometry import ClipGeometry, DenseDepth


def sidecar_path(geometry_dir: str | Path, clip_uid: str) -> Path:
    return Path(geometry_dir) / f"{clip_uid}.npz"


class Sidecar:
    """A validated sidecar file; depth arrays stay lazily loaded from the npz."""

    def __init__(self, path: Path) -> None:
        self.path = path
        if not path.exists():
            raise InputError(
                f"{path}: geometry sidecar not found (expected DIR/<clip_uid>.npz, see "
                "docs: 'given' geometry)"
            )
        try:
            self._npz = np.load(path, allow_pickle=False)
            keys = set(self._npz.files)
        except Exception as exc:  # noqa: BLE001 - numpy raises several types for bad archives
            raise InputError(f"{path}: not a readable .npz archive ({exc})") from None
        problems = [
            Problem(str(path), k, "an array", "missing") for k in ("K", "c2w", "valid") if k not in keys
        ]
        if problems:
            raise InputError(f"{path}: invalid geometry sidecar", problems)
        self.K = np.asarray(self._npz["K"], dtype=np.float64)
        self.c2w = np.asarray(self._npz["c2w"], dtype=np.float64)
        self.valid = np.asarray(self._npz["valid"]).astype(bool)
        n = self.c2w.shape[0] if self.c2w.ndim == 3 else -1
        if self.K.shape != (3, 3):
            problems.append(Problem(str(path), "K", "shape (3, 3)", str(self.K.shape)))
        if self.c2w.ndim != 3 or self.c2w.shape[1:] != (4, 4):
            problems.append(Problem(str(path), "c2w", "shape (N, 4, 4)", str(self.c2w.shape)))
        if self.valid.shape != (n,):
            problems.append(Problem(str(path), "valid", f"shape ({n},)", str(self.valid.shape)))
        self.has_depth = "depth" in keys
        if self.has_depth:
            dshape = self._npz["depth"].shape
            if len(dshape) != 3 or dshape[0] != n:
                problems.append(Problem(str(path), "depth", f"shape ({n}, H, W)", str(dshape)))
            self.depth_shape = dshape
        if "image_size" in keys:
            w, h = (int(x) for x in np.asarray(self._npz["image_size"]).reshape(-1)[:2])
        elif self.has_depth:
            h, w = int(self._npz["depth"].shape[1]), int(self._npz["depth"].shape[2])
        else:
            w, h = int(round(2 * self.K[0, 2])), int(round(2 * self.K[1, 2]))
        self.image_size = (w, h)
        if self.has_depth and tuple(self.depth_shape[1:]) != (h, w):
            problems.append(
                Problem(
                    str(path),
                    "depth",
                    f"maps of H x W = {h} x {w} (image_size)",
                    f"{self.depth_shape[1]} x {self.depth_shape[2]}",
                )
            )
        if (
            "depth_uncertainty" in keys
            and self.has_depth
            and self._npz["depth_uncertainty"].shape != self.depth_shape
        ):
            problems.append(
                Problem(
                    str(path),
                    "depth_uncertainty",
                    f"shape {self.depth_shape}",
                    str(self._npz["depth_uncertainty"].shape),
                )
            )
        if problems:
            raise InputError(f"{path}: invalid geometry sidecar", problems)
        self.has_uncertainty = "depth_uncertainty" in keys
        self._depth: np.ndarray | None = None
        self._unc: np.ndarray | None = None

    @property
    def num_frames(self) -> int:
        return int(self.c2w.shape[0])

    def depth_maps(self) -> tuple[np.ndarray, np.ndarray | None]:
        if not self.has_depth:
            raise InputError(
                f"{self.path}: has no 'depth' array; the 'given' provider needs depth maps "
                "(a poses-only file can align --geometry colmap|vggt)"
            )
        if self._depth is None:
            self._depth = self._npz["depth"]
            self._unc = self._npz["depth_uncertainty"] if self.has_uncertainty else None
        return self._depth, self._unc


def load_sidecar(geometry_dir: str | Path, clip_uid: str) -> Sidecar:
    return Sidecar(sidecar_path(geometry_dir, clip_uid))


def given_geometry(geometry_dir: str | Path, clip_uid: str) -> ClipGeometry:
    """ClipGeometry from DIR/<clip_uid>.npz; already in benchmark coordinates (alignment = identity)."""
    sc = load_sidecar(geometry_dir, clip_uid)
    depth, unc = sc.depth_maps()
    n = sc.num_frames
    return ClipGeometry(
        clip_uid=clip_uid,
        provider="given",
        image_size=sc.image_size,
        K=np.broadcast_to(sc.K, (n, 3, 3)).copy(),
        c2w=sc.c2w,
        valid=sc.valid,
        depth=DenseDepth(depth, unc),
        info={"sidecar": str(sc.path)},
    )


def reference_poses(geometry_dir: str | Path | None, clip_uid: str) -> tuple[np.ndarray, np.ndarray] | None:
    """(c2w (N,4,4), valid (N,)) of a clip from its sidecar, or None if the clip has no sidecar."""
    if geometry_dir is None or not sidecar_path(geometry_dir, clip_uid).exists():
        return None
    sc = load_sidecar(geometry_dir, clip_uid)
    return sc.c2w, sc.valid


def write_sidecar(
    path: str | Path,
    K: np.ndarray,
    c2w: np.ndarray,
    valid: np.ndarray,
    image_size: tuple[int, int],
    depth: np.ndarray | None = None,
    depth_uncertainty: np.ndarray | None = None,
) -> None:
    """Write a sidecar in the documented format (atomic)."""
    arrays: dict[str, np.ndarray] = {
        "K": np.asarray(K, np.float64),
        "c2w": np.asarray(c2w, np.float64),
        "valid": np.asarray(valid, bool),
        "image_size": np.asarray(image_size, np.int64),
    }
    if depth is not None:
        arrays["depth"] = np.asarray(depth, np.float16)
    if depth_uncertainty is not None:
        arrays["depth_uncertainty"] = np.asarray(depth_uncertainty, np.float16)
    atomic_save_npz(path, **arrays)

