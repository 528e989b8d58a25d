"""Seeded cases for `eagle merge` and `eagle train` (and a Ray address that does not answer), on a tiny
`eagle synth --masks` set (tests/fuzz_data.py's size): damaged part files, output paths, stale parts,
damaged run folders and training data, resumes on other data, a full disk, Ctrl-C.

Every run must end with exit 0 and the right result, or exit 2 with one `error:` line that names the file
(and JSON path or option), with no traceback, nothing written or destroyed (the protected files are
compared byte for byte) and no temporary file left. Each case is one test named by its kind and seed, so a
failure can be replayed. `test_the_suite_has_teeth` turns checks into no-ops and sees their cases fail.

Training runs here use tests/test_train.py's tiny config; most cases fail before any step, and those that
must train past the checks use a stand-in step (`_fast_step`): these cases test the run folder's
bookkeeping, not learning. The Ctrl-C case trains for real and resumes to the uninterrupted run's tensors.
"""

from __future__ import annotations

import contextlib
import copy
import errno
import io
import json
import os
import shlex
import shutil
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from eagle_cli.cli.main import run_cli
from tests.fuzz_data import predict_2d, preprocess

# `make test` runs pytest with --dist loadgroup: one xdist worker takes the module, so its set is built once
pytestmark = pytest.mark.xdist_group("fuzz_merge_train")

SEED = 32
TRAIN_SETS = [
    "train.iterations=4",  # never the default's hundreds, even where a case expected a refusal trains
    "train.frames_per_episode=3",
    "train.max_span=6",
    "train.checkpoint_every=2",
    "train.lr=2e-3",
    "amm.n_init=4",
    "glm.n_init=4",
    "amm.n_update=2",
    "backbone.mobilenet_taps=s8",
    "train.feature_cache_mb=200",
]


@dataclass
class Set:
    root: Path
    parts: list[Path] = field(default_factory=list)
    finished: Path | None = None  # a 4-iteration run, uninterrupted
    stopped: Path | None = None  # the same run, Ctrl-C during iteration 3 (checkpoint at 2)
    stopped_err: str = ""

    @property
    def data(self) -> Path:  # the synth dataset: vq_train.json, dataset.json, masks/, clips/
        return self.root / "ds"

    @property
    def ann(self) -> Path:
        return self.data / "vq_train.json"

    @property
    def cache(self) -> Path:
        return self.root / "cache"

    @property
    def full(self) -> Path:
        return self.root / "full.json"


def train_args(t: Set, out: Path, *extra: str, annotations: Path | None = None,
               cache: Path | None = None) -> list[str]:
    argv = ["train", "--annotations", str(annotations or t.ann), "--cache", str(cache or t.cache),
            "--out", str(out), "--quiet"]
    for s in TRAIN_SETS:
        argv += ["--set", s]
    return argv + list(extra)


def _quiet(fn: Callable[[], int]) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = fn()
    return rc, err.getvalue()


@pytest.fixture(scope="module")
def tset(tmp_path_factory: pytest.TempPathFactory) -> Set:
    t = Set(tmp_path_factory.mktemp("fuzz_mt"))
    synth = ["synth", "--out", str(t.data), "--clips", "2", "--queries-per-clip", "2", "--frames", "40",
             "--resolution", "320x180", "--workers", "1", "--difficulty", "easy", "--seed", "3",
             "--split", "train", "--masks"]
    assert _quiet(lambda: run_cli(synth))[0] == 0
    assert _quiet(lambda: preprocess(t.ann, t.data / "clips", t.cache))[0] == 0
    assert _quiet(lambda: predict_2d(t.ann, t.cache, t.full))[0] == 0
    for i in range(2):  # the shards of the same run: they reuse the full run's query records
        part = t.root / "parts" / f"part{i}.json"
        shutil.copytree(f"{t.full}.queries", f"{part}.queries")
        assert _quiet(lambda p=part, i=i: predict_2d(t.ann, t.cache, p, "--shard", f"{i}/2"))[0] == 0
        t.parts.append(part)
    t.finished = t.root / "run_finished"
    assert _quiet(lambda: run_cli(train_args(t, t.finished, "--iterations", "4")))[0] == 0
    # Ctrl-C during iteration 3 of the same run (the first Ctrl-C raises KeyboardInterrupt in the loop)
    import eagle_cli.train.trainer as trainer

    real_step = trainer.step_losses

    def interrupted_at_3(*args: Any) -> dict:
        if args[-1] == 3:
            raise KeyboardInterrupt
        return real_step(*args)

    t.stopped = t.root / "run_stopped"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(trainer, "step_losses", interrupted_at_3)
        rc, t.stopped_err = _quiet(lambda: run_cli(train_args(t, t.stopped, "--iterations", "4")))
    assert rc == 130, t.stopped_err
    return t


def _outcome(rc: int, capsys: pytest.CaptureFixture[str], want: int | None = None) -> str:
    """Exit 0, or 2 with exactly one `error:` line; never a traceback. Returns stderr."""
    cap = capsys.readouterr()
    text = cap.out + cap.err
    assert "Traceback" not in text, text
    assert rc in (0, 2), (rc, text)
    if want is not None:
        assert rc == want, (rc, text)
    if rc == 2:
        assert sum(ln.startswith("error:") for ln in cap.err.splitlines()) == 1, cap.err
    return " ".join(cap.err.split())


def _files(*roots: Path) -> dict[str, bytes]:
    """Every file under the roots (or the root itself when it is a file), path -> bytes."""
    out = {}
    for r in roots:
        for f in [r] if r.is_file() else sorted(r.rglob("*")) if r.is_dir() else []:
            if f.is_file():
                out[str(f)] = f.read_bytes()
    return out


def _temps(*roots: Path) -> list[str]:
    return [str(f) for r in roots if r.is_dir() for f in r.rglob("*") if ".tmp" in f.name]


# ================================================================== merge
def _merge(parts: list[Path], ann: Path, out: Path, *extra: str) -> int:
    return run_cli(["merge", *map(str, parts), "--annotations", str(ann), "--out", str(out), *extra])


def _load_parts(t: Set) -> list[dict]:
    return [json.loads(p.read_text()) for p in t.parts]


def _write_parts(t: Set, objs: list[Any], where: Path, sidecars: bool = True) -> list[Path]:
    where.mkdir(parents=True, exist_ok=True)
    out = []
    for src, obj in zip(t.parts, objs, strict=True):
        dst = where / src.name
        dst.write_text(obj if isinstance(obj, str) else json.dumps(obj))
        if sidecars:
            shutil.copy(f"{src}.config.json", f"{dst}.config.json")
        out.append(dst)
    return out


def _tracks(p: dict) -> list[tuple[str, dict]]:
    """(JSON path, track) of every query set of a part."""
    return [
        (f'results.videos[{vi}].clips[{ci}].predictions[{ai}].query_sets["{q}"]', tr)
        for vi, v in enumerate(p["results"]["videos"])
        for ci, c in enumerate(v["clips"])
        for ai, a in enumerate(c["predictions"])
        for q, tr in a["query_sets"].items()
    ]


def _pick(rng: np.random.Generator, seq: list) -> Any:
    return seq[int(rng.integers(len(seq)))]


def _track(parts: list[dict], rng: np.random.Generator, min_boxes: int = 0) -> tuple[int, str, dict]:
    choices = [(k, path, tr) for k, p in enumerate(parts) for path, tr in _tracks(p)
               if len(tr["bboxes"]) >= min_boxes]
    return _pick(rng, choices)


# Each mutation changes the parts (list of parsed JSON) or the annotations, and returns what the error must
# say (fragments), or None when the merge must succeed.
def m_videos_int(t, parts, ann, rng):
    k = int(rng.integers(2))
    parts[k]["results"]["videos"] = [1]
    return [f"part{k}.json", "results.videos[0]"]


def m_clip_str(t, parts, ann, rng):
    k = int(rng.integers(2))
    parts[k]["results"]["videos"][0]["clips"][0] = "a-clip"
    return [f"part{k}.json", "results.videos[0].clips[0]"]


def m_query_sets_list(t, parts, ann, rng):
    k = int(rng.integers(2))
    pred = parts[k]["results"]["videos"][0]["clips"][0]["predictions"][0]
    pred["query_sets"] = list(pred["query_sets"].values())
    return [f"part{k}.json", "results.videos[0].clips[0].predictions[0].query_sets"]


def m_bboxes_str(t, parts, ann, rng):
    k, path, tr = _track(parts, rng)
    tr["bboxes"] = "none"
    return [f"part{k}.json", "bboxes"]


def m_score(t, parts, ann, rng):
    k, path, tr = _track(parts, rng)
    tr["score"] = _pick(rng, ["high", None, [1]])
    return [f"part{k}.json", "score"]


def m_box_value(t, parts, ann, rng):
    k, path, tr = _track(parts, rng, 1)
    box = _pick(rng, tr["bboxes"])
    key = _pick(rng, ["fno", "x1", "y2"])
    if rng.random() < 0.5:
        del box[key]
    else:
        box[key] = _pick(rng, [float("nan"), "3", None, 2.5 if key == "fno" else True])
    return [f"part{k}.json", "bboxes"]


def m_gap(t, parts, ann, rng):
    k, path, tr = _track(parts, rng, 3)
    del tr["bboxes"][int(rng.integers(1, len(tr["bboxes"]) - 1))]
    return [f"part{k}.json", f"{path}.bboxes", "contiguous"]


def m_results_list(t, parts, ann, rng):
    k = int(rng.integers(2))
    parts[k]["results"] = _pick(rng, [[], "x", None])
    return [f"part{k}.json", "results"]


def m_top_level(t, parts, ann, rng):
    k = int(rng.integers(2))
    parts[k] = _pick(rng, [[parts[k]], 3, None, True])
    return [f"part{k}.json", "an object"]


def m_not_json(t, parts, ann, rng):
    k = int(rng.integers(2))
    text = json.dumps(parts[k])
    parts[k] = text[: int(rng.integers(1, len(text) - 1))]
    return [f"part{k}.json", "JSON"]


def m_shard_entry(t, parts, ann, rng):
    k = int(rng.integers(2))
    sh = parts[k]["shard"]
    choice = int(rng.integers(3))
    if choice == 0:
        parts[k]["shard"] = "0/2"
    elif choice == 1:
        sh["index"] = _pick(rng, [2, -1, "0", 0.5])
    else:
        sh["config_hash"] = _pick(rng, [5, None, ["a"]])
    return [f"part{k}.json", "shard"]


def m_fingerprint_other(t, parts, ann, rng):
    k = int(rng.integers(2))
    mine = parts[k]["shard"]["annotations_fingerprint"]
    parts[k]["shard"]["annotations_fingerprint"] = other = f"{int(rng.integers(2**62)):016x}"
    return [f"part{k}.json", "shard.annotations_fingerprint", mine, other, str(ann)]


def m_fingerprint_missing(t, parts, ann, rng):
    k = int(rng.integers(2))
    del parts[k]["shard"]["annotations_fingerprint"]
    return [f"part{k}.json", "shard.annotations_fingerprint", "written before", "rerun"]


def m_annotations_changed(t, parts, ann, rng):
    """The parts are fine; the annotation file given to merge is not the one they were predicted on: the
    same uids, another query frame or visual crop."""
    a = json.loads(ann.read_text())
    qsets = [qs for v in a["videos"] for c in v["clips"] for x in c["annotations"]
             for qs in x["query_sets"].values() if qs.get("is_valid")]
    qs = _pick(rng, qsets)
    if rng.random() < 0.5:
        qs["query_frame"] -= 1
    else:
        qs["visual_crop"]["x"] += 1
    ann.write_text(json.dumps(a))
    theirs = parts[0]["shard"]["annotations_fingerprint"]
    return ["part0.json", "part1.json", theirs, str(ann), "another annotation file"]


def m_ok_empty_track(t, parts, ann, rng):
    k, path, tr = _track(parts, rng, 1)
    tr["bboxes"], tr["score"] = [], 0.0
    return None


def m_ok_extra_keys(t, parts, ann, rng):
    parts[int(rng.integers(2))]["note"] = {"by": "a person", "n": [1, 2]}
    return None


MERGE_KINDS: dict[str, Callable] = {
    f.__name__[2:]: f for f in (
        m_videos_int, m_clip_str, m_query_sets_list, m_bboxes_str, m_score, m_box_value, m_gap,
        m_results_list, m_top_level, m_not_json, m_shard_entry, m_fingerprint_other, m_fingerprint_missing,
        m_annotations_changed, m_ok_empty_track, m_ok_extra_keys,
    )
}


def _merge_case(t: Set, kind: str, seed: int, tmp: Path, capsys) -> None:
    rng = np.random.default_rng([SEED, 1, seed])
    tmp.mkdir(parents=True, exist_ok=True)
    parts = _load_parts(t)
    ann = tmp / "vq_train.json"
    shutil.copy(t.ann, ann)
    want = MERGE_KINDS[kind](t, parts, ann, rng)
    given = _write_parts(t, parts, tmp / "parts")
    out = tmp / "out" / "merged.json"
    protected = _files(tmp)
    capsys.readouterr()
    rc = _merge(given, ann, out)
    err = _outcome(rc, capsys, 0 if want is None else 2)
    assert not _temps(tmp)
    if want is not None:
        for fragment in want:
            assert fragment in err, (fragment, err)
        assert _files(tmp) == protected  # nothing written: no merged file, no run config
        return
    merged, full = json.loads(out.read_text()), json.loads(t.full.read_text())
    expect = copy.deepcopy(full)  # the parts' tracks, placed as the unsharded run places them
    by_key = {}
    for p in parts:
        for v in p["results"]["videos"]:
            for c in v["clips"]:
                for ai, a in enumerate(c["predictions"]):
                    for q, tr in a["query_sets"].items():
                        by_key[f"{c['clip_uid']}/{ai}_{q}"] = tr
    for v in expect["results"]["videos"]:
        for c in v["clips"]:
            for ai, a in enumerate(c["predictions"]):
                for q in a["query_sets"]:
                    a["query_sets"][q] = by_key[f"{c['clip_uid']}/{ai}_{q}"]
    assert merged == expect
    assert run_cli(["validate", "--gt", str(ann), "--pred", str(out)]) == 0
    capsys.readouterr()


@pytest.mark.parametrize("seed", range(2))
@pytest.mark.parametrize("kind", list(MERGE_KINDS))
def test_fuzz_merge_parts(tset: Set, tmp_path: Path, kind: str, seed: int, capsys) -> None:
    _merge_case(tset, kind, seed, tmp_path, capsys)


def test_merging_the_clean_parts_gives_the_unsharded_file(tset: Set, tmp_path: Path, capsys) -> None:
    out = tmp_path / "m.json"
    capsys.readouterr()
    assert _merge(tset.parts, tset.ann, out) == 0
    _outcome(0, capsys)
    assert out.read_bytes() == tset.full.read_bytes()
    assert Path(f"{out}.config.json").read_bytes() == Path(f"{tset.full}.config.json").read_bytes()
    # a whole-run file as the only part: merged with a warning (no fingerprint to check)
    assert _merge([tset.full], tset.ann, tmp_path / "w.json") == 0
    err = _outcome(0, capsys)
    assert "warning: 1 file(s) given as parts have no \"shard\" entry" in err
    assert (tmp_path / "w.json").read_bytes() == tset.full.read_bytes()


MERGE_OUTPUTS = ["exists", "annotations", "part", "part_sidecar", "under_file", "folder", "unwritable"]


@pytest.mark.parametrize("kind", MERGE_OUTPUTS)
def test_merge_output_paths(tset: Set, tmp_path: Path, kind: str, capsys) -> None:
    parts = _write_parts(tset, _load_parts(tset), tmp_path / "parts")
    ann = tmp_path / "vq_train.json"
    shutil.copy(tset.ann, ann)
    (tmp_path / "old.json").write_text("old")
    (tmp_path / "afile").write_text("a file")
    (tmp_path / "adir").mkdir()
    # a run config among the parts (as a glob gives them) whose part is gone: OUT.config.json would be it
    stale = tmp_path / "parts" / "gone.json.config.json"
    shutil.copy(f"{parts[0]}.config.json", stale)
    parts.append(stale)
    extra: list[str] = [] if kind == "exists" else ["--overwrite"]
    out = {"exists": tmp_path / "old.json", "annotations": ann, "part": parts[1],
           "part_sidecar": stale.with_name("gone.json"),
           "under_file": tmp_path / "afile" / "m.json", "folder": tmp_path / "adir",
           "unwritable": Path("/proc/eagle-merge-test.json")}[kind]
    protected = _files(tmp_path)
    capsys.readouterr()
    rc = _merge(parts, ann, out, *extra)
    err = _outcome(rc, capsys, 2)
    assert _files(tmp_path) == protected and not _temps(tmp_path)
    assert {"exists": "--overwrite", "annotations": "--annotations", "part": "PARTS[1]",
            "part_sidecar": "PARTS[2]", "under_file": "not a folder", "folder": "existing folder",
            "unwritable": "writable"}[kind] in err, err


def test_merge_overwrite_never_leaves_another_runs_config(tset: Set, tmp_path: Path, capsys) -> None:
    parts = _load_parts(tset)
    out = tmp_path / "m.json"
    side = Path(f"{out}.config.json")
    a = _write_parts(tset, parts, tmp_path / "a")
    assert _merge(a, tset.ann, out) == 0 and side.is_file()
    # parts of another config (same tracks here, so only the run config can tell)
    other = copy.deepcopy(parts)
    cfg_b = {"config_hash": "b" * 16, "config": {"method": "template", "note": "config B"}}
    for p in other:
        p["shard"]["config_hash"] = cfg_b["config_hash"]
    b = _write_parts(tset, other, tmp_path / "b", sidecars=False)
    for p in b:
        Path(f"{p}.config.json").write_text(json.dumps(cfg_b))
    assert _merge(b, tset.ann, out) == 2  # no --overwrite: refused, nothing changed
    assert json.loads(side.read_text())["config_hash"] != cfg_b["config_hash"]
    assert _merge(b, tset.ann, out, "--overwrite") == 0
    assert json.loads(side.read_text()) == cfg_b
    # parts without any run config: the old one goes
    c = _write_parts(tset, [{k: v for k, v in p.items() if k != "shard"} | {"shard": {
        kk: vv for kk, vv in p["shard"].items() if kk != "config_hash"}} for p in parts], tmp_path / "c",
        sidecars=False)
    assert _merge(c, tset.ann, out, "--overwrite") == 0
    assert out.read_bytes() == tset.full.read_bytes() and not side.exists()
    capsys.readouterr()


def test_merge_on_a_full_disk_changes_nothing(tset: Set, tmp_path: Path, monkeypatch, capsys) -> None:
    parts = _write_parts(tset, _load_parts(tset), tmp_path / "parts")
    out = tmp_path / "m.json"
    out.write_text("the previous merge")
    Path(f"{out}.config.json").write_text("its run config")
    protected = _files(tmp_path)

    def full(fd: int) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)
    capsys.readouterr()
    rc = _merge(parts, tset.ann, out, "--overwrite")
    err = _outcome(rc, capsys, 2)
    assert "No space left on device" in err and str(out) in err and "nothing was written" in err
    assert _files(tmp_path) == protected and not _temps(tmp_path)


# ================================================================== train
def _fast_step(loc, synth, real, tcfg, store, step: int) -> dict[str, float]:
    """A stand-in training step: a deterministic loss of the weights and the step's episode."""
    from eagle_cli.train.data import sample_episode

    ep = sample_episode(synth, real, tcfg.train, step)
    loss = sum((p.float() ** 2).sum() for p in loc.weights.parameters()) * 1e-3 * (1 + ep.reference % 3)
    loss.backward()
    v = float(loss.detach())
    return {"loss": v, "seg": v, "tck": 0.0}


def _copy_run(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


def _copy_data(t: Set, dst: Path) -> Path:
    """A copy of the annotations with their synth masks (not the videos)."""
    dst.mkdir(parents=True)
    shutil.copy(t.ann, dst / t.ann.name)
    shutil.copy(t.data / "dataset.json", dst / "dataset.json")
    shutil.copytree(t.data / "masks", dst / "masks")
    return dst / t.ann.name


def _jpeg(path: Path, rng: np.random.Generator) -> None:
    import cv2

    path.parent.mkdir(parents=True, exist_ok=True)
    assert cv2.imwrite(str(path), rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))


@dataclass
class TrainCase:
    argv: list[str]
    protect: list[Path]  # their bytes must not change
    absent: list[Path] = field(default_factory=list)  # must not exist afterwards (not created)
    says: list[str] = field(default_factory=list)  # in the error
    want: int = 2


def t_out_file(t, tmp, rng):
    out = tmp / "afile"
    out.write_text("x")
    return TrainCase(train_args(t, out), [out], says=["--out", "existing file"])


def t_out_under_file(t, tmp, rng):
    (tmp / "afile").write_text("x")
    out = tmp / "afile" / _pick(rng, ["run", "a/b"])
    return TrainCase(train_args(t, out), [tmp / "afile"], says=["--out", "not a folder"])


def t_out_unwritable(t, tmp, rng):
    return TrainCase(train_args(t, Path("/proc/eagle-train-test")), [], says=["--out", "writable"])


def t_out_is_cache(t, tmp, rng):
    out = t.cache / "run" if rng.random() < 0.5 else t.cache
    return TrainCase(train_args(t, out), [t.cache], [t.cache / "run"], says=["--out", "--cache"])


def t_model_as_checkpoint(t, tmp, rng):
    run = _copy_run(t.stopped, tmp / "run")
    shutil.copy(t.finished / "model.pt", run / "checkpoint.pt")
    return TrainCase(train_args(t, run, "--resume", "--iterations", "4"), [run],
                     says=[str(run / "checkpoint.pt"), "no training state"])


def t_checkpoint_state_dict_list(t, tmp, rng):
    run = _copy_run(t.stopped, tmp / "run")
    data = torch.load(run / "checkpoint.pt", weights_only=True)
    data["state_dict"] = list(data["state_dict"].values())
    torch.save(data, run / "checkpoint.pt")
    return TrainCase(train_args(t, run, "--resume", "--iterations", "4"), [run],
                     says=[str(run / "checkpoint.pt"), "'state_dict'", "found list"])


def t_log_truncated(t, tmp, rng):
    run = _copy_run(t.stopped, tmp / "run")
    text = (run / "log.jsonl").read_text()
    (run / "log.jsonl").write_text(text[: int(rng.integers(1, len(text) - 2))])
    return TrainCase(train_args(t, run, "--resume", "--iterations", "4"), [run],
                     says=[str(run / "log.jsonl"), "damaged training log"])


def t_log_rows(t, tmp, rng):
    run = _copy_run(t.stopped, tmp / "run")
    rows = [json.loads(x) for x in (run / "log.jsonl").read_text().splitlines()]
    k = int(rng.integers(len(rows)))
    how = int(rng.integers(3))
    if how == 0:
        del rows[k]["iteration"]
    elif how == 1:
        del rows[k]
    else:
        rows[k]["loss"] = "low"
    (run / "log.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return TrainCase(train_args(t, run, "--resume", "--iterations", "4"), [run],
                     says=[str(run / "log.jsonl")])


def t_dataset_json(t, tmp, rng):
    ann = _copy_data(t, tmp / "data")
    ds = ann.parent / "dataset.json"
    text = ds.read_text()
    ds.write_text(_pick(rng, [text[: len(text) // 2], '{"clips": 3}', "[]", '{"clips": [{"clip_uid": 1}]}',
                              text.replace('"object_id": ', '"object_id": "x', 1)]))
    out = tmp / "run"
    return TrainCase(train_args(t, out, annotations=ann), [ann.parent], [out], says=[str(ds)])


def t_masks_npz(t, tmp, rng):
    ann = _copy_data(t, tmp / "data")
    npz = _pick(rng, sorted((ann.parent / "masks").glob("*.npz")))
    how = int(rng.integers(3))
    if how == 0:
        npz.write_bytes(b"not a zip file at all")
    elif how == 1:
        npz.write_bytes(npz.read_bytes()[:200])  # truncated
    else:
        np.savez(npz.with_suffix(""), ids=np.zeros((3, 4), np.uint8))  # another shape
    out = tmp / "run"
    return TrainCase(train_args(t, out, annotations=ann), [ann.parent], [out], says=[str(npz)])


def t_finished_no_checkpoint(t, tmp, rng):
    run = _copy_run(t.finished, tmp / "run")
    (run / "checkpoint.pt").unlink()
    extra = _pick(rng, [["--iterations", "4"], ["--resume", "--iterations", "4"], ["--iterations", "6"]])
    return TrainCase(train_args(t, run, *extra), [run], says=[str(run), "--overwrite"])


def t_resume_other_annotations(t, tmp, rng):
    ann = _copy_data(t, tmp / "data")
    a = json.loads(ann.read_text())
    box = a["videos"][0]["clips"][0]["annotations"][0]["query_sets"]["1"]["response_track"][0]
    box["width"] += 2  # the ground truth trained on
    ann.write_text(json.dumps(a))
    run = _copy_run(t.stopped, tmp / "run")
    saved = torch.load(run / "checkpoint.pt", weights_only=True)["train"]["data"]["annotations"]
    return TrainCase(train_args(t, run, "--resume", "--iterations", "4", annotations=ann), [run],
                     says=[str(run / "checkpoint.pt"), "train.data.annotations", saved, "--annotations"])


def t_resume_other_cache(t, tmp, rng):
    cache = tmp / "cache"
    assert preprocess(t.ann, t.data / "clips", cache, "--blur-window", "3") == 0
    run = _copy_run(t.stopped, tmp / "run")
    return TrainCase(train_args(t, run, "--resume", "--iterations", "4", cache=cache), [run],
                     says=["train.data.cache", "--cache"])


def t_resume_fewer_iterations(t, tmp, rng):
    run = _copy_run(t.finished, tmp / "run")
    n = _pick(rng, ["1", "2", "3"])
    return TrainCase(train_args(t, run, "--resume", "--iterations", n), [run],
                     says=[str(run / "checkpoint.pt"), "iteration 4", "cannot go back"])


def t_rerun_finished(t, tmp, rng):
    run = _copy_run(t.finished, tmp / "run")
    return TrainCase(train_args(t, run, "--iterations", _pick(rng, ["4", "6"])), [run],
                     says=["--resume", "--overwrite"])


def t_real_missing_masks(t, tmp, rng):
    real = tmp / "real"
    seq = real / "davis2016" / "blackswan"
    for k in range(3):
        _jpeg(seq / "frames" / f"{k:05d}.jpg", rng)
    if rng.random() < 0.5:  # one mask missing
        (seq / "masks").mkdir()
        for k in (0, 2):
            _jpeg(seq / "masks" / f"{k:05d}.png", rng)
        says = ["masks", "00001.jpg"]
    else:  # no masks folder
        says = ["blackswan", "no masks/"]
    out = tmp / "run"
    argv = ["train", "--real", str(real), "--out", str(out), "--quiet", *[x for s in TRAIN_SETS for x in
                                                                         ("--set", s)]]
    return TrainCase(argv, [real], [out], says=says)


def t_ok_overwrite_finished(t, tmp, rng):
    """--overwrite on a finished run: a new run (exit 0)."""
    run = _copy_run(t.finished, tmp / "run")
    return TrainCase(train_args(t, run, "--overwrite", "--iterations", "2"), [], want=0)


def t_ok_resume_longer(t, tmp, rng):
    """--resume with more iterations on the same data: continues (exit 0)."""
    run = _copy_run(t.stopped, tmp / "run")
    return TrainCase(train_args(t, run, "--resume", "--iterations", _pick(rng, ["4", "6"])), [], want=0)


TRAIN_KINDS: dict[str, Callable] = {
    f.__name__[2:]: f for f in (
        t_out_file, t_out_under_file, t_out_unwritable, t_out_is_cache, t_model_as_checkpoint,
        t_checkpoint_state_dict_list, t_log_truncated, t_log_rows, t_dataset_json, t_masks_npz,
        t_finished_no_checkpoint, t_resume_other_annotations, t_resume_other_cache, t_resume_fewer_iterations,
        t_rerun_finished, t_real_missing_masks, t_ok_overwrite_finished, t_ok_resume_longer,
    )
}


def _train_case(t: Set, kind: str, seed: int, tmp: Path, capsys, monkeypatch) -> None:
    import eagle_cli.train.trainer as trainer

    monkeypatch.setattr(trainer, "step_losses", _fast_step)
    rng = np.random.default_rng([SEED, 2, seed])
    tmp.mkdir(parents=True, exist_ok=True)
    case = TRAIN_KINDS[kind](t, tmp, rng)
    protected = _files(*case.protect)
    capsys.readouterr()
    rc = run_cli(case.argv)
    err = _outcome(rc, capsys, case.want)
    for fragment in case.says:
        assert fragment in err, (fragment, err)
    assert _files(*case.protect) == protected
    for p in case.absent:
        assert not p.exists(), p
    assert not _temps(tmp, t.cache)


# kinds whose case does not depend on the seed run once (seed 0); a skip would count as a pass
UNSEEDED = ("out_file", "out_unwritable", "resume_other_cache", "ok_overwrite_finished")
TRAIN_CASES = [(kind, seed) for kind in TRAIN_KINDS for seed in range(2) if not (seed and kind in UNSEEDED)]


@pytest.mark.parametrize(("kind", "seed"), TRAIN_CASES)
def test_fuzz_train(tset: Set, tmp_path: Path, kind: str, seed: int, capsys, monkeypatch) -> None:
    _train_case(tset, kind, seed, tmp_path, capsys, monkeypatch)


def test_ctrl_c_says_what_was_saved_and_its_resume_command_repeats_the_run(tset: Set, capsys) -> None:
    """The fixture's run was interrupted during iteration 3 (checkpoints every 2): the message names the
    checkpoint's iteration and file and the exact command; running that command gives the tensors, the
    optimizer state and the log of the uninterrupted run."""
    from eagle_cli.model.checkpoint import read_checkpoint

    err = " ".join(tset.stopped_err.split())
    ckpt = tset.stopped / "checkpoint.pt"
    assert f"interrupted during iteration 3: {ckpt} holds the run after iteration 2 of 4" in err, err
    assert "Traceback" not in err and not _temps(tset.stopped)
    cmd = tset.stopped_err.split("Resume with:\n")[1].strip().splitlines()[0].strip()
    argv = shlex.split(cmd)
    assert argv[:2] == ["eagle", "train"] and "--resume" in argv
    run = tset.root / "run_resumed"
    shutil.copytree(tset.stopped, run)
    argv = [str(run) if a == str(tset.stopped) else a for a in argv[1:]]
    capsys.readouterr()
    assert run_cli(argv) == 0
    _outcome(0, capsys)
    for name in ("model.pt", "checkpoint.pt"):
        a, b = read_checkpoint(tset.finished / name), read_checkpoint(run / name)
        assert a["state_dict"].keys() == b["state_dict"].keys()
        assert all(torch.equal(a["state_dict"][k], b["state_dict"][k]) for k in a["state_dict"])
    ta = read_checkpoint(tset.finished / "checkpoint.pt")["train"]
    tb = read_checkpoint(run / "checkpoint.pt")["train"]
    assert ta["iteration"] == tb["iteration"] == 4 and ta["data"] == tb["data"]
    for k, st in ta["optimizer"]["state"].items():
        assert all(torch.equal(v, tb["optimizer"]["state"][k][n]) for n, v in st.items())

    def strip(p: Path) -> list[dict]:
        rows = [json.loads(x) for x in p.read_text().splitlines()]
        return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]

    assert strip(tset.finished / "log.jsonl") == strip(run / "log.jsonl")


def test_a_full_disk_while_checkpointing_is_one_error_and_leaves_no_temp_file(
    tset: Set, tmp_path: Path, capsys, monkeypatch
) -> None:
    import eagle_cli.model.checkpoint as checkpoint
    import eagle_cli.train.trainer as trainer

    monkeypatch.setattr(trainer, "step_losses", _fast_step)
    real_save = torch.save

    def full_disk(obj: Any, f: Any, *a: Any, **kw: Any) -> None:
        buf = io.BytesIO()
        real_save(obj, buf)
        Path(f).write_bytes(buf.getvalue()[: len(buf.getvalue()) // 3])  # part of it, then the disk is full
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(checkpoint.torch, "save", full_disk)
    run = tmp_path / "run"
    capsys.readouterr()
    rc = run_cli(train_args(tset, run, "--iterations", "4"))
    err = _outcome(rc, capsys, 2)
    assert f"{run / 'checkpoint.pt'}: cannot write (No space left on device)" in err
    assert not _temps(tmp_path) and not (run / "checkpoint.pt").exists()
    # a full disk when the finished model is written: the checkpoint (iteration 4) stays, resumable
    monkeypatch.setattr(checkpoint.torch, "save", lambda obj, f, *a, **kw: (
        full_disk(obj, f) if Path(f).name.startswith("model.pt") else real_save(obj, f, *a, **kw)))
    rc = run_cli(train_args(tset, run, "--iterations", "4", "--overwrite"))
    err = _outcome(rc, capsys, 2)
    assert f"{run / 'model.pt'}: cannot write" in err and not _temps(tmp_path)
    monkeypatch.setattr(checkpoint.torch, "save", real_save)
    assert run_cli(train_args(tset, run, "--iterations", "4", "--resume")) == 0
    _outcome(0, capsys)
    assert (run / "model.pt").is_file()


def test_a_checkpoint_whose_state_dict_is_a_list_is_refused_by_predict(tset: Set, tmp_path: Path,
                                                                        capsys) -> None:
    data = torch.load(tset.finished / "model.pt", weights_only=True)
    data["state_dict"] = list(data["state_dict"].values())
    bad = tmp_path / "bad.pt"
    torch.save(data, bad)
    out = tmp_path / "p.json"
    capsys.readouterr()
    rc = predict_2d(tset.ann, tset.cache, out, "--method", "eagle", "--checkpoint", str(bad))
    err = _outcome(rc, capsys, 2)
    assert f"{bad}: checkpoint entry 'state_dict'" in err and not out.exists()


# ================================================================== ray
def test_a_ray_address_that_does_not_answer_fails_fast_naming_it(tset: Set, tmp_path: Path, capsys) -> None:
    out = tmp_path / "p.json"
    t0 = time.perf_counter()
    capsys.readouterr()
    rc = predict_2d(tset.ann, tset.cache, out, "--executor", "ray", "--ray-address", "127.0.0.1:1")
    err = _outcome(rc, capsys, 2)
    assert time.perf_counter() - t0 < 30
    assert "--ray-address 127.0.0.1:1" in err and not out.exists()


def test_ray_joins_with_a_probe_and_one_bounded_attempt(monkeypatch) -> None:
    """No Ray cluster needed: a stand-in `ray` module. A probe that times out names the address; a port
    that answers but is no Ray cluster gets one connection attempt (RAY_gcs_server_port_wait_time_s=1),
    and the user's own setting of it is kept."""
    import sys
    import types

    from eagle_cli.errors import InputError
    from eagle_cli.scale import executor

    seen: list[str | None] = []
    fake = types.ModuleType("ray")
    fake.is_initialized = lambda: False  # type: ignore[attr-defined]

    def init(**kw: Any) -> None:
        seen.append(os.environ.get(executor.RAY_RETRIES_ENV))
        raise ConnectionError(f"Failed to connect to Ray cluster at {kw['address']}")

    fake.init = init  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "ray", fake)
    monkeypatch.delenv(executor.RAY_RETRIES_ENV, raising=False)
    with socket.socket() as srv:
        srv.bind(("127.0.0.1", 0))
        srv.listen(1)
        address = f"127.0.0.1:{srv.getsockname()[1]}"
        opts = executor.ExecutorOptions("ray", address)
        with pytest.raises(InputError, match=f"--ray-address {address}"), executor.ray_session(opts):
            pass
        assert seen == ["1"] and executor.RAY_RETRIES_ENV not in os.environ
        monkeypatch.setenv(executor.RAY_RETRIES_ENV, "7")
        with pytest.raises(InputError), executor.ray_session(opts):
            pass
        assert seen == ["1", "7"] and os.environ[executor.RAY_RETRIES_ENV] == "7"

    def no_answer(*a: Any, **kw: Any) -> None:
        raise TimeoutError("timed out")

    monkeypatch.setattr(socket, "create_connection", no_answer)
    unreachable = executor.ExecutorOptions("ray", "ray://10.9.8.7:6379")
    said = r"--ray-address ray://10\.9\.8\.7:6379: nothing answers .*no answer within"
    with pytest.raises(InputError, match=said), executor.ray_session(unreachable):
        pass
    assert len(seen) == 2  # never reached ray.init


# ================================================================== teeth
def test_the_suite_has_teeth(tset: Set, tmp_path: Path, capsys, monkeypatch) -> None:
    """With a check turned into a no-op, its case fails: the parts' fingerprints (a part of another
    annotation file is merged, exit 0), the parts' schema (a garbage track), the training data's
    fingerprints (a resume on other annotations trains on) and a finished run's protection (its model
    is replaced)."""
    import eagle_cli.train.trainer as trainer
    import eagle_cli.vq2d.merge as merge

    with monkeypatch.context() as mp:
        mp.setattr(merge, "_shard_problems", lambda *a: [])
        with pytest.raises(AssertionError):
            _merge_case(tset, "fingerprint_other", 0, tmp_path / "m", capsys)
    with monkeypatch.context() as mp:  # no schema check of the parts: a garbage track gets through
        mp.setattr(merge.data_schemas, "check", lambda *a: None)
        with pytest.raises(Exception):  # noqa: B017 - an assertion of the case, or the traceback itself
            _merge_case(tset, "bboxes_str", 0, tmp_path / "s", capsys)
    checks = [("_fingerprint_problems", lambda *a: [], "resume_other_annotations"),
              ("_run_folder_problems", lambda *a: None, "rerun_finished")]
    for name, noop, kind in checks:
        with monkeypatch.context() as mp:
            mp.setattr(trainer, name, noop)
            with pytest.raises(AssertionError):
                _train_case(tset, kind, 0, tmp_path / kind, capsys, mp)
    capsys.readouterr()
