"""Synthetic-data speed: per-stage CPU time per frame at 960x540 and whole-dataset throughput.

Rows follow docs/CONTRACTS.md ("Benchmarks"). CPU time (time.process_time) is what counts on the
shared 2-core machine; wall time is reported too but is inflated by other load.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from eagle_cli.synth.generate import SynthOptions, generate_dataset, make_scene, render_clip  # noqa: E402


def _row(metric: str, value: float, unit: str, **extra: object) -> dict:
    return {"bench": "synth", "metric": metric, "value": float(value), "unit": unit, **extra}


def stage_timings(n_frames: int, W: int = 960, H: int = 540) -> list[dict]:
    """Render, effects, encode and sidecar CPU ms per frame on one clip of one scene (the real
    `render_clip` code path, which times its own stages)."""
    opts = SynthOptions(resolution=(W, H))
    scene = make_scene(opts, 0)
    targets = [o.obj_id for o in scene.objects if o.is_target][:3]
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "clips").mkdir()
        (Path(d) / "geometry").mkdir()
        t = render_clip(scene, opts, 0, n_frames, targets, Path(d), "bench").timings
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
