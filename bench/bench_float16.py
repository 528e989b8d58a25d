"""float16 features (a benchmark, not a test): `backbone.feature_dtype=float16` (the default) against float32.

The disk feature store holds 2.8 MB per frame in float32 (MobileNetV2 s4+s8 at 448), 6.7 GB for a clip of
2,400 frames; float16 halves that and the in-memory blocks, and rounds every feature. Two measurements:

- `gate`: the CI regression pipeline (tests/regression_gate.py: 6 synth queries, EAGLE, VQ2D and VQ3D) with
  float16, every gated metric against the float32 run at the gate's tolerance (TOL_REL);
- `ego4d`: one Ego4D-shaped clip of 1,200 frames (the long-clip bench's `len1200`, bench/bench_long.py),
  `--workers 2`, both dtypes: metrics, speed, and how many queries keep the same window and boxes.

Usage: python bench/bench_float16.py [--quick] [--keep DIR] [--json F]
(`make bench` runs it with the rest: bench/results/float16.json)
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

BENCH = "float16"
# both named, so the comparison does not depend on which one is the default
F16 = ["--set", "backbone.feature_dtype=float16"]
F32 = ["--set", "backbone.feature_dtype=float32"]


def predictions_by_query(path: Path) -> dict[tuple[str, int, str], dict]:
    """A challenge file -> {(clip_uid, annotation index, query set id): its prediction (bboxes, score)}."""
    doc = json.loads(path.read_text())
    out = {}
    for v in doc["results"]["videos"]:
        for c in v["clips"]:
            for ai, pred in enumerate(c["predictions"]):
                for qid, q in pred["query_sets"].items():
                    out[(c["clip_uid"], ai, qid)] = q
    return out


def compare_predictions(a: Path, b: Path) -> dict[str, float]:
    """Queries of two prediction files with the same window (frame numbers) and with the same boxes too,
    and the largest box coordinate difference (pixels) over the frames both windows hold."""
    pa, pb = predictions_by_query(a), predictions_by_query(b)
    same_window = same_boxes = 0
    worst = 0.0
    for k, pred in pa.items():
        boxes, other = pred["bboxes"], pb.get(k, {}).get("bboxes", [])
        fa = {x["fno"]: x for x in boxes}
        fb = {x["fno"]: x for x in other}
        same_window += fa.keys() == fb.keys()
        same_boxes += boxes == other
        for f in fa.keys() & fb.keys():
            worst = max(worst, *(abs(float(fa[f][t]) - float(fb[f][t])) for t in ("x1", "y1", "x2", "y2")))
    return {"queries": float(len(pa)), "same_window": float(same_window), "same_boxes": float(same_boxes),
            "max_box_diff_px": worst}


def gate_rows(root: Path) -> list[dict]:
    from tests.regression_gate import GATED, run_pipeline, within

    ref = run_pipeline(root, ("backbone.feature_dtype=float32",), methods=("eagle",), out_name="float32")
    got = run_pipeline(root, ("backbone.feature_dtype=float16",), methods=("eagle",), out_name="float16")
    rows, moved, gated = [], 0, 0
    for group, keys in GATED.items():
        if group not in ref["metrics"]:
            continue
        for k in keys:
            a, b = float(ref["metrics"][group][k]), float(got["metrics"][group][k])
            gated += 1
            moved += not within(b, a)
            rows += [{"bench": BENCH, "set": "gate", "metric": f"{group}.{k}.float32", "value": a},
                     {"bench": BENCH, "set": "gate", "metric": f"{group}.{k}.float16", "value": b}]
    rows.append({"bench": BENCH, "set": "gate", "metric": "gated_metrics_outside_tolerance",
                 "value": float(moved)})
    rows.append({"bench": BENCH, "set": "gate", "metric": "gated_metrics", "value": float(gated)})
    cmp = compare_predictions(ref["paths"]["out"] / "pred_eagle.json",
                              got["paths"]["out"] / "pred_eagle.json")
    rows += [{"bench": BENCH, "set": "gate", "metric": k, "value": v} for k, v in cmp.items()]
    return rows


def ego4d_rows(root: Path, quick: bool) -> list[dict]:
    from bench_long import SEED, _fresh, make_set, predict

    n = 600 if quick else 1200
    ds = make_set(root, f"len{n}", 1, str(n), SEED + n)  # the long-clip bench's clip of this length
    rows = []
    outs = {}
    for name, extra in (("float32", F32), ("float16", F16)):
        out = _fresh(root / f"pred_f16bench_{name}.json")
        res = predict(ds, out, 2, extra)
        outs[name] = out
        rows += [{"bench": BENCH, "set": f"len{n}", "run": name, "metric": k, "value": float(res[k])}
                 for k in ("frames_per_wall_s", "frames_per_cpu_s", "peak_rss_mib", "frame_steps")]
        rows += [{"bench": BENCH, "set": f"len{n}", "run": name, "metric": k, "value": v}
                 for k, v in res["metrics"].items()]
        print(f"{name}: {res['frames_per_wall_s']:.1f} frames/s wall, {res['metrics']}", file=sys.stderr)
    cmp = compare_predictions(outs["float32"], outs["float16"])
    rows += [{"bench": BENCH, "set": f"len{n}", "metric": k, "value": v} for k, v in cmp.items()]
    print(cmp, file=sys.stderr)
    return rows


def run(quick: bool = False, keep: Path | None = None) -> list[dict]:
    tmp = tempfile.TemporaryDirectory(prefix="bench_float16_")
    root = Path(tmp.name) if keep is None else keep
    root.mkdir(parents=True, exist_ok=True)
    try:
        return gate_rows(root / "gate") + ego4d_rows(root, quick)
    finally:
        tmp.cleanup()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--keep", type=Path, default=None, help="work folder kept (and reused by a rerun)")
    ap.add_argument("--json", type=Path, default=None)
    a = ap.parse_args()
    t0 = time.perf_counter()
    rows = run(a.quick, a.keep)
    for r in rows:
        print(r, file=sys.stderr)
    if a.json:
        from run_all import machine

        from eagle_cli.utils.io import atomic_write_json

        atomic_write_json(a.json, {"bench": BENCH, "machine": machine(), "wall_s": time.perf_counter() - t0,
                                   "rows": rows, "date": time.strftime("%Y-%m-%d")}, indent=1)


if __name__ == "__main__":
    main()
