"""Scale check (a benchmark, not a test): N synthetic query sets over short clips through
`eagle preprocess`, `eagle predict vq2d --method template` and `eagle evaluate vq2d`, with the local
and the Ray executor.

Reports, per executor and stage: throughput (query sets/s, frames/s), the driver's peak RSS and its RSS
over the run (sampled; first vs last quarter), and the time per query from the first to the last
thousand completions (record mtimes), so that anything growing per query shows. The two executors must
write identical prediction files (checked).

The clips are short pattern videos (a few distinct files copied under many clip_uids), `--queries-per-clip`
query sets each, letterboxed to `--size` (small, to keep the localizer cheap: the point is the
per-query overhead of the toolkit, not the model).

Usage: python bench/bench_scale.py [--queries 10000] [--queries-per-clip 10] [--frames 12] [--size 64]
       [--executors local,ray] [--workers 2] [--json bench/results/scale.json]
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

BENCH = "scale"


def make_dataset(root: Path, queries: int, per_clip: int, frames: int) -> Path:
    from tests.pattern_video import vq2d_annotations_for_clips, write_pattern_video

    clips_dir = root / "clips"
    clips_dir.mkdir(parents=True)
    n_clips = -(-queries // per_clip)
    w, h = 320, 180
    sources = []
    for k in range(4):
        p = root / f"src{k}.mp4"
        write_pattern_video(p, frames, 5.0, w, h, seed=k)
        sources.append(p)
    uids = [f"clip-{k:06d}" for k in range(n_clips)]
    for k, u in enumerate(uids):
        shutil.copyfile(sources[k % len(sources)], clips_dir / f"{u}.mp4")
    one = dict(width=w, height=h, query_frame=frames - 1, crop_frame=1, track=(2, 4),
               crop_box=(100, 50, 80, 60))
    ann = vq2d_annotations_for_clips({u: one for u in uids})
    left = queries
    for v in ann["videos"]:
        a = v["clips"][0]["annotations"][0]
        base = a["query_sets"]["1"]
        sets = {}
        for q in range(min(per_clip, left)):
            qs = copy.deepcopy(base)
            qs["query_frame"] = frames - 1 - (q % 3)
            qs["visual_crop"]["frame_number"] = q % 2
            sets[str(q + 1)] = qs
        left -= len(sets)
        a["query_sets"] = sets
    (root / "vq_val.json").write_text(json.dumps(ann))
    return root


def _rss_sampler(pid: int, samples: list[tuple[float, int]], stop: threading.Event) -> None:
    import psutil

    try:
        p = psutil.Process(pid)
        while not stop.is_set():
            samples.append((time.perf_counter(), p.memory_info().rss))
            stop.wait(0.25)
    except psutil.Error:
        return


def run_cli(args: list[str]) -> dict:
    """`eagle ARGS` in a fresh driver process: wall, the driver's peak RSS (its own getrusage) and RSS
    samples over the run."""
    code = (
        "import resource, sys\n"
        "from eagle_cli.cli.main import run_cli\n"
        f"rc = run_cli({args!r})\n"
        "print('MAXRSS', resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr)\n"
        "sys.exit(rc)\n"
    )
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=HERE.parent)
    samples: list[tuple[float, int]] = []
    stop = threading.Event()
    th = threading.Thread(target=_rss_sampler, args=(proc.pid, samples, stop), daemon=True)
    th.start()
    out, err = proc.communicate()
    wall = time.perf_counter() - t0
    stop.set()
    th.join()
    if proc.returncode != 0:
        raise RuntimeError(f"eagle {' '.join(args)} failed ({proc.returncode}):\n{err[-3000:]}")
    maxrss = next(int(line.split()[1]) for line in err.splitlines() if line.startswith("MAXRSS"))
    rss = [r for _, r in samples]
    q = max(1, len(rss) // 4)
    return {"wall_s": wall, "driver_peak_rss_mib": maxrss / 1024,
            "driver_rss_first_quarter_max_mib": max(rss[:q], default=0) / 2**20,
            "driver_rss_last_quarter_max_mib": max(rss[-q:], default=0) / 2**20,
            "rss_samples": len(rss), "stdout": out[-500:]}


def per_query_flatness(out: Path) -> dict:
    """Time per query over the first and the last thousand completions (record mtimes)."""
    times = sorted(p.stat().st_mtime_ns for p in Path(f"{out}.queries").rglob("*.json"))
    k = min(1000, len(times) // 4)
    if k < 2:
        return {}
    first = (times[k - 1] - times[0]) / 1e9 / (k - 1)
    last = (times[-1] - times[-k]) / 1e9 / (k - 1)
    return {"records": len(times), "window": k, "first_s_per_query": first, "last_s_per_query": last,
            "last_over_first": last / first if first > 0 else float("nan")}


def run(quick: bool = False) -> list[dict]:
    """For bench/run_all.py: 300 (quick) or 2000 query sets, both executors. The 10^4 check of issue 16
    is `python bench/bench_scale.py --queries 10000` (about an hour on 2 shared cores)."""
    return run_scale(300 if quick else 2000, 10, 12, 64, ["local", "ray"], 2)


def run_scale(
    queries: int, per_clip: int, frames: int, size: int, executors: list[str], workers: int
) -> list[dict]:
    rows: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="bench_scale_") as tmp_s:
        tmp = Path(tmp_s)
        t0 = time.perf_counter()
        ds = make_dataset(tmp / "ds", queries, per_clip, frames)
        n_clips = -(-queries // per_clip)
        print(f"dataset: {queries} query sets, {n_clips} clips x {frames} frames in "
              f"{time.perf_counter() - t0:.1f} s", file=sys.stderr)
        ann = str(ds / "vq_val.json")
        preds = {}
        kw = {"queries": queries, "clips": n_clips, "frames_per_clip": frames, "size": size,
              "cpus": os.cpu_count()}
        for ex in executors:
            ex_args = ["--executor", ex] if ex == "ray" else ["--workers", str(workers)]
            cache = tmp / f"cache_{ex}"
            r = run_cli(["preprocess", "--annotations", ann, "--clips", str(ds / "clips"),
                         "--out", str(cache), "--size", str(size), "--quiet", *ex_args])
            r.pop("stdout")
            rows.append({"bench": BENCH, "metric": "preprocess_clips_per_s", "value": n_clips / r["wall_s"],
                         "unit": "clips/s", "executor": ex, **kw, **r})
            out = tmp / f"pred_{ex}.json"
            r = run_cli(["predict", "vq2d", "--annotations", ann, "--cache", str(cache), "--out", str(out),
                         "--method", "template", "--quiet", *ex_args])
            print(r.pop("stdout").strip(), file=sys.stderr)
            rows.append({"bench": BENCH, "metric": "predict_queries_per_s", "value": queries / r["wall_s"],
                         "unit": "queries/s", "executor": ex, **kw, **r, **per_query_flatness(out)})
            preds[ex] = out.read_bytes()
            r = run_cli(["evaluate", "vq2d", "--gt", ann, "--pred", str(out)])
            r.pop("stdout")
            rows.append({"bench": BENCH, "metric": "evaluate_queries_per_s", "value": queries / r["wall_s"],
                         "unit": "queries/s", "executor": ex, **kw, **r})
            for row in rows[-3:]:
                print(f"{row['metric']:26s} {ex:5s} {row['value']:9.2f} {row['unit']:10s} wall "
                      f"{row['wall_s']:7.1f} s, driver peak {row['driver_peak_rss_mib']:.0f} MiB "
                      f"(first/last quarter {row['driver_rss_first_quarter_max_mib']:.0f}/"
                      f"{row['driver_rss_last_quarter_max_mib']:.0f})"
                      + (f", s/query first/last {row['first_s_per_query']:.4f}/{row['last_s_per_query']:.4f}"
                         if "first_s_per_query" in row else ""), file=sys.stderr)
        if len(preds) > 1:
            same = len(set(preds.values())) == 1
            rows.append({"bench": BENCH, "metric": "executors_identical_predictions", "value": float(same),
                         "unit": "bool", **kw})
            assert same, "the executors wrote different prediction files"
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--queries", type=int, default=10000)
    ap.add_argument("--queries-per-clip", type=int, default=10)
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--executors", default="local,ray")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args()
    t0 = time.perf_counter()
    rows = run_scale(a.queries, a.queries_per_clip, a.frames, a.size, a.executors.split(","), a.workers)
    if a.json:
        from run_all import machine

        from eagle_cli.utils.io import atomic_write_json

        atomic_write_json(a.json, {"bench": "bench_scale", "machine": machine(), "argv": sys.argv[1:],
                                   "wall_s": time.perf_counter() - t0, "rows": rows,
                                   "date": time.strftime("%Y-%m-%d")}, indent=2)


if __name__ == "__main__":
    main()
