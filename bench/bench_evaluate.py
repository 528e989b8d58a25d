"""Benchmark `eagle evaluate vq2d`: whole process (wall, CPU, peak RSS) and in-process scoring.

Generates a realistic VQ2D GT / prediction pair (tracks of 1-25 boxes, float GT coordinates, integer
predicted boxes as the official writer casts them, a share of invalid query sets and tied scores) with
4,673 queries (the val split's size) and 50,000 queries, then times `eagle evaluate vq2d` in a
subprocess and `evaluate_vq2d` in-process. The target for 4.7k queries is 0.3 s wall, 120 MiB.
When the official environment is present (EGO4D_VQ2D_PYTHON: a python with numpy < 1.24, pandas;
EGO4D_VQ2D_SCRIPT: episodic-memory/VQ2D/evaluate_vq.py), the official scorer is timed on the same
files and the ratio official / ours is reported. Run alone: `python bench/bench_evaluate.py [--quick]`.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def make_vq2d_pair(n_queries: int, seed: int = 0, tie_fraction: float = 0.3) -> tuple[dict, dict]:
    """-> (GT dict in the v1.0.5 layout, challenge prediction dict) with n_queries valid query sets."""
    rng = np.random.default_rng(seed)
    videos, pvideos = [], []
    q = 0
    vi = 0
    while q < n_queries:
        vuid = f"video-{vi:05d}"
        clips, pclips = [], []
        for ci in range(int(rng.integers(1, 4))):
            cuid = f"{vuid}-clip-{ci}"
            anns, panns = [], []
            for ai in range(int(rng.integers(1, 4))):
                qsets, pq = {}, {}
                for k in range(1, 4):
                    if q >= n_queries:
                        break
                    qid = str(k)
                    if rng.random() < 0.05:
                        qsets[qid] = {"is_valid": False, "errors": ["bad"], "warnings": []}
                        continue
                    L = int(rng.integers(1, 26))
                    qf = int(rng.integers(60, 900))
                    s = int(rng.integers(0, qf - L))
                    w, h = rng.uniform(20, 400, 2)
                    x, y = rng.uniform(0, 1500), rng.uniform(0, 700)
                    rt = []
                    for f in range(s, s + L):
                        x += rng.normal(0, 3)
                        y += rng.normal(0, 3)
                        rt.append(
                            {
                                "frame_number": f,
                                "x": float(x),
                                "y": float(y),
                                "width": float(w),
                                "height": float(h),
                                "rotation": 0,
                                "original_width": 1920,
                                "original_height": 1080,
                                "video_frame_number": 6 * f,
                            }
                        )
                    vc = {
                        "frame_number": qf + 3,
                        "x": float(x),
                        "y": float(y),
                        "width": float(w),
                        "height": float(h),
                        "rotation": 0,
                        "original_width": 1920,
                        "original_height": 1080,
                        "video_frame_number": 6 * (qf + 3),
                    }
                    qsets[qid] = {
                        "is_valid": True,
                        "errors": [],
                        "warnings": [],
                        "query_frame": qf,
                        "query_video_frame": 6 * qf,
                        "object_title": "mug",
                        "visual_crop": vc,
                        "response_track": rt,
                    }
                    # prediction: shifted/partial track of 1-25 boxes, integer boxes
                    pl = int(rng.integers(1, 26))
                    ps = max(0, s + int(rng.integers(-10, 10)))
                    dx, dy = rng.normal(0, 20, 2)
                    bbs = [
                        {
                            "fno": f,
                            "x1": int(x + dx),
                            "y1": int(y + dy),
                            "x2": int(x + dx + w),
                            "y2": int(y + dy + h),
                        }
                        for f in range(ps, ps + pl)
                    ]
                    score = 1.0 if rng.random() < tie_fraction else float(rng.random())
                    pq[qid] = {"bboxes": bbs, "score": score}
                    q += 1
                anns.append({"annotation_uid": f"{cuid}-ann-{ai}", "warnings": [], "query_sets": qsets})
                panns.append({"annotation_uid": f"{cuid}-ann-{ai}", "query_sets": pq})
            clips.append(
                {
                    "clip_uid": cuid,
                    "video_start_sec": 0.0,
                    "video_end_sec": 480.0,
                    "clip_fps": 5.0,
                    "annotation_complete": True,
                    "annotations": anns,
                }
            )
            pclips.append({"clip_uid": cuid, "predictions": panns})
        videos.append({"video_uid": vuid, "split": "val", "clips": clips})
        pvideos.append({"video_uid": vuid, "clips": pclips})
        vi += 1
    gt = {
        "version": "1.0.5",
        "date": "220927",
        "description": "VQ Annotations (val) synthetic",
        "manifest": "",
        "videos": videos,
    }
    pred = {"version": "1.0.5", "challenge": "ego4d_vq2d_challenge", "results": {"videos": pvideos}}
    return gt, pred


def _time_process(gt_path: Path, pred_path: Path, repeats: int,
                  cmd: list[str] | None = None) -> tuple[float, float, float]:
    """-> (median wall s, median user+sys CPU s, max peak RSS MiB) of the `eagle evaluate vq2d` process
    (or of `cmd`)."""
    eagle = Path(sys.executable).parent / "eagle"
    cmd = cmd or [str(eagle), "evaluate", "vq2d", "--gt", str(gt_path), "--pred", str(pred_path)]
    walls, cpus, rss = [], [], []
    for _ in range(repeats):
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _, status, ru = os.wait4(proc.pid, 0)  # rusage of this child only
        walls.append(time.perf_counter() - t0)
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            raise RuntimeError(f"eagle evaluate failed on {gt_path}")
        cpus.append(ru.ru_utime + ru.ru_stime)
        rss.append(ru.ru_maxrss / 1024.0)  # Linux reports KiB
    return float(np.median(walls)), float(np.median(cpus)), float(max(rss))


def run(quick: bool = False) -> list[dict]:
    from eval.vq2d import evaluate_vq2d

    rows: list[dict] = []
    sizes = [4673] if quick else [4673, 50000]
    official_py, official_script = os.environ.get("EGO4D_VQ2D_PYTHON"), os.environ.get("EGO4D_VQ2D_SCRIPT")
    with tempfile.TemporaryDirectory() as td:
        for n in sizes:
            gt, pred = make_vq2d_pair(n, seed=n)
            gp, pp = Path(td) / f"gt_{n}.json", Path(td) / f"pred_{n}.json"
            gp.write_text(json.dumps(gt))
            pp.write_text(json.dumps(pred))
            tag = f"vq2d_{n // 1000}k" if n % 1000 == 0 else f"vq2d_{n / 1000:.1f}k"
            wall, cpu, rss = _time_process(gp, pp, repeats=3 if n <= 5000 else 1)
            rows += [
                {"bench": "evaluate", "metric": f"{tag}_process_wall", "value": wall, "unit": "s"},
                {"bench": "evaluate", "metric": f"{tag}_process_cpu", "value": cpu, "unit": "s"},
                {"bench": "evaluate", "metric": f"{tag}_process_peak_rss", "value": rss, "unit": "MiB"},
            ]
            if official_py and official_script and n <= 5000:
                cmd = [official_py, official_script, "--gt-file", str(gp), "--pred-file", str(pp)]
                o_wall, o_cpu, o_rss = _time_process(gp, pp, repeats=3, cmd=cmd)
                for metric, value, unit in (("official_process_wall", o_wall, "s"),
                                            ("official_peak_rss", o_rss, "MiB"),
                                            ("official_over_ours_wall", o_wall / wall, "x")):
                    rows.append({"bench": "evaluate", "metric": f"{tag}_{metric}", "value": value,
                                 "unit": unit})
            t0, c0 = time.perf_counter(), time.process_time()
            evaluate_vq2d(gt, pred)
            rows += [
                {
                    "bench": "evaluate",
                    "metric": f"{tag}_inprocess_wall",
                    "value": time.perf_counter() - t0,
                    "unit": "s",
                },
                {
                    "bench": "evaluate",
                    "metric": f"{tag}_inprocess_cpu",
                    "value": time.process_time() - c0,
                    "unit": "s",
                },
            ]
            t0, c0 = time.perf_counter(), time.process_time()
            evaluate_vq2d(gt, pred, validate=False)
            rows.append(
                {
                    "bench": "evaluate",
                    "metric": f"{tag}_scoring_only_cpu",
                    "value": time.process_time() - c0,
                    "unit": "s",
                }
            )
            rows.append(
                {
                    "bench": "evaluate",
                    "metric": f"{tag}_gt_file_size",
                    "value": gp.stat().st_size / 2**20,
                    "unit": "MiB",
                }
            )
    return rows


if __name__ == "__main__":
    for r in run(quick="--quick" in sys.argv):
        print(f"{r['metric']:<32s} {r['value']:>10.4f} {r['unit']}")
