"""The VQ3D job: 2D response tracks + per-clip geometry -> `pred_3d_vec_world` / `pred_3d_vec`.

For each VQ3D query set: the mapping file gives the VQ2D annotation index and query set in the same clip;
the VQ2D annotations give the query frame; the VQ2D prediction gives the response track (boxes, score),
and, when the 2D model's per-query record (`PRED2D.json.queries/<clip>/<ai>_<qset>.json`) exists, the
mask centres and mask-probability statistics of each frame. Each clip's geometry comes from one provider
(`given` / `colmap` / `vggt`), is aligned to benchmark coordinates (Sim(3) from camera centres of frames
with known poses), and the response frames are lifted and aggregated (`eagle_cli/vq3d/aggregation.py`).

Outputs (all atomic):
- RESULTS.json: the official merged layout (VQ3D annotations + `gt_3d_vec*` from
  `add_ground_truth_vectors` + `pred_3d_vec_world` and, when the query-frame pose is valid,
  `pred_3d_vec`), scored directly by `eagle evaluate vq3d --results`;
- RESULTS.json.details.json: per query, the per-view lift (pixel, depth, tau, 3D point, weights),
  flags and the clip's alignment report;
- RESULTS.json.parts/<clip_uid>.json: per-clip results, reused on a rerun with the same settings and the
  same inputs for that clip (resume): the clip's query tasks as read from the four JSON inputs (query
  frames, 2D tracks and records: `task_digest`), and the hashes of its geometry sidecars, 2D records and
  frames (`clip_input_hashes`). The key holds nothing from other clips or file paths, so the parts
  saved by `--shard` runs (which may read a shard's 2D part file) serve the run that assembles them.
"""

from __future__ import annotations

import copy
import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from eagle_cli.config import EagleConfig, VQ3DConfig
from eagle_cli.errors import EagleError, InputError, Problem
from eagle_cli.utils.io import atomic_write_json, read_json, refuse_overwrite
from eagle_cli.vq3d.aggregation import ViewObservation, aggregate_views, displacement_in_camera
from eagle_cli.vq3d.geometry import ClipGeometry, align_geometry


@dataclass
class QueryTask:
    """One VQ3D query set with everything the 3D step needs."""

    video_uid: str
    clip_uid: str
    ai: int  # VQ3D annotation index
    qid: str  # VQ3D query-set id
    ai2d: int | None = None
    qset2d: str | None = None
    query_frame: int | None = None
    observations: list[ViewObservation] = field(default_factory=list)
    track_score: float = 0.0
    source: str = "none"  # record | boxes | none
    problem: str = ""

    @property
    def key(self) -> str:
        return f"{self.clip_uid}/{self.ai}_{self.qid}"


def _validate(obj: Any, kind: str, source: str) -> None:
    """Validate at the boundary with data_schemas (when that package provides `validate`)."""
    try:
        from data_schemas import validate
    except ImportError:
        return
    validate(obj, kind, source)


def _box_centre(b: dict) -> np.ndarray:
    return np.array([0.5 * (b["x1"] + b["x2"]), 0.5 * (b["y1"] + b["y2"])], dtype=np.float64)


def record_path(vq2d_pred: Path, clip_uid: str, ai: int, qset: str) -> Path:
    return Path(str(vq2d_pred) + ".queries") / clip_uid / f"{ai}_{qset}.json"


def observations_from_prediction(
    qpred: dict, record: dict | None
) -> tuple[list[ViewObservation], float, str]:
    """Response-track frames of one 2D prediction -> observations (mask centres + P stats from the record
    when it covers the frame, else box centres and the track score)."""
    bboxes = qpred.get("bboxes") or []
    score = float(qpred.get("score", 0.0) or 0.0)
    by_frame: dict[int, int] = {}
    if record is not None:
        by_frame = {int(f): k for k, f in enumerate(record.get("frames", []))}
    obs = []
    used_record = False
    for b in bboxes:
        f = int(b["fno"])
        box = np.array([b["x1"], b["y1"], b["x2"], b["y2"]], dtype=np.float64)
        o = ViewObservation(frame=f, uv=_box_centre(b), box=box)
        k = by_frame.get(f)
        if k is not None:
            used_record = True
            mc = (record.get("mask_center") or [None] * (k + 1))[k]
            if mc is not None:
                o.uv = np.asarray(mc, dtype=np.float64)
            for name in ("p_av", "p_lambda", "p_max"):
                vals = record.get(name)
                if vals is not None and k < len(vals) and vals[k] is not None:
                    setattr(o, name, float(vals[k]))
            sc = record.get("scores")
            if sc is not None and k < len(sc) and sc[k] is not None:
                o.score = float(sc[k])
        obs.append(o)
    return obs, score, "record" if used_record else ("boxes" if obs else "none")


def build_tasks(
    vq3d: dict,
    mapping: dict,
    vq2d: dict,
    pred2d: dict,
    pred2d_path: Path | None,
    sources: tuple[str, str, str, str],
) -> list[QueryTask]:
    """Resolve every VQ3D query set to its query frame and 2D response track."""
    f3d, fmap, f2d, fpred = sources
    ann2d = {
        c.get("clip_uid"): (v.get("video_uid"), c) for v in vq2d.get("videos", []) for c in v.get("clips", [])
    }
    pred_clips = {
        c.get("clip_uid"): c for v in pred2d.get("results", {}).get("videos", []) for c in v.get("clips", [])
    }
    tasks: list[QueryTask] = []
    for v in vq3d.get("videos", []):
        vuid = v.get("video_uid")
        for c in v.get("clips", []):
            cuid = c.get("clip_uid")
            for ai, a in enumerate(c.get("annotations", [])):
                if not a:
                    continue
                for qid in a.get("query_sets", {}):
                    t = QueryTask(vuid, cuid, ai, str(qid))
                    tasks.append(t)
                    m = mapping.get(vuid, {}).get(cuid, {}).get(str(ai), {}).get(str(qid))
                    if m is None:
                        t.problem = f"{fmap}: no entry [{vuid}][{cuid}][{ai}][{qid}]"
                        continue
                    t.ai2d, t.qset2d = int(m["ai"]), str(m["qset_id"])
                    clip2d = ann2d.get(cuid)
                    try:
                        qs2d = clip2d[1]["annotations"][t.ai2d]["query_sets"][t.qset2d]  # type: ignore[index]
                        t.query_frame = int(qs2d["query_frame"])
                    except (TypeError, KeyError, IndexError):
                        t.problem = (
                            f"{f2d}: clip {cuid} has no annotations[{t.ai2d}].query_sets[{t.qset2d!r}]"
                        )
                        continue
                    pc = pred_clips.get(cuid)
                    try:
                        qpred = pc["predictions"][t.ai2d]["query_sets"][t.qset2d]  # type: ignore[index]
                    except (TypeError, KeyError, IndexError):
                        t.problem = (
                            f"{fpred}: no prediction for clip {cuid} annotation {t.ai2d} qset {t.qset2d}"
                        )
                        continue
                    rec = None
                    if pred2d_path is not None:
                        rec = matching_record(record_path(pred2d_path, cuid, t.ai2d, t.qset2d), qpred)
                    t.observations, t.track_score, t.source = observations_from_prediction(qpred, rec)
                    if not t.observations:
                        t.problem = "empty response track"
    return tasks


def matching_record(path: Path, qpred: dict) -> dict | None:
    """The 2D record at `path` if it is readable and was made for this very prediction entry (same
    response track): a record left from another 2D run must not feed this one's lifting."""
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(rec, dict) or rec.get("response_track") != qpred:
        return None
    return rec


def _file_digest(path: Path) -> str | None:
    if not path.is_file():
        return None
    from eagle_cli.preprocess.hashing import file_hash

    return file_hash(path)


def clip_input_hashes(job: VQ3DJob, clip_uid: str, tasks: list[QueryTask]) -> dict[str, Any]:
    """Hashes of the per-clip files a part depends on besides the four JSON inputs: geometry sidecars,
    the 2D records its queries read, and (colmap / vggt) the clip's frames."""
    from eagle_cli.vq3d.given import sidecar_path

    out: dict[str, Any] = {}
    for name, d in (("geometry", job.geometry_dir), ("poses", job.poses_dir)):
        if d is not None:
            out[name] = _file_digest(sidecar_path(d, clip_uid))
    out["records"] = {
        f"{t.ai2d}_{t.qset2d}": _file_digest(record_path(job.records_base, clip_uid, t.ai2d, t.qset2d))
        for t in tasks
        if t.source == "record"
    }
    if job.geometry != "given":
        meta = Path(job.cache) / clip_uid / "meta.json" if job.cache is not None else None
        if meta is not None and meta.is_file():
            out["frames"] = _file_digest(meta)  # holds the cache fingerprint
        elif job.clips_dir is not None:
            out["frames"] = _file_digest(Path(job.clips_dir) / f"{clip_uid}.mp4")
    return out


def task_digest(t: QueryTask) -> dict[str, Any]:
    """Everything a clip's lifting reads from one query task (eagle_cli/vq3d/predict.py lift_clip), as
    plain JSON: part of the clip's part key."""
    d = asdict(t)
    d["observations"] = [
        {**asdict(o), "uv": np.asarray(o.uv, dtype=float).tolist(),
         "box": None if o.box is None else np.asarray(o.box, dtype=float).tolist()}
        for o in t.observations
    ]
    return d


def config_hash(cfg: VQ3DConfig, geometry: str, extra: dict) -> str:
    blob = json.dumps({"vq3d": cfg.model_dump(mode="json"), "geometry": geometry, **extra}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def resolve_align(cfg: VQ3DConfig, geometry: str) -> str:
    if cfg.align != "auto":
        return cfg.align
    return "none" if geometry == "given" else "poses"


def prepare_clip_geometry(
    geom: ClipGeometry, ref: tuple[np.ndarray, np.ndarray] | None, align: str, cfg: VQ3DConfig
) -> tuple[ClipGeometry | None, dict]:
    """Align a provider's clip geometry; returns (aligned geometry or None, alignment info)."""
    if align == "none":
        return geom, {"method": "none"}
    if geom.info.get("aligned"):  # the provider aligned (and merged) its models itself
        return geom, {"method": align, "models": geom.info.get("models", [])}
    if ref is None:
        return None, {"method": align, "error": "no reference poses for this clip (need --poses-dir)"}
    try:
        aligned, rep = align_geometry(
            geom,
            ref[0],
            ref[1],
            align,
            cfg.align_threshold,  # type: ignore[arg-type]
            cfg.align_iterations,
            cfg.align_min_pairs,
            angle_threshold_deg=cfg.align_angle_threshold_deg,
        )
    except ValueError as exc:
        return None, {"method": align, "error": str(exc)}
    return aligned, rep.to_dict()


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


@dataclass
class VQ3DJob:
    annotations: Path
    mapping: Path
    vq2d_pred: Path
    vq2d_annotations: Path
    out: Path
    geometry: str = "given"  # given | colmap | vggt
    geometry_dir: Path | None = None  # sidecars (given) / reference poses + K (others)
    poses_dir: Path | None = None  # reference poses for alignment + GT vectors (default geometry_dir)
    cache: Path | None = None
    clips_dir: Path | None = None
    vggt_weights: Path | None = None
    plots: Path | None = None
    overwrite: bool = False
    cfg: EagleConfig = field(default_factory=EagleConfig)
    progress: bool = True
    shard: Any = None  # eagle_cli.scale.shard.Shard: only its clips, saved as parts; no RESULTS.json
    executor: Any = None  # eagle_cli.scale.executor.ExecutorOptions (ray: one task per clip)
    # the PRED2D whose .queries/ folder holds the 2D records, when not vq2d_pred (`predict all --shard`
    # reads its shard's part file and the records shared by all shards)
    vq2d_records: Path | None = None

    @property
    def records_base(self) -> Path:
        return self.vq2d_records if self.vq2d_records is not None else self.vq2d_pred


def _frame_loader(job: VQ3DJob, clip_uid: str):
    from eagle_cli.vq3d.frames import cache_frame_loader, video_frame_loader

    if job.cache is not None and (Path(job.cache) / clip_uid).is_dir():
        return cache_frame_loader(job.cache, clip_uid)[0]
    if job.clips_dir is not None:
        return video_frame_loader(Path(job.clips_dir) / f"{clip_uid}.mp4")
    raise InputError(
        f"{clip_uid}: --geometry {job.geometry} needs frames: clip not in --cache "
        f"{job.cache} and no --clips folder given"
    )


def _clip_num_frames(
    job: VQ3DJob, clip_uid: str, ref: tuple[np.ndarray, np.ndarray] | None, tasks: list[QueryTask]
) -> int:
    if ref is not None:
        return int(ref[0].shape[0])
    if job.cache is not None and (Path(job.cache) / clip_uid).is_dir():
        from eagle_cli.preprocess.cache import ClipCache

        return ClipCache.open(job.cache, clip_uid).num_frames
    return 1 + max([t.query_frame or 0 for t in tasks] + [o.frame for t in tasks for o in t.observations])


def build_clip_geometry(job: VQ3DJob, clip_uid: str, tasks: list[QueryTask]) -> ClipGeometry:
    from eagle_cli.vq3d import given

    cfg = job.cfg.vq3d
    if job.geometry == "given":
        if job.geometry_dir is None:
            raise InputError("--geometry given needs --geometry-dir DIR with <clip_uid>.npz sidecars")
        return given.given_geometry(job.geometry_dir, clip_uid)
    ref_dir = job.poses_dir or job.geometry_dir
    ref = given.reference_poses(ref_dir, clip_uid)
    K = given.load_sidecar(ref_dir, clip_uid).K if ref is not None else None
    n = _clip_num_frames(job, clip_uid, ref, tasks)
    queries = [
        ([o.frame for o in t.observations], t.query_frame if t.query_frame is not None else -1)
        for t in tasks
        if not t.problem
    ]
    loader = _frame_loader(job, clip_uid)
    if job.geometry == "colmap":
        from eagle_cli.vq3d.colmap import colmap_geometry

        return colmap_geometry(clip_uid, n, queries, loader, K, cfg, ref, resolve_align(cfg, "colmap"))
    if job.geometry == "vggt":
        from eagle_cli.vq3d.vggt import vggt_geometry

        return vggt_geometry(clip_uid, n, queries, loader, job.vggt_weights, cfg, job.cfg.backbone.device)
    raise InputError(f"--geometry {job.geometry!r}: expected given, colmap or vggt")


def run_vq3d(job: VQ3DJob) -> dict:
    """Run the whole VQ3D job; returns a summary. See the module docstring for the outputs."""

    from eagle_cli import inputs
    from eagle_cli.vq3d import given

    problems = inputs.check_output("--out", job.out, "file")
    if job.plots is not None:
        problems += inputs.check_output("--plots", job.plots, "folder")
    if job.geometry == "given" and job.geometry_dir is None:
        problems.append(Problem(inputs.OPTIONS, "--geometry-dir", "a folder of <clip_uid>.npz sidecars "
                                "(--geometry given)", "nothing"))
    for option, d in (("--geometry-dir", job.geometry_dir), ("--poses-dir", job.poses_dir),
                      ("--cache", job.cache), ("--clips", job.clips_dir)):
        if d is not None:
            problems += inputs.check_input_folder(option, d)
    inputs.raise_problems(problems)
    refuse_overwrite(job.out, job.overwrite)
    if job.geometry == "vggt":  # fail before any work when the package or weights are missing
        from eagle_cli.vq3d.vggt import _require_vggt

        _require_vggt(job.vggt_weights)
    srcs = (str(job.annotations), str(job.mapping), str(job.vq2d_annotations), str(job.vq2d_pred))
    vq3d = read_json(job.annotations)
    mapping = read_json(job.mapping)
    vq2d = read_json(job.vq2d_annotations)
    pred2d = read_json(job.vq2d_pred)
    for obj, kind, s in (
        (vq3d, "vq3d_annotations", srcs[0]),
        (mapping, "vq2d_vq3d_mapping", srcs[1]),
        (vq2d, "vq2d_annotations", srcs[2]),
        (pred2d, "vq2d_predictions", srcs[3]),
    ):
        _validate(obj, kind, s)
    cfg = job.cfg.vq3d
    align = resolve_align(cfg, job.geometry)
    tasks = build_tasks(vq3d, mapping, vq2d, pred2d, job.records_base, srcs)
    by_clip: dict[str, list[QueryTask]] = {}
    for t in tasks:
        by_clip.setdefault(t.clip_uid, []).append(t)
    if job.shard is not None:  # the partition of the VQ2D annotations, as for preprocess and predict vq2d
        from eagle_cli.scale.shard import shard_clips

        keep = shard_clips(vq2d, job.shard)
        by_clip = {u: ts for u, ts in by_clip.items() if u in keep}
    ref_dir = job.poses_dir or job.geometry_dir
    # the whole run's identity, recorded in details.json (the parts have their own per-clip keys)
    inputs = [[str(Path(p).resolve()), hashlib.sha256(Path(p).read_bytes()).hexdigest()] for p in srcs]
    h = config_hash(cfg, job.geometry, {"align": align, "inputs": inputs})
    parts_dir = Path(str(job.out) + ".parts")
    details: list[dict] = []
    clip_info: dict[str, dict] = {}
    t_start = time.perf_counter()
    try:
        _lift_clips(job, by_clip, vq3d, parts_dir, details, clip_info, align, ref_dir)
    except KeyboardInterrupt:
        raise inputs.Interrupted(
            f"interrupted: {len(clip_info)} of {len(by_clip)} clip(s) are saved under {parts_dir}/ (no "
            f"{job.out.name} written yet). Rerun the same command to resume: saved clips are reused."
        ) from None
    if job.shard is not None:
        return {
            "queries": len(details),
            "with_pred_3d_vec_world": sum(d["pred_3d_vec_world"] is not None for d in details),
            "with_pred_3d_vec": sum(d["pred_3d_vec"] is not None for d in details),
            "seconds": time.perf_counter() - t_start,
            "out": str(parts_dir),
            "shard": str(job.shard),
        }

    def poses(clip_uid: str):
        return given.reference_poses(ref_dir, clip_uid)

    merged = merge_results(copy.deepcopy(vq3d), mapping, vq2d, poses, details)
    _validate(merged, "vq3d_results", str(job.out))
    atomic_write_json(
        Path(str(job.out) + ".details.json"),
        {
            "config_hash": h,
            "geometry": job.geometry,
            "align": align,
            "config": cfg.model_dump(mode="json"),
            "clips": clip_info,
            "queries": details,
        },
    )
    atomic_write_json(job.out, merged)
    n_pred = sum(d["pred_3d_vec_world"] is not None for d in details)
    n_qf = sum(d["pred_3d_vec"] is not None for d in details)
    return {
        "queries": len(details),
        "with_pred_3d_vec_world": n_pred,
        "with_pred_3d_vec": n_qf,
        "seconds": time.perf_counter() - t_start,
        "out": str(job.out),
    }


def _lift_clips(
    job: VQ3DJob,
    by_clip: dict[str, list[QueryTask]],
    vq3d: dict,
    parts_dir: Path,
    details: list[dict],
    clip_info: dict[str, dict],
    align: str,
    ref_dir: Path | None,
) -> None:
    """Geometry, alignment and lifting per clip; each clip's part is saved as soon as it is done."""
    from rich.progress import Progress

    cfg = job.cfg.vq3d
    done: dict[str, tuple[list[dict], dict]] = {}
    with Progress(disable=not job.progress, transient=True) as bar:
        task_bar = bar.add_task(f"VQ3D ({job.geometry})", total=len(by_clip))
        todo: list[tuple[str, list[QueryTask], str]] = []
        for clip_uid, ctasks in by_clip.items():
            part = parts_dir / f"{clip_uid}.json"
            # the clip's own inputs only (module docstring): a shard's part serves the assembling run
            key = {"align": align, "tasks": [task_digest(t) for t in ctasks],
                   "clip": clip_input_hashes(job, clip_uid, ctasks)}
            hc = config_hash(cfg, job.geometry, key)
            saved = _saved_part(part, hc)
            if saved is not None:
                done[clip_uid] = (saved["queries"], saved["clip"])
                bar.advance(task_bar)
                continue
            todo.append((clip_uid, ctasks, hc))
        try:
            if job.executor is not None and job.executor.is_ray:
                from eagle_cli.scale.executor import run_remote

                def on_done(k: int, res: tuple[list[dict], dict]) -> None:
                    done[todo[k][0]] = res
                    bar.advance(task_bar)

                args = [(job, uid, ct, vq3d, hc, str(parts_dir), align, ref_dir) for uid, ct, hc in todo]
                run_remote(lift_clip, args, job.executor, on_done)
            else:
                for uid, ct, hc in todo:
                    done[uid] = lift_clip(job, uid, ct, vq3d, hc, str(parts_dir), align, ref_dir)
                    bar.advance(task_bar)
        finally:  # in clip order, whichever order the clips finished in
            for clip_uid in by_clip:
                if clip_uid in done:
                    details.extend(done[clip_uid][0])
                    clip_info[clip_uid] = done[clip_uid][1]


def _saved_part(part: Path, hc: str) -> dict | None:
    if not part.exists():
        return None
    try:
        saved = read_json(part)
    except InputError:
        return None
    return saved if isinstance(saved, dict) and saved.get("config_hash") == hc else None


def lift_clip(
    job: VQ3DJob,
    clip_uid: str,
    ctasks: list[QueryTask],
    vq3d: dict,
    hc: str,
    parts_dir: str,
    align: str,
    ref_dir: Path | None,
) -> tuple[list[dict], dict]:
    """One clip: geometry, alignment, lifting; its part is saved before returning (also as a Ray task)."""
    from eagle_cli.vq3d import given

    cfg = job.cfg.vq3d
    t0 = time.perf_counter()
    info: dict[str, Any] = {"provider": job.geometry}
    geom = None
    if any(not t.problem for t in ctasks):
        try:
            raw = build_clip_geometry(job, clip_uid, ctasks)
            info["provider_info"] = {k: v for k, v in raw.info.items() if k != "frames"}
            info["sfm_frames"] = raw.info.get("frames")
            geom, info["alignment"] = prepare_clip_geometry(
                raw, given.reference_poses(ref_dir, clip_uid) if align != "none" else None, align, cfg
            )
        except EagleError:
            raise
        except Exception as exc:  # noqa: BLE001 - SfM / model failures must not stop the batch
            info["error"] = f"{type(exc).__name__}: {exc}"
    info["geometry_seconds"] = time.perf_counter() - t0
    qdetails = []
    for t in ctasks:
        tq = time.perf_counter()
        d = predict_query(geom, t, cfg)
        d["seconds"] = time.perf_counter() - tq + info["geometry_seconds"] / len(ctasks)
        d["alignment"] = info.get("alignment")
        qdetails.append(d)
    part = {"config_hash": hc, "clip": info, "queries": qdetails}
    atomic_write_json(Path(parts_dir) / f"{clip_uid}.json", part)
    if job.plots is not None and geom is not None:
        from eagle_cli.vq3d.visualize import plot_clip

        plot_clip(geom, qdetails, vq3d, job.plots, cfg.ply_stride)
    return qdetails, info


def check_inputs_exist(paths: dict[str, Path | None]) -> None:
    problems = [
        Problem(str(p), "", "an existing file", "nothing")
        for name, p in paths.items()
        if p is not None and not Path(p).exists()
    ]
    if problems:
        raise InputError("input file(s) not found", problems)


def run_variants(job: VQ3DJob, variants: dict[str, VQ3DConfig]) -> dict[str, dict]:
    """Lift the same 2D predictions under several lifting / weighting configs, building (and aligning)
    each clip's geometry once with `job.cfg.vq3d`. Nothing is written. For benchmarks and ablations.

    Returns {name: {"merged": results dict (official layout), "details": [...], "cpu_seconds": lifting
    CPU time of this variant, "geometry_cpu_seconds": shared geometry CPU time, "queries": n}}.
    """
    from eagle_cli.vq3d import given

    srcs = (str(job.annotations), str(job.mapping), str(job.vq2d_annotations), str(job.vq2d_pred))
    vq3d, mapping = read_json(job.annotations), read_json(job.mapping)
    vq2d, pred2d = read_json(job.vq2d_annotations), read_json(job.vq2d_pred)
    cfg = job.cfg.vq3d
    align = resolve_align(cfg, job.geometry)
    tasks = build_tasks(vq3d, mapping, vq2d, pred2d, job.records_base, srcs)
    by_clip: dict[str, list[QueryTask]] = {}
    for t in tasks:
        by_clip.setdefault(t.clip_uid, []).append(t)
    if job.shard is not None:  # the partition of the VQ2D annotations, as for preprocess and predict vq2d
        from eagle_cli.scale.shard import shard_clips

        keep = shard_clips(vq2d, job.shard)
        by_clip = {u: ts for u, ts in by_clip.items() if u in keep}
    ref_dir = job.poses_dir or job.geometry_dir
    out: dict[str, dict] = {name: {"details": [], "cpu_seconds": 0.0} for name in variants}
    geometry_cpu = 0.0
    clips: dict[str, dict] = {}
    for clip_uid, ctasks in by_clip.items():
        t0 = time.process_time()
        geom, info = None, {}
        try:
            raw = build_clip_geometry(job, clip_uid, ctasks)
            info["provider_info"] = {k: v for k, v in raw.info.items() if k != "frames"}
            geom, info["alignment"] = prepare_clip_geometry(
                raw, given.reference_poses(ref_dir, clip_uid) if align != "none" else None, align, cfg
            )
        except EagleError:
            raise
        except Exception as exc:  # noqa: BLE001 - SfM failures count as queries without geometry
            info["error"] = f"{type(exc).__name__}: {exc}"
        geometry_cpu += time.process_time() - t0
        clips[clip_uid] = info
        for name, vcfg in variants.items():
            t1 = time.process_time()
            out[name]["details"].extend(predict_query(geom, t, vcfg) for t in ctasks)
            out[name]["cpu_seconds"] += time.process_time() - t1

    def poses(clip_uid: str):
        return given.reference_poses(ref_dir, clip_uid)

    for res in out.values():
        res["merged"] = merge_results(copy.deepcopy(vq3d), mapping, vq2d, poses, res["details"])
        res["geometry_cpu_seconds"] = geometry_cpu
        res["queries"] = len(tasks)
        res["clips"] = clips
    return out
