"""The VQ3D job: 2D response tracks + per-clip geometry -> `pred_3d_vec_world` / `pred_3d_vec`.

`run_vq3d` checks the options, reads the inputs into query tasks (eagle_cli/vq3d/tasks.py), and per
clip (`lift_clip`, locally or as one Ray task per clip) gets the clip's geometry from one provider
(`given` / `colmap` / `vggt`), aligned to benchmark coordinates (eagle_cli/vq3d/clip_geometry.py), and
lifts and aggregates the response frames of each query (eagle_cli/vq3d/results.py `predict_query`).

Outputs (all atomic):
- RESULTS.json: the official merged layout (VQ3D annotations + `gt_3d_vec*` from
  `add_ground_truth_vectors` + `pred_3d_vec_world` and, when the query-frame pose is valid,
  `pred_3d_vec`), scored directly by `eagle evaluate vq3d --results`;
- RESULTS.json.details.json: per query, the per-view lift (pixel, depth, tau, 3D point, weights),
  flags and the clip's alignment report;
- RESULTS.json.parts/<clip_uid>.json: per-clip results, reused on a rerun with the same settings and the
  same inputs for that clip (resume, keyed by the clip's own inputs only: eagle_cli/vq3d/resume.py), so
  the parts saved by `--shard` runs serve the run that assembles them.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from eagle_cli.errors import Problem
from eagle_cli.utils.io import refuse_overwrite
from eagle_cli.vq3d.clip_geometry import aligned_clip_geometry
from eagle_cli.vq3d.job import VQ3DJob, resolve_align
from eagle_cli.vq3d.results import merged_results, predict_query, write_results
from eagle_cli.vq3d.resume import clip_part_hash, part_path, parts_dir_of, run_hash, saved_part, write_part
from eagle_cli.vq3d.tasks import QueryTask, load_inputs


def _summary(details: list[dict], t_start: float, out: str) -> dict[str, Any]:
    return {
        "queries": len(details),
        "with_pred_3d_vec_world": sum(d["pred_3d_vec_world"] is not None for d in details),
        "with_pred_3d_vec": sum(d["pred_3d_vec"] is not None for d in details),
        "seconds": time.perf_counter() - t_start,
        "out": out,
    }


def run_vq3d(job: VQ3DJob) -> dict:
    """Run the whole VQ3D job; returns a summary. See the module docstring for the outputs."""

    from eagle_cli import inputs

    problems = inputs.check_output("--out", job.out, "file")
    if job.plots is not None:
        problems += inputs.check_output("--plots", job.plots, "folder")
    if job.geometry == "given" and job.geometry_dir is None:
        problems.append(Problem(inputs.OPTIONS, "--geometry-dir", "a folder of <clip_uid>.npz sidecars "
                                "(--geometry given)", "nothing"))
    for option, d in (("--geometry-dir", job.geometry_dir), ("--poses-dir", job.poses_dir),
                      ("--cache", job.cache), ("--clips", job.clips_dir)):
        if d is not None:
            problems += inputs.check_input_folder(option, d)
    inputs.raise_problems(problems)
    refuse_overwrite(job.out, job.overwrite)
    if job.geometry == "vggt":  # fail before any work when the package or weights are missing
        from eagle_cli.vq3d.vggt import require_vggt

        require_vggt(job.vggt_weights)
    inp = load_inputs(job)
    align = resolve_align(job.cfg.vq3d, job.geometry)
    # the whole run's identity, recorded in details.json (the parts have their own per-clip keys)
    h = run_hash(job, align, inp.sources)
    parts_dir = parts_dir_of(job.out)
    details: list[dict] = []
    clip_info: dict[str, dict] = {}
    t_start = time.perf_counter()
    try:
        _lift_clips(job, inp.by_clip, inp.vq3d, parts_dir, details, clip_info, align)
    except KeyboardInterrupt:
        raise inputs.Interrupted(
            f"interrupted: {len(clip_info)} of {len(inp.by_clip)} clip(s) are saved under {parts_dir}/ (no "
            f"{job.out.name} written yet). Rerun the same command to resume: saved clips are reused."
        ) from None
    if job.shard is not None:
        return {**_summary(details, t_start, str(parts_dir)), "shard": str(job.shard)}
    write_results(job, merged_results(inp, job.ref_dir, details), details, clip_info, h, align)
    return _summary(details, t_start, str(job.out))


def _lift_clips(
    job: VQ3DJob,
    by_clip: dict[str, list[QueryTask]],
    vq3d: dict,
    parts_dir: Path,
    details: list[dict],
    clip_info: dict[str, dict],
    align: str,
) -> None:
    """Geometry, alignment and lifting per clip, each clip's saved part reused when its key matches;
    each clip's part is saved as soon as it is done. Fills `details` and `clip_info` in clip order."""
    from rich.progress import Progress

    done: dict[str, tuple[list[dict], dict]] = {}
    with Progress(disable=not job.progress, transient=True) as bar:
        task_bar = bar.add_task(f"VQ3D ({job.geometry})", total=len(by_clip))
        todo: list[tuple[str, list[QueryTask], str]] = []
        for clip_uid, ctasks in by_clip.items():
            hc = clip_part_hash(job, clip_uid, ctasks, align)
            saved = saved_part(part_path(parts_dir, clip_uid), hc)
            if saved is not None:
                done[clip_uid] = (saved["queries"], saved["clip"])
                bar.advance(task_bar)
                continue
            todo.append((clip_uid, ctasks, hc))
        try:
            if job.executor is not None and job.executor.is_ray:
                from eagle_cli.scale.executor import run_remote

                def on_done(k: int, res: tuple[list[dict], dict]) -> None:
                    done[todo[k][0]] = res
                    bar.advance(task_bar)

                args = [(job, uid, ct, vq3d, hc, str(parts_dir), align) for uid, ct, hc in todo]
                run_remote(lift_clip, args, job.executor, on_done)
            else:
                for uid, ct, hc in todo:
                    done[uid] = lift_clip(job, uid, ct, vq3d, hc, str(parts_dir), align)
                    bar.advance(task_bar)
        finally:  # in clip order, whichever order the clips finished in
            for clip_uid in by_clip:
                if clip_uid in done:
                    details.extend(done[clip_uid][0])
                    clip_info[clip_uid] = done[clip_uid][1]


def lift_clip(
    job: VQ3DJob,
    clip_uid: str,
    ctasks: list[QueryTask],
    vq3d: dict,
    hc: str,
    parts_dir: str,
    align: str,
) -> tuple[list[dict], dict]:
    """One clip: geometry, alignment, lifting; its part is saved before returning (also as a Ray task)."""
    cfg = job.cfg.vq3d
    t0 = time.perf_counter()
    info: dict[str, Any] = {"provider": job.geometry}
    geom = None
    if any(not t.problem for t in ctasks):
        geom, geom_info = aligned_clip_geometry(job, clip_uid, ctasks, align)
        info.update(geom_info)
    info["geometry_seconds"] = time.perf_counter() - t0
    qdetails = []
    for t in ctasks:
        tq = time.perf_counter()
        d = predict_query(geom, t, cfg)
        d["seconds"] = time.perf_counter() - tq + info["geometry_seconds"] / len(ctasks)
        d["alignment"] = info.get("alignment")
        qdetails.append(d)
    write_part(parts_dir, clip_uid, hc, info, qdetails)
    if job.plots is not None and geom is not None:
        from eagle_cli.vq3d.visualize import plot_clip

        plot_clip(geom, qdetails, vq3d, job.plots, cfg.ply_stride)
    return qdetails, info
