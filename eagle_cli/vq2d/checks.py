"""The input-checking pass of `eagle predict vq2d`, run before any query is computed.

Clip level (fatal, every clip listed in one error): the clip is missing from the frame cache, or its
cache is damaged (meta.json, index, frames.bin or a crop differs from what preprocess recorded).
Query level (the query is skipped with a warning, fatal under --strict): the cache was made for other
annotations, so it lacks the query's search window [0, query_frame) or its visual crop, or holds a
crop cut from another frame or box.
"""

from __future__ import annotations

import importlib.util
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from eagle_cli.config import EagleConfig
from eagle_cli.errors import DependencyError, InputError, Problem
from eagle_cli.preprocess.cache import REPAIR, ClipCache
from eagle_cli.vq2d.records import query_inputs_hash

REPREPROCESS = "rerun `eagle preprocess` with these annotations"


@dataclass
class CheckedQueries:
    usable: list[Any] = field(default_factory=list)  # runner.QuerySpec, in input order
    skipped: list[tuple[Any, Problem]] = field(default_factory=list)
    inputs_hash: dict[str, str] = field(default_factory=dict)  # QuerySpec.key -> record resume key


def _annotation_box(vc: dict[str, Any]) -> list[float]:
    x, y, w, h = (float(vc[k]) for k in ("x", "y", "width", "height"))
    return [x, y, x + w, y + h]


def query_problem(spec: Any, cache: Any, source: str) -> Problem | None:
    """Why `spec` cannot run on `cache` (a ClipCache), or None."""
    n, uid, vc = cache.num_frames, spec.clip_uid, spec.visual_crop
    held = f"the cache of clip {uid} holds frames 0..{n - 1}; {REPREPROCESS}"
    if not 0 <= spec.query_frame <= n:
        return Problem(source, f"{spec.path}.query_frame", f"0..{n} ({held})", str(spec.query_frame))
    key = f"{spec.annotation_index}_{spec.qset_id}"
    info = cache.meta["visual_crops"].get(key)
    if info is None:
        return Problem(source, f"{spec.path}.visual_crop",
                       f"a crop cut by `eagle preprocess` ({REPREPROCESS})",
                       f"no crop {key} in the cache of clip {uid}")
    fno = vc.get("frame_number")
    if not isinstance(fno, int) or not 0 <= fno < n:
        return Problem(source, f"{spec.path}.visual_crop.frame_number", f"0..{n - 1} ({held})", repr(fno))
    size = (vc.get("original_width"), vc.get("original_height"))
    if size != tuple(cache.original_size):
        return Problem(source, f"{spec.path}.visual_crop", f"original size {cache.original_size[0]}x"
                       f"{cache.original_size[1]} as in the cache of clip {uid} ({REPREPROCESS})",
                       f"{size[0]}x{size[1]}")
    box = _annotation_box(vc)
    w, h = cache.original_size
    if not (box[2] > max(box[0], 0) and box[3] > max(box[1], 0) and box[0] < w and box[1] < h):
        return Problem(source, f"{spec.path}.visual_crop", f"a box of positive size inside the {w}x{h} frame",
                       f"x1y1x2y2 {box}")
    same = info["frame_number"] == fno and all(
        math.isclose(a, b, abs_tol=1e-6) for a, b in zip(info["box_xyxy"], box, strict=True)
    )
    if not same:
        return Problem(source, f"{spec.path}.visual_crop",
                       f"the crop the cache holds (frame {info['frame_number']}, box {info['box_xyxy']}; "
                       f"{REPREPROCESS})", f"frame {fno}, box {box}")
    return None


def check_queries(specs: list[Any], cache_dir: Path, source: str, chash: str) -> CheckedQueries:
    """Open and verify each needed clip once, then check each query against its clip."""

    clip_problems: list[Problem] = []
    caches: dict[str, Any] = {}
    for uid in dict.fromkeys(s.clip_uid for s in specs):
        try:
            with ClipCache.open(cache_dir, uid) as c:
                damage = c.verify()
        except InputError as exc:
            clip_problems.append(Problem(str(cache_dir), uid, "a finished frame-cache clip", exc.message))
            continue
        if damage:
            clip_problems.append(Problem(str(cache_dir / uid), uid, "an intact frame-cache clip",
                                         f"{'; '.join(damage[:3])}; {REPAIR}"))
            continue
        caches[uid] = c
    if clip_problems:
        raise InputError(
            f"{cache_dir}: {len(clip_problems)} clip(s) missing from the frame cache or damaged "
            "(run `eagle preprocess` on these annotations, which rebuilds them)",
            clip_problems,
        )
    out = CheckedQueries()
    for s in specs:
        cache = caches[s.clip_uid]
        p = query_problem(s, cache, source)
        if p is None:
            out.usable.append(s)
            out.inputs_hash[s.key] = query_inputs_hash(s, cache.fingerprint, chash)
        else:
            out.skipped.append((s, p))
    return out


def check_early_stop(cfg: EagleConfig) -> None:
    """InputError when `schedule.early_stop` is on without what it reads: EAGLE's backward scan with the
    presence curve and the calibrated window rule."""
    if not cfg.schedule.early_stop:
        return
    need = {"method": ("eagle", cfg.method), "fusion.presence": ("query_match", cfg.fusion.presence),
            "postprocess.rule": ("presence", cfg.postprocess.rule), "schedule.scan": ("backward",
                                                                                       cfg.schedule.scan)}
    problems = [Problem("config", key, want, str(got)) for key, (want, got) in need.items() if want != got]
    if problems:
        raise InputError("schedule.early_stop=true reads the calibrated presence of a backward scan",
                         problems)


def check_weight_files(cfg: EagleConfig) -> None:
    """DependencyError, before anything is written, when a SAM or fusion weight file the config names is
    missing (the backbone's files: `check_backbone_files`)."""


    if cfg.method != "eagle":
        return
    if cfg.mask.sam_weights:
        if not Path(cfg.mask.sam_weights).is_file():
            raise DependencyError(f"--sam-weights {cfg.mask.sam_weights}: file not found (SAM checkpoint)")
        if importlib.util.find_spec("segment_anything") is None:
            raise DependencyError("--sam-weights needs the segment-anything package: "
                                  "pip install segment-anything (into .venv)")
    from eagle_cli.model.checkpoint import load_weights, resolve_checkpoint

    ckpt = resolve_checkpoint(cfg.fusion.checkpoint)
    if ckpt is not None:
        load_weights(ckpt, cfg)  # a missing, newer or mismatched checkpoint fails before any work
