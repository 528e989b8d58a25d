"""Resume: the per-clip result files (`RESULTS.json.parts/<clip_uid>.json`), their keys, and the VQ3D
config hash.

A clip's part is reused on a rerun with the same settings and the same inputs for that clip: the clip's
query tasks as read from the four JSON inputs (query frames, 2D tracks and records: `task_digest`), and
the hashes of its geometry sidecars, 2D records and frames (`clip_input_hashes`). The key holds nothing
from other clips or file paths, so the parts saved by `--shard` runs (which may read a shard's 2D part
file) serve the run that assembles them. `run_hash` is the whole run's identity (recorded in
RESULTS.json.details.json, not used for resuming).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from eagle_cli.config import VQ3DConfig
from eagle_cli.errors import InputError
from eagle_cli.utils.io import atomic_write_json, read_json
from eagle_cli.vq2d.records import query_record_path
from eagle_cli.vq3d.job import VQ3DJob
from eagle_cli.vq3d.tasks import QueryTask


def parts_dir_of(out: Path) -> Path:
    """RESULTS.json -> RESULTS.json.parts/, the folder of the per-clip parts."""
    return Path(str(out) + ".parts")


def part_path(parts_dir: str | Path, clip_uid: str) -> Path:
    return Path(parts_dir) / f"{clip_uid}.json"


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
        f"{t.ai2d}_{t.qset2d}": _file_digest(query_record_path(job.records_base, clip_uid, t.ai2d, t.qset2d))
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


def vq3d_config_hash(cfg: VQ3DConfig, geometry: str, extra: dict) -> str:
    """16 hex digits of the SHA-256 of the VQ3D config, the geometry provider and `extra` (canonical JSON)."""
    blob = json.dumps({"vq3d": cfg.model_dump(mode="json"), "geometry": geometry, **extra}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def run_hash(job: VQ3DJob, align: str, sources: tuple[str, ...]) -> str:
    """The whole run's identity: config, provider, alignment and the four JSON inputs (path and content)."""
    inputs = [[str(Path(p).resolve()), hashlib.sha256(Path(p).read_bytes()).hexdigest()] for p in sources]
    return vq3d_config_hash(job.cfg.vq3d, job.geometry, {"align": align, "inputs": inputs})


def clip_part_hash(job: VQ3DJob, clip_uid: str, ctasks: list[QueryTask], align: str) -> str:
    """The key of a clip's part: the clip's own inputs only (module docstring)."""
    key = {"align": align, "tasks": [task_digest(t) for t in ctasks],
           "clip": clip_input_hashes(job, clip_uid, ctasks)}
    return vq3d_config_hash(job.cfg.vq3d, job.geometry, key)


def saved_part(part: Path, hc: str) -> dict | None:
    """The part saved at `part` if it is readable and has the key `hc`, else None (to be computed)."""
    if not part.exists():
        return None
    try:
        saved = read_json(part)
    except InputError:
        return None
    return saved if isinstance(saved, dict) and saved.get("config_hash") == hc else None


def write_part(parts_dir: str | Path, clip_uid: str, hc: str, info: dict, queries: list[dict]) -> None:
    """Save a clip's part (atomic): its key, the clip's geometry info and its queries' detail records."""
    atomic_write_json(part_path(parts_dir, clip_uid), {"config_hash": hc, "clip": info, "queries": queries})
