"""Preprocess and predict on bad inputs, stale caches and records, and bad output paths: the cases of
the edge-case run (query_frame beyond the cache, records reused across changed annotations, the
--time-offset sign, unwritable outputs, damaged caches, bad options, Ctrl-C), each checked against an
expectation worked out by hand or against a clean run on the same inputs."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from eagle_cli.geometry.letterbox import points_original_to_letterbox
from eagle_cli.preprocess.cache import ClipCache
from tests.fuzz_data import TinySet, make_tiny_set, predict_2d, predict_3d, predictions_of, preprocess
from tests.pattern_video import (
    code_cell_centres,
    read_frame_code,
    vq2d_annotations_for_clips,
    write_pattern_video,
)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> TinySet:
    return make_tiny_set(tmp_path_factory.mktemp("checked"))


def _errors(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if ln.startswith("error:")]


def test_query_frame_beyond_the_cache_is_skipped_with_a_warning(
    tiny: TinySet, tmp_path: Path, capsys
) -> None:
    ann = tiny.annotations()
    spec = tiny.queries[0]  # (video index, clip index, annotation index, qset id)
    qs = tiny.query_set(ann, spec)
    n = tiny.num_frames(spec)
    qs["query_frame"] = n + 1  # frames 0..n needed, the cache holds 0..n-1
    path = tmp_path / "vq.json"
    path.write_text(json.dumps(ann))
    for method, workers in (("template", "2"), ("eagle", "1")):
        out = tmp_path / f"{method}.json"
        # --checkpoint none: the shipped model is for MobileNetV2 features
        extra = ("--backbone", "fhog", "--checkpoint", "none")
        rc = predict_2d(path, tiny.cache, out, "--method", method, "--workers", workers, *extra)
        err = capsys.readouterr()
        assert rc == 0, err.err
        assert (
            "warning: skipping query" in err.err and f"found {n + 1}" in err.err and "query_frame" in err.err
        )
        assert "1 skipped" in err.out
        preds = predictions_of(out)
        assert preds[tiny.key(spec)] == {"bboxes": [], "score": 0.0}
        assert all(t["bboxes"] for k, t in preds.items() if k != tiny.key(spec))
    assert predict_2d(path, tiny.cache, tmp_path / "strict.json", "--strict") == 2
    err = capsys.readouterr().err
    assert _errors(err) and "--strict" in err and "Traceback" not in err
    assert not (tmp_path / "strict.json").exists()


def test_records_are_not_reused_when_the_query_annotation_changes(
    tiny: TinySet, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "pred.json"
    assert predict_2d(tiny.ann_path, tiny.cache, out) == 0
    out.unlink()
    ann = tiny.annotations()
    spec = max(tiny.queries, key=lambda q: tiny.query_set(ann, q)["query_frame"])
    tiny.query_set(ann, spec)["query_frame"] = 10
    changed = tmp_path / "vq_changed.json"
    changed.write_text(json.dumps(ann))
    capsys.readouterr()
    assert predict_2d(changed, tiny.cache, out) == 0
    assert f"1 computed, {len(tiny.queries) - 1} reused" in capsys.readouterr().out
    track = predictions_of(out)[tiny.key(spec)]
    assert track["bboxes"] and all(b["fno"] < 10 for b in track["bboxes"])
    # and the whole file equals a run without any earlier records
    assert predict_2d(changed, tiny.cache, tmp_path / "clean.json") == 0
    assert predictions_of(out) == predictions_of(tmp_path / "clean.json")


def test_changed_cache_invalidates_records(tiny: TinySet, tmp_path: Path) -> None:
    """A cache rebuilt at another size has another fingerprint: no record made on the old one is used."""
    cache = tmp_path / "cache"
    shutil.copytree(tiny.cache, cache)
    out = tmp_path / "pred.json"
    assert predict_2d(tiny.ann_path, cache, out) == 0
    assert preprocess(tiny.ann_path, tiny.clips, cache, "--size", "320") == 0
    out.unlink()
    assert predict_2d(tiny.ann_path, cache, out) == 0
    assert predict_2d(tiny.ann_path, cache, tmp_path / "clean.json") == 0
    assert predictions_of(out) == predictions_of(tmp_path / "clean.json")
    recs = [json.loads(p.read_text()) for p in Path(f"{out}.queries").rglob("*.json")]
    fingerprints = {ClipCache.open(cache, r["clip_uid"]).fingerprint for r in recs}
    assert len(recs) == len(tiny.queries) and len(fingerprints) == 2


@pytest.fixture(scope="module")
def source_30fps(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("fps30")
    (d / "clips").mkdir()
    write_pattern_video(d / "clips" / "c30.mp4", 150, 30.0, 192, 112)
    spec = {"c30": dict(width=192, height=112, query_frame=20, crop_frame=3, track=(2, 5))}
    (d / "vq.json").write_text(json.dumps(vq2d_annotations_for_clips(spec)))
    return d


@pytest.mark.parametrize(
    ("offset", "expected"),
    [
        # nearest source frame to i / 5 + 1 s at 30 fps: 30 + 6 i, exact
        ("1", [30 + 6 * i for i in range(20)]),
        # i / 5 - 0.5 s: before the first frame for i <= 2 (nearest is frame 0), then 6 i - 15
        ("-0.5", [0, 0, 0] + [6 * i - 15 for i in range(3, 21)]),
    ],
)
def test_time_offset_follows_the_readme_rule(
    source_30fps: Path, tmp_path: Path, offset: str, expected
) -> None:
    d = source_30fps
    assert preprocess(d / "vq.json", d / "clips", tmp_path / "cache", "--time-offset", offset) == 0
    c = ClipCache.open(tmp_path / "cache", "c30")
    assert c.meta["frame_mapping"]["source_indices"] == expected
    centres = points_original_to_letterbox(code_cell_centres(192, 112), c.letterbox)
    assert [read_frame_code(c.frame(i), centres) for i in range(c.num_frames)] == expected  # from the pixels


@pytest.mark.parametrize("offset", ["inf", "-inf", "nan"])
def test_non_finite_time_offset_is_an_option_error(
    source_30fps: Path, tmp_path: Path, offset: str, capsys
) -> None:
    d = source_30fps
    assert preprocess(d / "vq.json", d / "clips", tmp_path / "cache", "--time-offset", offset) == 2
    err = capsys.readouterr().err
    assert _errors(err) and "--time-offset: expected a finite number" in err and "Traceback" not in err
    assert not (tmp_path / "cache").exists()


def _unwritable(tmp_path: Path) -> list[Path]:
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    return [
        blocker / "out.json",
        blocker / "deeper" / "out.json",
        Path("/proc/eagle-test/out.json"),
        Path("/proc/out.json"),
        tmp_path,
    ]  # the last: an existing folder where a file is wanted


def test_unwritable_outputs_are_option_errors(tiny: TinySet, tmp_path: Path, capsys) -> None:
    for bad in _unwritable(tmp_path):
        runs = [predict_2d(tiny.ann_path, tiny.cache, bad), predict_3d(tiny, tiny.pred2d, bad)]
        if bad != tmp_path:
            runs.append(preprocess(tiny.ann_path, tiny.clips, bad.parent / "cache"))
        err = capsys.readouterr().err
        assert runs == [2] * len(runs), (bad, err)
        assert len(_errors(err)) == len(runs) and err.count("--out: expected") == len(runs), err
        assert "Traceback" not in err


def _damage(clip: Path, how: str) -> None:
    meta = clip / "meta.json"
    if how == "meta_list":
        meta.write_text("[]")
    elif how == "meta_no_num_frames":
        m = json.loads(meta.read_text())
        del m["num_frames"]
        meta.write_text(json.dumps(m))
    elif how == "index":
        (clip / "frames.idx.npy").write_bytes(b"not an index")
    elif how == "frame_byte":
        data = bytearray((clip / "frames.bin").read_bytes())
        data[len(data) // 2] ^= 0xFF
        (clip / "frames.bin").write_bytes(bytes(data))
    elif how == "crop":
        next((clip / "crops").glob("*.png")).unlink()


@pytest.mark.parametrize("how", ["meta_list", "meta_no_num_frames", "index", "frame_byte", "crop"])
def test_damaged_cache_is_named_by_predict_and_healed_by_preprocess(
    tiny: TinySet, tmp_path: Path, how: str, capsys
) -> None:
    cache = tmp_path / "cache"
    shutil.copytree(tiny.cache, cache)
    uid = tiny.clip_uids[0]
    _damage(cache / uid, how)
    assert predict_2d(tiny.ann_path, cache, tmp_path / "p.json") == 2
    err = capsys.readouterr().err
    assert _errors(err) and uid in err and "rerun `eagle preprocess`" in err and "Traceback" not in err
    assert preprocess(tiny.ann_path, tiny.clips, cache) == 0
    status = {c["clip_uid"]: c for c in json.loads((cache / "preprocess_summary.json").read_text())["clips"]}
    assert status[uid]["status"] == "done" and status[uid]["message"].startswith("rebuilt (damaged")
    assert status[tiny.clip_uids[1]]["status"] == "skipped"
    # the healed clip holds what a clean preprocess writes (JPEG encoding is deterministic)
    assert (cache / uid / "frames.bin").read_bytes() == (tiny.cache / uid / "frames.bin").read_bytes()
    assert predict_2d(tiny.ann_path, cache, tmp_path / "p.json") == 0
    assert predictions_of(tmp_path / "p.json") == predictions_of(tiny.pred2d)


@pytest.mark.parametrize("uid", ["..", "a b", "../escaped"])
def test_preprocess_refuses_clip_uids_that_are_not_plain_names(
    tiny: TinySet, tmp_path: Path, uid: str, capsys
) -> None:
    """CACHE/<clip_uid> must stay inside CACHE: '..' would be the cache's parent (the rule of
    eagle_cli/utils/names.py, shared with geometry and report)."""
    ann = json.loads(tiny.ann_path.read_text())
    ann["videos"][0]["clips"][0]["clip_uid"] = uid
    path = tmp_path / "ann.json"
    path.write_text(json.dumps(ann))
    assert preprocess(path, tiny.clips, tmp_path / "cache") == 2
    err = capsys.readouterr().err
    assert _errors(err) and "videos[0].clips[0].clip_uid" in err and "plain name" in err
    assert "Traceback" not in err and not (tmp_path / "cache").exists()


@pytest.mark.parametrize(
    ("argv", "option"),
    [
        (["--size", "0"], "--size"),
        (["--size", "-1"], "--size"),
        (["--blur-window", "0"], "--blur-window"),
        (["--workers", "-2"], "--workers"),
        (["--set", "preprocess.jpeg_quality=101"], "preprocess.jpeg_quality"),
    ],
)
def test_preprocess_option_errors(
    tiny: TinySet, tmp_path: Path, argv: list[str], option: str, capsys
) -> None:
    assert preprocess(tiny.ann_path, tiny.clips, tmp_path / "cache", *argv) == 2
    err = capsys.readouterr().err
    assert _errors(err) and option in err and "Traceback" not in err
    assert not (tmp_path / "cache").exists()


@pytest.mark.parametrize(
    ("argv", "option"),
    [
        (["--device", "gpu"], "--device: expected cpu, cuda or cuda:N, found 'gpu'"),
        (["--set", "postprocess.median_window=4"], "median_window must be odd"),
        (["--set", "postprocess.peak_ratio=.nan"], "postprocess.peak_ratio"),
        (["--workers", "-1"], "--workers: expected an integer >= 1"),
        (["--limit", "-1"], "--limit: expected an integer >= 0"),
    ],
)
def test_predict_option_errors_come_before_any_work(
    tiny: TinySet, tmp_path: Path, argv: list[str], option: str, capsys
) -> None:
    out = tmp_path / "p.json"
    assert predict_2d(tiny.ann_path, tiny.cache, out, *argv) == 2
    err = capsys.readouterr().err
    assert _errors(err) and option in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []  # no config file, no records


def test_option_problems_are_reported_together(tiny: TinySet, tmp_path: Path, capsys) -> None:
    argv = ["--workers", "-1", "--limit", "-2", "--set", "postprocess.median_window=4"]
    assert predict_2d(tiny.ann_path, tiny.cache, tmp_path / "p.json", *argv) == 2
    err = capsys.readouterr().err
    assert len(_errors(err)) == 1 and all(s in err for s in ("--workers", "--limit", "median_window"))


def test_vq3d_parts_follow_the_geometry_sidecars(tiny: TinySet, tmp_path: Path) -> None:
    geo = tmp_path / "geometry"
    shutil.copytree(tiny.geometry, geo)
    out = tmp_path / "r.json"
    assert predict_3d(tiny, tiny.pred2d, out, geo) == 0
    first = json.loads(out.read_text())
    # move every camera of the first clip by 1 m along x: a swapped or fixed geometry folder
    uid = tiny.clip_uids[0]
    with np.load(geo / f"{uid}.npz") as z:
        arrays = {k: z[k] for k in z.files}
    arrays["c2w"] = arrays["c2w"].copy()
    arrays["c2w"][:, 0, 3] += 1.0
    np.savez(geo / f"{uid}.npz", **arrays)
    out.unlink()
    assert predict_3d(tiny, tiny.pred2d, out, geo) == 0
    assert predict_3d(tiny, tiny.pred2d, tmp_path / "clean.json", geo) == 0
    assert json.loads(out.read_text()) == json.loads((tmp_path / "clean.json").read_text())
    assert json.loads(out.read_text()) != first


def test_stale_2d_records_do_not_feed_vq3d(tiny: TinySet, tmp_path: Path) -> None:
    """Records beside PRED.json that belong to another prediction file are ignored, not lifted."""
    pred = tmp_path / "pred.json"
    shutil.copy(tiny.pred2d, pred)
    shutil.copytree(f"{tiny.pred2d}.queries", f"{pred}.queries")
    for rec_path in Path(f"{pred}.queries").rglob("*.json"):
        rec = json.loads(rec_path.read_text())
        rec["mask_center"] = [[1.0, 1.0] for _ in rec["frames"]]
        rec["response_track"] = {"bboxes": [], "score": 0.0}  # made for another prediction
        rec_path.write_text(json.dumps(rec))
    assert predict_3d(tiny, pred, tmp_path / "a.json") == 0
    shutil.rmtree(f"{pred}.queries")
    assert predict_3d(tiny, pred, tmp_path / "b.json") == 0
    assert json.loads((tmp_path / "a.json").read_text()) == json.loads((tmp_path / "b.json").read_text())


def test_second_ctrl_c_exits_at_once() -> None:
    """First Ctrl-C raises KeyboardInterrupt; during a slow clean-up a second one ends the process."""
    code = textwrap.dedent(
        """
        import sys, time
        from eagle_cli.inputs import second_interrupt_exits
        with second_interrupt_exits():
            try:
                print("ready", flush=True)
                time.sleep(60)
            except KeyboardInterrupt:
                print("cleaning up", flush=True)
                time.sleep(60)
        sys.exit(0)
        """
    )
    p = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert p.stdout is not None
    assert p.stdout.readline().strip() == "ready"
    p.send_signal(signal.SIGINT)
    assert p.stdout.readline().strip() == "cleaning up"
    t0 = time.monotonic()
    p.send_signal(signal.SIGINT)
    rc = p.wait(timeout=20)
    assert rc == 130 and time.monotonic() - t0 < 10
    assert "interrupted again" in p.stderr.read()  # type: ignore[union-attr]


def test_ctrl_c_on_predict_says_what_was_saved(tiny: TinySet, tmp_path: Path) -> None:
    out = tmp_path / "p.json"
    argv = [
        sys.executable,
        "-m",
        "eagle_cli.cli.main",
        "predict",
        "vq2d",
        "--annotations",
        str(tiny.ann_path),
        "--cache",
        str(tiny.cache),
        "--out",
        str(out),
        "--method",
        "eagle",
        "--backbone",
        "fhog",
        "--checkpoint",
        "none",
        "--quiet",
    ]
    p = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while (
        not list(Path(f"{out}.queries").rglob("*.json")) and time.monotonic() < deadline and p.poll() is None
    ):
        time.sleep(0.05)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    assert (
        "interrupted:" in err and "query records are saved under" in err and "Rerun the same command" in err
    )
    assert "Traceback" not in err and not out.exists()
    saved = len(list(Path(f"{out}.queries").rglob("*.json")))
    assert f"{saved} of {len(tiny.queries)}" in err
