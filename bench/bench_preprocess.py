"""Benchmark `eagle preprocess`: throughput vs bare PyAV decoding and vs the floor (a bare loop that
decodes, letterboxes and JPEG-encodes the same frames, run side by side over whole runs of 50 short
clips with 2 workers), the per-frame budget (decode, resize, blur, encode, write) at 540p and 1080p with
the JPEG encoders at hand, disk bytes per frame, read-back speed, hash speed and peak memory for two
clip lengths.

Videos are generated here (H.264, moving textured content with burnt-in frame codes). Timings are
CPU seconds (the bench machine is shared; wall time and the load average are reported too). Usage:
    python bench/bench_preprocess.py [--quick] [--floor-only [--heights 540,1080] [--repeats 3] [--json F]]
(`--json F` merges: rows of F that this run did not measure, e.g. the other height, are kept.)
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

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


def _floor_clip(args: tuple[str, int, int, int]) -> int:
    """The floor for one clip: decode, letterbox (swscale AREA into the padded canvas) and JPEG-encode
    every frame, nothing else (no hash, blur, write, crops or metadata)."""
    import av
    import cv2
    import numpy as np

    from eagle_cli.geometry.letterbox import make_letterbox

    path, size, quality, threads = args
    n = 0
    with av.open(path) as c:
        s = c.streams.video[0]
        s.thread_type, s.thread_count = "AUTO", threads
        lb = make_letterbox(s.codec_context.width, s.codec_context.height, size)
        canvas = np.zeros((lb.size, lb.size, 3), np.uint8)
        content = canvas[lb.pad_y : lb.pad_y + lb.new_h, lb.pad_x : lb.pad_x + lb.new_w]
        params = [int(cv2.IMWRITE_JPEG_QUALITY), quality]
        for f in c.decode(s):
            content[...] = f.reformat(width=lb.new_w, height=lb.new_h, format="bgr24",
                                      interpolation="AREA").to_ndarray()
            ok, _ = cv2.imencode(".jpg", canvas, params)
            n += 1
    return n


def _floor_run(paths: list[str], workers: int, size: int, quality: int,
               threads: int) -> tuple[int, float, float]:
    """The floor over a whole run: a fresh pool of `workers` spawned processes, like `eagle preprocess`.
    Returns (frames, wall s, CPU s of this process and its workers)."""
    ctx = mp.get_context("spawn")
    c0, t0 = _children_cpu() + time.process_time(), time.perf_counter()
    pool = ctx.Pool(workers)
    n = sum(pool.imap_unordered(_floor_clip, [(p, size, quality, threads) for p in paths]))
    pool.close()
    pool.join()
    return n, time.perf_counter() - t0, _children_cpu() + time.process_time() - c0


def ratio_of_sums_ci(num: list[float], den: list[float], level: float = 0.95, resamples: int = 10000,
                     seed: int = 0) -> tuple[float, float]:
    """Percentile bootstrap interval of sum(num) / sum(den) over paired runs (num[k], den[k]): the pairs
    are resampled together, so drift of the machine's speed that both runs of a pair share cancels."""
    import numpy as np

    a, b = np.asarray(num, float), np.asarray(den, float)
    if a.shape != b.shape or a.size < 2:
        raise ValueError(f"expected two equal-length lists of >= 2 paired runs, got {a.size} and {b.size}")
    idx = np.random.default_rng(seed).integers(0, a.size, size=(resamples, a.size))
    r = a[idx].sum(axis=1) / b[idx].sum(axis=1)
    lo, hi = np.quantile(r, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def _budget(path: str, size: int, quality: int) -> dict[str, float]:
    """Milliseconds of each stage of the pipeline, one thread, in this process: per frame (decode,
    resize, blur, encode, hash of the stored JPEG, write) and per clip (opening the video, which also
    probes the stream; hashing the source file; finishing the clip folder: index, meta.json, the two
    fsyncs and the rename, wall and CPU)."""
    import av
    import cv2
    import numpy as np

    from eagle_cli.geometry.letterbox import make_letterbox
    from eagle_cli.preprocess.blur import laplacian_variance
    from eagle_cli.preprocess.cache import ClipCacheWriter
    from eagle_cli.preprocess.hashing import bytes_hash, file_hash

    enc: dict[str, object] = {}
    try:
        import simplejpeg

        enc["encode_simplejpeg"] = lambda img: simplejpeg.encode_jpeg(img, quality, colorspace="BGR")
    except ImportError:
        pass
    try:
        from turbojpeg import TurboJPEG

        tj = TurboJPEG()
        enc["encode_turbojpeg"] = lambda img: tj.encode(img, quality=quality)
    except (ImportError, RuntimeError, OSError):  # the package needs libturbojpeg.so
        pass
    t = {k: 0.0 for k in ("decode", "resize", "blur", "encode", "hash", "write", *enc)}
    n = 0
    params = [int(cv2.IMWRITE_JPEG_QUALITY), quality]
    with av.open(path) as c, tempfile.TemporaryFile() as fh:
        s = c.streams.video[0]
        s.thread_type, s.thread_count = "AUTO", 1
        lb = make_letterbox(s.codec_context.width, s.codec_context.height, size)
        canvas = np.zeros((lb.size, lb.size, 3), np.uint8)
        content = canvas[lb.pad_y : lb.pad_y + lb.new_h, lb.pad_x : lb.pad_x + lb.new_w]
        it = c.decode(s)
        while True:
            t0 = time.perf_counter()
            f = next(it, None)
            t1 = time.perf_counter()
            if f is None:
                break
            content[...] = f.reformat(width=lb.new_w, height=lb.new_h, format="bgr24",
                                      interpolation="AREA").to_ndarray()
            t2 = time.perf_counter()
            laplacian_variance(cv2.cvtColor(content, cv2.COLOR_BGR2GRAY))
            t3 = time.perf_counter()
            ok, buf = cv2.imencode(".jpg", canvas, params)
            t4 = time.perf_counter()
            bytes_hash(buf.data)  # ClipCacheWriter hashes frames.bin
            t5 = time.perf_counter()
            fh.write(buf.data)
            t6 = time.perf_counter()
            for k, fn in enc.items():
                ta = time.perf_counter()
                fn(canvas)
                t[k] += time.perf_counter() - ta
            for k, dt in (("decode", t1 - t0), ("resize", t2 - t1), ("blur", t3 - t2), ("encode", t4 - t3),
                          ("hash", t5 - t4), ("write", t6 - t5)):
                t[k] += dt
            n += 1
    out = {f"{k}_ms_per_frame": 1000 * v / max(n, 1) for k, v in t.items()}
    reps = 5
    t0 = time.perf_counter()
    for _ in range(reps):
        av.open(path).close()
    out["open_ms_per_clip"] = 1000 * (time.perf_counter() - t0) / reps
    t0 = time.perf_counter()
    for _ in range(reps):
        file_hash(Path(path))
    out["source_hash_ms_per_clip"] = 1000 * (time.perf_counter() - t0) / reps
    wall = cpu = 0.0
    with tempfile.TemporaryDirectory(prefix="bench_finish_") as d:
        for r in range(reps):  # a clip's worth of frames, then only the finish is timed
            w = ClipCacheWriter(Path(d), f"c{r}", quality)
            for _ in range(n):
                w.add_frame_bgr(canvas)
            meta = {"blur": {"scores": [1.0] * n, "flags": [False] * n}, "visual_crops": {}}
            c0, t0 = time.process_time(), time.perf_counter()
            w.finish(meta)
            wall, cpu = wall + time.perf_counter() - t0, cpu + time.process_time() - c0
    out["finish_ms_per_clip"] = 1000 * wall / reps
    out["finish_cpu_ms_per_clip"] = 1000 * cpu / reps
    return out


def run_floor(quick: bool = False, clips_n: int = 50, repeats: int = 2,
              heights: tuple[int, ...] = (540, 1080), threads: int = 1,
              pipeline_threads: int | None = None) -> list[dict]:
    """Whole runs of `clips_n` short clips with --workers 2: `eagle preprocess` vs the floor, alternated
    (best of `repeats` each, since the machine is shared), at 540p and 1080p; then the per-frame budget."""
    from eagle_cli.config import PreprocessConfig
    from eagle_cli.preprocess.batch import run_jobs
    from eagle_cli.preprocess.jobs import clip_jobs_from_annotations
    from tests.pattern_video import vq2d_annotations_for_clips, write_pattern_video

    rows: list[dict] = []
    cfg = PreprocessConfig()
    frames = 20 if quick else 40
    clips_n = 12 if quick else clips_n
    for h in heights:
        w = h * 16 // 9
        label = f"{w}x{h}@5fps"
        with tempfile.TemporaryDirectory(prefix="bench_floor_") as tmp_s:
            tmp = Path(tmp_s)
            clips = tmp / "clips"
            clips.mkdir()
            uids = [f"c{k:03d}" for k in range(clips_n)]
            for k, u in enumerate(uids):
                write_pattern_video(clips / f"{u}.mp4", frames, 5.0, w, h, seed=k)
            # a visual crop of a typical Ego4D size (w/10 x h/6), not half the frame: its lossless PNG
            # is the one per-clip cost the floor lacks that grows with the crop
            one = dict(width=w, height=h, query_frame=frames - 1, crop_frame=1, track=(2, 4),
                       crop_box=(0.45 * w, 0.4 * h, w / 10, h / 6))
            ann = vq2d_annotations_for_clips({u: one for u in uids})
            jobs = clip_jobs_from_annotations(ann, "bench")
            paths = [str(clips / f"{u}.mp4") for u in uids]
            floor, pipe, floor_cpu, pipe_cpu = [], [], [], []
            load_before = os.getloadavg()  # wall times are distorted when other processes load the machine
            for r in range(repeats):
                n_floor, wall_f, cpu_f = _floor_run(paths, 2, cfg.size, cfg.jpeg_quality, threads)
                cache = tmp / f"cache{r}"
                c0, t0 = _children_cpu() + time.process_time(), time.perf_counter()
                summary = run_jobs(jobs, clips, cache, cfg, workers=2, show_progress=False,
                                   decoder_threads=pipeline_threads)
                wall_p = time.perf_counter() - t0
                pipe_cpu.append(_children_cpu() + time.process_time() - c0)
                floor_cpu.append(cpu_f)
                assert all(x.status == "done" for x in summary.results), summary.results
                n_pipe = sum(x.frames for x in summary.results)
                assert n_pipe == n_floor, (n_pipe, n_floor)
                floor.append(wall_f)
                pipe.append(wall_p)
            load = [round(x, 2) for x in (*load_before, *os.getloadavg())]
            kw = {"video": label, "clips": clips_n, "frames_per_clip": frames, "workers": 2,
                  "repeats": repeats, "floor_decoder_threads": threads,
                  "preprocess_decoder_threads": pipeline_threads or "default (cpus // workers)",
                  "load_avg_1_5_15_before_after": load}
            rows.append({"bench": BENCH, "metric": "floor_fps_wall_2workers", "value": n_floor / min(floor),
                         "unit": "frames/s", **kw})
            rows.append({"bench": BENCH, "metric": "preprocess_fps_wall_2workers_whole_run",
                         "value": n_pipe / min(pipe), "unit": "frames/s", **kw})
            rows.append({"bench": BENCH, "metric": "ratio_to_floor_wall_whole_run",
                         "value": min(floor) / min(pipe), "unit": "x", **kw, "floor_s": floor,
                         "preprocess_s": pipe})
            rows.append({"bench": BENCH, "metric": "ratio_to_floor_wall_whole_run_mean",
                         "value": sum(floor) / sum(pipe), "unit": "x", **kw})
            if repeats >= 2:  # how far the host's noise leaves the mean ratio uncertain
                for name, num, den in (("wall", floor, pipe), ("cpu", floor_cpu, pipe_cpu)):
                    lo, hi = ratio_of_sums_ci(num, den)
                    for end, v in (("lo", lo), ("hi", hi)):
                        rows.append({"bench": BENCH, "metric": f"ratio_to_floor_{name}_whole_run_ci95_{end}",
                                     "value": v, "unit": "x", **kw, "method": "paired percentile bootstrap, "
                                     "10000 resamples of the repeats"})
            # each preprocess run against the floor run just before it
            paired = sorted(f / p for f, p in zip(floor, pipe, strict=True))
            rows.append({"bench": BENCH, "metric": "ratio_to_floor_wall_whole_run_median_paired",
                         "value": statistics.median(paired), "unit": "x", **kw, "paired_ratios": paired})
            rows.append({"bench": BENCH, "metric": "ratio_to_floor_cpu_whole_run",
                         "value": sum(floor_cpu) / sum(pipe_cpu), "unit": "x", **kw,
                         "floor_cpu_s": floor_cpu, "preprocess_cpu_s": pipe_cpu})
            for when, v in (("before", load[0]), ("after", load[3])):
                rows.append({"bench": BENCH, "metric": f"load_avg_1min_{when}", "value": v, "unit": "load",
                             "video": label, "cpus": os.cpu_count()})
            n_all = n_floor * repeats  # CPU milliseconds per frame over whole runs, start-up included
            rows.append({"bench": BENCH, "metric": "floor_cpu_ms_per_frame",
                         "value": 1000 * sum(floor_cpu) / n_all, "unit": "ms", **kw})
            rows.append({"bench": BENCH, "metric": "preprocess_cpu_ms_per_frame",
                         "value": 1000 * sum(pipe_cpu) / n_all, "unit": "ms", **kw})
            for k, ms in _budget(paths[0], cfg.size, cfg.jpeg_quality).items():
                rows.append({"bench": BENCH, "metric": f"budget_{k}", "value": ms, "unit": "ms",
                             "video": label, "threads": 1})
    return rows


def run(quick: bool = False) -> list[dict]:
    import numpy as np

    from eagle_cli.config import PreprocessConfig
    from eagle_cli.preprocess.batch import run_jobs
    from eagle_cli.preprocess.cache import ClipCache
    from eagle_cli.preprocess.hashing import file_hash
    from eagle_cli.preprocess.jobs import clip_jobs_from_annotations
    from tests.pattern_video import vq2d_annotations_for_clips, write_pattern_video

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
        row("content_hash_speed", big.stat().st_size / 1e6 / (time.perf_counter() - t0), "MB/s")

        # peak memory for two clip lengths (fresh process each, one worker in-process)
        for n in ([60, 240] if quick else [100, 600]):
            uid = f"mem{n}"
            write_pattern_video(clips / f"{uid}.mp4", n, 5.0, 1280, 720, seed=n)
            (tmp / f"{uid}.json").write_text(json.dumps(vq2d_annotations_for_clips(
                {uid: dict(width=1280, height=720, query_frame=n - 1, crop_frame=1, track=(2, 4))})))
            mb = _peak_rss_mb(["preprocess", "--annotations", str(tmp / f"{uid}.json"), "--clips", str(clips),
                               "--out", str(tmp / "cache_mem"), "--workers", "1", "--quiet"])
            row("peak_rss_one_worker", mb, "MiB", video="1280x720@5fps", frames=n)
    return rows + run_floor(quick)


def _positive_ints(text: str) -> tuple[int, ...]:
    try:
        out = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected heights like 540,1080; got {text!r}") from None
    if not out or min(out) < 16:
        raise argparse.ArgumentTypeError(f"expected heights >= 16, got {text!r}")
    return out


def _merge_rows(path: Path, rows: list[dict], today: str) -> tuple[list[dict], list[str]]:
    """This run's rows (dated today) plus the rows of the existing file at `path` that this run did not
    measure (another height, an encoder not installed now), which keep their own date. Returns (rows,
    the kept rows' names) so that running one height at a time never drops the other's results."""
    for r in rows:
        r["date"] = today
    if not path.is_file():
        return rows, []
    old = json.loads(path.read_text())
    have = {(r["metric"], r.get("video")) for r in rows}
    kept = [{**r, "date": r.get("date", old.get("date"))} for r in old.get("rows", [])
            if (r.get("metric"), r.get("video")) not in have]
    return rows + kept, [f"{r['metric']} ({r.get('video')}, {r['date']})" for r in kept]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="smaller inputs")
    ap.add_argument("--floor-only", action="store_true", help="only preprocess vs the floor, and the budget")
    ap.add_argument("--heights", type=_positive_ints, default=(540, 1080), help="16:9 heights, e.g. 540")
    ap.add_argument("--repeats", type=int, default=2, help="alternated floor / preprocess runs per height")
    ap.add_argument("--decoder-threads", type=int, default=None, help="PyAV threads per preprocess clip")
    ap.add_argument("--floor-threads", type=int, default=1, help="PyAV threads per floor clip")
    ap.add_argument("--json", type=Path, default=None,
                    help="--floor-only: write the rows here (rows of other heights already there are kept)")
    a = ap.parse_args(argv)
    if a.repeats < 1:
        ap.error(f"--repeats: expected >= 1, got {a.repeats}")
    if not a.floor_only:
        for flag, given in (("--json", a.json is not None), ("--heights", a.heights != (540, 1080)),
                            ("--repeats", a.repeats != 2)):
            if given:  # the full bench writes bench/results/preprocess.json through bench/run_all.py
                ap.error(f"{flag} is for --floor-only runs")
        rows = run(quick=a.quick)
    else:
        rows = run_floor(a.quick, repeats=a.repeats, heights=a.heights, threads=a.floor_threads,
                         pipeline_threads=a.decoder_threads)
    for r in rows:
        extra = {k: v for k, v in r.items() if k not in ("bench", "metric", "value", "unit")}
        print(f"{r['metric']:38s} {r['value']:12.2f} {r['unit']:22s} {extra}")
    if a.json is not None:
        from run_all import machine

        from eagle_cli.utils.io import atomic_write_json

        today = time.strftime("%Y-%m-%d")
        merged, kept = _merge_rows(a.json, rows, today)
        if kept:
            print(f"{a.json}: kept {len(kept)} row(s) this run did not measure: {', '.join(kept)}",
                  file=sys.stderr)
        atomic_write_json(a.json, {"bench": "bench_preprocess --floor-only", "machine": machine(),
                                   "argv": sys.argv[1:] if argv is None else argv, "rows": merged,
                                   "date": today}, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
