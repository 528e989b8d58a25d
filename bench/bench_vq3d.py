"""Accuracy and speed of `eagle predict vq3d` on an `eagle synth` medium set (issue 6 item 6).

For the `given` (synth sidecar) and `colmap` (pycolmap SfM + pose Sim(3)) geometry, with perfect 2D
tracks (the GT response tracks as predictions) and with EAGLE's own 2D tracks (`eagle predict vq2d`,
default weight-free config), and for each aggregation ablation: L2 (m), angle (rad), Succ, Succ*, QwP
(eval.vq3d.evaluate_vq3d, official semantics), L2 to the exact object centre (generator truth, without
the simulated annotator noise), and CPU seconds per query (geometry shared by the ablations, split
evenly over the queries, plus the lifting). The machine is shared, so CPU time is the speed to read.
For colmap also: registered fraction of the SfM frames, query frames with a valid pose, CPU per clip.

Full: 6 clips x 3 query sets, 150-250 frames, 640x360, seed 11 (the lifting defaults were chosen on
seeds 1 and 3). Quick: 2 clips x 2, 60-90 frames, perfect and EAGLE tracks, main variants. Usage:
    python bench/bench_vq3d.py [--quick] [--keep DIR]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

BENCH = "vq3d"

# name -> vq3d config overrides (lifting and aggregation ablations)
VARIANTS: dict[str, dict] = {
    "fw": {},  # EAGLE: FW = s_conf * g_conf (with the default lift and outlier rejection)
    "last": {"weighting": "last"},  # Ego4D baseline: last response frame only
    "p_av": {"weighting": "p_av"},
    "p_lambda": {"weighting": "p_lambda"},
    "p_max": {"weighting": "p_max"},
    "s_conf": {"weighting": "s_conf"},  # s_conf without g_conf
    "egoloc": {"weighting": "egoloc"},  # box-median depth, detection-score weights, no offset
    "uniform": {"weighting": "uniform"},
    "fw_no_outlier_rejection": {"outlier_radius": 0.0},
    "fw_no_offset": {"center_offset": 0.0},
    # the paper's literal lift: D(u, v) at the lift pixel, no centre offset, plain weighted mean
    "fw_paper_lift": {"depth_mode": "point", "center_offset": 0.0, "outlier_radius": 0.0},
}
QUICK_VARIANTS = ["fw", "last", "s_conf", "egoloc", "fw_paper_lift"]
METRICS = {"L2": "m", "angle": "rad", "success": "%", "success_star": "%", "qwp": "%"}


def make_dataset(root: Path, quick: bool) -> Path:
    from eagle_cli.cli.main import run_cli

    ds = root / "synth"
    clips, q, frames = ("2", "2", "60-90") if quick else ("6", "3", "150-250")
    rc = run_cli(
        [
            "synth",
            "--out",
            str(ds),
            "--clips",
            clips,
            "--queries-per-clip",
            q,
            "--frames",
            frames,
            "--resolution",
            "640x360",
            "--difficulty",
            "medium",
            "--seed",
            "11",
            "--workers",
            "1",
        ]
    )
    if rc != 0:
        raise RuntimeError("eagle synth failed")
    rc = run_cli(
        [
            "preprocess",
            "--annotations",
            str(ds / "vq_val.json"),
            "--clips",
            str(ds / "clips"),
            "--out",
            str(ds / "cache"),
            "--workers",
            "1",
            "--quiet",
        ]
    )
    if rc != 0:
        raise RuntimeError("eagle preprocess failed")
    return ds


def track_files(ds: Path, root: Path) -> dict[str, Path]:
    from eagle_cli.config import EagleConfig
    from eagle_cli.utils.io import atomic_write_json
    from eagle_cli.vq2d.challenge import annotations_to_predictions
    from eagle_cli.vq2d.run import predict_vq2d

    gt = json.loads((ds / "vq_val.json").read_text())
    perfect = root / "tracks" / "perfect.json"
    atomic_write_json(perfect, annotations_to_predictions(gt))
    eagle = root / "tracks" / "eagle.json"
    if not eagle.exists():
        predict_vq2d(ds / "vq_val.json", ds / "cache", eagle, EagleConfig(), show_progress=False)
    return {"perfect": perfect, "eagle": eagle}


def true_centres(ds: Path) -> dict[tuple[str, int, str], np.ndarray]:
    info = json.loads((ds / "dataset.json").read_text())
    out = {}
    for c in info["clips"]:
        objs = {o["object_id"]: np.array(o["center_world"]) for o in c["objects"]}
        for q in c["queries"]:
            out[(c["clip_uid"], q["annotation_index"], q["qset_id"])] = objs[q["object_id"]]
    return out


def run_variants(job, variants: dict) -> dict[str, dict]:
    """Lift the same 2D predictions under several lifting / weighting configs (VQ3DConfig), building
    (and aligning) each clip's geometry once with `job.cfg.vq3d` (a VQ3DJob). Nothing is written.

    Returns {name: {"merged": results dict (official layout), "details": [...], "cpu_seconds": lifting
    CPU time of this variant, "geometry_cpu_seconds": shared geometry CPU time, "queries": n}}.
    """
    import time

    from eagle_cli.vq3d.clip_geometry import aligned_clip_geometry
    from eagle_cli.vq3d.job import resolve_align
    from eagle_cli.vq3d.results import merged_results, predict_query
    from eagle_cli.vq3d.tasks import load_inputs

    inp = load_inputs(job)
    align = resolve_align(job.cfg.vq3d, job.geometry)
    out: dict[str, dict] = {name: {"details": [], "cpu_seconds": 0.0} for name in variants}
    geometry_cpu = 0.0
    clips: dict[str, dict] = {}
    for clip_uid, ctasks in inp.by_clip.items():
        t0 = time.process_time()
        geom, info = aligned_clip_geometry(job, clip_uid, ctasks, align)
        geometry_cpu += time.process_time() - t0
        clips[clip_uid] = info
        for name, vcfg in variants.items():
            t1 = time.process_time()
            out[name]["details"].extend(predict_query(geom, t, vcfg) for t in ctasks)
            out[name]["cpu_seconds"] += time.process_time() - t1
    for res in out.values():
        res["merged"] = merged_results(inp, job.ref_dir, res["details"])
        res["geometry_cpu_seconds"] = geometry_cpu
        res["queries"] = len(inp.tasks)
        res["clips"] = clips
    return out


def run(quick: bool, keep: str | None = None) -> list[dict]:
    from eagle_cli.config import EagleConfig
    from eagle_cli.vq3d.job import VQ3DJob
    from eval.vq3d import evaluate_vq3d

    tmp = Path(keep) if keep else Path(tempfile.mkdtemp(prefix="bench_vq3d_"))
    tmp.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    try:
        ds = tmp / "synth" if (tmp / "synth" / "cache").is_dir() else make_dataset(tmp, quick)
        tracks = track_files(ds, tmp)
        truth = true_centres(ds)
        base_cfg = EagleConfig()
        names = QUICK_VARIANTS if quick else list(VARIANTS)
        variants = {n: base_cfg.vq3d.model_copy(update=VARIANTS[n]) for n in names}
        for geometry in ("given", "colmap"):
            for tname, tfile in tracks.items():
                job = VQ3DJob(
                    annotations=ds / "vq3d_val.json",
                    mapping=ds / "mapping_vq2d_to_vq3d_queries_annotations_val.json",
                    vq2d_pred=tfile,
                    vq2d_annotations=ds / "vq_val.json",
                    out=tmp / "unused.json",
                    geometry=geometry,
                    geometry_dir=ds / "geometry",
                    cache=ds / "cache",
                    cfg=base_cfg,
                    progress=False,
                )
                results = run_variants(job, variants)
                for name, res in results.items():
                    m = evaluate_vq3d(res["merged"]).metrics
                    key = f"{geometry}.{tname}.{name}"
                    base = {
                        "bench": BENCH,
                        "geometry": geometry,
                        "tracks": tname,
                        "variant": name,
                        "queries": res["queries"],
                    }
                    for k, unit in METRICS.items():
                        rows.append({**base, "metric": f"{key}.{k}", "value": float(m[k]), "unit": unit})
                    errs = [
                        np.linalg.norm(
                            np.array(d["pred_3d_vec_world"])
                            - truth[(d["clip_uid"], d["vq2d"]["annotation_index"], d["vq2d"]["qset_id"])]
                        )
                        for d in res["details"]
                        if d["pred_3d_vec_world"] is not None
                    ]
                    rows.append(
                        {
                            **base,
                            "metric": f"{key}.L2_true_centre",
                            "value": float(np.mean(errs)) if errs else float("nan"),
                            "unit": "m",
                        }
                    )
                    sec = (res["geometry_cpu_seconds"] + res["cpu_seconds"]) / max(res["queries"], 1)
                    rows.append({**base, "metric": f"{key}.cpu_s_per_query", "value": sec, "unit": "s"})
                if geometry == "colmap":
                    any_res = next(iter(results.values()))
                    reg = [
                        c.get("provider_info", {}).get("registered", 0)
                        / max(c.get("provider_info", {}).get("frames_in", 1), 1)
                        for c in any_res["clips"].values()
                    ]
                    qf_ok = [d["pred_3d_vec"] is not None for d in any_res["details"]]
                    n_clips = max(len(any_res["clips"]), 1)
                    base = {"bench": BENCH, "geometry": geometry, "tracks": tname}
                    rows.append(
                        {
                            **base,
                            "metric": f"colmap.{tname}.registered_fraction",
                            "value": float(np.mean(reg)),
                            "unit": "",
                        }
                    )
                    rows.append(
                        {
                            **base,
                            "metric": f"colmap.{tname}.query_frames_with_pose",
                            "value": 100.0 * float(np.mean(qf_ok)),
                            "unit": "%",
                        }
                    )
                    rows.append(
                        {
                            **base,
                            "metric": f"colmap.{tname}.cpu_s_per_clip",
                            "value": any_res["geometry_cpu_seconds"] / n_clips,
                            "unit": "s",
                        }
                    )
    finally:
        if not keep:
            shutil.rmtree(tmp, ignore_errors=True)
    return rows


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument(
        "--keep", default=None, help="work folder to keep (and reuse its synth set and 2D tracks)"
    )
    args = ap.parse_args()
    rows = run(args.quick, args.keep)
    for r in rows:
        print(f"{r['metric']:<48s} {r['value']:>10.4f} {r['unit']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
