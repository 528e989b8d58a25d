"""What a VQ3D run outputs: each query's detail record, the official merged results and their files.

- `predict_query`: one query's response track lifted with its clip's aligned geometry and aggregated
  (eagle_cli/vq3d/aggregation.py) -> the detail record with `pred_3d_vec_world` and, when the
  query-frame pose is valid, `pred_3d_vec` (or None, with flags saying why);
- `merge_results` / `merged_results`: the official merged layout (VQ3D annotations + `gt_3d_vec*` from
  `add_ground_truth_vectors` + the prediction vectors), scored directly by
  `eagle evaluate vq3d --results`;
- `write_results`: RESULTS.json and RESULTS.json.details.json (per query, the per-view lift, flags and
  the clip's alignment report; per clip, its geometry info), both atomic.
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import Any

from eagle_cli.config import VQ3DConfig
from eagle_cli.utils.io import atomic_write_json
from eagle_cli.vq3d.aggregation import aggregate_views, displacement_in_camera
from eagle_cli.vq3d.geometry import ClipGeometry
from eagle_cli.vq3d.job import VQ3DJob, validate_json
from eagle_cli.vq3d.tasks import QueryTask, VQ3DInputs


def predict_query(
    geom: ClipGeometry | None, task: QueryTask, cfg: VQ3DConfig, weighting: str | None = None
) -> dict:
    """One query -> detail record with `pred_3d_vec_world` / `pred_3d_vec` (or None)."""
    out: dict[str, Any] = {
        "video_uid": task.video_uid,
        "clip_uid": task.clip_uid,
        "annotation_index": task.ai,
        "query_set": task.qid,
        "vq2d": {"annotation_index": task.ai2d, "qset_id": task.qset2d},
        "query_frame": task.query_frame,
        "track_score": task.track_score,
        "track_source": task.source,
        "weighting": weighting or cfg.weighting,
        "pred_3d_vec_world": None,
        "pred_3d_vec": None,
        "views": [],
        "flags": [],
    }
    if task.problem:
        out["flags"].append(task.problem)
        return out
    if geom is None:
        out["flags"].append("no aligned geometry for the clip")
        return out
    agg = aggregate_views(geom, task.observations, cfg, task.track_score, weighting)
    out["views"] = [asdict(v) for v in agg.views]
    out["flags"].extend(agg.flags)
    if agg.point_world is None:
        return out
    out["pred_3d_vec_world"] = [float(x) for x in agg.point_world]
    if task.query_frame is not None and geom.is_valid(task.query_frame):
        out["pred_3d_vec"] = [
            float(x) for x in displacement_in_camera(geom.c2w[task.query_frame], agg.point_world)
        ]
    else:
        out["flags"].append("query frame has no valid pose: no pred_3d_vec")
    return out


def merge_results(vq3d: dict, mapping: dict, vq2d: dict, poses: Callable, details: list[dict]) -> dict:
    """Official merged layout: annotations + gt vectors + prediction vectors."""
    from eagle_cli.vq3d.ground_truth import add_ground_truth_vectors

    merged = add_ground_truth_vectors(vq3d, mapping, vq2d, poses)
    by_key = {(d["video_uid"], d["clip_uid"], d["annotation_index"], d["query_set"]): d for d in details}
    for v in merged.get("videos", []):
        for c in v.get("clips", []):
            for ai, a in enumerate(c.get("annotations", [])):
                for qid, qs in (a.get("query_sets") or {}).items():
                    d = by_key.get((v.get("video_uid"), c.get("clip_uid"), ai, str(qid)))
                    qs.pop("pred_3d_vec_world", None)
                    qs.pop("pred_3d_vec", None)
                    if d is None or d["pred_3d_vec_world"] is None:
                        continue
                    qs["pred_3d_vec_world"] = d["pred_3d_vec_world"]
                    if d["pred_3d_vec"] is not None:
                        qs["pred_3d_vec"] = d["pred_3d_vec"]
    return merged


def merged_results(inputs: VQ3DInputs, ref_dir: Path | None, details: list[dict]) -> dict:
    """`merge_results` on a copy of the job's VQ3D annotations, the GT vectors from the reference poses
    of the sidecars under `ref_dir`."""
    from eagle_cli.vq3d.given import reference_poses

    poses = functools.partial(reference_poses, ref_dir)
    return merge_results(copy.deepcopy(inputs.vq3d), inputs.mapping, inputs.vq2d, poses, details)


def write_results(
    job: VQ3DJob, merged: dict, details: list[dict], clip_info: dict[str, dict], run_hash: str, align: str
) -> None:
    """Validate the merged results, then write RESULTS.json.details.json and RESULTS.json (atomic)."""
    validate_json(merged, "vq3d_results", str(job.out))
    atomic_write_json(
        Path(str(job.out) + ".details.json"),
        {
            "config_hash": run_hash,
            "geometry": job.geometry,
            "align": align,
            "config": job.cfg.vq3d.model_dump(mode="json"),
            "clips": clip_info,
            "queries": details,
        },
    )
    atomic_write_json(job.out, merged)
