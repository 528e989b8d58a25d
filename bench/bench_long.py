"""Long clips (a benchmark, not a test): `eagle predict vq2d` on Ego4D-shaped synthetic clips.

The set is `eagle synth --profile ego4d` (600-2,400 frames, 3-6 query sets per clip, small objects seen
several times; docs/synth.md), rendered at 640x360 and letterboxed to 448 like every bench. Runs, each in
a fresh process tree whose per-process peak RSS is sampled:

- `before`: the code as it was before the long-clip work (commit BEFORE_COMMIT, exported with `git archive`
  and run from there): one clip per worker, features in a per-process LRU of 2 GB, the per-step kernels of
  then;
- `store`: the default, the disk feature store shared by all workers, queries spread over them;
- `store_w1`: the same with one worker, whose prediction file must be byte-identical to `store`'s;
- `store_float32`: the default with `backbone.feature_dtype=float32` (the features kept exact): what the
  default's float16 rounding moves, and its speed.

Also, one clip each of 600, 1,200 and 2,400 frames (3-6 query sets) with the default: the peak RSS per
worker and the cost per frame step, so that a cost growing with clip length shows. Per-stage CPU costs
come from the per-query records, the backbone's from the feature precompute (docs/benchmarks.md turns
them into a cost model).

Part `fast`: the opt-in fast GLM (`glm.response_norm=taps`, on the default float16 features), `--workers 2`,
with its speed-up against the old code of the same run and the queries whose windows and boxes stay the old
code's. With `speed` in the same run it reuses that part's run of the old code; alone (`make bench-fast`
reruns it, merged) it runs the old code again.

Usage: python bench/bench_long.py [--quick] [--keep DIR] [--parts speed,scaling,early,fast] [--json F]
[--merge]
(`make bench-long` = bench/run_all.py --only long: the table, and bench/results/long.json)
"""

from __future__ import annotations

import argparse
import contextlib
import json
import re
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

BENCH = "long"
SEED = 31
CLIPS = 6
RESOLUTION = "640x360"
SCALING_FRAMES = (600, 1200, 2400)
# the last commit before the disk feature store and the faster per-step kernels ("today's" speed)
BEFORE_COMMIT = "48518f29a0648d67e9a37971489689b7d1828aff"


def export_commit(commit: str, dest: Path) -> Path:
    """The code of `commit` (eagle_cli, eval, data_schemas) under dest, from this checkout's history."""
    if (dest / "eagle_cli").is_dir():
        return dest
    repo = HERE.parent
    known = subprocess.run(["git", "-C", str(repo), "cat-file", "-e", f"{commit}^{{commit}}"],
                           capture_output=True)
    if known.returncode != 0:
        raise RuntimeError(f"bench_long: commit {commit[:10]} (the 'before' code) is not in {repo}'s "
                           "history; run it from a full clone (not --depth 1), or with --parts scaling,early")
    dest.mkdir(parents=True, exist_ok=True)
    arch = subprocess.run(["git", "-C", str(repo), "archive", "--format=tar", commit, "eagle_cli", "eval",
                           "data_schemas"], capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", str(dest)], input=arch.stdout, check=True)
    return dest


def eagle(args: list[str]) -> list[str]:
    return [sys.executable, "-c", "import sys; from eagle_cli.cli.main import run_cli; "
            "sys.exit(run_cli(sys.argv[1:]))", *args]


def _sample_tree(pid: int, peaks: dict[int, int], stop: threading.Event) -> None:
    import psutil

    try:
        root = psutil.Process(pid)
    except psutil.Error:
        return
    while not stop.is_set():
        try:
            procs = [root, *root.children(recursive=True)]
        except psutil.Error:
            return
        for p in procs:
            with contextlib.suppress(psutil.Error):  # a worker that just ended
                peaks[p.pid] = max(peaks.get(p.pid, 0), p.memory_info().rss)
        stop.wait(0.2)


def run_tree(args: list[str], cwd: Path | None = None) -> dict:
    """`eagle ARGS` in a fresh process tree: wall seconds, stdout, the peak RSS of its largest process.
    `cwd`: a folder holding another version's eagle_cli, imported in place of this checkout's."""
    peaks: dict[int, int] = {}
    stop = threading.Event()
    t0 = time.perf_counter()
    proc = subprocess.Popen(eagle(args), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=HERE.parent if cwd is None else cwd)
    th = threading.Thread(target=_sample_tree, args=(proc.pid, peaks, stop), daemon=True)
    th.start()
    out, err = proc.communicate()
    wall = time.perf_counter() - t0
    stop.set()
    th.join()
    if proc.returncode != 0:
        raise RuntimeError(f"eagle {' '.join(args)} failed ({proc.returncode}):\n{err[-3000:]}")
    rss = sorted(peaks.values(), reverse=True)
    return {"wall_s": wall, "stdout": out.strip(), "peak_rss_mib": rss[0] / 2**20 if rss else 0.0,
            "processes": len(rss)}


def make_set(root: Path, name: str, clips: int, frames: str | None, seed: int) -> Path:
    """An ego4d-profile synth set under root/name with its frame cache (reused when both are there)."""
    ds = root / name
    if (ds / "dataset.json").is_file() and (ds / "cache").is_dir():
        return ds
    args = ["synth", "--out", str(ds), "--profile", "ego4d", "--clips", str(clips), "--seed", str(seed),
            "--resolution", RESOLUTION, "--overwrite"]
    if frames is not None:
        args += ["--frames", frames]
    r = run_tree(args)
    print(f"{name}: {r['stdout'].splitlines()[-1]} ({r['wall_s']:.0f} s)", file=sys.stderr)
    shutil.rmtree(ds / "cache", ignore_errors=True)
    run_tree(["preprocess", "--annotations", str(ds / "vq_val.json"), "--clips", str(ds / "clips"),
              "--out", str(ds / "cache"), "--quiet"])
    return ds


def predict(ds: Path, out: Path, workers: int, extra: list[str], code: Path | None = None) -> dict:
    r = run_tree(["predict", "vq2d", "--annotations", str(ds / "vq_val.json"), "--cache", str(ds / "cache"),
                  "--out", str(out), "--workers", str(workers), "--quiet", *extra], cwd=code)
    m = re.search(r"(\d+) frames in ([\d.]+) s \(([\d.]+) frames/s wall, ([\d.]+) per CPU-second\)",
                  r["stdout"])
    assert m, r["stdout"]
    frames, cpu_rate = int(m.group(1)), float(m.group(4))
    recs = [json.loads(p.read_text()) for p in sorted(Path(f"{out}.queries").rglob("*.json"))]
    rec_cpu = sum(float(x["timings"]["total_cpu"]) for x in recs)
    stages: dict[str, float] = {}
    for x in recs:
        for k, v in x["timings"].items():
            if k in ("read", "backbone", "init", "presence", "amm", "glm", "fusion", "mask_box", "verify",
                     "update", "postprocess"):
                stages[k] = stages.get(k, 0.0) + float(v)
    total_cpu = frames / cpu_rate if cpu_rate > 0 else 0.0
    from eval.vq2d import evaluate_vq2d

    gt = json.loads((ds / "vq_val.json").read_text())
    report = evaluate_vq2d(gt, json.loads(out.read_text()))
    metrics = {k: float(report.metrics[k]) for k in ("tAP_25", "stAP_25", "recovery", "success")}
    return {
        "frame_steps": frames, "queries": len(recs), "wall_s": r["wall_s"],
        "frames_per_wall_s": frames / r["wall_s"], "frames_per_cpu_s": cpu_rate, "cpu_s": total_cpu,
        "precompute_cpu_s": max(0.0, total_cpu - rec_cpu),
        "stage_ms_per_frame_step": {k: 1000 * v / max(1, frames) for k, v in sorted(stages.items())},
        "peak_rss_mib": r["peak_rss_mib"], "processes": r["processes"],
        "metrics": metrics,
    }


def unique_frames(ds: Path) -> int:
    """Frames the backbone must see: per clip, the 8-frame blocks covering [0, largest query frame)."""
    gt = json.loads((ds / "vq_val.json").read_text())
    meta = json.loads((ds / "dataset.json").read_text())
    n_of = {c["clip_uid"]: c["num_frames"] for c in meta["clips"]}
    total = 0
    for v in gt["videos"]:
        for c in v["clips"]:
            top = max((int(q["query_frame"]) for a in c["annotations"] for q in a["query_sets"].values()),
                      default=0)
            total += min(n_of.get(c["clip_uid"], top), -(-top // 8) * 8)
    return total


def max_score_diff(a: Path, b: Path) -> float:
    """The largest difference of a query's score between two prediction files (same queries)."""
    from bench_float16 import predictions_by_query

    pa, pb = predictions_by_query(a), predictions_by_query(b)
    return max((abs(float(pa[k].get("score", 0.0)) - float(pb[k].get("score", 0.0)))
                for k in pa.keys() & pb.keys()), default=0.0)


EGO4D_VAL_QUERIES = 4500  # the figure for the Ego4D VQ2D val split
PRESENCE = ["--set", "fusion.presence=query_match", "--set", "postprocess.rule=presence"]
EARLY = [*PRESENCE, "--set", "schedule.early_stop=true"]
# the opt-in fast setting: the GLM resamples its filter's tap maps (glm.response_norm=taps)
FAST = ["--set", "glm.response_norm=taps"]
# the features kept exact (the default rounds them to float16)
F32 = ["--set", "backbone.feature_dtype=float32"]


def _fresh(out: Path) -> Path:
    """`out` with no records or features left by an earlier (interrupted) run, which it would reuse."""
    out.unlink(missing_ok=True)
    for suffix in (".queries", ".features"):
        shutil.rmtree(f"{out}{suffix}", ignore_errors=True)
    return out


def _metric_rows(set_name: str, run_name: str, res: dict, extra: dict) -> list[dict]:
    base = {"bench": BENCH, "set": set_name, "run": run_name, **extra}
    rows = [{**base, "metric": k, "value": float(res[k])} for k in
            ("frames_per_wall_s", "frames_per_cpu_s", "peak_rss_mib", "frame_steps", "wall_s", "cpu_s",
             "precompute_cpu_s")]
    rows += [{**base, "metric": k, "value": v} for k, v in res["metrics"].items()]
    stages = res["stage_ms_per_frame_step"]
    rows += [{**base, "metric": f"stage_ms.{k}", "value": v} for k, v in stages.items()]
    return rows


def cost_model(res: dict, unique: int, queries: int, workers: int) -> list[dict]:
    """Per-frame CPU costs of the default run and the wall time of an Ego4D-val-sized run from them."""
    steps = res["frame_steps"]
    backbone_ms = 1000 * res["precompute_cpu_s"] / max(1, unique)  # once per clip frame
    step_ms = 1000 * (res["cpu_s"] - res["precompute_cpu_s"]) / max(1, steps)  # per query per frame
    efficiency = res["cpu_s"] / max(1e-9, res["wall_s"]) / workers  # busy share of the workers' cores
    steps_q, unique_q = steps / max(1, queries), unique / max(1, queries)
    cpu_q = (steps_q * step_ms + unique_q * backbone_ms) / 1000
    rows = [("backbone_ms_per_clip_frame", backbone_ms), ("step_ms_per_frame_step", step_ms),
            ("worker_efficiency", efficiency), ("frame_steps_per_query", steps_q),
            ("clip_frames_per_query", unique_q), ("cpu_s_per_query", cpu_q)]
    for w in (workers, 8, 16):
        rows.append((f"ego4d_val_hours.cpu.w{w}", EGO4D_VAL_QUERIES * cpu_q / (w * efficiency) / 3600))
        # a GPU running the backbone (unmeasured): the per-step work stays on the CPU workers
        rows.append((f"ego4d_val_hours.gpu_backbone.w{w}",
                     EGO4D_VAL_QUERIES * steps_q * step_ms / 1000 / (w * efficiency) / 3600))
    return [{"bench": BENCH, "set": "ego4d", "run": "store", "metric": k, "value": float(v)} for k, v in rows]


def speed_set(root: Path, quick: bool) -> tuple[Path, dict, Path]:
    """The speed parts' set (made or reused under root), its row fields, and the old code exported there."""
    clips, frames = (2, "600-900") if quick else (CLIPS, None)
    ds = make_set(root, "ego4d", clips, frames, SEED)
    meta = json.loads((ds / "dataset.json").read_text())
    kw = {"clips": clips, "clip_frames": [c["num_frames"] for c in meta["clips"]],
          "queries": meta["num_queries"], "unique_frames": unique_frames(ds), "seed": SEED}
    return ds, kw, export_commit(BEFORE_COMMIT, root / "before_code")


def run(quick: bool = False, keep: Path | None = None,
        parts: tuple[str, ...] = ("speed", "scaling", "early", "fast")) -> list[dict]:
    rows: list[dict] = []
    tmp_ctx = tempfile.TemporaryDirectory(prefix="bench_long_")
    root = Path(tmp_ctx.name) if keep is None else keep
    root.mkdir(parents=True, exist_ok=True)

    def report(name: str, res: dict) -> None:
        print(f"{name:14s} {res['frame_steps']} frame steps: {res['frames_per_wall_s']:.1f} frames/s wall, "
              f"{res['frames_per_cpu_s']:.1f} per CPU-s, peak RSS {res['peak_rss_mib']:.0f} MiB, "
              + ", ".join(f"{k} {v:.3f}" for k, v in res["metrics"].items()), file=sys.stderr)

    before: tuple[Path, dict] | None = None  # the old code's run of the speed part, reused by the fast part
    try:
        if "speed" in parts:
            ds, kw, before_code = speed_set(root, quick)
            runs, results = {}, {}
            plan = (("before", 2, [], before_code), ("store", 2, [], None), ("store_w1", 1, [], None),
                    ("store_float32", 2, F32, None))
            for name, workers, extra, code in plan:
                out = _fresh(root / f"pred_{name}.json")
                res = predict(ds, out, workers, extra, code)
                runs[name], results[name] = out, res
                rows += _metric_rows("ego4d", name, res, {**kw, "workers": workers})
                report(name, res)
            before = (runs["before"], results["before"])
            from bench_float16 import compare_predictions

            same = compare_predictions(runs["before"], runs["store"])
            same_w1 = runs["store"].read_bytes() == runs["store_w1"].read_bytes()
            checks = {"identical_1_and_2_workers": same_w1,
                      "before_same_windows": same["same_window"], "before_same_boxes": same["same_boxes"],
                      "before_queries": same["queries"], "before_max_box_diff_px": same["max_box_diff_px"],
                      "before_max_score_diff": max_score_diff(runs["before"], runs["store"]),
                      "speedup_wall_vs_before": results["store"]["frames_per_wall_s"]
                      / results["before"]["frames_per_wall_s"]}
            same32 = compare_predictions(runs["store_float32"], runs["store"])
            checks |= {"float32_same_windows": same32["same_window"],
                       "float32_same_boxes": same32["same_boxes"],
                       "float32_max_box_diff_px": same32["max_box_diff_px"],
                       "float32_max_score_diff": max_score_diff(runs["store_float32"], runs["store"]),
                       "float16_speedup_wall": results["store"]["frames_per_wall_s"]
                       / results["store_float32"]["frames_per_wall_s"]}
            rows += [{"bench": BENCH, "set": "ego4d", "metric": k, "value": float(v)}
                     for k, v in checks.items()]
            rows += cost_model(results["store"], kw["unique_frames"], kw["queries"], 2)
            print(checks, file=sys.stderr)
        if "fast" in parts:  # the opt-in fast settings against the old code, in one run of their own
            ds, kw, before_code = speed_set(root, quick)
            kw["workers"] = 2
            runs, results = {}, {}
            for name, extra, code in (("before", [], before_code), ("taps", FAST, None)):
                if name == "before" and before is not None:
                    out, res = before
                else:
                    out = _fresh(root / f"pred_fast_{name}.json")
                    res = predict(ds, out, 2, extra, code)
                runs[name], results[name] = out, res
                rows += _metric_rows("ego4d_fast", name, res, kw)
                report(name, res)
            from bench_float16 import compare_predictions

            fast_checks: dict[str, float] = {}
            for name in ("taps",):
                same = compare_predictions(runs["before"], runs[name])
                fast_checks[f"{name}.speedup_wall_vs_before"] = (results[name]["frames_per_wall_s"]
                                                            / results["before"]["frames_per_wall_s"])
                fast_checks[f"{name}.before_same_windows"] = same["same_window"]
                fast_checks[f"{name}.before_same_boxes"] = same["same_boxes"]
            fast_checks["before_queries"] = float(kw["queries"])
            rows += [{"bench": BENCH, "set": "ego4d_fast", "metric": k, "value": float(v)}
                     for k, v in fast_checks.items()]
            print(fast_checks, file=sys.stderr)
        if "scaling" in parts:
            for n in (SCALING_FRAMES[:1] if quick else SCALING_FRAMES):
                one = make_set(root, f"len{n}", 1, str(n), SEED + n)
                m1 = json.loads((one / "dataset.json").read_text())
                res = predict(one, _fresh(root / f"pred_len{n}.json"), 2, [])
                kw1 = {"clip_frames": [n], "queries": m1["num_queries"], "unique_frames": unique_frames(one),
                       "workers": 2}
                rows += _metric_rows(f"len{n}", "store", res, kw1)
                rows.append({"bench": BENCH, "set": f"len{n}", "run": "store",
                             "metric": "cpu_ms_per_frame_step",
                             "value": 1000 * res["cpu_s"] / max(1, res["frame_steps"]), **kw1})
                report(f"len{n}", res)
        if "early" in parts:  # the presence rule with and without the early stop, on long clips
            ds = make_set(root, "ego4d_early", 1 if quick else 2, "600-900" if quick else None, SEED + 1)
            meta = json.loads((ds / "dataset.json").read_text())
            kw = {"clip_frames": [c["num_frames"] for c in meta["clips"]], "queries": meta["num_queries"],
                  "workers": 2}
            for name, extra in (("presence", PRESENCE), ("presence_early_stop", EARLY)):
                res = predict(ds, _fresh(root / f"pred_{name}.json"), 2, extra)
                rows += _metric_rows("ego4d_early", name, res, kw)
                report(name, res)
    finally:
        if keep is None:
            tmp_ctx.cleanup()
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--keep", type=Path, default=None, help="work folder kept (and reused by a rerun)")
    ap.add_argument("--json", type=Path, default=None)
    ap.add_argument("--parts", default="speed,scaling,early,fast",
                    help="comma list of speed, scaling, early, fast (the opt-in fast settings)")
    ap.add_argument("--merge", action="store_true",
                    help="keep the rows of --json's other sets and replace only those of the parts run now")
    a = ap.parse_args()
    t0 = time.perf_counter()
    rows = run(a.quick, a.keep, tuple(a.parts.split(",")))
    if a.json:
        from run_all import machine

        from eagle_cli.utils.io import atomic_write_json

        # the layout bench/run_all.py writes (`make bench-long`): a merge then rewrites only what it measured
        out = {"bench": Path(__file__).stem, "machine": machine(), "wall_s": time.perf_counter() - t0,
               "rows": rows, "date": time.strftime("%Y-%m-%d")}
        if a.merge and a.json.exists():
            out = merge_rows(json.loads(a.json.read_text()), out)
        atomic_write_json(a.json, out, indent=2)


def merge_rows(old: dict, new: dict) -> dict:
    """The bench JSON `old` with every row of a set that `new` measured replaced by `new`'s rows. `set_dates`
    keeps the date each set was measured on; `date` and `wall_s` are this run's."""
    fresh = {r["set"] for r in new["rows"]}
    dates = {**{r["set"]: old.get("date") for r in old["rows"]}, **old.get("set_dates", {})}
    dates.update({s: new["date"] for s in fresh})
    kept = [r for r in old["rows"] if r["set"] not in fresh]
    return {**new, "rows": kept + new["rows"], "set_dates": dates}


if __name__ == "__main__":
    main()
