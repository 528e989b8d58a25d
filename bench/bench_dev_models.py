"""Trained models against the weight-free parts on the synth dev set (30 queries, seed 11), with what went
wrong on the ground-truth frames each one missed: where training experiments are chosen (never on the
42-query or held-out benchmarks). `--dataset real_val` scores the real validation plans instead (DAVIS
sequences that a validation run trains without, docs/training.md); `real_dev`, the real dev plans.

Each MODEL is NAME=OVERRIDE[,OVERRIDE...] (config overrides; NAME= alone is the default config). Rows:
NAME.{tAP_25, stAP_25, recovery, success, gt_frame_hit50} and NAME.frames.{hit, big, small, shifted, away,
none}: the share of GT frames whose per-frame box has IoU >= 0.5 (hit), contains >= 80 % of the GT box but
is larger (big), lies >= 80 % inside it but is smaller (small), overlaps otherwise (shifted), misses it
(away), or is absent (none). Usage:
    python bench/bench_dev_models.py --keep DIR [--json F] weight_free= trained=fusion.checkpoint=run/model.pt
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
sys.path.insert(0, str(HERE))

BENCH = "dev_models"
DATASETS = ("synth_dev", "real_dev", "real_val")  # bench_predict.SETS names


def run(keep: Path, models: list[tuple[str, list[str]]], dataset: str = "synth_dev") -> list[dict]:
    import bench_predict as bp

    from eagle_cli.config import EagleConfig
    from eagle_cli.vq2d.run import predict_vq2d

    keep.mkdir(parents=True, exist_ok=True)
    marker = keep / "dataset.txt"  # which set the folder holds: a reused folder of another set is refused
    if (keep / "synth" / "cache").is_dir():
        held = marker.read_text().strip() if marker.is_file() else dataset
        if held != dataset:
            raise SystemExit(f"{keep} holds the {held} set, not {dataset}: use another --keep")
        ds = keep / "synth"
    else:
        ds = bp.make_dataset(keep, False, dataset)
        marker.write_text(dataset + "\n")
    ann = ds / "vq_val.json"
    rows: list[dict] = []
    for name, overrides in models:
        cfg = EagleConfig().with_overrides(overrides)
        out = keep / "pred" / f"{name}.json"
        predict_vq2d(ann, ds / "cache", out, cfg, overwrite=True, show_progress=False)
        rows += rows_of(name, overrides, ann, out)
        mine = [r for r in rows if r["variant"] == name]
        print(name, {r["metric"].split(".", 1)[1]: round(r["value"], 3) for r in mine})
    return rows


def rows_of(name: str, overrides: list[str], ann: Path, out: Path) -> list[dict]:
    """The rows of one finished prediction `out` (with its records) on the annotations `ann`."""
    import bench_predict as bp

    from eval.vq2d import evaluate_vq2d

    m = evaluate_vq2d(json.loads(ann.read_text()), json.loads(out.read_text())).metrics
    base = {"bench": BENCH, "variant": name, "overrides": overrides}
    rows = [{**base, "metric": f"{name}.{k}", "value": float(m[k]), "unit": u} for k, u in bp.METRICS.items()]
    hit = 100 * bp.frame_hit_rate(ann, out)
    rows.append({**base, "metric": f"{name}.gt_frame_hit50", "value": hit, "unit": "%"})
    for k, v in bp.frame_outcomes(ann, out).items():
        rows.append({**base, "metric": f"{name}.frames.{k}", "value": v, "unit": "%"})
    return rows


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--keep", required=True, type=Path, help="work folder (its dataset is reused)")
    ap.add_argument("--dataset", choices=DATASETS, default="synth_dev",
                    help="synth_dev (30 synth queries), real_dev (7 real queries on training sequences) or "
                    "real_val (6 real queries on the sequences a validation run leaves out)")
    ap.add_argument("--json", type=Path, default=None, help="write the rows here (merged by variant)")
    ap.add_argument("models", nargs="+", help="NAME=OVERRIDE[,OVERRIDE...]")
    a = ap.parse_args()
    models = []
    for spec in a.models:
        name, _, ov = spec.partition("=")
        models.append((name, [o for o in ov.split(",") if o]))
    rows = run(a.keep, models, a.dataset)
    if a.json is not None:
        from eagle_cli.utils.io import atomic_write_json

        head = json.loads(a.json.read_text()) if a.json.is_file() else {}
        names = {n for n, _ in models}
        rows = [r for r in head.get("rows", []) if r["variant"] not in names] + rows
        atomic_write_json(a.json, {**head, "bench": BENCH, "dataset": a.dataset, "rows": rows}, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
