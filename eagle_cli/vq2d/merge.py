"""`eagle merge`: shard part files (`eagle predict vq2d --shard I/N`) -> the complete challenge file.

The output is built exactly as an unsharded `eagle predict vq2d` builds its PRED.json (the annotations'
order of videos, clips, annotations and query sets; one {bboxes, score} per valid query set), so merging
the N parts of a run gives the same bytes as the single-machine run.

Every valid query set of the annotations must come from exactly one part: a query set found in two
parts, or in none, is an error that names it (and, when the parts are shards of one partition, the
shard that is missing). `allow_missing` fills the missing ones in as the official writer does: an
empty track, score 0.

The parts must come from one config: each part's config hash (its "shard" entry, or the run config
PRED.json.config.json saved next to it) must agree, and that run config is then saved next to the merged
file too, as an unsharded run saves it. Run configs given among the parts (a `part_*.json` glob also
matches `part_0.json.config.json`) are skipped with a note.
"""

from __future__ import annotations

import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import data_schemas
from eagle_cli import inputs
from eagle_cli.config import SAVED_KEYS
from eagle_cli.errors import InputError, Problem
from eagle_cli.scale.shard import shard_of_clips
from eagle_cli.utils.io import atomic_write_json, read_json, refuse_overwrite
from eagle_cli.vq2d.challenge import build_predictions
from eagle_cli.vq2d.queries import iter_query_specs
from eval.constants import CHALLENGE


@dataclass
class MergeSummary:
    out: Path
    parts: int
    queries: int
    missing: int  # filled with empty tracks (allow_missing)
    skipped: list[str]  # run configs (PRED.json.config.json) given among the parts, not merged
    config_hash: str | None  # the parts' config hash, None when no part says


def _is_run_config(path: Path, obj: Any) -> bool:
    """The run config `eagle predict` saves next to PRED.json ({"config_hash", "config"})."""
    return path.name.endswith(".config.json") and isinstance(obj, dict) and set(obj) == SAVED_KEYS


def _config_of(path: Path, part: dict[str, Any]) -> tuple[str | None, dict | None]:
    """(config hash, saved run config or None) of a part: the hash from its "shard" entry, else from the
    run config saved next to it (PRED.json.config.json; for a `predict all --shard` part
    pred.shard-I-of-N.json, the shared pred.json.config.json)."""
    sh = part.get("shard")
    chash = sh.get("config_hash") if isinstance(sh, dict) and isinstance(sh.get("config_hash"), str) else None
    side = Path(f"{path}.config.json")
    shared = re.fullmatch(r"(.+)\.shard-\d+-of-\d+(\.[^.]+)", path.name)
    if not side.is_file() and shared:  # `predict all --shard`: its config is beside pred.json
        side = path.with_name(f"{shared.group(1)}{shared.group(2)}.config.json")
    saved = read_json(side) if side.is_file() else None
    if not _is_run_config(side, saved) or not isinstance(saved["config_hash"], str):
        return chash, None
    if chash is not None and saved["config_hash"] != chash:  # an older run's config: not this part's
        return chash, None
    return saved["config_hash"], saved


def _part_tracks(part: dict[str, Any], src: str, problems: list[Problem]) -> dict[str, tuple[dict, str]]:
    """key -> (track, JSON path in the part) for every query set the part predicts."""
    out: dict[str, tuple[dict, str]] = {}
    videos = (part.get("results") or {}).get("videos") if isinstance(part.get("results"), dict) else None
    if not isinstance(videos, list):
        problems.append(Problem(src, "results.videos", "a list (a VQ2D challenge/part file)",
                                type(videos).__name__))
        return out
    for vi, v in enumerate(videos):
        for ci, c in enumerate((v or {}).get("clips") or []):
            uid = (c or {}).get("clip_uid")
            for ai, p in enumerate((c or {}).get("predictions") or []):
                for qid, track in ((p or {}).get("query_sets") or {}).items():
                    path = f'results.videos[{vi}].clips[{ci}].predictions[{ai}].query_sets["{qid}"]'
                    if not isinstance(track, dict) or "bboxes" not in track or "score" not in track:
                        problems.append(Problem(src, path, "{bboxes, score}", repr(track)[:80]))
                        continue
                    out[f"{uid}/{ai}_{qid}"] = (track, path)
    return out


def merge_parts(
    parts: list[str | os.PathLike[str]],
    annotations_path: str | os.PathLike[str],
    out: str | os.PathLike[str],
    *,
    allow_missing: bool = False,
    overwrite: bool = False,
) -> MergeSummary:

    ann_path, out = Path(annotations_path), Path(out)
    if not parts:
        raise InputError("eagle merge: expected at least one part file (PRED.json of a --shard run)")
    inputs.raise_problems(
        inputs.check_input_file("--annotations", ann_path)
        + [p for k, f in enumerate(parts) for p in inputs.check_input_file(f"PARTS[{k}]", Path(f))]
        + inputs.check_output("--out", out, "file")
    )
    refuse_overwrite(out, overwrite)
    annotations = read_json(ann_path)
    data_schemas.check(annotations, "vq2d_annotations", str(ann_path))
    specs = list(iter_query_specs(annotations))
    wanted = {s.key: s for s in specs}
    problems: list[Problem] = []
    tracks: dict[str, dict] = {}
    seen_in: dict[str, str] = {}
    shards: dict[int, set[int]] = {}  # shard count -> indices given
    skipped: list[str] = []
    hashes: dict[str, str] = {}  # config hash -> the first part that has it
    saved_config: dict[str, dict] = {}  # config hash -> a run config saved next to a part
    for f in parts:
        src = str(f)
        part = read_json(Path(f))
        if _is_run_config(Path(f), part):
            skipped.append(src)
            continue
        if not isinstance(part, dict):
            problems.append(Problem(src, "", "a VQ2D challenge/part file (an object)", type(part).__name__))
            continue
        if part.get("challenge") != CHALLENGE:
            problems.append(Problem(src, "challenge", repr(CHALLENGE), repr(part.get("challenge"))))
        if part.get("version") != annotations.get("version"):
            problems.append(Problem(src, "version", f"{annotations.get('version')!r} (from {ann_path})",
                                    repr(part.get("version"))))
        sh = part.get("shard")
        if isinstance(sh, dict) and isinstance(sh.get("count"), int) and isinstance(sh.get("index"), int):
            shards.setdefault(sh["count"], set()).add(sh["index"])
        chash, saved = _config_of(Path(f), part)
        if chash is not None:
            if hashes and chash not in hashes:
                h0, f0 = next(iter(hashes.items()))
                problems.append(Problem(src, "shard.config_hash", f"{h0}, the config of {f0} (one run's "
                                        "parts)", f"{chash} (a run with another config)"))
            hashes.setdefault(chash, src)
            if saved is not None:
                saved_config.setdefault(chash, saved)
        for key, (track, path) in _part_tracks(part, src, problems).items():
            if key not in wanted:
                problems.append(Problem(src, path, f"a valid query set of {ann_path}",
                                        f"{key} (not in the annotations)"))
                continue
            if key in seen_in:
                problems.append(Problem(src, path, "each query set in one part only",
                                        f"{key} also in {seen_in[key]}"))
                continue
            seen_in[key] = src
            tracks[key] = track
    if skipped and len(skipped) == len(parts):
        raise InputError(f"eagle merge: every file given is a run config ({', '.join(skipped)}), not a part "
                         "file; give the PRED.json files of the --shard runs")
    if problems:
        raise InputError(f"eagle merge: {len(problems)} problem(s) in the part files", problems)
    missing = [s for s in specs if s.key not in tracks]
    if missing and not allow_missing:
        raise InputError(_missing_message(missing, shards, annotations, shard_of_clips),
                         [Problem(str(ann_path), s.path, "a prediction in one of the parts", "none")
                          for s in missing])
    if missing:
        print(f"warning: {len(missing)} query set(s) missing from the parts, written as empty tracks "
              "(--allow-missing)", file=sys.stderr)
    if skipped:
        print(f"note: skipped {len(skipped)} run config file(s) given among the parts: {', '.join(skipped)}",
              file=sys.stderr)
    chash = next(iter(hashes), None)
    if chash in saved_config:  # as an unsharded run saves it next to its PRED.json
        atomic_write_json(Path(f"{out}.config.json"), saved_config[chash], indent=2)
    atomic_write_json(out, build_predictions(annotations, tracks))
    return MergeSummary(out, len(parts) - len(skipped), len(specs), len(missing), skipped, chash)


def _missing_message(missing: list, shards: dict[int, set[int]], annotations: dict, shard_of_clips) -> str:
    head = f"eagle merge: {len(missing)} query set(s) of the annotations are in none of the parts"
    if len(shards) != 1:
        return head + " (use --allow-missing to write them as empty tracks)"
    (count, given), = shards.items()
    owner = shard_of_clips(annotations, count)
    lost = sorted({owner.get(s.clip_uid, -1) for s in missing} - {-1})
    absent = [k for k in lost if k not in given]
    names = ", ".join(f"{k}/{count}" for k in absent) or "none (the parts given are incomplete)"
    return (f"{head}; missing shard(s): {names} (parts given: "
            f"{', '.join(f'{k}/{count}' for k in sorted(given))}). Run the missing shard(s), or use "
            "--allow-missing to write their query sets as empty tracks")
