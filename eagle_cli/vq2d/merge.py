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

Every part is checked in full before anything is written: its shape (the challenge schema, JSON path,
expected and found), its header, contiguous tracks, and its provenance. A `--shard` part's "shard" entry
carries the config hash and `annotations_fingerprint` (`annotations_fingerprint` below: the valid query
sets' uids, query frames and visual crops); a part predicted on an annotation file with another
fingerprint is refused, naming both fingerprints and both files. A shard part without a fingerprint
(written before parts carried one) is refused too, with how to rewrite it cheaply: delete it and rerun its
shard's command, which reuses every saved query record. A whole-run PRED.json (no "shard" entry) given as
a part has no fingerprint to check: it is merged with a warning.

The output is never one of the inputs, an existing file is replaced only with `overwrite`, and the merged
file and its run config are written as one step: both go to temporary files first (a full disk fails
there, with one error and no temporary file left), then the old run config is removed, the merged file
renamed into place and the new run config beside it. So a merged file is never left beside the run config
of another run (`--overwrite` with parts that carry no run config removes the old one).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import sys
import tempfile
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import data_schemas
from eagle_cli import inputs
from eagle_cli.config import SAVED_KEYS
from eagle_cli.errors import InputError, Problem
from eagle_cli.scale.shard import shard_of_clips
from eagle_cli.utils.io import read_json
from eagle_cli.vq2d.challenge import build_predictions
from eagle_cli.vq2d.queries import QuerySpec, iter_query_specs
from eval.constants import CHALLENGE

FINGERPRINT_KEY = "annotations_fingerprint"  # in a part's "shard" entry


@dataclass
class MergeSummary:
    out: Path
    parts: int
    queries: int
    missing: int  # filled with empty tracks (allow_missing)
    skipped: list[str]  # run configs (PRED.json.config.json) given among the parts, not merged
    config_hash: str | None  # the parts' config hash, None when no part says


def annotations_fingerprint(specs: Iterable[QuerySpec]) -> str:
    """sha256 (16 hex digits) of what a prediction depends on in an annotation file: every valid query
    set's (clip uid, annotation index, query-set id, video uid, query frame, visual crop), independent of
    the order of videos and clips. The response tracks (the ground truth) do not enter it."""
    rows = sorted(
        json.dumps([s.key, s.video_uid, s.query_frame, s.visual_crop], sort_keys=True, default=str)
        for s in specs
    )
    return hashlib.sha256("\n".join(rows).encode("utf-8")).hexdigest()[:16]


def _shard_problems(src: str, sh: Any, fingerprint: str, ann_path: Path) -> list[Problem]:
    """The "shard" entry of a `--shard` part: index/count, and the annotations' fingerprint."""
    if not isinstance(sh, dict):
        return [Problem(src, "shard", "an object {index, count, config_hash, annotations_fingerprint}",
                        type(sh).__name__)]
    out: list[Problem] = []
    idx, count = sh.get("index"), sh.get("count")
    if not (type(idx) is int and type(count) is int and 0 <= idx < count):
        out.append(Problem(src, "shard", "integers 0 <= index < count", f"index {idx!r}, count {count!r}"))
    if "config_hash" in sh and not isinstance(sh["config_hash"], str):
        out.append(Problem(src, "shard.config_hash", "a string", repr(sh["config_hash"])[:80]))
    have = sh.get(FINGERPRINT_KEY)
    if have is None:
        out.append(Problem(
            src, f"shard.{FINGERPRINT_KEY}", f"{fingerprint}, the fingerprint of {ann_path}",
            "none: a part written before parts carried one. Delete it and rerun its shard's `eagle predict "
            "vq2d ... --shard I/N` command (its saved query records are reused), then merge again"))
    elif have != fingerprint:
        out.append(Problem(
            src, f"shard.{FINGERPRINT_KEY}", f"{fingerprint}, the fingerprint of {ann_path}",
            f"{have!r}: predicted on another annotation file (its query sets' uids, query frames or visual "
            "crops differ); rerun the shard on this one"))
    return out


def _contiguity_problems(src: str, path: str, track: dict) -> list[Problem]:
    """A track's boxes cover frames t_start..t_end once each (else the official scorer fails)."""
    fnos = [b["fno"] for b in track["bboxes"]]
    if not fnos or len(fnos) == max(fnos) - min(fnos) + 1:
        return []
    return [Problem(src, f"{path}.bboxes", "a contiguous track (frames t_start..t_end, one box each)",
                    f"{len(fnos)} boxes over frames {min(fnos)}..{max(fnos)}")]


def _write_outputs(files: list[tuple[Path, bytes | None]]) -> None:
    """Write [(path, bytes or None = remove it)] as one step: every file to a temporary file beside it
    (flushed and fsync'ed), then the removals, then the renames in the order given. A failure while
    writing (a full disk) changes nothing and leaves no temporary file; it is one InputError."""
    tmps: list[tuple[Path, Path]] = []
    target = files[0][0]
    written = False  # True once the first removal or rename has changed something
    try:
        for target, data in files:
            if data is None:
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
            tmps.append((target, Path(name)))
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
            os.chmod(name, 0o666 & ~_UMASK)
        written = True
        for target, data in files:
            if data is None:
                target.unlink(missing_ok=True)
        for target, tmp in tmps:
            os.replace(tmp, target)
    except OSError as exc:
        done = "" if written else "; nothing was written"
        raise InputError(f"{target}: cannot write ({exc.strerror or exc}){done}") from None
    finally:
        for _, tmp in tmps:
            tmp.unlink(missing_ok=True)


_UMASK = os.umask(0)
os.umask(_UMASK)


def _json_bytes(obj: Any, indent: int | None = None) -> bytes:
    """As eagle_cli.utils.io.atomic_write_json writes it."""
    return (json.dumps(obj, indent=indent, allow_nan=True) + "\n").encode("utf-8")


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
    """key -> (track, JSON path in the part) for every query set the part predicts. `part` has passed
    the challenge schema (data_schemas "vq2d_predictions"), so every level has its shape."""
    out: dict[str, tuple[dict, str]] = {}
    for vi, v in enumerate(part["results"]["videos"]):
        for ci, c in enumerate(v["clips"]):
            uid = c["clip_uid"]
            for ai, p in enumerate(c["predictions"]):
                for qid, track in p["query_sets"].items():
                    path = f'results.videos[{vi}].clips[{ci}].predictions[{ai}].query_sets["{qid}"]'
                    problems += _contiguity_problems(src, path, track)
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
    given = [("--annotations", ann_path), *((f"PARTS[{k}]", Path(f)) for k, f in enumerate(parts))]
    inputs.raise_problems(
        inputs.check_input_file("--annotations", ann_path)
        + [p for k, f in enumerate(parts) for p in inputs.check_input_file(f"PARTS[{k}]", Path(f))]
        # --out is none of the inputs, nor is the run config written beside it (replaced or removed)
        + inputs.check_outputs_vs_inputs([("--out", out)], given, overwrite=overwrite)
        + inputs.check_outputs_vs_inputs([("--out", Path(f"{out}.config.json"))], given, overwrite=None)
    )
    annotations = read_json(ann_path)
    data_schemas.check(annotations, "vq2d_annotations", str(ann_path))
    specs = list(iter_query_specs(annotations))
    wanted = {s.key: s for s in specs}
    fingerprint = annotations_fingerprint(specs)
    problems: list[Problem] = []
    unchecked: list[str] = []  # whole-run files given as parts: no fingerprint to check
    tracks: dict[str, dict] = {}
    seen_in: dict[str, str] = {}
    shards: dict[int, set[int]] = {}  # shard count -> indices given
    skipped: list[str] = []
    hashes: dict[str, str] = {}  # config hash -> the first part that has it
    saved_config: dict[str, dict] = {}  # config hash -> a run config saved next to a part
    for f in parts:
        src = str(f)
        try:
            part = read_json(Path(f))
        except InputError as exc:  # not JSON, not UTF-8: reported with the others, nothing written
            problems += exc.problems or [Problem(src, "", "a JSON part file", exc.message)]
            continue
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
        try:
            data_schemas.check(part, "vq2d_predictions", src)
        except InputError as exc:  # the wrong shape: every problem, by JSON path
            problems += [p for p in exc.problems if p.path not in ("challenge", "version")] or [
                Problem(src, "", "a VQ2D challenge/part file", exc.message)]
            continue
        sh = part.get("shard")
        if "shard" not in part:
            unchecked.append(src)
        else:
            shard_problems = _shard_problems(src, sh, fingerprint, ann_path)
            problems += shard_problems
            if shard_problems:
                continue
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
    if unchecked:
        print(f"warning: {len(unchecked)} file(s) given as parts have no \"shard\" entry (not `--shard` part "
              f"files), so nothing says which annotation file they were predicted on: {', '.join(unchecked)}",
              file=sys.stderr)
    chash = next(iter(hashes), None)
    side = Path(f"{out}.config.json")
    # the old run config goes, the merged file comes, its run config (as an unsharded run saves it) beside it
    _write_outputs([
        (side, None),
        (out, _json_bytes(build_predictions(annotations, tracks))),
        *([(side, _json_bytes(saved_config[chash], indent=2))] if chash in saved_config else []),
    ])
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
