"""Ego4D's released VQ3D camera poses -> `given` geometry sidecars (`eagle geometry ego4d`).

Two release layouts are read, both one pose per 5 fps clip frame:
- the JSON file `all_clips_camera_poses.json`: `{clip_uid: {"camera_poses": [N x (3x4 or 4x4)],
  "good_poses": [N bools]}}` (the VQ3D baseline's pose file);
- the per-clip tree `ROOT/<clip_uid>/egovideo/superglue_track/poses/` with
  `cameras_pnp_triangulation.npy` (N, 3, 4) and `good_pose_reprojection.npy` (N,) (the output of the
  camera-pose estimation; `ROOT/<clip_uid>/superglue_track/poses/` is accepted too).

The official baseline pads each 3x4 pose with [0, 0, 0, 1] and uses it as camera-to-world (OpenCV
camera) in the pose world, despite its name `Ci_T_G`; invalid frames get the identity here (their
`valid` flag is False). Intrinsics come from a 3x3 text file (`intrinsics.txt`, as `np.loadtxt`
reads it): one for all clips (`--intrinsics`) or `ROOT/<clip_uid>/egovideo/intrinsics.txt`. Ego4D's
K puts the principal point of a W x H image at ((W - 1) / 2, (H - 1) / 2) (the official code derives
W = 2 (cx + 0.5)): pixel-centre convention, so 0.5 is added to cx, cy for the sidecar's pixel-corner
convention. Ego4D releases no depth: a sidecar without `depth` serves `--geometry colmap|vggt` as the
alignment reference (`--poses-dir`); `--depth-dir` adds metric depth maps for `--geometry given`.
"""

from __future__ import annotations

import json
import os
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from eagle_cli.errors import EagleError, InputError, Problem
from eagle_cli.utils.io import read_json
from eagle_cli.utils.names import describe, is_plain_name, plain_name_problems
from eagle_cli.vq3d.given import sidecar_path, write_sidecar

POSES_FILE = "cameras_pnp_triangulation.npy"
VALID_FILE = "good_pose_reprojection.npy"
POSE_SUBDIRS = ("egovideo/superglue_track/poses", "superglue_track/poses")
INTRINSICS_SUBPATHS = ("egovideo/intrinsics.txt", "intrinsics.txt")


@dataclass
class ClipPoses:
    """c2w (N, 4, 4) float64 camera-to-world (OpenCV camera, pose world), valid (N,) bool."""

    clip_uid: str
    c2w: np.ndarray
    valid: np.ndarray
    source: str


@dataclass
class ClipPlan:
    """One sidecar to write, its every input checked: K (pixel-corner), image size (W, H), poses, depth."""

    clip_uid: str
    target: Path
    K: np.ndarray
    size: tuple[int, int]
    poses: ClipPoses
    depth: Path | None


@dataclass
class SidecarSummary:
    written: list[Path] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)  # clips already converted (no --overwrite)
    missing: list[str] = field(default_factory=list)  # clips asked for that the release lacks


@dataclass
class SidecarPlan:
    """What `eagle geometry ego4d` will do, decided before anything is written."""

    out: Path
    todo: list[ClipPlan] = field(default_factory=list)
    summary: SidecarSummary = field(default_factory=SidecarSummary)


POSES_EXPECTED = "a list of N camera poses, each 3x4 or 4x4 numbers"
FLAGS_EXPECTED = "a list of N true/false flags, one per camera pose"
DEPTH_MAX = 65504.0  # sidecars store depth as float16


def _is_number(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _pose_matrix_problem(pose: object, shape: tuple[int, int] | None, file: str, path: str) -> Problem | None:
    """None if `pose` is a 3x4 or 4x4 list of numbers (of `shape` when given), else what is wrong."""
    want = (f"{shape[0]}x{shape[1]} numbers (as the first pose)" if shape
            else "a 3x4 or 4x4 pose (camera_poses: (N, 3, 4) or (N, 4, 4))")
    if not isinstance(pose, list) or len(pose) not in (3, 4) or (shape and len(pose) != shape[0]):
        return Problem(file, path, want, describe(pose))
    for r, row in enumerate(pose):
        if not isinstance(row, list) or len(row) != 4:
            return Problem(file, f"{path}[{r}]", "a row of 4 numbers", describe(row))
        for c, v in enumerate(row):
            if not _is_number(v):
                return Problem(file, f"{path}[{r}][{c}]", "a number", describe(v))
    return None


def json_clip_poses(entry: object, file: str, path: str) -> tuple[tuple[np.ndarray, np.ndarray] | None,
                                                                   list[Problem]]:
    """One clip of all_clips_camera_poses.json -> ((N, 4, 4) c2w, (N,) valid), or the problems found."""
    if not isinstance(entry, dict):
        return None, [Problem(file, path, "an object with camera_poses and good_poses", describe(entry))]
    problems = [Problem(file, f"{path}.{k}", POSES_EXPECTED if k == "camera_poses" else FLAGS_EXPECTED,
                        "nothing") for k in ("camera_poses", "good_poses") if k not in entry]
    if problems:
        return None, problems
    poses, flags = entry["camera_poses"], entry["good_poses"]
    if not isinstance(poses, list) or not poses:
        problems.append(Problem(file, f"{path}.camera_poses", POSES_EXPECTED, describe(poses)))
    else:
        shape = None
        for i, pose in enumerate(poses):
            bad = _pose_matrix_problem(pose, shape, file, f"{path}.camera_poses[{i}]")
            if bad is not None:
                problems.append(bad)
                break
            shape = shape or (len(pose), 4)
    if not isinstance(flags, list):
        problems.append(Problem(file, f"{path}.good_poses", FLAGS_EXPECTED, describe(flags)))
    else:
        for i, f in enumerate(flags):
            if not (isinstance(f, bool) or (type(f) is int and f in (0, 1))):
                problems.append(Problem(file, f"{path}.good_poses[{i}]", "true or false", describe(f)))
                break
        if isinstance(poses, list) and poses and len(flags) != len(poses):
            problems.append(Problem(file, f"{path}.good_poses", f"one flag per camera pose ({len(poses)})",
                                    f"{len(flags)} flags"))
    if problems:
        return None, problems
    arr, valid = np.asarray(poses, dtype=np.float64), np.asarray(flags, dtype=bool)
    finite = np.isfinite(arr).all(axis=(1, 2))
    if not finite[valid].all():
        i = int(np.flatnonzero(valid & ~finite)[0])
        return None, [Problem(file, f"{path}.camera_poses[{i}]", "finite numbers (a valid pose)",
                              "NaN or infinite values")]
    return to_c2w(arr, valid, f"{file}: {path}"), []


def to_c2w(poses: np.ndarray, valid: np.ndarray, source: str) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3, 4) or (N, 4, 4) poses + (N,) flags -> (N, 4, 4) c2w (identity where invalid), (N,) bool."""
    poses = np.asarray(poses, dtype=np.float64)
    valid = np.asarray(valid).astype(bool).reshape(-1)
    if poses.ndim != 3 or poses.shape[1:] not in ((3, 4), (4, 4)) or poses.shape[0] == 0:
        raise InputError(f"{source}: expected poses of shape (N, 3, 4) or (N, 4, 4), found {poses.shape}")
    if valid.shape[0] != poses.shape[0]:
        raise InputError(
            f"{source}: expected one valid flag per pose ({poses.shape[0]}), found {valid.shape[0]}"
        )
    c2w = np.tile(np.eye(4), (poses.shape[0], 1, 1))
    c2w[valid, :3, :] = poses[valid, :3, :]
    if not np.isfinite(c2w).all():
        raise InputError(f"{source}: valid poses hold NaN or infinite values")
    return c2w, valid


def read_pose_json(path: Path) -> tuple[dict[str, ClipPoses], list[Problem]]:
    """all_clips_camera_poses.json -> ({clip_uid: ClipPoses}, the problems of the clips left out)."""
    data = read_json(path)
    if not isinstance(data, dict):
        raise InputError(f"{path}: not a pose file", [
            Problem(str(path), "(top level)", "a JSON object {clip_uid: {camera_poses, good_poses}}",
                    describe(data))])
    out: dict[str, ClipPoses] = {}
    problems: list[Problem] = []
    for uid, entry in data.items():
        jpath = f"[{json.dumps(uid)}]"
        bad = plain_name_problems(str(path), jpath, uid, "clip uid (key)")
        if bad:
            problems += bad
            continue
        got, bad = json_clip_poses(entry, str(path), jpath)
        problems += bad
        if got is not None:
            out[uid] = ClipPoses(uid, got[0], got[1], f"{path}{jpath}")
    return out, problems


def pose_dir_of(root: Path, clip_uid: str) -> Path | None:
    for sub in POSE_SUBDIRS:
        d = root / clip_uid / sub
        if (d / POSES_FILE).is_file():
            return d
    return None


def npy_header_problem(path: Path) -> str | None:
    """None if `path` starts as a .npy file does, else what it is instead."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(6)
    except OSError as exc:
        return f"an unreadable file ({exc.strerror or exc})"
    if head != b"\x93NUMPY":
        return "not a .npy file (no numpy header)" if head else "an empty file"
    return None


def _load_npy(path: Path, what: str) -> tuple[np.ndarray | None, list[Problem]]:
    """A numeric .npy array (never pickled objects), or the problem of the file."""
    bad = npy_header_problem(path)
    if bad:
        return None, [Problem(str(path), "", f"a .npy array of {what}", bad)]
    try:
        arr = np.load(path, allow_pickle=False)
    except Exception as exc:  # noqa: BLE001 - numpy raises several types for bad files
        return None, [Problem(str(path), "", f"a .npy array of {what}", f"an unreadable file ({exc})"[:200])]
    if not isinstance(arr, np.ndarray) or arr.dtype.kind not in "biuf":
        found = f"dtype {arr.dtype}" if isinstance(arr, np.ndarray) else "a .npz archive"
        return None, [Problem(str(path), "", f"a .npy array of {what}", found)]
    return arr, []


def read_pose_tree(root: Path) -> tuple[dict[str, ClipPoses], list[Problem]]:
    """ROOT/<clip_uid>/egovideo/superglue_track/poses/*.npy -> ({clip_uid: ClipPoses}, problems)."""
    out: dict[str, ClipPoses] = {}
    problems: list[Problem] = []
    for clip in sorted(p for p in root.iterdir() if p.is_dir()):
        d = pose_dir_of(root, clip.name)
        if d is None:
            continue
        bad = plain_name_problems(str(clip), "(folder name)", clip.name)
        if bad:
            problems += bad
            continue
        if not (d / VALID_FILE).is_file():
            problems.append(Problem(str(d), VALID_FILE, f"the valid-pose flags next to {POSES_FILE}",
                                    "nothing"))
            continue
        poses, bad = _load_npy(d / POSES_FILE, "camera poses (N, 3, 4)")
        valid, bad2 = _load_npy(d / VALID_FILE, "valid-pose flags (N,)")
        problems += bad + bad2
        if poses is None or valid is None:
            continue
        if poses.ndim != 3 or poses.shape[1:] not in ((3, 4), (4, 4)) or poses.shape[0] == 0:
            problems.append(Problem(str(d / POSES_FILE), "", "poses of shape (N, 3, 4) or (N, 4, 4)",
                                    f"shape {poses.shape}"))
            continue
        if valid.shape != (poses.shape[0],):
            problems.append(Problem(str(d / VALID_FILE), "", f"one valid flag per pose ({poses.shape[0]})",
                                    f"shape {valid.shape}" if valid.ndim != 1 else f"{valid.shape[0]}"))
            continue
        try:
            c2w, valid = to_c2w(poses, valid, str(d / POSES_FILE))
        except InputError as exc:
            problems.append(Problem(str(d / POSES_FILE), "", "finite numbers in every valid pose",
                                    exc.message.rsplit(": ", 1)[-1]))
            continue
        out[clip.name] = ClipPoses(clip.name, c2w, valid, str(d))
    if not out and not problems:
        raise InputError(
            f"{root}: no clip pose folders found (expected ROOT/<clip_uid>/{POSE_SUBDIRS[0]}/{POSES_FILE})"
        )
    return out, problems


def intrinsics_problems(path: Path) -> tuple[np.ndarray | None, list[Problem]]:
    """A 3x3 text matrix (intrinsics.txt, pixel-centre convention as Ego4D writes it) -> (K, []), or
    (None, what is wrong)."""
    try:
        with warnings.catch_warnings():  # an empty file: the problem below, not a numpy warning
            warnings.simplefilter("ignore", UserWarning)
            K = np.loadtxt(path, dtype=np.float64, ndmin=1)
    except Exception as exc:  # noqa: BLE001 - loadtxt raises several types
        return None, [Problem(str(path), "", "a 3x3 intrinsics matrix (9 numbers)",
                              f"unreadable text ({exc})"[:200])]
    if K.size != 9:
        return None, [Problem(str(path), "", "a 3x3 intrinsics matrix (9 numbers)", f"{K.size} numbers")]
    K = K.reshape(3, 3)
    problems = []
    if not np.isfinite(K).all():
        problems.append(Problem(str(path), "", "finite numbers", str(K.tolist())))
    for (i, j), want, ok in (
        ((0, 0), "fx > 0", K[0, 0] > 0), ((1, 1), "fy > 0", K[1, 1] > 0),
        ((0, 2), "a principal point cx >= 0 (pixel centres: cx = (W - 1) / 2)", K[0, 2] >= 0),
        ((1, 2), "a principal point cy >= 0 (pixel centres: cy = (H - 1) / 2)", K[1, 2] >= 0),
        ((1, 0), "0", K[1, 0] == 0), ((2, 0), "0", K[2, 0] == 0), ((2, 1), "0", K[2, 1] == 0),
        ((2, 2), "1", K[2, 2] == 1),
    ):
        if not ok:
            problems.append(Problem(str(path), f"K[{i}][{j}]", want, repr(float(K[i, j]))))
    return (None, problems) if problems else (K, [])


def read_intrinsics(path: Path) -> np.ndarray:
    """A 3x3 text matrix (intrinsics.txt) -> K (3, 3), pixel-centre convention as Ego4D writes it."""
    K, problems = intrinsics_problems(path)
    if K is None:
        raise InputError(f"{path}: not a usable intrinsics matrix", problems)
    return K


def to_corner_convention(K: np.ndarray) -> tuple[np.ndarray, tuple[int, int]]:
    """Ego4D K (principal point at ((W-1)/2, (H-1)/2)) -> sidecar K (+0.5) and the image size (W, H)."""
    Kc = K.copy()
    Kc[0, 2] += 0.5
    Kc[1, 2] += 0.5
    return Kc, (int(round(2 * Kc[0, 2])), int(round(2 * Kc[1, 2])))


def depth_problems(path: Path, n: int, size: tuple[int, int]) -> list[Problem]:
    """DEPTH_DIR/<clip_uid>.npy must be a numeric .npy array (N, H, W) of depths in [0, 65504] metres
    (0 = unknown; the sidecar keeps float16). Read frame by frame through a memory map."""
    w, h = size
    want = f"a .npy array ({n}, {h}, {w}) (frames, H, W) of metric depths"
    bad = npy_header_problem(path)
    if bad:
        return [Problem(str(path), "", want, bad)]
    try:
        depth = np.load(path, mmap_mode="r", allow_pickle=False)
    except Exception as exc:  # noqa: BLE001 - numpy raises several types for bad files
        return [Problem(str(path), "", want, f"not a readable .npy file ({exc})"[:200])]
    if not isinstance(depth, np.ndarray):
        return [Problem(str(path), "", want, "a .npz archive")]
    if depth.dtype.kind not in "iuf":
        return [Problem(str(path), "", want, f"dtype {depth.dtype}")]
    if depth.shape != (n, h, w):
        return [Problem(str(path), "", want, f"shape {depth.shape}")]
    step = max(1, (1 << 24) // max(1, h * w))
    for start in range(0, n, step):
        block = np.asarray(depth[start:start + step], dtype=np.float64)
        bad = ~(np.isfinite(block) & (block >= 0) & (block <= DEPTH_MAX))
        if bad.any():
            f, i, j = (int(x) for x in np.argwhere(bad)[0])
            return [Problem(str(path), f"[{start + f}][{i}][{j}]", f"a depth in metres from 0 (unknown) to "
                            f"{DEPTH_MAX:g}", repr(float(block[f, i, j])))]
    return []


def read_depth(path: Path) -> np.ndarray:
    """A depth file that depth_problems passed."""
    return np.asarray(np.load(path, mmap_mode="r", allow_pickle=False))


def plan_ego4d_sidecars(
    out: Path,
    *,
    poses_json: Path | None = None,
    poses_root: Path | None = None,
    intrinsics: Path | None = None,
    clip_uids: list[str] | None = None,
    depth_dir: Path | None = None,
    overwrite: bool = False,
    inputs: list[Path] | None = None,
) -> SidecarPlan:
    """Check every input of every sidecar to write (poses, intrinsics, depth, the target paths) and
    decide what to write; one InputError lists every problem. Nothing is written. `inputs`: files that a
    sidecar may not replace (the command's input files)."""
    if (poses_json is None) == (poses_root is None):
        raise InputError("give exactly one of --poses-json FILE or --poses-root DIR")
    clips, problems = read_pose_json(poses_json) if poses_json is not None else read_pose_tree(poses_root)  # type: ignore[arg-type]
    shared_K = None
    if intrinsics is not None:
        shared_K, bad = intrinsics_problems(intrinsics)
        problems += bad
    bad_uids = {u for u in clip_uids or [] if not is_plain_name(u)}  # the caller reports them
    wanted = list(clips) if clip_uids is None else [u for u in dict.fromkeys(clip_uids) if u not in bad_uids]
    plan = SidecarPlan(out, summary=SidecarSummary(missing=[u for u in wanted if u not in clips]))
    protected = {os.path.realpath(p) for p in inputs or []}
    no_intrinsics = 0
    for uid in (u for u in wanted if u in clips):
        cp = clips[uid]
        target = sidecar_path(out, uid)
        if target.is_dir() or os.path.realpath(target) in protected:
            what = "a folder" if target.is_dir() else "an input file of this command"
            problems.append(Problem(str(target), "", f"a path for the sidecar of clip {uid}", what))
            continue
        if target.exists() and not overwrite:
            plan.summary.skipped.append(uid)
            continue
        K = shared_K
        if intrinsics is None:
            found = [poses_root / uid / s for s in INTRINSICS_SUBPATHS] if poses_root is not None else []
            path = next((p for p in found if p.is_file()), None)
            if path is None:
                no_intrinsics += 1
                problems.append(Problem(cp.source, uid, "intrinsics: --intrinsics FILE or "
                                        f"ROOT/<clip_uid>/{INTRINSICS_SUBPATHS[0]}", "none"))
                continue
            K, bad = intrinsics_problems(path)
            problems += bad
        if K is None:
            continue
        Kc, size = to_corner_convention(K)
        depth = depth_dir / f"{uid}.npy" if depth_dir is not None else None
        if depth is not None and not depth.is_file():
            depth = None  # a clip without depth gets a poses-only sidecar
        if depth is not None:
            bad = depth_problems(depth, cp.c2w.shape[0], size)
            if bad:
                problems += bad
                continue
        plan.todo.append(ClipPlan(uid, target, Kc, size, cp, depth))
    if problems:
        what = [f"{no_intrinsics} clip(s) without camera intrinsics"] if no_intrinsics else []
        if len(problems) > no_intrinsics:
            what.append(f"{len(problems) - no_intrinsics} problem(s) in the camera-pose inputs")
        raise InputError(f"{', '.join(what)}; nothing written", problems)
    return plan


def write_planned_sidecars(plan: SidecarPlan) -> SidecarSummary:
    """Write the sidecars of a checked plan (each atomically). A write error (a full disk) is one
    EagleError; the sidecars finished before it stay (complete files that a rerun keeps)."""
    summary = plan.summary
    created = [d for d in (plan.out, *plan.out.parents) if not d.exists()]  # folders this run makes
    for job in plan.todo:
        try:
            plan.out.mkdir(parents=True, exist_ok=True)
            depth = read_depth(job.depth) if job.depth is not None else None
            write_sidecar(job.target, job.K, job.poses.c2w, job.poses.valid, job.size, depth)
        except OSError as exc:
            for d in created if not summary.written else []:  # leave no empty --out behind
                if not d.is_dir():
                    continue
                try:
                    d.rmdir()
                except OSError:
                    break
            done = f"; {len(summary.written)} finished sidecar(s) kept" if summary.written else ""
            why = exc.strerror or str(exc)
            raise EagleError(f"{job.target}: cannot write the sidecar ({why}){done}") from None
        summary.written.append(job.target)
    return summary


def write_ego4d_sidecars(out: Path, **kwargs: Any) -> SidecarSummary:
    """Write OUT/<clip_uid>.npz for every clip of the release (or of `clip_uids`): every input is checked
    first (plan_ego4d_sidecars), then the sidecars are written."""
    return write_planned_sidecars(plan_ego4d_sidecars(out, **kwargs))
