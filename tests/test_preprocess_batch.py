"""Batch behaviour: resume, partial/crashed clips, per-clip errors, --strict, reader errors."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from eagle_cli.cli.main import run_cli
from eagle_cli.errors import InputError
from eagle_cli.preprocess.cache import ClipCache
from tests.pattern_video import vq2d_annotations_for_clips, write_pattern_video

W, H = 128, 72


def clip_spec(query_frame: int = 20) -> dict:
    return dict(width=W, height=H, query_frame=query_frame, crop_frame=2, track=(3, 6))


@pytest.fixture(scope="module")
def videos(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("videos")
    write_pattern_video(d / "good.mp4", 25, 5.0, W, H)
    write_pattern_video(d / "other.mp4", 25, 5.0, W, H, seed=7)
    write_pattern_video(d / "long.mp4", 600, 5.0, 320, 180)
    return d


def make_set(tmp: Path, videos: Path, clips: dict[str, str], spec: dict[str, dict] | None = None) -> Path:
    """clips: clip_uid -> name of a video in `videos` (copied), or '' for no file."""
    (tmp / "clips").mkdir(exist_ok=True)
    for uid, name in clips.items():
        if name:
            shutil.copy(videos / name, tmp / "clips" / f"{uid}.mp4")
    spec = spec or {uid: clip_spec() for uid in clips}
    (tmp / "vq.json").write_text(json.dumps(vq2d_annotations_for_clips(spec)))
    return tmp


def run(tmp: Path, *extra: str) -> int:
    return run_cli(
        [
            "preprocess",
            "--annotations",
            str(tmp / "vq.json"),
            "--clips",
            str(tmp / "clips"),
            "--out",
            str(tmp / "cache"),
            "--quiet",
            *extra,
        ]
    )


def statuses(tmp: Path) -> dict[str, str]:
    s = json.loads((tmp / "cache" / "preprocess_summary.json").read_text())
    return {c["clip_uid"]: c["status"] for c in s["clips"]}


def test_resume_skips_finished_and_redoes_changed(tmp_path: Path, videos: Path) -> None:
    make_set(tmp_path, videos, {"a": "good.mp4", "b": "good.mp4"})
    assert run(tmp_path, "--workers", "2") == 0
    assert statuses(tmp_path) == {"a": "done", "b": "done"}
    # the bytes a clip reports are the bytes of its folder on disk
    clips = json.loads((tmp_path / "cache" / "preprocess_summary.json").read_text())["clips"]
    for c in clips:
        folder = tmp_path / "cache" / c["clip_uid"]
        on_disk = sum(f.stat().st_size for f in folder.rglob("*") if f.is_file())
        assert c["bytes"] == on_disk > 0
    mtime = (tmp_path / "cache" / "a" / "frames.bin").stat().st_mtime_ns
    assert run(tmp_path, "--workers", "1") == 0
    assert statuses(tmp_path) == {"a": "skipped", "b": "skipped"}
    assert (tmp_path / "cache" / "a" / "frames.bin").stat().st_mtime_ns == mtime
    # a changed source is redone; so is a clip whose cache was damaged after it was finished
    shutil.copy(videos / "other.mp4", tmp_path / "clips" / "a.mp4")
    with open(tmp_path / "cache" / "b" / "frames.bin", "r+b") as fh:
        fh.truncate(1000)
    assert run(tmp_path, "--workers", "1") == 0
    assert statuses(tmp_path) == {"a": "done", "b": "done"}
    assert ClipCache.open(tmp_path / "cache", "b").frame(20).shape == (448, 448, 3)
    new_hash = ClipCache.open(tmp_path / "cache", "a").meta["source"]["hash"]
    assert new_hash != ClipCache.open(tmp_path / "cache", "b").meta["source"]["hash"]
    # a changed parameter also invalidates the cached clip
    assert run(tmp_path, "--workers", "1", "--size", "224") == 0
    assert statuses(tmp_path) == {"a": "done", "b": "done"}
    assert ClipCache.open(tmp_path / "cache", "a").frame(0).shape == (224, 224, 3)


def dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_leftover_partial_folder_is_redone(tmp_path: Path, videos: Path) -> None:
    make_set(tmp_path, videos, {"a": "good.mp4"})
    stale = tmp_path / "cache" / f".a.partial-{dead_pid()}"
    stale.mkdir(parents=True)
    (stale / "frames.bin").write_bytes(b"half a clip")
    with pytest.raises(InputError, match="partial"):
        ClipCache.open(tmp_path / "cache", "a")
    assert run(tmp_path, "--workers", "1") == 0
    assert statuses(tmp_path) == {"a": "done"} and not stale.exists()
    assert ClipCache.open(tmp_path / "cache", "a").num_frames == 21


def test_crash_mid_write_then_resume(tmp_path: Path, videos: Path) -> None:
    make_set(
        tmp_path,
        videos,
        {"long": "long.mp4"},
        {"long": dict(width=320, height=180, query_frame=590, crop_frame=2, track=(3, 6))},
    )
    cmd = [
        sys.executable,
        "-m",
        "eagle_cli.cli.main",
        "preprocess",
        "--annotations",
        str(tmp_path / "vq.json"),
        "--clips",
        str(tmp_path / "clips"),
        "--out",
        str(tmp_path / "cache"),
        "--workers",
        "1",
        "--quiet",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    partial = tmp_path / "cache" / f".long.partial-{proc.pid}"
    t0 = time.monotonic()
    while not (partial / "frames.bin").exists() or (partial / "frames.bin").stat().st_size < 20000:
        assert proc.poll() is None and time.monotonic() - t0 < 60, "preprocess ended before it was killed"
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)  # a crash: no cleanup runs
    proc.wait()
    assert partial.exists() and not (tmp_path / "cache" / "long").exists()
    assert run(tmp_path, "--workers", "1") == 0
    assert statuses(tmp_path) == {"long": "done"} and not partial.exists()
    assert ClipCache.open(tmp_path / "cache", "long").num_frames == 591


def test_bad_videos_fail_alone(tmp_path: Path, videos: Path, capsys: pytest.CaptureFixture[str]) -> None:
    make_set(
        tmp_path,
        videos,
        {"ok": "good.mp4", "corrupt": "", "truncated": "", "short": "good.mp4", "missing": ""},
        {
            "ok": clip_spec(),
            "corrupt": clip_spec(),
            "truncated": clip_spec(),
            "short": clip_spec(40),
            "missing": clip_spec(),
        },
    )
    (tmp_path / "clips" / "corrupt.mp4").write_bytes(os.urandom(50_000))
    data = (videos / "good.mp4").read_bytes()
    (tmp_path / "clips" / "truncated.mp4").write_bytes(data[: len(data) // 2])
    assert run(tmp_path, "--workers", "2") == 1
    st = statuses(tmp_path)
    assert st == {
        "ok": "done",
        "corrupt": "failed",
        "truncated": "failed",
        "short": "failed",
        "missing": "failed",
    }
    out = capsys.readouterr()
    assert "corrupt.mp4" in out.err and "truncated.mp4" in out.err
    assert "need frames 0..39" in out.err  # short: 25 frames, query frame 40
    assert "no video file" in out.err
    assert ClipCache.open(tmp_path / "cache", "ok").num_frames == 21
    for uid in ("corrupt", "truncated", "short", "missing"):
        assert not (tmp_path / "cache" / uid).exists()
        assert not list((tmp_path / "cache").glob(f".{uid}.partial-*"))


def test_strict_stops_at_first_failure(tmp_path: Path, videos: Path) -> None:
    make_set(tmp_path, videos, {"bad": "", "later": "good.mp4"})
    assert run(tmp_path, "--workers", "1", "--strict") == 1
    assert statuses(tmp_path) == {"bad": "failed", "later": "not run"}


def test_bad_annotations_are_input_errors(
    tmp_path: Path, videos: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    make_set(tmp_path, videos, {"a": "good.mp4"})
    ann = json.loads((tmp_path / "vq.json").read_text())
    ann["videos"][0]["clips"][0]["annotations"][0]["query_sets"]["1"]["visual_crop"]["frame_number"] = "x"
    (tmp_path / "vq.json").write_text(json.dumps(ann))
    assert run(tmp_path) == 2
    err = capsys.readouterr().err
    assert "visual_crop" in err and "frame_number" in err


def test_reader_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="does not exist"):
        ClipCache.open(tmp_path / "nope", "a")
    (tmp_path / "a").mkdir()
    with pytest.raises(InputError, match="meta.json"):
        ClipCache.open(tmp_path, "a")


def _clip_in_worker(task: tuple) -> tuple[str, str | None, int]:
    """Runs in a pool worker: one clip through the worker's entry point, then the worker's settings."""
    import cv2

    from eagle_cli.preprocess.worker import run_task

    res = run_task(task)
    return res.status, os.environ.get("OPENBLAS_NUM_THREADS"), cv2.getNumThreads()


@pytest.mark.parametrize("user_blas", [None, "3"])
def test_pool_workers_get_one_blas_thread_and_their_share_of_opencv(
    tmp_path: Path, videos: Path, monkeypatch: pytest.MonkeyPatch, user_blas: str | None
) -> None:
    """Workers start with OPENBLAS_NUM_THREADS=1 unless the user set it (kept), the driver's environment
    is left as it was, and a clip task gives OpenCV the task's thread count (1 here)."""
    from eagle_cli.config import PreprocessConfig
    from eagle_cli.preprocess.batch import start_worker_pool
    from eagle_cli.preprocess.jobs import clip_jobs_from_annotations

    if user_blas is None:
        monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    else:
        monkeypatch.setenv("OPENBLAS_NUM_THREADS", user_blas)
    make_set(tmp_path, videos, {"a": "good.mp4"})
    job = clip_jobs_from_annotations(json.loads((tmp_path / "vq.json").read_text()), "vq.json")[0]
    task = (job, tmp_path / "clips" / "a.mp4", tmp_path / "cache", PreprocessConfig().model_dump(), 1, 0.0)
    pool, _ = start_worker_pool(1)
    try:
        status, blas, cv_threads = pool.apply(_clip_in_worker, (task,))
    finally:
        pool.terminate()
        pool.join()
    assert (status, blas, cv_threads) == ("written", user_blas or "1", 1)  # the driver commits it
    assert os.environ.get("OPENBLAS_NUM_THREADS") == user_blas  # the driver's own environment


def _one_job(tmp: Path, videos: Path, name: str = "good.mp4"):  # noqa: ANN202 - a ClipJob
    from eagle_cli.preprocess.jobs import clip_jobs_from_annotations

    make_set(tmp, videos, {"a": name})
    return clip_jobs_from_annotations(json.loads((tmp / "vq.json").read_text()), "vq.json")[0]


def test_written_then_committed_equals_a_committed_clip(tmp_path: Path, videos: Path) -> None:
    """A clip left `written` by a worker holds nothing usable until it is committed, and once committed
    its folder is byte for byte the folder the in-process path writes (the fingerprint included)."""
    from eagle_cli.config import PreprocessConfig
    from eagle_cli.preprocess.clip import commit_written, process_clip

    job = _one_job(tmp_path, videos)
    video, cfg = tmp_path / "clips" / "a.mp4", PreprocessConfig()
    direct = process_clip(job, video, tmp_path / "direct", cfg)
    res = process_clip(job, video, tmp_path / "deferred", cfg, commit=False)
    assert (direct.status, res.status) == ("done", "written")
    assert not (tmp_path / "deferred" / "a").exists()  # not in place before the commit
    partial = Path(res.extra["partial_dir"])
    assert partial.is_dir() and partial.parent == tmp_path / "deferred"
    res = commit_written(res, tmp_path / "deferred")
    assert res.status == "done" and "partial_dir" not in res.extra and not partial.exists()
    for f in sorted((tmp_path / "direct" / "a").rglob("*")):
        if f.is_file() and f.name != "meta.json":
            assert (
                f.read_bytes()
                == (tmp_path / "deferred" / "a" / f.relative_to(tmp_path / "direct" / "a")).read_bytes()
            )
    with ClipCache.open(tmp_path / "direct", "a") as c1, ClipCache.open(tmp_path / "deferred", "a") as c2:
        assert c1.fingerprint == c2.fingerprint and not c2.verify()


def test_a_commit_that_fails_drops_the_clip_and_the_stale_one_it_replaces(
    tmp_path: Path, videos: Path
) -> None:
    """The disk failing between writing and syncing: the clip is `failed`, its partial folder is gone,
    and so is the outdated clip it was rebuilding (never left to be used)."""
    from eagle_cli.config import PreprocessConfig
    from eagle_cli.preprocess.clip import commit_written, process_clip

    job = _one_job(tmp_path, videos)
    video, cfg, cache = tmp_path / "clips" / "a.mp4", PreprocessConfig(), tmp_path / "cache"
    assert process_clip(job, video, cache, cfg).status == "done"
    shutil.copy(videos / "other.mp4", video)  # the source changed: the cached clip is stale
    res = process_clip(job, video, cache, cfg, commit=False)
    assert res.status == "written" and res.extra["replaces_stale"] and (cache / "a").is_dir()
    partial = Path(res.extra["partial_dir"])
    (partial / "frames.bin").unlink()  # what a vanished file system looks like to the commit
    res = commit_written(res, cache)
    assert res.status == "failed" and "frames.bin" in res.message
    assert not partial.exists() and not (cache / "a").exists()
