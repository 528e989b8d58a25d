"""`eagle predict vq2d`: annotations + frame cache -> per-query records + challenge prediction file.

For `--out PRED.json`:
- `PRED.json.queries/<clip_uid>/<annotation_index>_<qset_id>.json`: one record per valid query set
  (docs/CONTRACTS.md "2D model"), written atomically as soon as the query is done. A rerun skips
  every query whose record exists with the same inputs hash (its annotation fields, its clip cache's
  fingerprint and the config hash: eagle_cli/vq2d/records.py), so a crashed run resumes.
- `PRED.json.config.json`: the full config of the run (and its hash).
- `PRED.json`: the challenge file, written last: `version` copied from the annotations, `challenge`
  "ego4d_vq2d_challenge", videos / clips / annotations in the annotations' order (the official scorer
  matches positionally), one {bboxes, score} per *valid* query set, boxes x1y1x2y2 as ints at original
  resolution. Query sets not processed (`--limit`) get the official writer's empty track, score 0.
A finished PRED.json is never overwritten without `overwrite=True`, which also recomputes every query.
With a shard (`--shard I/N`, eagle_cli/scale/shard.py) PRED.json is a part file: the same layout for
that shard's clips only, plus a top-level "shard" entry; `eagle merge` (eagle_cli/vq2d/merge.py)
assembles the parts. `part_out` writes that part file elsewhere while the records stay under
PRED.json.queries/, shared by all shards (`eagle predict all --shard`: one unsharded rerun then writes
PRED.json from the saved records). `--executor ray` runs each clip as a Ray task (run_clip_task)
writing the same records.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import shutil
import sys
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

import data_schemas
from eagle_cli import inputs
from eagle_cli.config import EagleConfig
from eagle_cli.errors import InputError
from eagle_cli.scale.executor import run_remote
from eagle_cli.scale.shard import shard_clips
from eagle_cli.utils.io import atomic_write_json, read_json, refuse_overwrite
from eagle_cli.utils.pools import abort_pool
from eagle_cli.utils.threads import set_torch_threads
from eagle_cli.vq2d.challenge import build_predictions
from eagle_cli.vq2d.checks import check_early_stop, check_queries, check_weight_files
from eagle_cli.vq2d.queries import QuerySpec, iter_query_specs
from eagle_cli.vq2d.records import config_hash, load_record, queries_dir, record_path
from eagle_cli.vq2d.workers import (
    QueryWorker,
    feature_store_for,
    feature_tasks,
    features_in_pool_worker,
    group_by_clip,
    init_pool_worker,
    longest_first,
    make_localizer,
    run_clip_in_pool_worker,
    run_clip_task,
    run_query_in_pool_worker,
)

FEATURE_CHUNK_BLOCKS = 8  # feature blocks per precompute task: 64 frames at 8 per block, a few seconds


@dataclass
class PredictSummary:
    out: Path
    num_queries: int
    computed: int
    reused: int
    frames: int
    seconds: float  # wall clock of the computed queries
    cpu_seconds: float  # CPU seconds of the computed queries, summed over workers
    config_hash: str
    skipped: int = 0  # query sets that cannot run on the cache (warned about, empty tracks)
    shard: Any = None  # eagle_cli.scale.shard.Shard of a part file, None for the whole file

    @property
    def frames_per_second(self) -> float:
        return self.frames / self.seconds if self.seconds > 0 else 0.0

    @property
    def frames_per_cpu_second(self) -> float:
        return self.frames / self.cpu_seconds if self.cpu_seconds > 0 else 0.0


def predict_vq2d(
    annotations_path: str | os.PathLike[str],
    cache_dir: str | os.PathLike[str],
    out: str | os.PathLike[str],
    cfg: EagleConfig,
    *,
    overwrite: bool = False,
    limit: int | None = None,
    show_progress: bool = True,
    stop_after: int | None = None,
    strict: bool = False,
    shard: Any = None,
    executor: Any = None,
    part_out: str | os.PathLike[str] | None = None,
    on_start: Callable[[], None] | None = None,
) -> PredictSummary:
    """Run the 2D localizer over every valid query set; see the module docstring for the files.

    `shard` (eagle_cli.scale.shard.Shard): only that shard's clips; PRED.json is then a part file (the
    shard's clips only, and a top-level "shard" entry) for `eagle merge`. `executor`
    (eagle_cli.scale.executor.ExecutorOptions): `ray` runs one task per clip on a Ray cluster.
    `part_out` (with `shard` only): the part file's path, the records staying under `out`.queries/.

    Every input is checked before any query runs (eagle_cli/vq2d/checks.py): a query set that
    cannot run on the cache is skipped with a warning and gets an empty track (`strict`: an error).
    `stop_after` (tests: a simulated crash) interrupts the run after that many new queries. Nothing is
    written before every input is checked; `on_start` is called then (the CLI prints the weights line).
    """

    ann_path, cache_dir, out = Path(annotations_path), Path(cache_dir), Path(out)
    if part_out is not None and shard is None:
        raise ValueError("part_out is for a shard's part file only")
    written = out if part_out is None else Path(part_out)  # the file this run writes last
    inputs.raise_problems(
        inputs.check_int("--limit", limit, 0)
        + inputs.check_device("--device", cfg.backbone.device)
        + inputs.check_output("--out", out, "file")
    )
    refuse_overwrite(written, overwrite)
    check_early_stop(cfg)
    if cfg.method == "eagle" or cfg.template.features == "backbone":
        from eagle_cli.model.backbones import check_backbone_files

        check_backbone_files(cfg.backbone)
    check_weight_files(cfg)
    annotations = read_json(ann_path)
    data_schemas.check(annotations, "vq2d_annotations", str(ann_path))
    specs = list(iter_query_specs(annotations))
    shard_set: set[str] | None = None
    if shard is not None:

        shard_set = shard_clips(annotations, shard)
        specs = [s for s in specs if s.clip_uid in shard_set]
    if limit is not None:
        specs = specs[: max(0, limit)]
    chash = config_hash(cfg)
    checked = check_queries(specs, cache_dir, str(ann_path), chash)
    if checked.skipped and (strict or not checked.usable):
        why = "--strict" if strict else "no query set left to run"
        raise InputError(
            f"{ann_path}: {len(checked.skipped)} query set(s) cannot run on the frame cache ({why})",
            [p for _, p in checked.skipped],
        )
    for s, p in checked.skipped:
        print(f"warning: skipping query {s.key}: {p}", file=sys.stderr)
    if on_start is not None:
        on_start()
    if overwrite and shard_set is not None:  # only this shard's clips: other shards may share the folder
        for uid in sorted(shard_set):
            shutil.rmtree(queries_dir(out) / uid, ignore_errors=True)
    elif overwrite and queries_dir(out).exists():
        shutil.rmtree(queries_dir(out))
    run = checked.usable
    todo = [s for s in run if load_record(record_path(out, s), chash, checked.inputs_hash[s.key]) is None]
    reused = len(run) - len(todo)
    t0 = time.perf_counter()
    feature_cpu = 0.0
    try:
        if executor is not None and executor.is_ray:
            hashes = checked.inputs_hash
            frames_done = _run_queries_ray(todo, hashes, cfg, cache_dir, out, chash, str(ann_path),
                                           show_progress, executor)
        else:
            frames_done, feature_cpu = _run_queries(todo, cfg, cache_dir, out, chash, str(ann_path),
                                                    show_progress, stop_after)
    except KeyboardInterrupt:
        keys = checked.inputs_hash
        saved = sum(load_record(record_path(out, s), chash, keys[s.key]) is not None for s in run)
        raise inputs.Interrupted(
            f"interrupted: {saved} of {len(run)} query records are saved under {queries_dir(out)}/ "
            f"(no {out.name} written yet). Rerun the same command to resume: saved queries are reused."
        ) from None
    seconds = time.perf_counter() - t0
    tracks: dict[str, dict[str, Any]] = {}
    todo_keys = {s.key for s in todo}
    cpu = feature_cpu  # the precompute of the shared feature store, then every computed query's own
    for s in run:
        rec = load_record(record_path(out, s), chash, checked.inputs_hash[s.key])
        if rec is None:
            raise InputError(
                f"{record_path(out, s)}: record missing after the run (disk full or a worker died?)"
            )
        tracks[s.key] = rec["response_track"]
        if s.key in todo_keys:
            cpu += float(rec.get("timings", {}).get("total_cpu", 0.0))
    atomic_write_json(  # written with the predictions: a run that fails early leaves no stray file
        Path(f"{out}.config.json"), {"config_hash": chash, "config": cfg.model_dump(mode="json")}, indent=2
    )
    preds = build_predictions(annotations, tracks, shard_set)
    if shard is not None:
        from eagle_cli.vq2d.merge import FINGERPRINT_KEY, annotations_fingerprint

        # `eagle merge` refuses parts of different configs, or predicted on another annotation file
        preds["shard"] = {**shard.to_dict(), "clips": len(shard_set or ()), "queries": len(specs),
                          "config_hash": chash,
                          FINGERPRINT_KEY: annotations_fingerprint(iter_query_specs(annotations))}
    atomic_write_json(written, preds)
    return PredictSummary(
        written, len(specs), len(todo), reused, frames_done, seconds, cpu, chash, len(checked.skipped), shard
    )


def _progress_bar(show: bool) -> Any:

    columns = [
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[rate]}"),
        TimeElapsedColumn(),
    ]
    return Progress(*columns, disable=not show, transient=False)


def _run_queries_ray(
    todo: list[QuerySpec],
    inputs_hash: dict[str, str],
    cfg: EagleConfig,
    cache_dir: Path,
    out: Path,
    chash: str,
    source: str,
    show_progress: bool,
    executor: Any,
) -> int:
    """`--executor ray`: one Ray task per clip (run_clip_task), records written by the tasks."""

    if not todo:
        return 0
    make_localizer(cfg)  # fail here, with a clear error, rather than in every task
    groups = group_by_clip(todo)
    cfg_json = cfg.model_dump_json()
    threads = max(1, int(executor.cpus_per_task))
    args = [
        (cfg_json, str(cache_dir), str(out), chash, source, g, [inputs_hash[s.key] for s in g], threads)
        for g in groups
    ]
    frames_done = 0
    t0 = time.perf_counter()
    with _progress_bar(show_progress) as bar:
        qtask = bar.add_task("queries", total=len(todo), rate="")

        def on_done(k: int, done: list[tuple[str, int, float]]) -> None:
            nonlocal frames_done
            frames_done += sum(n for _, n, _ in done)
            rate = frames_done / max(time.perf_counter() - t0, 1e-9)
            bar.update(qtask, advance=len(groups[k]), rate=f"{rate:.1f} frames/s")

        run_remote(run_clip_task, args, executor, on_done)
    return frames_done


def _run_queries(
    todo: list[QuerySpec],
    cfg: EagleConfig,
    cache_dir: Path,
    out: Path,
    chash: str,
    source: str,
    show_progress: bool,
    stop_after: int | None,
) -> tuple[int, float]:
    """Run `todo` in this process or a local pool; returns (frames processed, CPU seconds of the pool's
    feature precompute). A clip's disk features are removed once its last query is done."""
    if not todo:
        return 0, 0.0
    total_frames = sum(max(0, s.query_frame) for s in todo)
    frames_done = 0
    feature_cpu = 0.0
    store = feature_store_for(cfg, out)
    left: dict[str, int] = {}
    for s in todo:
        left[s.clip_uid] = left.get(s.clip_uid, 0) + 1

    def query_done(spec_clip: str) -> None:
        left[spec_clip] -= 1
        if left[spec_clip] == 0 and store is not None:
            store.remove_clip(spec_clip)

    t0 = time.perf_counter()
    with _progress_bar(show_progress) as bar:
        qtask = bar.add_task("queries", total=len(todo), rate="")
        ftask = bar.add_task("frames ", total=total_frames, rate="")

        def on_frames(n: int) -> None:
            nonlocal frames_done
            frames_done += n
            rate = frames_done / max(time.perf_counter() - t0, 1e-9)
            bar.update(ftask, advance=n, rate=f"{rate:.1f} frames/s")

        window = {s.key: max(0, s.query_frame) for s in todo}

        def unscanned(done: list[tuple[str, int, float]]) -> None:  # early stop: the bar's total shrinks
            skipped = sum(window[k] - n for k, n, _ in done)
            if skipped > 0:
                bar.update(ftask, total=bar.tasks[ftask].total - skipped)

        workers = max(1, int(cfg.runner.workers))
        if workers == 1:
            set_torch_threads(cfg.runner.torch_threads)
            worker = QueryWorker(cfg, cache_dir, out, chash, source)
            for k, spec in enumerate(todo):
                if stop_after is not None and k >= stop_after:
                    raise KeyboardInterrupt(f"simulated crash after {k} queries")
                unscanned([worker.run(spec, on_frames)])
                bar.update(qtask, advance=1)
                query_done(spec.clip_uid)
        else:

            make_localizer(cfg)  # fail here, with a clear error, rather than in every worker's initializer
            ctx = mp.get_context("spawn")  # fork after torch threads start can deadlock
            with ProcessPoolExecutor(
                workers,
                mp_context=ctx,
                initializer=init_pool_worker,
                initargs=(cfg.model_dump_json(), str(cache_dir), str(out), chash, source),
            ) as pool:
                futures: dict[Any, str | None] = {}  # future -> its query's clip (None: not one query)
                chunk_blocks: dict[Any, int] = {}  # feature-chunk future -> its number of blocks
                block = max(1, int(cfg.schedule.batch_frames))
                if store is None:
                    for g in group_by_clip(todo):
                        futures[pool.submit(run_clip_in_pool_worker, g)] = None
                else:
                    btask = bar.add_task("features", total=0, rate="")
                    for g in group_by_clip(todo):  # FIFO: a clip's features, then its queries
                        for uid, blocks in feature_tasks(g, block, FEATURE_CHUNK_BLOCKS):
                            fut = pool.submit(features_in_pool_worker, uid, blocks)
                            futures[fut], chunk_blocks[fut] = None, len(blocks)
                            bar.update(btask, total=(bar.tasks[btask].total or 0) + len(blocks))
                        for s in longest_first(g):
                            futures[pool.submit(run_query_in_pool_worker, s)] = s.clip_uid
                try:
                    for fut in as_completed(futures):
                        res = fut.result()
                        if fut in chunk_blocks:  # a feature chunk: (frames computed, CPU seconds)
                            feature_cpu += res[1]
                            bar.update(btask, advance=chunk_blocks[fut])
                            continue
                        on_frames(sum(n for _, n, _ in res))
                        unscanned(res)
                        bar.update(qtask, advance=len(res))
                        clip = futures[fut]
                        if clip is not None:
                            query_done(clip)
                except BaseException:  # Ctrl-C or a failed query: do not run the queued rest first
                    abort_pool(pool, list(futures))
                    raise
    return frames_done, feature_cpu
