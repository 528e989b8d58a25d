"""The per-query records of `eagle predict vq2d`: where they live, their keys, and their contents.

For `--out PRED.json` a query's record is `PRED.json.queries/<clip_uid>/<annotation_index>_<qset_id>.json`
(docs/CONTRACTS.md "2D model"). A record may be reused only if it was computed from the same inputs:
the query's own annotation fields, the identity of its clip's frame cache (the fingerprint
`eagle preprocess` stores in meta.json) and the config hash (`config_hash`: everything that changes
results). The key of those three is stored in the record as `inputs_hash`.
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from eagle_cli.config import EagleConfig
from eagle_cli.geometry.letterbox import Letterbox, boxes_letterbox_to_original, points_letterbox_to_original
from eagle_cli.model.interfaces import LocalizationResult
from eagle_cli.vq2d.challenge import clip_boxes_to_frame
from eagle_cli.vq2d.postprocess import response_track
from eagle_cli.vq2d.queries import QuerySpec

INPUTS_FIELD = "inputs_hash"



def query_inputs_hash(spec: Any, cache_fingerprint: str, chash: str) -> str:
    """sha256 (16 hex digits) of what a query's record depends on. `spec` is a runner.QuerySpec."""
    data = {
        "video_uid": spec.video_uid,
        "clip_uid": spec.clip_uid,
        "annotation_index": spec.annotation_index,
        "qset_id": spec.qset_id,
        "query_frame": spec.query_frame,
        "visual_crop": spec.visual_crop,
        "cache": cache_fingerprint,
        "config": chash,
    }
    text = json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def config_hash(cfg: EagleConfig) -> str:
    """Hash of everything that changes results (runtime-only fields excluded: device, runner; the
    training settings, which change results only through the checkpoint, whose content is hashed)."""
    data = cfg.model_dump(mode="json")
    data.pop("runner", None)
    data.pop("train", None)
    data["backbone"].pop("device", None)
    if cfg.method == "eagle":
        from eagle_cli.model.checkpoint import file_digest, resolve_checkpoint

        ckpt = resolve_checkpoint(cfg.fusion.checkpoint)
        if ckpt is not None and ckpt.is_file():
            data["fusion"]["checkpoint"] = file_digest(ckpt)
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def queries_dir(out: str | Path) -> Path:
    """PRED.json -> the folder of its per-query records, PRED.json.queries/."""
    return Path(f"{out}.queries")


def query_record_path(out: str | Path, clip_uid: str, annotation_index: int, qset_id: str) -> Path:
    """PRED.json and a query set's ids -> PRED.json.queries/<clip_uid>/<annotation_index>_<qset_id>.json."""
    return queries_dir(out) / str(clip_uid) / f"{annotation_index}_{qset_id}.json"


def record_path(out: str | Path, spec: QuerySpec) -> Path:
    """PRED.json and a QuerySpec -> the path of its record (`query_record_path`)."""
    return query_record_path(out, spec.clip_uid, spec.annotation_index, spec.qset_id)


def load_record(path: Path, chash: str, inputs_hash: str | None = None) -> dict[str, Any] | None:
    """The record at `path` if it is complete and was made with config hash `chash` (and, when given,
    from the inputs whose key is `inputs_hash`)."""
    if not path.is_file():
        return None
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError, OSError):
        return None
    if not isinstance(rec, dict) or rec.get("config_hash") != chash or "response_track" not in rec:
        return None
    if inputs_hash is not None and rec.get(INPUTS_FIELD) != inputs_hash:
        return None
    return rec


def rows_to_nullable_lists(rows: np.ndarray) -> list[list[float] | None]:
    """(n, k) float rows -> JSON lists, a row with a non-finite value as null."""
    return [None if not np.all(np.isfinite(r)) else [float(v) for v in r] for r in rows]


def make_record(
    spec: QuerySpec,
    res: LocalizationResult,
    lb: Letterbox,
    cfg: EagleConfig,
    chash: str,
    timings: dict[str, float],
) -> dict[str, Any]:
    """Per-query record (CONTRACTS.md "2D model"): curves, original-resolution boxes, response track.

    `timings` are CPU seconds per stage (the localizer's stages, query_setup, postprocess, total_cpu) plus
    total_wall; box rows that fall outside the frame after mapping back become null.
    """
    w, h = lb.src_w, lb.src_h
    order = np.argsort(np.asarray(res.frames, dtype=np.int64), kind="stable")  # any scan order -> ascending
    frames = np.asarray(res.frames, dtype=np.int64)[order]
    scores = np.asarray(res.scores, dtype=np.float64)[order]
    boxes = clip_boxes_to_frame(
        boxes_letterbox_to_original(np.asarray(res.boxes, dtype=np.float64).reshape(-1, 4)[order], lb), w, h
    )
    bad = ~np.all(np.isfinite(boxes), axis=1) | (boxes[:, 2] <= boxes[:, 0]) | (boxes[:, 3] <= boxes[:, 1])
    boxes[bad] = np.nan
    centres = points_letterbox_to_original(
        np.asarray(res.centers, dtype=np.float64).reshape(-1, 2)[order], lb
    )
    p_stats = {k: np.asarray(getattr(res, k), dtype=np.float64)[order] for k in ("p_av", "p_lambda", "p_max")}
    extra = {
        k: [None if not np.isfinite(v) else float(v) for v in np.asarray(getattr(res, k), np.float64)[order]]
        for k in ("s_conf", "verify", "presence")
        if getattr(res, k, None) is not None
    }
    t0 = time.process_time()
    curve = scores
    if cfg.postprocess.rule == "presence" and getattr(res, "presence", None) is not None:
        curve = np.nan_to_num(np.asarray(res.presence, dtype=np.float64)[order], nan=0.0)
    track, smoothed, info = response_track(frames, curve, boxes, cfg.postprocess, spec, w, h)
    lo, hi = info["window_idx"]
    timings = {
        **{k: float(v) for k, v in res.timings.items()},
        **timings,
        "postprocess": time.process_time() - t0,
    }
    return {
        "clip_uid": spec.clip_uid,
        "video_uid": spec.video_uid,
        "annotation_index": spec.annotation_index,
        "qset_id": spec.qset_id,
        "query_frame": spec.query_frame,
        "config_hash": chash,
        "method": cfg.method,
        "frames": frames.tolist(),
        "scores": [float(v) for v in np.nan_to_num(scores, nan=0.0)],
        "smoothed": [None if not np.isfinite(v) else float(v) for v in smoothed],
        "boxes": rows_to_nullable_lists(boxes),
        "mask_center": rows_to_nullable_lists(centres),
        **{k: [float(v) for v in arr] for k, arr in p_stats.items()},
        **extra,
        "response_track": track,
        "postprocess": {
            "fallback": info["fallback"],
            "peak_idx": info["peak_idx"],
            "window_idx": [int(lo), int(hi)],
        },
        "timings": timings,
    }
