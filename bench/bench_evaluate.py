"""Benchmark `eagle evaluate vq2d`: whole process (wall, CPU, peak RSS) and in-process scoring.

Generates a realistic VQ2D GT / prediction pair (tracks of 1-25 boxes, float GT coordinates, integer
predicted boxes as the official writer casts them, a share of invalid query sets and tied scores) with
4,673 queries (the val split's size) and 50,000 queries, then times the `eagle evaluate vq2d` process
(the venv's `eagle` entry script, this checkout first on PYTHONPATH) and the scoring in-process (the
decode, the numpy-free path the command runs, the numpy fast path behind --per-query / --bootstrap). The
target for 4.7k queries is 0.3 s wall, 120 MiB peak RSS.

Whole-process numbers: RUNS runs (15 at 4.7k), reported as median and min of wall and of user + sys CPU
time, and the largest peak RSS (getrusage of each child). Wall time is only meaningful on a quiet machine:
the 1-minute load average before and after is recorded with the rows, and CPU time is the fairer number
when the machine is loaded. The project's bytecode is compiled first (compileall), as an installed wheel
has it, so that no run pays for compiling sources (PYTHONDONTWRITEBYTECODE may be set).

Side by side, in interleaved runs (so that both see the same machine state):
- EAGLE_BENCH_BASELINE: a checkout of another version of this project (e.g. `git archive main | tar -x
  -C DIR`): the same entry script with DIR on PYTHONPATH; the rows give baseline / ours ratios, and
  EAGLE_BENCH_BASELINE_NAME (e.g. the commit) names it in their notes;
- EGO4D_VQ2D_PYTHON (a python with numpy < 1.24, pandas) and EGO4D_VQ2D_SCRIPT
  (episodic-memory/VQ2D/evaluate_vq.py): the official scorer on the same files, as official / ours.
The metrics JSON of every timed version is checked equal to the in-process reference path.
Run alone: `python bench/bench_evaluate.py [--quick]`.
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


def _compile(repo: Path) -> None:
    """Bytecode for the project's packages in repo (as a wheel install has it)."""
    dirs = [str(repo / d) for d in ("eagle_cli", "eval", "data_schemas") if (repo / d).is_dir()]
    subprocess.run([sys.executable, "-m", "compileall", "-q", *dirs], check=True, stdout=subprocess.DEVNULL)


def _eagle_cmd(gt_path: Path, pred_path: Path, json_out: Path | None = None) -> list[str]:
    eagle = Path(sys.executable).parent / "eagle"
    cmd = [str(eagle)] if eagle.exists() else [sys.executable, "-m", "eagle_cli.cli.main"]
    cmd += ["evaluate", "vq2d", "--gt", str(gt_path), "--pred", str(pred_path)]
    return cmd + (["--json", str(json_out)] if json_out is not None else [])


def _env(repo: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(repo), *filter(None, [env.get("PYTHONPATH")])])
    return env


# Runs the command as a child of a small fresh process and prints its [wall, user + sys, peak RSS KiB, exit
# code]. Linux keeps a process's peak RSS across fork and exec, so a child forked straight from this bench
# (which holds the parsed files) would report the bench's own peak, not the scorer's.
_LAUNCHER = """
import json, os, sys, time
cmd = sys.argv[1:]
t0 = time.perf_counter()
pid = os.fork()
if pid == 0:
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    os.execvp(cmd[0], cmd)
_, status, ru = os.wait4(pid, 0)
wall = time.perf_counter() - t0
print(json.dumps([wall, ru.ru_utime + ru.ru_stime, ru.ru_maxrss, os.waitstatus_to_exitcode(status)]))
"""


def _one_run(cmd: list[str], env: dict[str, str] | None) -> tuple[float, float, float]:
    """-> (wall s, user + sys CPU s, peak RSS MiB) of one process running cmd."""
    proc = subprocess.run([sys.executable, "-S", "-c", _LAUNCHER, *cmd], env=env, capture_output=True,
                          text=True)
    try:
        wall, cpu, rss_kib, rc = json.loads(proc.stdout)
    except ValueError:
        rc = proc.returncode or -1
    if rc != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({rc}): {proc.stderr[-2000:]}")
    return wall, cpu, rss_kib / 1024.0  # Linux reports KiB


def time_processes(cmds: dict[str, tuple[list[str], dict[str, str] | None]], runs: int) -> dict[str, dict]:
    """Interleaved runs of each command (one warm-up each, not counted) -> per name: wall / CPU median and
    min, largest peak RSS, runs."""
    samples: dict[str, list[tuple[float, float, float]]] = {k: [] for k in cmds}
    for cmd, env in cmds.values():
        _one_run(cmd, env)  # page cache, bytecode
    for _ in range(runs):
        for k, (cmd, env) in cmds.items():
            samples[k].append(_one_run(cmd, env))
    out = {}
    for k, ss in samples.items():
        walls, cpus, rss = (np.array(x) for x in zip(*ss, strict=True))
        out[k] = {"wall": float(np.median(walls)), "wall_min": float(walls.min()),
                  "cpu": float(np.median(cpus)), "cpu_min": float(cpus.min()), "peak_rss": float(rss.max()),
                  "runs": len(ss)}
    return out


def _rows(tag: str, who: str, st: dict, note: str) -> list[dict]:
    pre = f"{tag}_{who}" if who else tag
    spec = (("process_wall", "wall", "s"), ("process_wall_min", "wall_min", "s"), ("process_cpu", "cpu", "s"),
            ("process_cpu_min", "cpu_min", "s"), ("process_peak_rss", "peak_rss", "MiB"),
            ("process_runs", "runs", "runs"))
    return [{"bench": "evaluate", "metric": f"{pre}_{m}", "value": st[k], "unit": u, "note": note}
            for m, k, u in spec]


def run(quick: bool = False) -> list[dict]:
    from eval import vq2d_decode, vq2d_fast, vq2d_pure
    from eval.vq2d import evaluate_vq2d

    rows: list[dict] = []
    sizes = [4673] if quick else [4673, 50000]
    official_py, official_script = os.environ.get("EGO4D_VQ2D_PYTHON"), os.environ.get("EGO4D_VQ2D_SCRIPT")
    baseline = os.environ.get("EAGLE_BENCH_BASELINE")
    _compile(REPO)
    if baseline:
        _compile(Path(baseline))
    with tempfile.TemporaryDirectory() as td:
        for n in sizes:
            gt, pred = make_vq2d_pair(n, seed=n)
            gp, pp = Path(td) / f"gt_{n}.json", Path(td) / f"pred_{n}.json"
            gp.write_text(json.dumps(gt))
            pp.write_text(json.dumps(pred))
            tag = f"vq2d_{n // 1000}k" if n % 1000 == 0 else f"vq2d_{n / 1000:.1f}k"
            expected = evaluate_vq2d(gt, pred).metrics
            cmds: dict[str, tuple[list[str], dict[str, str] | None]] = {"": (_eagle_cmd(gp, pp), _env(REPO))}
            check = {"": (_eagle_cmd(gp, pp, Path(td) / "m.json"), _env(REPO))}
            if baseline and n <= 5000:
                cmds["baseline"] = (_eagle_cmd(gp, pp), _env(Path(baseline)))
                check["baseline"] = (_eagle_cmd(gp, pp, Path(td) / "m.json"), _env(Path(baseline)))
            if official_py and official_script and n <= 5000:
                cmds["official"] = ([official_py, official_script, "--gt-file", str(gp), "--pred-file",
                                     str(pp)], None)
            for who, (cmd, env) in check.items():  # bit-identical metrics, every timed version of ours
                subprocess.run(cmd, env=env, check=True, stdout=subprocess.DEVNULL)
                got = json.loads((Path(td) / "m.json").read_text())
                name = f"{tag}_{who}_metrics_identical" if who else f"{tag}_metrics_identical"
                same = int(got == expected)
                rows.append({"bench": "evaluate", "metric": name, "value": same, "unit": "bool"})
            load0 = os.getloadavg()[0]
            stats = time_processes(cmds, runs=15 if n <= 5000 else 3)
            load1 = os.getloadavg()[0]
            cpus = os.cpu_count()
            loaded = max(load0, load1) > 0.5
            note = (f"load average {load0:.1f} before, {load1:.1f} after, on {cpus} CPUs"
                    + ("; machine loaded: wall inflated, CPU time the fairer number" if loaded else ""))
            for who, st in stats.items():
                named = os.environ.get("EAGLE_BENCH_BASELINE_NAME", baseline) if who == "baseline" else ""
                rows += _rows(tag, who, st, f"{note}; baseline: {named}" if named else note)
            ours = stats[""]
            for who in ("baseline", "official"):
                if who in stats:
                    for m, k in (("wall", "wall"), ("cpu", "cpu")):
                        rows.append({"bench": "evaluate", "metric": f"{tag}_{who}_over_ours_{m}",
                                     "value": stats[who][k] / ours[k], "unit": "x", "note": note})
            rows.append({"bench": "evaluate", "metric": f"{tag}_load_avg_1min", "value": max(load0, load1),
                         "unit": "", "note": f"{cpus} CPUs"})
            t0, c0 = time.perf_counter(), time.process_time()
            evaluate_vq2d(gt, pred)
            rows += [
                {"bench": "evaluate", "metric": f"{tag}_inprocess_wall", "value": time.perf_counter() - t0,
                 "unit": "s", "note": "reference path on parsed dicts, value checks included"},
                {"bench": "evaluate", "metric": f"{tag}_inprocess_cpu", "value": time.process_time() - c0,
                 "unit": "s", "note": "reference path on parsed dicts, value checks included"},
            ]
            c0 = time.process_time()
            evaluate_vq2d(gt, pred, validate=False)
            rows.append({"bench": "evaluate", "metric": f"{tag}_scoring_only_cpu",
                         "value": time.process_time() - c0, "unit": "s", "note": "reference path, no checks"})
            del gt, pred
            c0 = time.process_time()
            decoded = vq2d_decode.decode(gp, pp)
            c1 = time.process_time()
            pure = None if decoded is None else vq2d_pure.score_metrics(*decoded, "legacy")
            assert pure is not None and pure.metrics == expected
            c2 = time.process_time()
            assert vq2d_fast.score_files(*decoded, "legacy").metrics == expected
            c3 = time.process_time()
            del decoded
            rows += [
                {"bench": "evaluate", "metric": f"{tag}_fast_decode_cpu", "value": c1 - c0, "unit": "s",
                 "note": "typed msgspec decode of both files (eval/vq2d_decode.py)"},
                {"bench": "evaluate", "metric": f"{tag}_pure_scoring_cpu", "value": c2 - c1, "unit": "s",
                 "note": "numpy-free path (eval/vq2d_pure.py, what the CLI runs): pairing, IoU, rank, AP"},
                {"bench": "evaluate", "metric": f"{tag}_fast_scoring_cpu", "value": c3 - c2, "unit": "s",
                 "note": "numpy fast path (eval/vq2d_fast.py: --per-query, --bootstrap, compare): pairing, "
                         "columns, scoring"},
                {"bench": "evaluate", "metric": f"{tag}_gt_file_size", "value": gp.stat().st_size / 2**20,
                 "unit": "MiB"},
            ]
    return rows


if __name__ == "__main__":
    for r in run(quick="--quick" in sys.argv):
        v = r["value"]
        print(f"{r['metric']:<44s} {v:>10.4f} {r['unit']}" if isinstance(v, float)
              else f"{r['metric']:<44s} {v:>10} {r['unit']}")
