"""Seeded fuzzing of preprocess, predict vq2d and predict vq3d with mutated annotations, caches, videos,
geometry sidecars, 2D predictions and option values, on a tiny synth set (tests/fuzz_data.py).

Every run must end with exit 0, or exit 2 and an `error:` line (preprocess: or exit 1 with the failed
clip in its summary), and never with a traceback. A finished output must equal what a clean run writes
on the same inputs: a fresh output path for predict (no earlier records or parts to reuse), a fresh
cache folder for preprocess. Each case is one test, named by its seed, so a failure can be replayed.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.fuzz_data import TinySet, make_tiny_set, predict_2d, predict_3d, predictions_of, preprocess

SEED = 17
CASES = {"options": 12, "annotations": 14, "cache": 12, "video": 4, "vq3d": 10}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> TinySet:
    t = make_tiny_set(tmp_path_factory.mktemp("fuzz"))
    assert predict_3d(t, t.pred2d, t.root / "r3.json") == 0
    return t


def _outcome(rc: int, capsys: pytest.CaptureFixture[str], allow_failed_clips: bool = False) -> str:
    """Check the invariants of one run; returns its stderr."""
    cap = capsys.readouterr()
    text = cap.out + cap.err
    assert "Traceback" not in text, text
    allowed = (0, 1, 2) if allow_failed_clips else (0, 2)
    assert rc in allowed, (rc, text)
    if rc == 2:
        assert any(ln.startswith("error:") for ln in cap.err.splitlines()), text
    if rc == 1:
        assert "failed" in cap.out, text
    return cap.err


def _random_json(rng: np.random.Generator) -> Any:
    return [None, -1, 0, 1, 10**9, -3.5, float("nan"), "7", "", [], {}, [1, 2], {"a": 1}, True][
        int(rng.integers(14))
    ]


def _pick(rng: np.random.Generator, seq: list) -> Any:
    return seq[int(rng.integers(len(seq)))]


# ------------------------------------------------------------------ options
PREDICT_OPTIONS: list[tuple[str, list[str]]] = [
    ("--workers", ["-1", "0", "1", "2", "x"]),
    ("--limit", ["-1", "0", "1", "3", "99"]),
    ("--device", ["cpu", "gpu", "cuda:x", "", "cuda:99"]),
    ("--scan", ["forward", "sideways"]),
    ("--method", ["template", "tracker"]),
    (
        "--set",
        [
            "postprocess.median_window=4",
            "postprocess.median_window=3",
            "postprocess.median_window=0",
            "postprocess.peak_ratio=.nan",
            "postprocess.peak_ratio=2",
            "postprocess.window_ratio=0.5",
            "template.work_size=0",
            "runner.workers=-3",
            "nosuch.key=1",
            "postprocess=3",
            "postprocess.missing_box=shrink",
            "template.scales=[]",
            "postprocess.crop_exclusion=-5",
            "a.b=[",
        ],
    ),
]
PREPROCESS_OPTIONS: list[tuple[str, list[str]]] = [
    ("--size", ["0", "-1", "8", "64", "nan"]),
    ("--time-offset", ["nan", "inf", "-inf", "0.1", "1e308"]),
    ("--blur-window", ["0", "-5", "3"]),
    ("--workers", ["-1", "0", "2"]),
    (
        "--set",
        [
            "preprocess.jpeg_quality=0",
            "preprocess.jpeg_quality=101",
            "preprocess.jpeg_quality=50",
            "preprocess.blur_ratio=-1",
            "preprocess.size=9000",
            "preprocess.nope=1",
        ],
    ),
]


def _bad_out(rng: np.random.Generator, tmp: Path, name: str) -> Path:
    blocker = tmp / "blocker"
    blocker.write_text("x")
    return _pick(rng, [tmp / name, tmp / "new" / "deeper" / name, blocker / name, Path("/proc") / name, tmp])


@pytest.mark.parametrize("case", range(CASES["options"]))
def test_fuzz_options(tiny: TinySet, tmp_path: Path, case: int, capsys) -> None:
    rng = np.random.default_rng([SEED, 1, case])
    opts = [
        PREDICT_OPTIONS[i] for i in rng.choice(len(PREDICT_OPTIONS), int(rng.integers(1, 4)), replace=False)
    ]
    argv = [a for flag, values in opts for a in (flag, _pick(rng, values))]
    out = _bad_out(rng, tmp_path, "p.json") if rng.random() < 0.4 else tmp_path / "p.json"
    rc = predict_2d(tiny.ann_path, tiny.cache, out, *argv)
    _outcome(rc, capsys)
    if rc == 0:  # a resumed run (all records reused) writes the same file as the fresh one
        first = out.read_text()
        out.unlink()
        assert predict_2d(tiny.ann_path, tiny.cache, out, *argv) == 0
        assert out.read_text() == first
        capsys.readouterr()
    pre = [
        PREPROCESS_OPTIONS[i]
        for i in rng.choice(len(PREPROCESS_OPTIONS), int(rng.integers(1, 3)), replace=False)
    ]
    argv = [a for flag, values in pre for a in (flag, _pick(rng, values))]
    cache = _bad_out(rng, tmp_path, "cache") if rng.random() < 0.4 else tmp_path / "cache"
    rc = preprocess(tiny.ann_path, tiny.clips, cache, *argv)
    _outcome(rc, capsys, allow_failed_clips=True)


# ------------------------------------------------------------------ annotations
def _mutate_annotations(ann: dict, tiny: TinySet, rng: np.random.Generator) -> None:
    q = _pick(rng, tiny.queries)
    qs = tiny.query_set(ann, q)
    vc = qs["visual_crop"]
    clip = ann["videos"][q[0]]["clips"][q[1]]
    kind = int(rng.integers(10))
    if kind == 0:
        qs["query_frame"] = _pick(rng, [-1, 0, 1, 10, 38, 39, 40, 41, 1000, "7", None, 3.5])
    elif kind == 1:
        vc["frame_number"] = _pick(rng, [-1, 0, 5, 39, 45, 10**6, None])
    elif kind == 2:
        vc[_pick(rng, ["x", "y", "width", "height"])] = _pick(rng, [-500, -1, 0, 0.5, 12.25, 319, 1e6, "3"])
    elif kind == 3:
        vc[_pick(rng, ["original_width", "original_height"])] = _pick(rng, [0, 1, 160, 321, 640])
    elif kind == 4:
        target = qs if rng.random() < 0.5 else vc
        del target[_pick(rng, sorted(target.keys()))]
    elif kind == 5:
        qs["is_valid"] = not qs.get("is_valid", True)
    elif kind == 6:
        clip["clip_uid"] = _pick(rng, [None, "", "a/b", tiny.clip_uids[1 - q[1] % 2], "unknown-clip"])
    elif kind == 7:
        qs[_pick(rng, list(qs.keys()))] = _random_json(rng)
    elif kind == 8:
        track = qs.get("response_track") or []
        if track:
            track[int(rng.integers(len(track)))]["frame_number"] = _pick(rng, [-3, 39, 500])
    else:
        clip["annotations"][q[2]]["query_sets"]["9"] = dict(qs, query_frame=int(rng.integers(1, 40)))


def _write_annotations(rng: np.random.Generator, tiny: TinySet, path: Path) -> None:
    if rng.random() < 0.12:  # a file that is not an annotation file at all
        path.write_bytes(_pick(rng, [b"[]", b"{", b"\xff\xfe\x00", b'{"videos": 3}', b"null", b""]))
        return
    ann = tiny.annotations()
    for _ in range(int(rng.integers(1, 3))):
        _mutate_annotations(ann, tiny, rng)
    path.write_text(json.dumps(ann))


@pytest.mark.parametrize("case", range(CASES["annotations"]))
def test_fuzz_annotations(tiny: TinySet, tmp_path: Path, case: int, capsys) -> None:
    rng = np.random.default_rng([SEED, 2, case])
    ann = tmp_path / "vq.json"
    _write_annotations(rng, tiny, ann)
    # predict on the old cache, next to the records of the clean run: nothing stale may be reused
    out = tmp_path / "p.json"
    shutil.copytree(f"{tiny.pred2d}.queries", f"{out}.queries")
    rc = predict_2d(ann, tiny.cache, out)
    _outcome(rc, capsys)
    if rc == 0:
        assert predict_2d(ann, tiny.cache, tmp_path / "clean.json") == 0
        assert predictions_of(out) == predictions_of(tmp_path / "clean.json")
        capsys.readouterr()
    # preprocess into a copy of the old cache: it must end as a fresh preprocess does
    cache = tmp_path / "cache"
    shutil.copytree(tiny.cache, cache)
    rc = preprocess(ann, tiny.clips, cache)
    _outcome(rc, capsys, allow_failed_clips=True)
    if rc == 0:
        assert preprocess(ann, tiny.clips, tmp_path / "fresh") == 0
        capsys.readouterr()
        fresh = _fingerprints(tmp_path / "fresh")  # clips the annotations no longer name may stay
        assert {k: v for k, v in _fingerprints(cache).items() if k in fresh} == fresh


def _fingerprints(cache: Path) -> dict[str, str]:
    return {p.parent.name: json.loads(p.read_text())["fingerprint"] for p in cache.glob("*/meta.json")}


# ------------------------------------------------------------------ caches
def _damage_cache(clip: Path, rng: np.random.Generator) -> None:
    files = sorted(p for p in clip.rglob("*") if p.is_file())
    f = _pick(rng, files)
    kind = int(rng.integers(7))
    if kind == 0:  # truncate
        data = f.read_bytes()
        f.write_bytes(data[: int(rng.integers(len(data)))])
    elif kind == 1:  # flip one byte
        data = bytearray(f.read_bytes())
        if data:
            data[int(rng.integers(len(data)))] ^= 1 << int(rng.integers(8))
        f.write_bytes(bytes(data))
    elif kind == 2:
        f.unlink()
    elif kind == 3:  # a folder where a file belongs
        f.unlink()
        f.mkdir()
    elif kind == 4:  # one meta.json field replaced by any JSON value
        meta = json.loads((clip / "meta.json").read_text())
        path = _pick(
            rng,
            [
                ("num_frames",),
                ("fps",),
                ("letterbox", "pad_x"),
                ("letterbox",),
                ("blur", "flags"),
                ("visual_crops",),
                ("original_size",),
                ("clip_uid",),
                ("frames", "bytes"),
                ("created_unix",),
                ("source", "hash"),
                ("fingerprint",),
            ],
        )
        node = meta
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = _random_json(rng)
        (clip / "meta.json").write_text(json.dumps(meta))
    elif kind == 5:
        (clip / "meta.json").write_text(_pick(rng, ["[]", "{}", "null", '"x"', "{", '{"format": 3}']))
    else:  # the whole clip folder replaced by a file
        shutil.rmtree(clip)
        clip.write_text("not a clip")


@pytest.mark.parametrize("case", range(CASES["cache"]))
def test_fuzz_cache(tiny: TinySet, tmp_path: Path, case: int, capsys) -> None:
    rng = np.random.default_rng([SEED, 3, case])
    cache = tmp_path / "cache"
    shutil.copytree(tiny.cache, cache)
    _damage_cache(cache / _pick(rng, tiny.clip_uids), rng)
    out = tmp_path / "p.json"
    rc = predict_2d(tiny.ann_path, cache, out)
    _outcome(rc, capsys)
    if rc == 0:  # damage that predict does not reject must not change the answer
        assert predictions_of(out) == predictions_of(tiny.pred2d)
        out.unlink()
    assert preprocess(tiny.ann_path, tiny.clips, cache) == 0  # heals
    _outcome(0, capsys)
    assert _fingerprints(cache) == _fingerprints(tiny.cache)
    assert predict_2d(tiny.ann_path, cache, out) == 0
    assert predictions_of(out) == predictions_of(tiny.pred2d)


# ------------------------------------------------------------------ videos
@pytest.mark.parametrize("case", range(CASES["video"]))
def test_fuzz_video(tiny: TinySet, tmp_path: Path, case: int, capsys) -> None:
    rng = np.random.default_rng([SEED, 4, case])
    clips, cache = tmp_path / "clips", tmp_path / "cache"
    shutil.copytree(tiny.clips, clips)
    shutil.copytree(tiny.cache, cache)
    video = clips / f"{_pick(rng, tiny.clip_uids)}.mp4"
    data = video.read_bytes()
    change: Callable[[], None] = _pick(
        rng,
        [
            lambda: video.write_bytes(data[: len(data) // 3]),
            lambda: video.write_bytes(
                data[:48] + bytes(rng.integers(0, 256, len(data) - 48, dtype=np.uint8))
            ),
            lambda: video.unlink(),
            lambda: video.write_bytes(b""),
        ],
    )
    change()
    rc = preprocess(tiny.ann_path, clips, cache)
    _outcome(rc, capsys, allow_failed_clips=True)
    assert preprocess(tiny.ann_path, clips, tmp_path / "fresh") == rc
    capsys.readouterr()
    # a clip whose video changed is rebuilt or dropped, never kept from the old video
    fresh = _fingerprints(tmp_path / "fresh")
    assert {k: v for k, v in _fingerprints(cache).items() if video.exists() or k != video.stem} == fresh
    out = tmp_path / "p.json"
    rc = predict_2d(tiny.ann_path, cache, out)
    _outcome(rc, capsys)


# ------------------------------------------------------------------ VQ3D inputs
def _mutate_vq3d_inputs(tiny: TinySet, geo: Path, pred: Path, rng: np.random.Generator) -> None:
    uid = _pick(rng, tiny.clip_uids)
    side = geo / f"{uid}.npz"
    kind = int(rng.integers(6))
    if kind == 0:
        side.write_bytes(side.read_bytes()[: int(rng.integers(side.stat().st_size))])
    elif kind == 1:
        side.unlink()
    elif kind in (2, 3):
        with np.load(side) as z:
            arrays = {k: z[k] for k in z.files}
        key = _pick(rng, sorted(arrays))
        if kind == 2:
            arrays.pop(key)
        else:
            a = arrays[key].astype(np.float64) if arrays[key].dtype.kind == "f" else arrays[key]
            if a.dtype.kind == "f" and a.size:
                a = a.copy()
                a.reshape(-1)[int(rng.integers(a.size))] = _pick(rng, [np.nan, np.inf, 1e9, 0.0, 0.3])
            else:
                a = a.reshape(-1)[: max(0, a.size - 1)]
            arrays[key] = a
        np.savez(side, **arrays)
    elif kind == 4:  # the other clip's sidecar under this name (a swapped geometry folder)
        other = geo / f"{tiny.clip_uids[1 - tiny.clip_uids.index(uid)]}.npz"
        shutil.copy(other, side)
    else:  # a changed 2D prediction entry
        p = json.loads(pred.read_text())
        clip = _pick(rng, p["results"]["videos"][0]["clips"] + p["results"]["videos"][-1]["clips"])
        track = next(iter(clip["predictions"][0]["query_sets"].values()))
        if track["bboxes"]:
            b = track["bboxes"][int(rng.integers(len(track["bboxes"])))]
            b[_pick(rng, ["x1", "x2", "fno"])] = _pick(rng, [0, 5, 100, -4, 10**6])
        track["score"] = _pick(rng, [0.0, 0.9, -1.0])
        pred.write_text(json.dumps(p))


@pytest.mark.parametrize("case", range(CASES["vq3d"]))
def test_fuzz_vq3d_inputs(tiny: TinySet, tmp_path: Path, case: int, capsys) -> None:
    rng = np.random.default_rng([SEED, 5, case])
    geo, pred = tmp_path / "geometry", tmp_path / "pred.json"
    shutil.copytree(tiny.geometry, geo)
    shutil.copy(tiny.pred2d, pred)
    shutil.copytree(f"{tiny.pred2d}.queries", f"{pred}.queries")
    out = tmp_path / "r3.json"  # next to the parts of the clean run
    shutil.copytree(tiny.root / "r3.json.parts", tmp_path / "r3.json.parts")
    _mutate_vq3d_inputs(tiny, geo, pred, rng)
    rc = predict_3d(tiny, pred, out, geo)
    _outcome(rc, capsys)
    if rc == 0:
        assert predict_3d(tiny, pred, tmp_path / "clean.json", geo) == 0
        assert json.loads(out.read_text()) == json.loads((tmp_path / "clean.json").read_text())
        capsys.readouterr()
