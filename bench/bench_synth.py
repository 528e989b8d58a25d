"""Synthetic-data speed: per-stage CPU time per frame at 960x540 and whole-dataset throughput.

Rows follow docs/CONTRACTS.md ("Benchmarks"). CPU time (time.process_time) is what counts on the
shared 2-core machine; wall time is reported too but is inflated by other load.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from eagle_cli.synth.camera_path import intrinsics_from_hfov, plan_camera_path  # noqa: E402
from eagle_cli.synth.effects import CameraEffects, EffectParams, image_motion  # noqa: E402
from eagle_cli.synth.generate import SynthOptions, _rng, generate_dataset, make_scene  # noqa: E402
from eagle_cli.synth.render import Renderer  # noqa: E402
from eagle_cli.synth.sidecar import SidecarWriter  # noqa: E402
from eagle_cli.synth.video import ClipWriter  # noqa: E402


def _row(metric: str, value: float, unit: str, **extra: object) -> dict:
    return {"bench": "synth", "metric": metric, "value": float(value), "unit": unit, **extra}


def stage_timings(n_frames: int, W: int = 960, H: int = 540) -> list[dict]:
    """Render, effects, encode and sidecar CPU ms per frame on one clip of one scene."""
    opts = SynthOptions(resolution=(W, H))
    scene = make_scene(opts, 0)
    targets = [o.obj_id for o in scene.objects if o.is_target][:3]
    c2w = plan_camera_path(scene, _rng(0, 2, 0), n_frames, targets)
    K = intrinsics_from_hfov(W, H, opts.config.hfov_deg)
    r = Renderer(scene, K, W, H)
    fx = CameraEffects(W, H, EffectParams(), _rng(0, 3, 0))
    t = {"render": 0.0, "effects": 0.0, "encode": 0.0, "sidecar": 0.0}
    with tempfile.TemporaryDirectory() as d:
        cfg = opts.config
        with (
            ClipWriter(Path(d) / "c.mp4", W, H, cfg.fps, cfg.crf, cfg.preset) as vw,
            SidecarWriter(Path(d) / "g.npz", n_frames, (W, H), cfg.depth_zip_level) as sc,
        ):
            for i in range(n_frames):
                t0 = time.process_time()
                fr = r.render(c2w[i])
                t1 = time.process_time()
                img = fx.apply(fr.image, image_motion(K, c2w[max(i - 1, 0)], c2w[i]))
                t2 = time.process_time()
                vw.write(img)
                t3 = time.process_time()
                sc.add_depth(fr.depth)
                t4 = time.process_time()
                t["render"] += t1 - t0
                t["effects"] += t2 - t1
                t["encode"] += t3 - t2
                t["sidecar"] += t4 - t3
            sc.finish(K, c2w, np.ones(n_frames, bool))
    res = f"{W}x{H}"
    rows = [_row(f"{k}_ms_per_frame", 1000 * v / n_frames, "ms (CPU)", resolution=res) for k, v in t.items()]
    rows.append(_row("render_fps_one_core", n_frames / t["render"], "frames/CPU-s", resolution=res))
    rows.append(_row("pipeline_fps_one_core", n_frames / sum(t.values()), "frames/CPU-s", resolution=res))
    return rows


def dataset_throughput(clips: int, frames: int, workers: int) -> list[dict]:
    """`generate_dataset` end to end (planning, rendering in `workers` processes, annotation)."""
    with tempfile.TemporaryDirectory() as d:
        t0, w0 = time.process_time(), time.perf_counter()
        s = generate_dataset(Path(d) / "ds", clips=clips, num_frames=frames, workers=workers)
        wall = time.perf_counter() - w0
        main_cpu = time.process_time() - t0
    worker_cpu = sum(s["cpu_seconds"].values())
    n = s["num_frames"]
    extra = {"clips": clips, "workers": workers, "resolution": "960x540"}
    return [
        _row("dataset_frames_per_wall_s", n / wall, "frames/s", **extra),
        _row(
            "dataset_cpu_s_per_frame",
            (worker_cpu + (main_cpu if workers == 1 else 0)) / n * 1000,
            "ms (CPU)",
            **extra,
        ),
        _row("dataset_queries", s["num_queries"], "queries", **extra),
    ]


def run(quick: bool) -> list[dict]:
    rows = stage_timings(20 if quick else 100)
    rows += dataset_throughput(clips=2, frames=20 if quick else 100, workers=2)
    return rows


if __name__ == "__main__":
    quick = "--quick" in sys.argv
    for row in run(quick):
        print(f"{row['metric']:32s} {row['value']:10.2f} {row['unit']}")
