"""Benchmark `eagle preprocess`: throughput vs bare PyAV decoding, disk bytes per frame, read-back
speed, hash speed and peak memory for two clip lengths.

Videos are generated here (H.264, moving textured content with burnt-in frame codes). Timings are
CPU seconds (the bench machine is shared; wall time is reported too). Usage:
    python bench/bench_preprocess.py [--quick]
"""

from __future__ import annotations

import json
import multiprocessing as mp
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

BENCH = "preprocess"


def _bare_decode(path: str) -> int:
    import av

    n = 0
    with av.open(path) as c:
        s = c.streams.video[0]
        s.thread_type, s.thread_count = "AUTO", 1
        for _ in c.decode(s):
            n += 1
    return n


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _bare_decode_all(paths: list[str], workers: int) -> tuple[int, float, float]:
    """Decode every file fully over `workers` spawned processes: (frames, wall s, cpu s)."""
    ctx = mp.get_context("spawn")
    c0, t0 = _children_cpu(), time.perf_counter()
    with ctx.Pool(workers) as pool:
        n = sum(pool.map(_bare_decode, paths))
    return n, time.perf_counter() - t0, _children_cpu() - c0


def _peak_rss_mb(args: list[str]) -> float:
    """Peak RSS of a fresh `python -c` child running `args` (MiB)."""
    code = (
        "import resource, sys\n"
        f"args = {args!r}\n"
        "from eagle_cli.cli.main import run_cli\n"
        "rc = run_cli(args)\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)\n"
        "sys.exit(rc)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return int(out.stdout.strip().splitlines()[-1]) / 1024


def run(quick: bool = False) -> list[dict]:
    import numpy as np

    from eagle_cli.config import PreprocessConfig
    from eagle_cli.preprocess.batch import run_jobs
    from eagle_cli.preprocess.cache import ClipCache
    from eagle_cli.preprocess.clip import file_hash
    from eagle_cli.preprocess.jobs import clip_jobs_from_annotations
    from eagle_cli.preprocess.pattern_video import vq2d_annotations_for_clips, write_pattern_video

    rows: list[dict] = []

    def row(metric: str, value: float, unit: str, **kw: object) -> None:
        rows.append({"bench": BENCH, "metric": metric, "value": float(value), "unit": unit, **kw})

    n5 = 120 if quick else 300
    with tempfile.TemporaryDirectory(prefix="bench_preprocess_") as tmp_s:
        tmp = Path(tmp_s)
        clips = tmp / "clips"
        clips.mkdir()
        # (uid, frames, fps, w, h): two 5 fps clips per size so that both workers are busy
        specs = [("hd5_a", n5, 5.0, 1920, 1080), ("hd5_b", n5, 5.0, 1920, 1080),
                 ("qhd5_a", n5, 5.0, 960, 540), ("qhd5_b", n5, 5.0, 960, 540),
                 ("hd30_a", 2 * n5, 30.0, 1920, 1080), ("hd30_b", 2 * n5, 30.0, 1920, 1080)]
        for k, (uid, n, fps, w, h) in enumerate(specs):
            write_pattern_video(clips / f"{uid}.mp4", n, fps, w, h, seed=k)
        ann = {}
        for uid, n, fps, w, h in specs:
            last = n - 1 if fps == 5.0 else int((n - 1) / fps * 5.0)
            ann[uid] = dict(width=w, height=h, query_frame=last, crop_frame=1, track=(2, 4))
        (tmp / "vq.json").write_text(json.dumps(vq2d_annotations_for_clips(ann)))
        jobs = clip_jobs_from_annotations(json.loads((tmp / "vq.json").read_text()), "vq.json")
        cfg = PreprocessConfig()
        for group, uids in [("1920x1080@5fps", ["hd5_a", "hd5_b"]), ("960x540@5fps", ["qhd5_a", "qhd5_b"]),
                            ("1920x1080@30fps", ["hd30_a", "hd30_b"])]:
            paths = [str(clips / f"{u}.mp4") for u in uids]
            n_bare, wall_b, cpu_b = _bare_decode_all(paths, 2)
            cache = tmp / f"cache_{uids[0]}"
            c0, t0 = _children_cpu(), time.perf_counter()
            summary = run_jobs([j for j in jobs if j.clip_uid in uids], clips, cache, cfg, workers=2,
                               show_progress=False)
            wall_p, cpu_p = time.perf_counter() - t0, _children_cpu() - c0
            assert all(r.status == "done" for r in summary.results), summary.results
            n_out = sum(r.frames for r in summary.results)
            # throughput counted in *source* frames decoded, the same work bare decoding does
            row("bare_decode_fps_cpu", n_bare / cpu_b, "frames/cpu-s", video=group)
            row("preprocess_fps_cpu", n_bare / cpu_p, "source frames/cpu-s", video=group)
            row("ratio_to_bare_cpu", cpu_b / cpu_p, "x", video=group)
            # steady state: CPU inside process_clip only (no worker start-up / imports), incl. hashing
            cpu_clip = sum(r.cpu_seconds for r in summary.results)
            row("ratio_to_bare_cpu_steady", n_bare / cpu_clip / (n_bare / cpu_b), "x", video=group)
            row("ratio_to_bare_wall_2workers", wall_b / wall_p, "x", video=group)
            row("preprocess_out_fps_wall_2workers", n_out / wall_p, "cached frames/s", video=group)
            fb = sum((cache / u / "frames.bin").stat().st_size for u in uids)
            tot = sum(f.stat().st_size for u in uids for f in (cache / u).rglob("*") if f.is_file())
            row("frames_bytes_per_frame", fb / n_out, "B", video=group, jpeg_quality=cfg.jpeg_quality)
            row("disk_bytes_per_frame_all", tot / n_out, "B", video=group)
            c = ClipCache.open(cache, uids[0])
            idx = np.random.default_rng(0).integers(0, c.num_frames, size=200)
            t0c = time.process_time()
            for i in idx:
                c.frame(int(i))
            row("random_read_fps_cpu", len(idx) / (time.process_time() - t0c), "frames/cpu-s", video=group)
        big = clips / "hd30_a.mp4"
        t0 = time.perf_counter()
        file_hash(big)
        row("blake2b_hash_speed", big.stat().st_size / 1e6 / (time.perf_counter() - t0), "MB/s")

        # peak memory for two clip lengths (fresh process each, one worker in-process)
        for n in ([60, 240] if quick else [100, 600]):
            uid = f"mem{n}"
            write_pattern_video(clips / f"{uid}.mp4", n, 5.0, 1280, 720, seed=n)
            (tmp / f"{uid}.json").write_text(json.dumps(vq2d_annotations_for_clips(
                {uid: dict(width=1280, height=720, query_frame=n - 1, crop_frame=1, track=(2, 4))})))
            mb = _peak_rss_mb(["preprocess", "--annotations", str(tmp / f"{uid}.json"), "--clips", str(clips),
                               "--out", str(tmp / "cache_mem"), "--workers", "1", "--quiet"])
            row("peak_rss_one_worker", mb, "MiB", video="1280x720@5fps", frames=n)
    return rows


if __name__ == "__main__":
    for r in run(quick="--quick" in sys.argv):
        extra = {k: v for k, v in r.items() if k not in ("bench", "metric", "value", "unit")}
        print(f"{r['metric']:34s} {r['value']:12.2f} {r['unit']:22s} {extra}")
