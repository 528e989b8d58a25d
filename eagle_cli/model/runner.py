"""`eagle predict vq2d`: annotations + frame cache -> per-query records + challenge prediction file.

For `--out PRED.json`:
- `PRED.json.queries/<clip_uid>/<annotation_index>_<qset_id>.json`: one record per valid query set
  (docs/CONTRACTS.md "2D model"), written atomically as soon as the query is done. A rerun skips
  every query whose record exists with the same inputs hash (its annotation fields, its clip cache's
  fingerprint and the config hash: eagle_cli/model/record_keys.py), so a crashed run resumes.
- `PRED.json.config.json`: the full config of the run (and its hash).
- `PRED.json`: the challenge file, written last: `version` copied from the annotations, `challenge`
  "ego4d_vq2d_challenge", videos / clips / annotations in the annotations' order (the official scorer
  matches positionally), one {bboxes, score} per *valid* query set, boxes x1y1x2y2 as ints at original
  resolution. Query sets not processed (`--limit`) get the official writer's empty track, score 0.
A finished PRED.json is never overwritten without `overwrite=True`, which also recomputes every query.
With a shard (`--shard I/N`, eagle_cli/scale/shard.py) PRED.json is a part file: the same layout for
that shard's clips only, plus a top-level "shard" entry; `eagle merge` (eagle_cli/scale/merge.py)
assembles the parts. `part_out` writes that part file elsewhere while the records stay under
PRED.json.queries/, shared by all shards (`eagle predict all --shard`: one unsharded rerun then writes
PRED.json from the saved records). `--executor ray` runs each clip as a Ray task (run_clip_task)
writing the same records.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from eagle_cli.config import EagleConfig, PostprocessConfig
from eagle_cli.errors import InputError, Problem
from eagle_cli.geometry.letterbox import (
    Letterbox,
    boxes_letterbox_to_original,
    boxes_original_to_letterbox,
    points_letterbox_to_original,
)
from eagle_cli.model.api import LocalizationResult, Localizer, QueryInput
from eagle_cli.model.postprocess import fill_window_boxes, select_response_window
from eagle_cli.model.record_keys import INPUTS_FIELD, query_inputs_hash
from eagle_cli.utils.io import atomic_write_json, read_json, refuse_overwrite
from eagle_cli.utils.pools import abort_pool, ignore_sigint

CHALLENGE = "ego4d_vq2d_challenge"


@dataclass(frozen=True)
class QuerySpec:
    """One valid query set, in annotation order (video, clip, annotation, query-set key order)."""

    video_uid: str
    clip_uid: str
    annotation_index: int
    qset_id: str
    query_frame: int
    visual_crop: dict[str, Any]
    path: str  # JSON path, for error messages

    @property
    def key(self) -> str:
        return f"{self.clip_uid}/{self.annotation_index}_{self.qset_id}"


def iter_query_specs(annotations: dict[str, Any]) -> Iterator[QuerySpec]:
    """Valid query sets of clips that have a clip_uid, in the order the official scorer walks them."""
    for vi, video in enumerate(annotations.get("videos", [])):
        for ci, clip in enumerate(video.get("clips", [])):
            if clip.get("clip_uid") is None:
                continue
            for ai, ann in enumerate(clip.get("annotations", [])):
                for qid, qs in ann.get("query_sets", {}).items():
                    if not qs.get("is_valid", False):
                        continue
                    yield QuerySpec(
                        video_uid=str(video["video_uid"]),
                        clip_uid=str(clip["clip_uid"]),
                        annotation_index=ai,
                        qset_id=str(qid),
                        query_frame=int(qs["query_frame"]),
                        visual_crop=dict(qs["visual_crop"]),
                        path=f'videos[{vi}].clips[{ci}].annotations[{ai}].query_sets["{qid}"]',
                    )


def config_hash(cfg: EagleConfig) -> str:
    """Hash of everything that changes results (runtime-only fields excluded: device, runner; the
    training settings, which change results only through the checkpoint, whose content is hashed)."""
    data = cfg.model_dump(mode="json")
    data.pop("runner", None)
    data.pop("train", None)
    data["backbone"].pop("device", None)
    if cfg.method == "eagle":
        from eagle_cli.model.learned import file_digest, resolve_checkpoint

        ckpt = resolve_checkpoint(cfg.fusion.checkpoint)
        if ckpt is not None and ckpt.is_file():
            data["fusion"]["checkpoint"] = file_digest(ckpt)
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


def queries_dir(out: Path) -> Path:
    return Path(f"{out}.queries")


def record_path(out: Path, spec: QuerySpec) -> Path:
    return queries_dir(out) / spec.clip_uid / f"{spec.annotation_index}_{spec.qset_id}.json"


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


def make_localizer(cfg: EagleConfig) -> Localizer:
    """EAGLE or the template baseline (imported lazily: the template needs no torch model)."""
    if cfg.method == "template" and cfg.template.features == "backbone":
        from eagle_cli.model.feature_template import FeatureTemplateLocalizer

        return FeatureTemplateLocalizer(cfg)
    if cfg.method == "template":
        from eagle_cli.model.template import TemplateLocalizer

        return TemplateLocalizer(cfg)
    from eagle_cli.model.backbones import build_backbone
    from eagle_cli.model.tracker import EagleLocalizer

    return EagleLocalizer(cfg, build_backbone(cfg.backbone))


def build_query(spec: QuerySpec, cache: Any, source: str) -> QueryInput:
    """QueryInput from an annotation's query set and its clip's ClipCache (crop box -> letterbox)."""
    crop_img, crop_box_orig = cache.visual_crop(spec.annotation_index, spec.qset_id)
    vc = spec.visual_crop
    fno = int(
        vc.get("frame_number", cache.visual_crop_info(spec.annotation_index, spec.qset_id)["frame_number"])
    )
    if not 0 <= fno < cache.num_frames:
        raise InputError(
            f"{source}: visual crop outside the cached clip",
            [
                Problem(
                    source, f"{spec.path}.visual_crop.frame_number", f"0..{cache.num_frames - 1}", str(fno)
                )
            ],
        )
    lb: Letterbox = cache.letterbox
    return QueryInput(
        clip_uid=spec.clip_uid,
        video_uid=spec.video_uid,
        annotation_index=spec.annotation_index,
        qset_id=spec.qset_id,
        query_frame=spec.query_frame,
        frames=cache,
        crop_frame_number=fno,
        crop_frame=cache.frame(fno),
        crop_box=boxes_original_to_letterbox(crop_box_orig, lb),
        crop_image_orig=crop_img,
        crop_box_orig=np.asarray(crop_box_orig, dtype=np.float64),
    )


def crop_frame_of(spec: QuerySpec) -> int | None:
    """The visual crop's frame number (None when the annotation lacks it)."""
    fno = spec.visual_crop.get("frame_number")
    return None if fno is None else int(fno)


def _clip_boxes(boxes: np.ndarray, w: int, h: int) -> np.ndarray:
    out = boxes.copy()
    out[:, [0, 2]] = np.clip(out[:, [0, 2]], 0, w)
    out[:, [1, 3]] = np.clip(out[:, [1, 3]], 0, h)
    return out


def boxes_to_challenge_ints(boxes: np.ndarray, w: int, h: int) -> np.ndarray:
    """(n, 4) float xyxy original pixels -> (n, 4) int64, rounded, clipped, at least 1 px wide and high."""
    b = np.rint(_clip_boxes(boxes, w, h)).astype(np.int64)
    b[:, 2] = np.maximum(b[:, 2], np.minimum(b[:, 0] + 1, w))
    b[:, 3] = np.maximum(b[:, 3], np.minimum(b[:, 1] + 1, h))
    b[:, 0] = np.minimum(b[:, 0], b[:, 2] - 1)
    b[:, 1] = np.minimum(b[:, 1], b[:, 3] - 1)
    return b


def _nullable(rows: np.ndarray) -> list[list[float] | None]:
    return [None if not np.all(np.isfinite(r)) else [float(v) for v in r] for r in rows]


def response_track(
    frames: np.ndarray,
    scores: np.ndarray,
    boxes: np.ndarray,
    cfg: PostprocessConfig,
    spec: QuerySpec,
    w: int,
    h: int,
) -> tuple[dict[str, Any], np.ndarray, dict[str, Any]]:
    """Per-frame curves -> the challenge response track {bboxes, score} (post-processing, box filling,
    int boxes at original resolution w x h), the smoothed curve and the post-processing info
    (with `window_idx` = [lo, hi], the final inclusive window; hi < lo when empty).

    frames (n,) ascending, scores (n,), boxes (n, 4) xyxy original pixels with NaN rows."""
    lo, hi, peak, smoothed, info = select_response_window(
        frames, scores, cfg, spec.query_frame, crop_frame_of(spec)
    )
    lo, hi, win = fill_window_boxes(boxes, lo, hi, info["peak_idx"], cfg.missing_box)
    if hi < lo:
        peak = 0.0  # nothing to show: an empty track must not rank high
    ints = boxes_to_challenge_ints(win, w, h) if hi >= lo else np.zeros((0, 4), np.int64)
    bboxes = [
        {"fno": int(frames[lo + k]), "x1": int(b[0]), "y1": int(b[1]), "x2": int(b[2]), "y2": int(b[3])}
        for k, b in enumerate(ints)
    ]
    info["window_idx"] = [int(lo), int(hi)]
    return {"bboxes": bboxes, "score": float(peak)}, smoothed, info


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
    boxes = _clip_boxes(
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
        for k in ("s_conf", "verify")
        if getattr(res, k, None) is not None
    }
    t0 = time.process_time()
    track, smoothed, info = response_track(frames, scores, boxes, cfg.postprocess, spec, w, h)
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
        "boxes": _nullable(boxes),
        "mask_center": _nullable(centres),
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


class QueryWorker:
    """Runs queries one by one: opens clip caches (one kept open), localizes, writes the record."""

    def __init__(self, cfg: EagleConfig, cache_dir: Path, out: Path, chash: str, source: str) -> None:
        self.cfg, self.cache_dir, self.out, self.chash, self.source = cfg, cache_dir, out, chash, source
        self.localizer = make_localizer(cfg)
        self._cache: tuple[str, Any] | None = None

    def _open(self, clip_uid: str) -> Any:
        if self._cache is None or self._cache[0] != clip_uid:
            from eagle_cli.preprocess.cache import ClipCache

            if self._cache is not None and hasattr(self._cache[1], "close"):
                self._cache[1].close()
            self._cache = (clip_uid, ClipCache.open(self.cache_dir, clip_uid))
        return self._cache[1]

    def run(self, spec: QuerySpec, progress: Callable[[int], None] | None = None) -> tuple[str, int, float]:
        """Localize one query and write its record; returns (key, processed frames, wall seconds)."""
        w0, c0 = time.perf_counter(), time.process_time()
        cache = self._open(spec.clip_uid)
        query = build_query(spec, cache, self.source)
        t_setup = time.process_time() - c0
        res = self.localizer.localize(query, progress)
        rec = make_record(
            spec,
            res,
            cache.letterbox,
            self.cfg,
            self.chash,
            {
                "query_setup": t_setup,
                "total_cpu": time.process_time() - c0,
                "total_wall": time.perf_counter() - w0,
            },
        )
        rec[INPUTS_FIELD] = query_inputs_hash(spec, cache.fingerprint, self.chash)
        atomic_write_json(record_path(self.out, spec), rec)
        return spec.key, len(rec["frames"]), time.perf_counter() - w0


_WORKER: QueryWorker | None = None


def _worker_init(cfg_json: str, cache_dir: str, out: str, chash: str, source: str) -> None:
    import torch

    global _WORKER
    ignore_sigint()
    torch.set_num_threads(1)
    _WORKER = QueryWorker(
        EagleConfig.model_validate_json(cfg_json), Path(cache_dir), Path(out), chash, source
    )
    torch.set_num_threads(1)  # the localizer may have set its own count


def _worker_run_clip(specs: list[QuerySpec]) -> list[tuple[str, int, float]]:
    """All queries of one clip in one worker, so they share its backbone features (model/features.py)."""
    assert _WORKER is not None
    return [_WORKER.run(spec) for spec in specs]


_TASK_WORKER: tuple[tuple[str, str, str], QueryWorker] | None = None


def run_clip_task(
    cfg_json: str,
    cache_dir: str,
    out: str,
    chash: str,
    source: str,
    specs: list[QuerySpec],
    inputs_hashes: list[str],
    threads: int,
) -> list[tuple[str, int, float]]:
    """One clip as a remote task (`--executor ray`): its queries that have no matching record yet.

    The localizer is built once per worker process and reused by the next clips of the same run. A
    retried task (its worker died) finds the records its first try wrote and does only the rest.
    """
    import torch

    from eagle_cli.scale.executor import fault_point

    global _TASK_WORKER
    key = (cfg_json, cache_dir, out)
    if _TASK_WORKER is None or _TASK_WORKER[0] != key:
        torch.set_num_threads(max(1, threads))
        _TASK_WORKER = (key, QueryWorker(EagleConfig.model_validate_json(cfg_json), Path(cache_dir),
                                         Path(out), chash, source))
        torch.set_num_threads(max(1, threads))  # the localizer may have set its own count
    worker = _TASK_WORKER[1]
    done = []
    for spec, ih in zip(specs, inputs_hashes, strict=True):
        if load_record(record_path(worker.out, spec), chash, ih) is not None:
            continue
        done.append(worker.run(spec))
        fault_point("predict_after_query")
    return done


def group_by_clip(specs: list[QuerySpec]) -> list[list[QuerySpec]]:
    """Queries grouped by clip (each group in annotation order), largest total search window first, so
    that a pool of workers finishes at about the same time (longest-processing-time-first)."""
    groups: dict[str, list[QuerySpec]] = {}
    for s in specs:
        groups.setdefault(s.clip_uid, []).append(s)
    return sorted(groups.values(), key=lambda g: -sum(max(0, s.query_frame) for s in g))


def build_predictions(
    annotations: dict[str, Any], tracks: dict[str, dict[str, Any]], clips_only: set[str] | None = None
) -> dict[str, Any]:
    """Challenge file mirroring `annotations`; `tracks` maps QuerySpec.key -> {bboxes, score}.

    `clips_only` (a shard's part file): only these clips, and only the videos that hold one."""
    videos = []
    for video in annotations.get("videos", []):
        clips = []
        for clip in video.get("clips", []):
            if clips_only is not None and clip.get("clip_uid") not in clips_only:
                continue
            preds = []
            for ai, ann in enumerate(clip.get("annotations", [])):
                qsets = {}
                for qid, qs in ann.get("query_sets", {}).items():
                    if not qs.get("is_valid", False):
                        continue
                    key = f"{clip.get('clip_uid')}/{ai}_{qid}"
                    qsets[str(qid)] = tracks.get(key, {"bboxes": [], "score": 0.0})
                pred: dict[str, Any] = {"query_sets": qsets}
                if "annotation_uid" in ann:
                    pred = {"annotation_uid": ann["annotation_uid"], **pred}
                preds.append(pred)
            clips.append({"clip_uid": clip.get("clip_uid"), "predictions": preds})
        if clips_only is None or clips:
            videos.append({"video_uid": video["video_uid"], "clips": clips})
    return {"version": annotations.get("version"), "challenge": CHALLENGE, "results": {"videos": videos}}


def check_caches(specs: list[QuerySpec], cache_dir: Path) -> None:
    """Open every needed clip once up front; one InputError listing every unusable clip."""
    from eagle_cli.preprocess.cache import ClipCache

    problems: list[Problem] = []
    for clip_uid in dict.fromkeys(s.clip_uid for s in specs):
        try:
            ClipCache.open(cache_dir, clip_uid).close()
        except InputError as exc:
            problems.append(Problem(str(cache_dir), clip_uid, "a finished frame-cache clip", exc.message))
    if problems:
        raise InputError(
            f"{cache_dir}: {len(problems)} clip(s) missing from the frame cache "
            "(run `eagle preprocess` first)",
            problems,
        )


@dataclass
class PredictSummary:
    out: Path
    num_queries: int
    computed: int
    reused: int
    frames: int
    seconds: float  # wall clock of the computed queries
    cpu_seconds: float  # CPU seconds of the computed queries, summed over workers
    config_hash: str
    skipped: int = 0  # query sets that cannot run on the cache (warned about, empty tracks)
    shard: Any = None  # eagle_cli.scale.shard.Shard of a part file, None for the whole file

    @property
    def frames_per_second(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0

    @property
    def frames_per_cpu_second(self) -> float:
        return self.frames / self.cpu_seconds if self.cpu_seconds > 0 else 0.0


def check_weight_files(cfg: EagleConfig) -> None:
    """DependencyError, before anything is written, when a SAM or fusion weight file the config names is
    missing (the backbone's files: `check_backbone_files`)."""
    import importlib.util

    from eagle_cli.errors import DependencyError

    if cfg.method != "eagle":
        return
    if cfg.mask.sam_weights:
        if not Path(cfg.mask.sam_weights).is_file():
            raise DependencyError(f"--sam-weights {cfg.mask.sam_weights}: file not found (SAM checkpoint)")
        if importlib.util.find_spec("segment_anything") is None:
            raise DependencyError("--sam-weights needs the segment-anything package: "
                                  "pip install segment-anything (into .venv)")
    from eagle_cli.model.learned import load_weights, resolve_checkpoint

    ckpt = resolve_checkpoint(cfg.fusion.checkpoint)
    if ckpt is not None:
        load_weights(ckpt, cfg)  # a missing, newer or mismatched checkpoint fails before any work


def predict_vq2d(
    annotations_path: str | os.PathLike[str],
    cache_dir: str | os.PathLike[str],
    out: str | os.PathLike[str],
    cfg: EagleConfig,
    *,
    overwrite: bool = False,
    limit: int | None = None,
    show_progress: bool = True,
    stop_after: int | None = None,
    strict: bool = False,
    shard: Any = None,
    executor: Any = None,
    part_out: str | os.PathLike[str] | None = None,
    on_start: Callable[[], None] | None = None,
) -> PredictSummary:
    """Run the 2D localizer over every valid query set; see the module docstring for the files.

    `shard` (eagle_cli.scale.shard.Shard): only that shard's clips; PRED.json is then a part file (the
    shard's clips only, and a top-level "shard" entry) for `eagle merge`. `executor`
    (eagle_cli.scale.executor.ExecutorOptions): `ray` runs one task per clip on a Ray cluster.
    `part_out` (with `shard` only): the part file's path, the records staying under `out`.queries/.

    Every input is checked before any query runs (eagle_cli/model/query_checks.py): a query set that
    cannot run on the cache is skipped with a warning and gets an empty track (`strict`: an error).
    `stop_after` (tests: a simulated crash) interrupts the run after that many new queries. Nothing is
    written before every input is checked; `on_start` is called then (the CLI prints the weights line).
    """
    import data_schemas
    from eagle_cli import inputs
    from eagle_cli.model.query_checks import check_queries

    ann_path, cache_dir, out = Path(annotations_path), Path(cache_dir), Path(out)
    if part_out is not None and shard is None:
        raise ValueError("part_out is for a shard's part file only")
    written = out if part_out is None else Path(part_out)  # the file this run writes last
    inputs.raise_problems(
        inputs.check_int("--limit", limit, 0)
        + inputs.check_device("--device", cfg.backbone.device)
        + inputs.check_output("--out", out, "file")
    )
    refuse_overwrite(written, overwrite)
    if cfg.method == "eagle" or cfg.template.features == "backbone":
        from eagle_cli.model.backbones import check_backbone_files

        check_backbone_files(cfg.backbone)
    check_weight_files(cfg)
    annotations = read_json(ann_path)
    data_schemas.check(annotations, "vq2d_annotations", str(ann_path))
    specs = list(iter_query_specs(annotations))
    shard_set: set[str] | None = None
    if shard is not None:
        from eagle_cli.scale.shard import shard_clips

        shard_set = shard_clips(annotations, shard)
        specs = [s for s in specs if s.clip_uid in shard_set]
    if limit is not None:
        specs = specs[: max(0, limit)]
    chash = config_hash(cfg)
    checked = check_queries(specs, cache_dir, str(ann_path), chash)
    if checked.skipped and (strict or not checked.usable):
        why = "--strict" if strict else "no query set left to run"
        raise InputError(
            f"{ann_path}: {len(checked.skipped)} query set(s) cannot run on the frame cache ({why})",
            [p for _, p in checked.skipped],
        )
    for s, p in checked.skipped:
        print(f"warning: skipping query {s.key}: {p}", file=sys.stderr)
    if on_start is not None:
        on_start()
    if overwrite and shard_set is not None:  # only this shard's clips: other shards may share the folder
        for uid in sorted(shard_set):
            shutil.rmtree(queries_dir(out) / uid, ignore_errors=True)
    elif overwrite and queries_dir(out).exists():
        shutil.rmtree(queries_dir(out))
    run = checked.usable
    todo = [s for s in run if load_record(record_path(out, s), chash, checked.inputs_hash[s.key]) is None]
    reused = len(run) - len(todo)
    t0 = time.perf_counter()
    try:
        if executor is not None and executor.is_ray:
            hashes = checked.inputs_hash
            frames_done = _run_queries_ray(todo, hashes, cfg, cache_dir, out, chash, str(ann_path),
                                           show_progress, executor)
        else:
            frames_done = _run_queries(todo, cfg, cache_dir, out, chash, str(ann_path), show_progress,
                                       stop_after)
    except KeyboardInterrupt:
        keys = checked.inputs_hash
        saved = sum(load_record(record_path(out, s), chash, keys[s.key]) is not None for s in run)
        raise inputs.Interrupted(
            f"interrupted: {saved} of {len(run)} query records are saved under {queries_dir(out)}/ "
            f"(no {out.name} written yet). Rerun the same command to resume: saved queries are reused."
        ) from None
    seconds = time.perf_counter() - t0
    tracks: dict[str, dict[str, Any]] = {}
    todo_keys = {s.key for s in todo}
    cpu = 0.0
    for s in run:
        rec = load_record(record_path(out, s), chash, checked.inputs_hash[s.key])
        if rec is None:
            raise InputError(
                f"{record_path(out, s)}: record missing after the run (disk full or a worker died?)"
            )
        tracks[s.key] = rec["response_track"]
        if s.key in todo_keys:
            cpu += float(rec.get("timings", {}).get("total_cpu", 0.0))
    atomic_write_json(  # written with the predictions: a run that fails early leaves no stray file
        Path(f"{out}.config.json"), {"config_hash": chash, "config": cfg.model_dump(mode="json")}, indent=2
    )
    preds = build_predictions(annotations, tracks, shard_set)
    if shard is not None:
        preds["shard"] = {**shard.to_dict(), "clips": len(shard_set or ()), "queries": len(specs),
                          "config_hash": chash}  # `eagle merge` refuses parts of different configs
    atomic_write_json(written, preds)
    return PredictSummary(
        written, len(specs), len(todo), reused, frames_done, seconds, cpu, chash, len(checked.skipped), shard
    )


def _progress_bar(show: bool) -> Any:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    columns = [
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[rate]}"),
        TimeElapsedColumn(),
    ]
    return Progress(*columns, disable=not show, transient=False)


def _run_queries_ray(
    todo: list[QuerySpec],
    inputs_hash: dict[str, str],
    cfg: EagleConfig,
    cache_dir: Path,
    out: Path,
    chash: str,
    source: str,
    show_progress: bool,
    executor: Any,
) -> int:
    """`--executor ray`: one Ray task per clip (run_clip_task), records written by the tasks."""
    from eagle_cli.scale.executor import run_remote

    if not todo:
        return 0
    make_localizer(cfg)  # fail here, with a clear error, rather than in every task
    groups = group_by_clip(todo)
    cfg_json = cfg.model_dump_json()
    threads = max(1, int(executor.cpus_per_task))
    args = [
        (cfg_json, str(cache_dir), str(out), chash, source, g, [inputs_hash[s.key] for s in g], threads)
        for g in groups
    ]
    frames_done = 0
    t0 = time.perf_counter()
    with _progress_bar(show_progress) as bar:
        qtask = bar.add_task("queries", total=len(todo), rate="")

        def on_done(k: int, done: list[tuple[str, int, float]]) -> None:
            nonlocal frames_done
            frames_done += sum(n for _, n, _ in done)
            rate = frames_done / max(time.perf_counter() - t0, 1e-9)
            bar.update(qtask, advance=len(groups[k]), rate=f"{rate:.1f} frames/s")

        run_remote(run_clip_task, args, executor, on_done)
    return frames_done


def _run_queries(
    todo: list[QuerySpec],
    cfg: EagleConfig,
    cache_dir: Path,
    out: Path,
    chash: str,
    source: str,
    show_progress: bool,
    stop_after: int | None,
) -> int:
    if not todo:
        return 0
    total_frames = sum(max(0, s.query_frame) for s in todo)
    frames_done = 0
    t0 = time.perf_counter()
    with _progress_bar(show_progress) as bar:
        qtask = bar.add_task("queries", total=len(todo), rate="")
        ftask = bar.add_task("frames ", total=total_frames, rate="")

        def on_frames(n: int) -> None:
            nonlocal frames_done
            frames_done += n
            rate = frames_done / max(time.perf_counter() - t0, 1e-9)
            bar.update(ftask, advance=n, rate=f"{rate:.1f} frames/s")

        workers = max(1, int(cfg.runner.workers))
        if workers == 1:
            import torch

            if cfg.runner.torch_threads > 0:
                torch.set_num_threads(cfg.runner.torch_threads)
            worker = QueryWorker(cfg, cache_dir, out, chash, source)
            for k, spec in enumerate(todo):
                if stop_after is not None and k >= stop_after:
                    raise KeyboardInterrupt(f"simulated crash after {k} queries")
                worker.run(spec, on_frames)
                bar.update(qtask, advance=1)
        else:
            import multiprocessing as mp

            make_localizer(cfg)  # fail here, with a clear error, rather than in every worker's initializer
            ctx = mp.get_context("spawn")  # fork after torch threads start can deadlock
            with ProcessPoolExecutor(
                workers,
                mp_context=ctx,
                initializer=_worker_init,
                initargs=(cfg.model_dump_json(), str(cache_dir), str(out), chash, source),
            ) as pool:
                futures = [pool.submit(_worker_run_clip, g) for g in group_by_clip(todo)]
                try:
                    for fut in as_completed(futures):
                        done = fut.result()
                        on_frames(sum(n for _, n, _ in done))
                        bar.update(qtask, advance=len(done))
                except BaseException:  # Ctrl-C or a failed query: do not run the queued rest first
                    abort_pool(pool, futures)
                    raise
    return frames_done
