"""Ground-truth VQ3D vectors, with the semantics of Ego4D's `prepare_ground_truth_for_queries.py`.

Per VQ3D query set (empty `{}` annotations skipped, their index kept for the mapping):
- `gt_3d_vec_world_k = (Rz_90 @ [position_k, 1])[:3]` for k = 1, 2 (Rz_90: rotation by -pi/2 about z,
  built with np.cos / np.sin as the evaluation does);
- when the clip has poses and the query frame's pose is valid,
  `gt_3d_vec_k = (inv(T[query_frame]) @ [gt_3d_vec_world_k, 1])[:3] / [3]` with T the camera-to-world pose.
The query frame comes from the VQ2D annotation the mapping file points to.
"""

from __future__ import annotations

import copy
from collections.abc import Callable

import numpy as np

from eagle_cli.errors import InputError, Problem
from eagle_cli.geometry.camera import rz_90 as rz_90_homogeneous

PoseLookup = Callable[[str], "tuple[np.ndarray, np.ndarray] | None"]


def scan_to_world(position: np.ndarray) -> np.ndarray:
    """(3,) annotation position (scan coordinates) -> pose world: (Rz_90 @ [p, 1])[:3]."""
    p = np.append(np.asarray(position, np.float64), 1.0)
    return (rz_90_homogeneous() @ p)[:3]


def world_to_query_camera(c2w_query: np.ndarray, p_world: np.ndarray) -> np.ndarray:
    """(3,) world point -> query-frame camera coordinates with the official `inv(T) @ [p, 1]`."""
    v = np.linalg.inv(np.asarray(c2w_query, np.float64)) @ np.append(np.asarray(p_world, np.float64), 1.0)
    return v[:3] / v[3]


def _vq2d_query_frames(vq2d: dict) -> dict[tuple[str, str, int, str], int]:
    out: dict[tuple[str, str, int, str], int] = {}
    for video in vq2d.get("videos", []):
        for clip in video.get("clips", []):
            for ai, ann in enumerate(clip.get("annotations", [])):
                for qid, qs in (ann.get("query_sets") or {}).items():
                    if isinstance(qs, dict) and "query_frame" in qs:
                        out[(video["video_uid"], clip["clip_uid"], ai, str(qid))] = int(qs["query_frame"])
    return out


def _position(qs: dict, k: int, where: str) -> np.ndarray:
    try:
        p = qs[f"3d_annotation_{k}"]["position"]
        return np.array([float(p["x"]), float(p["y"]), float(p["z"])])
    except (KeyError, TypeError, ValueError):
        raise InputError(
            "VQ3D annotations: a query set lacks a 3D box position",
            [
                Problem(
                    "vq3d", f"{where}.3d_annotation_{k}.position", "{x, y, z} numbers", "missing or invalid"
                )
            ],
        ) from None


def add_ground_truth_vectors(vq3d: dict, mapping: dict, vq2d: dict, poses: PoseLookup) -> dict:
    """Deep copy of `vq3d` with `gt_3d_vec_world_1/2` (always) and `gt_3d_vec_1/2` (valid query-frame
    pose) added to every query set.

    mapping: `{video_uid: {clip_uid: {str(ai_vq3d): {qid: {"ai": ai_vq2d, "qset_id": str}}}}}`.
    poses(clip_uid) -> (c2w (N, 4, 4), valid (N,) bool), or None when the clip has no poses.
    """
    out = copy.deepcopy(vq3d)
    qframes = _vq2d_query_frames(vq2d)
    problems: list[Problem] = []
    pose_cache: dict[str, tuple[np.ndarray, np.ndarray] | None] = {}
    for vi, video in enumerate(out.get("videos", [])):
        vuid = video["video_uid"]
        for ci, clip in enumerate(video.get("clips", [])):
            cuid = clip["clip_uid"]
            for ai, ann in enumerate(clip.get("annotations", [])):
                if not ann:
                    continue
                for qid, qs in (ann.get("query_sets") or {}).items():
                    where = f"videos[{vi}].clips[{ci}].annotations[{ai}].query_sets[{qid!r}]"
                    if not qs:
                        continue
                    try:
                        m = mapping[vuid][cuid][str(ai)][str(qid)]
                        key = (vuid, cuid, int(m["ai"]), str(m["qset_id"]))
                    except (KeyError, TypeError, ValueError):
                        problems.append(
                            Problem(
                                "mapping",
                                f"[{vuid!r}][{cuid!r}][{str(ai)!r}][{str(qid)!r}]",
                                "an entry {ai, qset_id} for this VQ3D query",
                                "none",
                            )
                        )
                        continue
                    if key not in qframes:
                        problems.append(
                            Problem(
                                "vq2d",
                                f"clip {cuid} annotations[{key[2]}].query_sets[{key[3]!r}]",
                                "the VQ2D query set the mapping points to, with a query_frame",
                                "none",
                            )
                        )
                        continue
                    qf = qframes[key]
                    worlds = [scan_to_world(_position(qs, k, where)) for k in (1, 2)]
                    for k, w in zip((1, 2), worlds, strict=True):
                        qs[f"gt_3d_vec_world_{k}"] = w.tolist()
                    if cuid not in pose_cache:
                        pose_cache[cuid] = poses(cuid)
                    pv = pose_cache[cuid]
                    if pv is None:
                        continue
                    c2w, valid = pv
                    if not 0 <= qf < len(c2w):
                        problems.append(
                            Problem(
                                "poses",
                                f"clip {cuid} frame {qf}",
                                f"a query frame within the {len(c2w)} posed frames",
                                str(qf),
                            )
                        )
                        continue
                    if bool(valid[qf]):
                        for k, w in zip((1, 2), worlds, strict=True):
                            qs[f"gt_3d_vec_{k}"] = world_to_query_camera(c2w[qf], w).tolist()
    if problems:
        raise InputError("cannot build VQ3D ground-truth vectors", problems)
    return out
