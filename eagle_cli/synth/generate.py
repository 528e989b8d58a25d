"""`generate_dataset`: render a synthetic VQ2D/VQ3D benchmark in the official layout.

Layout (docs/CONTRACTS.md, "Synthetic dataset layout"):
    DIR/clips/<clip_uid>.mp4, DIR/vq_<split>.json, DIR/vq3d_<split>.json,
    DIR/mapping_vq2d_to_vq3d_queries_annotations_<split>.json, DIR/geometry/<clip_uid>.npz, DIR/dataset.json

Determinism: every random choice comes from generators seeded by (seed, role, index), so the same
options give byte-identical JSON, sidecars and videos. A video groups `clips_per_video` clips that
share one room (one scan), each with its own camera walk.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from eagle_cli.config import SEED_MAX, SynthConfig, SynthDifficulty
from eagle_cli.errors import InputError
from eagle_cli.synth import annotate as an
from eagle_cli.synth.camera_path import PathParams, intrinsics_from_hfov, plan_camera_path
from eagle_cli.synth.effects import CameraEffects, EffectParams, image_motion
from eagle_cli.synth.render import Renderer
from eagle_cli.synth.scene import Scene, SceneParams, build_scene
from eagle_cli.synth.sidecar import SidecarWriter
from eagle_cli.synth.video import ClipWriter
from eagle_cli.utils.io import atomic_write_json

GENERATOR_VERSION = "eagle-synth 1"
Difficulty = Literal["easy", "medium", "hard"]
Profile = Literal["default", "ego4d"]


@dataclass(frozen=True)
class ProfileParams:
    """Clip statistics a profile sets (`eagle synth --profile`); see docs/synth.md for the choice."""

    num_frames: tuple[int, int]  # inclusive range of frames per clip
    queries_per_clip: tuple[int, int] | None  # inclusive range drawn per clip; None = --queries-per-clip
    object_scale: float  # multiplies the difficulty preset's object scale
    frames_per_visit: int  # one look at each target per this many frames (at least 3 looks)
    target_segment_frames: tuple[int, int]  # frames spent on one look at a target


# Ego4D VQ2D val: clips of a few hundred to a few thousand frames at 5 fps, several query sets per clip,
# response tracks mostly 3-30 frames, objects mostly under 2 % of the frame, query frames over the clip
PROFILES: dict[str, ProfileParams] = {
    "ego4d": ProfileParams((600, 2400), (3, 6), 0.85, 300, (4, 22)),
}


@dataclass
class SynthOptions:
    clips: int = 4
    queries_per_clip: int = 3
    difficulty: Difficulty = "medium"
    seed: int = 0
    resolution: tuple[int, int] = (960, 540)  # (W, H), both even
    split: str = "val"
    num_frames: tuple[int, int] = (150, 250)  # inclusive range of frames per clip
    clips_per_video: int = 2
    overwrite: bool = False
    preview: bool = False
    preview_frames: int = 4
    # also write DIR/masks/<clip_uid>.npz: the renderer's per-pixel object ids (N, H, W) uint8, the exact
    # masks `eagle train` learns from (object ids in dataset.json)
    masks: bool = False
    # render processes; 0 = one per CPU core (at most 4). More than 1 uses 'spawn' processes, so a
    # calling script needs the usual `if __name__ == "__main__":` guard
    workers: int = 1
    # "ego4d": long clips, 3-6 query sets each, small objects seen several times (PROFILES); it sets
    # num_frames (unless given) and the queries per clip
    profile: Profile = "default"
    config: SynthConfig = field(default_factory=SynthConfig)

    @property
    def profile_params(self) -> ProfileParams | None:
        return PROFILES.get(self.profile)

    @property
    def max_queries_per_clip(self) -> int:
        pp = self.profile_params
        if pp is None or pp.queries_per_clip is None:
            return self.queries_per_clip
        return pp.queries_per_clip[1]

    def check(self) -> None:
        W, H = self.resolution
        if W < 32 or H < 32 or W % 2 or H % 2:
            raise InputError(f"--resolution {W}x{H}: expected even width and height >= 32")
        if self.clips < 1:
            raise InputError(f"--clips {self.clips}: expected at least 1")
        if self.profile not in ("default", *PROFILES):
            raise InputError(f"--profile {self.profile!r}: expected default or {', '.join(PROFILES)}")
        if not 1 <= self.queries_per_clip <= 12:
            raise InputError(f"--queries-per-clip {self.queries_per_clip}: expected 1..12")
        lo, hi = self.num_frames
        if not 20 <= lo <= hi <= 5000:
            raise InputError(f"num_frames {self.num_frames}: expected 20 <= min <= max <= 5000")
        if self.difficulty not in ("easy", "medium", "hard"):
            raise InputError(f"--difficulty {self.difficulty!r}: expected easy, medium or hard")
        if self.clips_per_video < 1:
            raise InputError(f"--clips-per-video {self.clips_per_video}: expected at least 1")
        if self.workers < 0:
            raise InputError(f"--workers {self.workers}: expected 0 (auto) or more")
        if not self.split or "/" in self.split:
            raise InputError(f"--split {self.split!r}: expected a plain name such as val")
        if not 0 <= self.seed <= SEED_MAX:  # numpy seeds are >= 0; the same bound as the config's seeds
            raise InputError(f"--seed {self.seed}: expected an integer >= 0 and <= {SEED_MAX}")


ProgressFn = Callable[[str, int, int], None]  # (stage, done, total)


def _rng(seed: int, role: int, *idx: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), role, *idx])


def _preset(opts: SynthOptions) -> SynthDifficulty:
    return getattr(opts.config, opts.difficulty)


@dataclass
class ClipResult:
    clip_uid: str
    num_frames: int
    vis: an.Visibility
    queries: list[an.Query]
    timings: dict[str, float]


def scene_params(opts: SynthOptions) -> SceneParams:
    pre = _preset(opts)
    prof = opts.profile_params
    return SceneParams(
        object_scale=pre.object_scale * (1.0 if prof is None else prof.object_scale),
        distractors_per_target=pre.distractors_per_target,
        distractor_similarity=pre.distractor_similarity,
        clutter_objects=pre.clutter_objects,
        occluders_per_target=pre.occluders_per_target,
    )


def make_scene(opts: SynthOptions, video_idx: int) -> Scene:
    """The room of one video (shared by its clips); a pure function of (seed, options, video_idx)."""
    return build_scene(
        _rng(opts.seed, 1, video_idx), scene_params(opts), num_targets=opts.max_queries_per_clip + 1
    )


@dataclass
class ClipPlan:
    video_idx: int
    clip_idx: int
    clip_uid: str
    num_frames: int
    targets: list[int]
    num_queries: int  # query sets asked of this clip


def path_params(opts: SynthOptions, num_frames: int) -> PathParams:
    """The camera path's parameters for one clip of `num_frames` frames under the options' profile."""
    pre, prof = _preset(opts), opts.profile_params
    pp = PathParams(fps=opts.config.fps, fast_turn_prob=pre.fast_turn_prob)
    if prof is None:
        return pp
    visits = max(3, int(round(num_frames / prof.frames_per_visit)))
    return dataclasses.replace(pp, target_visits=visits, target_segment_frames=prof.target_segment_frames)


def render_clip(
    scene: Scene,
    opts: SynthOptions,
    clip_idx: int,
    num_frames: int,
    targets: list[int],
    out: Path,
    clip_uid: str,
    progress: ProgressFn | None = None,
) -> ClipResult:
    """Render one clip: writes the mp4 and the geometry sidecar; returns visibility statistics."""
    import cv2

    cv2.setNumThreads(1)  # identical pixels whether a clip renders in the main process or a worker
    cfg, pre = opts.config, _preset(opts)
    W, H = opts.resolution
    rng = _rng(opts.seed, 2, clip_idx)
    pp = path_params(opts, num_frames)
    c2w = plan_camera_path(scene, rng, num_frames, targets, pp, jitter_scale=pre.jitter_scale)
    K = intrinsics_from_hfov(W, H, cfg.hfov_deg)
    renderer = Renderer(scene, K, W, H)
    fx = CameraEffects(
        W,
        H,
        EffectParams(
            blur_scale=pre.blur_scale, exposure_sigma=pre.exposure_sigma, noise_sigma=pre.noise_sigma
        ),
        _rng(opts.seed, 3, clip_idx),
    )
    n_obj = len(scene.objects)
    ids = np.zeros((num_frames, H, W), np.uint8) if opts.masks else None
    if ids is not None and n_obj > 255:
        raise InputError(f"--masks: {n_obj} objects do not fit the uint8 id buffers")
    vis = an.Visibility(
        np.zeros((num_frames, n_obj + 1), np.int64),
        np.zeros((num_frames, n_obj + 1)),
        np.full((num_frames, n_obj + 1, 4), np.nan),
        np.zeros(num_frames),
    )
    t = {"render": 0.0, "effects": 0.0, "encode": 0.0, "sidecar": 0.0}
    with (
        ClipWriter(out / "clips" / f"{clip_uid}.mp4", W, H, cfg.fps, cfg.crf, cfg.preset) as vw,
        SidecarWriter(out / "geometry" / f"{clip_uid}.npz", num_frames, (W, H), cfg.depth_zip_level) as sc,
    ):
        for i in range(num_frames):
            t0 = time.process_time()
            fr = renderer.render(c2w[i])
            t1 = time.process_time()
            motion = image_motion(K, c2w[max(i - 1, 0)], c2w[i])
            img = fx.apply(fr.image, motion)
            t2 = time.process_time()
            vw.write(img)
            t3 = time.process_time()
            sc.add_depth(fr.depth)
            t4 = time.process_time()
            t["render"] += t1 - t0
            t["effects"] += t2 - t1
            t["encode"] += t3 - t2
            t["sidecar"] += t4 - t3
            if ids is not None:
                ids[i] = fr.ids
            vis.visible_px[i] = fr.stats.visible_px
            vis.full_area[i] = fr.stats.full_area
            vis.bbox[i] = fr.stats.bbox
            vis.motion[i] = float(np.hypot(*motion))
            if progress:
                progress("render", i + 1, num_frames)
        sc.finish(K, c2w, np.ones(num_frames, bool))
    if ids is not None:
        (out / "masks").mkdir(exist_ok=True)
        tmp = out / "masks" / f"{clip_uid}.tmp.npz"
        np.savez_compressed(tmp, ids=ids)
        tmp.replace(out / "masks" / f"{clip_uid}.npz")
    return ClipResult(clip_uid, num_frames, vis, [], t)


def _pick_queries(
    scene: Scene, res: ClipResult, targets: list[int], opts: SynthOptions, rng: np.random.Generator,
    count: int,
) -> list[an.Query]:
    """One query per object, targets first, then other non-clutter objects as a fallback."""
    cfg = opts.config
    W, H = opts.resolution
    scale = (W * H) / (960 * 540)
    qp = an.QueryParams(
        cfg.min_visible_fraction,
        max(4, int(round(cfg.min_visible_px * scale))),
        cfg.min_track,
        cfg.max_gap,
        cfg.crop_min_fraction,
    )
    fallback = [o.obj_id for o in scene.objects if o.obj_id not in targets and o.group >= 0]
    out: list[an.Query] = []
    for oid in targets + fallback:
        if len(out) == count:
            break
        q = an.select_query(res.vis, oid, qp, rng)
        if q is not None:
            out.append(q)
    return out


def _render_plan(args: tuple[SynthOptions, ClipPlan, str]) -> ClipResult:
    """Worker entry point: rebuild the (deterministic) scene and render one clip."""
    opts, plan, out = args
    import cv2

    cv2.setNumThreads(1)
    scene = make_scene(opts, plan.video_idx)
    q = _WORKER_QUEUE

    def report(stage: str, done: int, total: int) -> None:
        if q is not None and (done % 10 == 0 or done == total):
            q.put((plan.clip_idx, done, total))

    return render_clip(
        scene, opts, plan.clip_idx, plan.num_frames, plan.targets, Path(out), plan.clip_uid, progress=report
    )


_WORKER_QUEUE: Any = None


def _init_worker(queue: Any) -> None:
    global _WORKER_QUEUE
    _WORKER_QUEUE = queue


def _render_all(
    plans: list[ClipPlan],
    opts: SynthOptions,
    out: Path,
    scenes: dict[int, Scene],
    progress: ProgressFn | None,
) -> list[ClipResult]:
    workers = opts.workers or min(4, os.cpu_count() or 1)
    workers = max(1, min(workers, len(plans)))
    total = len(plans)
    if workers == 1:
        results = []
        for k, plan in enumerate(plans):
            cb = (
                (lambda s, d, t, c=plan.clip_idx: progress(f"clip {c + 1}/{total}", d, t))
                if progress
                else None
            )
            results.append(
                render_clip(
                    scenes[plan.video_idx],
                    opts,
                    plan.clip_idx,
                    plan.num_frames,
                    plan.targets,
                    out,
                    plan.clip_uid,
                    progress=cb,
                )
            )
            if progress:
                progress("clips", k + 1, total)
        return results
    import multiprocessing as mp
    import queue as queue_mod
    from concurrent.futures import ProcessPoolExecutor, wait

    ctx = mp.get_context("spawn")  # fork deadlocks inside OpenCV thread pools
    q = ctx.Queue()
    with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker, initargs=(q,)) as ex:
        futs = [ex.submit(_render_plan, (opts, p, str(out))) for p in plans]
        pending = set(futs)
        while pending:
            done, pending = wait(pending, timeout=0.2)
            while True:
                try:
                    c, d, t = q.get_nowait()
                except queue_mod.Empty:
                    break
                if progress:
                    progress(f"clip {c + 1}/{total}", d, t)
            if progress:
                progress("clips", total - len(pending), total)
        return [f.result() for f in futs]


def generate_dataset(
    out_dir: str | os.PathLike[str],
    options: SynthOptions | None = None,
    progress: ProgressFn | None = None,
    **overrides: Any,
) -> dict:
    """Generate the dataset into `out_dir`; returns a summary dict (also stored in dataset.json).

    `overrides` set SynthOptions fields, e.g. `generate_dataset(d, clips=1, queries_per_clip=2,
    resolution=(320, 180), num_frames=60, seed=0)`; an int `num_frames` means exactly that many.
    """
    opts = dataclasses.replace(options) if options is not None else SynthOptions()
    for k, v in overrides.items():
        if not hasattr(opts, k):
            raise TypeError(f"unknown synth option {k!r}")
        if k == "num_frames" and isinstance(v, int):
            v = (v, v)
        if k == "resolution":
            v = (int(v[0]), int(v[1]))
        setattr(opts, k, v)
    opts.check()
    out = Path(out_dir)
    _prepare_out(out, opts.overwrite)
    cfg = opts.config
    W, H = opts.resolution
    n_videos = (opts.clips + opts.clips_per_video - 1) // opts.clips_per_video

    # plan: uids, lengths and targets are drawn in the main process, in a fixed order
    uid_rng = _rng(opts.seed, 0)
    scenes: dict[int, Scene] = {}
    videos: list[tuple[str, list[ClipPlan]]] = []
    clip_idx = 0
    for vi in range(n_videos):
        video_uid = an.seeded_uuid(uid_rng)
        scenes[vi] = make_scene(opts, vi)
        scene_targets = [o.obj_id for o in scenes[vi].objects if o.is_target]
        plans = []
        for _ in range(min(opts.clips_per_video, opts.clips - clip_idx)):
            crng = _rng(opts.seed, 4, clip_idx)
            lo, hi = opts.num_frames
            n = int(crng.integers(lo, hi + 1))
            nq = opts.queries_per_clip
            prof = opts.profile_params
            if prof is not None and prof.queries_per_clip is not None:
                nq = int(crng.integers(prof.queries_per_clip[0], prof.queries_per_clip[1] + 1))
            targets = [int(x) for x in crng.permutation(scene_targets)][:nq]
            plans.append(ClipPlan(vi, clip_idx, an.seeded_uuid(uid_rng), n, targets, nq))
            clip_idx += 1
        videos.append((video_uid, plans))
    all_plans = [p for _, ps in videos for p in ps]
    results = _render_all(all_plans, opts, out, scenes, progress)
    by_clip = {r.clip_uid: r for r in results}

    vq2d_videos, vq3d_videos, mapping, clips_info = [], [], {}, []
    timings = {"render": 0.0, "effects": 0.0, "encode": 0.0, "sidecar": 0.0}
    frames_total = 0
    for vi, (video_uid, plans) in enumerate(videos):
        scene = scenes[vi]
        scan_uid = f"synth_scan_{video_uid[:8]}"
        v2, v3 = [], []
        video_t = 0.0
        for plan in plans:
            res = by_clip[plan.clip_uid]
            clip_uid, n = plan.clip_uid, plan.num_frames
            crng = _rng(opts.seed, 6, plan.clip_idx)
            source_uid = an.seeded_uuid(crng)
            for k in timings:
                timings[k] += res.timings[k]
            frames_total += n
            queries = _pick_queries(scene, res, plan.targets, opts, crng, plan.num_queries)
            vsf = int(round(video_t * an.CANONICAL_FPS))
            anns2, anns3 = [], []
            for a0 in range(0, len(queries), 3):
                qs2, qs3 = {}, {}
                for j, q in enumerate(queries[a0 : a0 + 3]):
                    obj = scene.object(q.obj_id)
                    qid = str(j + 1)
                    qs2[qid] = an.query_set_record(q, res.vis, obj, (W, H), vsf)
                    arng = _rng(opts.seed, 5, plan.clip_idx, q.obj_id)
                    ann3 = [
                        an.annotation_3d(
                            obj,
                            arng,
                            cfg.annotator_pos_sigma,
                            cfg.annotator_dim_sigma,
                            np.deg2rad(cfg.annotator_yaw_sigma_deg),
                        )
                        for _ in range(2)
                    ]
                    qs3[qid] = {
                        "object_title": obj.title,
                        "3d_annotation_1": ann3[0],
                        "3d_annotation_2": ann3[1],
                    }
                anns2.append({"annotation_uid": an.seeded_uuid(crng), "warnings": [], "query_sets": qs2})
                anns3.append({"query_sets": qs3})
            # VQ3D lists a clip's annotations in reverse order (real files differ from VQ2D too),
            # so consumers must go through the mapping file
            order3 = list(range(len(anns3)))[::-1]
            mapping.setdefault(video_uid, {})[clip_uid] = {
                str(i3): {qid: {"ai": ai2, "qset_id": qid} for qid in anns3[ai2]["query_sets"]}
                for i3, ai2 in enumerate(order3)
            }
            v2.append(an.clip_record(clip_uid, source_uid, n, video_t, anns2))
            v3.append({"clip_uid": clip_uid, "annotations": [anns3[i] for i in order3]})
            clips_info.append(
                {
                    "clip_uid": clip_uid,
                    "video_uid": video_uid,
                    "num_frames": n,
                    "queries": [
                        {
                            "annotation_index": a // 3,
                            "qset_id": str(a % 3 + 1),
                            "object_id": q.obj_id,
                            "query_frame": q.query_frame,
                            "response_track": list(q.track),
                            "visual_crop_frame": q.crop_frame,
                        }
                        for a, q in enumerate(queries)
                    ],
                    "objects": [
                        {
                            "object_id": o.obj_id,
                            "title": o.title,
                            "center_world": o.center.tolist(),
                            "size": o.size.tolist(),
                            "yaw": o.yaw,
                            "group": o.group,
                            "is_target": o.is_target,
                        }
                        for o in scene.objects
                    ],
                }
            )
            video_t += n / an.CLIP_FPS + float(crng.uniform(20.0, 200.0))
        vq2d_videos.append({"video_uid": video_uid, "split": opts.split, "clips": v2})
        vq3d_videos.append({"video_uid": video_uid, "split": opts.split, "scan_uid": scan_uid, "clips": v3})

    atomic_write_json(out / f"vq_{opts.split}.json", an.vq2d_file(vq2d_videos, opts.split))
    atomic_write_json(out / f"vq3d_{opts.split}.json", an.vq3d_file(vq3d_videos, opts.split))
    atomic_write_json(out / f"mapping_vq2d_to_vq3d_queries_annotations_{opts.split}.json", mapping)
    n_queries = sum(len(c["queries"]) for c in clips_info)
    summary = {
        "generator": GENERATOR_VERSION,
        "options": {
            k: v
            for k, v in asdict(opts).items()
            if k not in ("overwrite", "preview", "config", "workers", "masks")
        },
        "config": opts.config.model_dump(mode="json"),
        "world": "z up, metres; VQ3D position = Rz_90^T @ p_world (scan coordinates)",
        "num_videos": n_videos,
        "num_clips": opts.clips,
        "num_frames": frames_total,
        "num_queries": n_queries,
        "queries_requested": sum(p.num_queries for p in all_plans),
        "clips": clips_info,
    }
    # dataset.json is written last: its presence marks a finished dataset
    atomic_write_json(out / "dataset.json", summary, indent=1)
    if opts.preview:
        from eagle_cli.synth.preview import write_previews

        write_previews(out, opts.split, out / "preview", per_clip=opts.preview_frames)
    # CPU seconds are informational only: they are not written to dataset.json (kept deterministic)
    return {**summary, "cpu_seconds": timings}


def _prepare_out(out: Path, overwrite: bool) -> None:
    """Refuse to touch a non-empty folder unless overwrite; only ever delete synth outputs."""
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a directory")
    if out.exists() and any(out.iterdir()):
        if not overwrite:
            raise InputError(f"{out}: already exists and is not empty; pass --overwrite to replace it")
        if not (out / "dataset.json").exists() and not (out / "clips").exists():
            raise InputError(f"{out}: not a synth dataset (no dataset.json); refusing to delete it")
        for sub in ("clips", "geometry", "preview", "masks"):
            shutil.rmtree(out / sub, ignore_errors=True)
        for f in out.glob("*.json"):
            f.unlink()
    out.mkdir(parents=True, exist_ok=True)
