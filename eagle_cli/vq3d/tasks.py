"""The VQ3D query tasks: each VQ3D query set resolved to its query frame and 2D response track.

For each VQ3D query set, the mapping file gives the VQ2D annotation index and query set in the same
clip; the VQ2D annotations give the query frame; the VQ2D prediction gives the response track (boxes,
score), and, when the 2D model's per-query record (`PRED2D.json.queries/<clip>/<ai>_<qset>.json`)
exists and was made for that very prediction, the mask centres and mask-probability statistics of each
frame. `load_inputs` reads and validates a job's four JSON inputs and groups its tasks by clip.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from eagle_cli.utils.io import read_json
from eagle_cli.vq2d.records import query_record_path
from eagle_cli.vq3d.aggregation import ViewObservation
from eagle_cli.vq3d.job import VQ3DJob, validate_json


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


def _box_centre(b: dict) -> np.ndarray:
    return np.array([0.5 * (b["x1"] + b["x2"]), 0.5 * (b["y1"] + b["y2"])], dtype=np.float64)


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
                        path = query_record_path(pred2d_path, cuid, t.ai2d, t.qset2d)
                        rec = matching_record(path, qpred)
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


@dataclass
class VQ3DInputs:
    """A job's four JSON inputs (validated) and its query tasks, grouped by clip in annotation order."""

    vq3d: dict
    mapping: dict
    vq2d: dict
    pred2d: dict
    sources: tuple[str, str, str, str]  # the four paths, as given: annotations, mapping, VQ2D, PRED2D
    tasks: list[QueryTask]  # every query set of the annotations
    by_clip: dict[str, list[QueryTask]]  # with a shard: only the shard's clips


def load_inputs(job: VQ3DJob) -> VQ3DInputs:
    """Read and validate the job's VQ3D annotations, mapping, VQ2D annotations and 2D predictions, and
    build its query tasks (with `job.shard`, `by_clip` keeps only the shard's clips: the partition of
    the VQ2D annotations, as for preprocess and predict vq2d)."""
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
        validate_json(obj, kind, s)
    tasks = build_tasks(vq3d, mapping, vq2d, pred2d, job.records_base, srcs)
    by_clip: dict[str, list[QueryTask]] = {}
    for t in tasks:
        by_clip.setdefault(t.clip_uid, []).append(t)
    if job.shard is not None:
        from eagle_cli.scale.shard import shard_clips

        keep = shard_clips(vq2d, job.shard)
        by_clip = {u: ts for u, ts in by_clip.items() if u in keep}
    return VQ3DInputs(vq3d, mapping, vq2d, pred2d, srcs, tasks, by_clip)
