"""`eagle preprocess` as a library call: all clips of an annotation file, in parallel, resumable.

Each clip runs in a worker process (spawned, so no inherited threads or locks) and is written
into `CACHE/.<clip_uid>.partial-<pid>/`, renamed to `CACHE/<clip_uid>/` when complete. A failure
is recorded for that clip and the others go on; `strict` stops the whole run at the first one.
Ctrl-C terminates the workers: only the clips in flight are lost (their partial folders are
removed now or by the next run).
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import queue
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.markup import escape
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    TextColumn,
    TimeElapsedColumn,
)
from rich.table import Table
from rich.text import Text

from eagle_cli.config import PreprocessConfig
from eagle_cli.errors import InputError
from eagle_cli.preprocess.cache import leftover_dirs
from eagle_cli.preprocess.clip import (
    ClipResult,
    commit_written,
    limit_opencv_threads,
    process_clip,
    remove_stale_partials,
)
from eagle_cli.preprocess.jobs import ClipJob, clip_jobs_from_annotations, find_clip_video
from eagle_cli.preprocess.worker import init_worker, run_task, warm_up
from eagle_cli.utils.io import atomic_write_json, read_json

SUMMARY_FILE = "preprocess_summary.json"


def default_workers() -> int:
    return max(1, min(2, os.cpu_count() or 1))


@dataclass
class BatchSummary:
    results: list[ClipResult]
    interrupted: bool = False
    stopped_early: bool = False  # --strict

    @property
    def failed(self) -> list[ClipResult]:
        return [r for r in self.results if r.status in ("failed", "interrupted")]

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for r in self.results:
            out[r.status] = out.get(r.status, 0) + 1
        return out

    def to_dict(self) -> dict[str, Any]:
        return {"counts": self.counts(), "interrupted": self.interrupted, "stopped_early": self.stopped_early,
                "clips": [asdict(r) for r in self.results]}


class _RateColumn(ProgressColumn):
    def render(self, task: Any) -> Text:
        speed = task.finished_speed or task.speed
        return Text(f"{speed:6.1f} frames/s" if speed else "   ... frames/s")


def preprocess_annotations(
    annotations: str | Path,
    clips_dir: str | Path,
    out: str | Path,
    cfg: PreprocessConfig,
    workers: int | None = None,
    strict: bool = False,
    time_offset_s: float = 0.0,
    console: Console | None = None,
    show_progress: bool = True,
    shard: Any = None,
    executor: Any = None,
) -> BatchSummary:
    """Preprocess every clip of a VQ2D annotation file into the cache folder `out`.

    `shard` (eagle_cli.scale.shard.Shard): only that shard's clips (the summary file is then
    preprocess_summary.shard-I-of-N.json). `executor` (eagle_cli.scale.executor.ExecutorOptions):
    `ray` runs one Ray task per clip instead of the local process pool."""
    annotations, clips_dir, out = Path(annotations), Path(clips_dir), Path(out)
    if not clips_dir.is_dir():
        raise InputError(f"{clips_dir}: --clips must be a folder of <clip_uid>.mp4 videos")
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: --out must be a folder")
    if not math.isfinite(time_offset_s):
        raise InputError(f"--time-offset: expected a finite number of seconds, found {time_offset_s}")
    ann = read_json(annotations)
    jobs = clip_jobs_from_annotations(ann, str(annotations))
    if shard is not None:
        from eagle_cli.scale.shard import shard_clips

        keep = shard_clips(ann, shard)
        jobs = [j for j in jobs if j.clip_uid in keep]
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{out}: cannot create the cache folder ({exc.strerror or exc})") from None
    leftovers = leftover_dirs(out)
    for job in jobs:
        if job.clip_uid in leftovers:
            remove_stale_partials(out, job.clip_uid, leftovers[job.clip_uid])
    summary_name = SUMMARY_FILE
    if shard is not None:
        summary_name = shard.file_name(SUMMARY_FILE)
    return run_jobs(jobs, clips_dir, out, cfg, workers, strict, time_offset_s, console, show_progress,
                    executor=executor, summary_name=summary_name)


def run_jobs(
    jobs: list[ClipJob],
    clips_dir: Path,
    out: Path,
    cfg: PreprocessConfig,
    workers: int | None = None,
    strict: bool = False,
    time_offset_s: float = 0.0,
    console: Console | None = None,
    show_progress: bool = True,
    executor: Any = None,
    summary_name: str = SUMMARY_FILE,
    decoder_threads: int | None = None,
) -> BatchSummary:
    """Run `jobs` (see preprocess_annotations). `decoder_threads`: PyAV threads per clip (default: the
    CPUs per worker, or --cpus-per-task with Ray)."""
    console = console or Console(stderr=True)
    workers = workers or default_workers()
    if workers < 1:
        raise InputError(f"--workers must be >= 1, got {workers}")
    ray = executor is not None and executor.is_ray
    pool = None
    if not ray and workers > 1 and len(jobs) > 1:  # start the workers now: they import while we prepare
        pool = start_worker_pool(min(workers, len(jobs)))
    cpus = os.cpu_count() or 1
    threads = max(1, int(executor.cpus_per_task)) if ray else max(1, cpus // workers)
    if decoder_threads is not None:
        threads = max(1, int(decoder_threads))
    tasks = [(j, find_clip_video(clips_dir, j.clip_uid), out, cfg.model_dump(), threads, time_offset_s)
             for j in jobs]
    total_frames = sum(max(0, j.needed_last + 1) for j in jobs)
    progress = Progress(
        TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), _RateColumn(),
        TimeElapsedColumn(), console=console, disable=not show_progress, transient=False,
    )
    summary = BatchSummary([])
    by_uid: dict[str, ClipResult] = {}
    with progress:
        t_clips = progress.add_task("clips", total=len(tasks))
        t_frames = progress.add_task("frames", total=total_frames)

        def done(res: ClipResult, job: ClipJob) -> bool:
            by_uid[res.clip_uid] = res
            progress.advance(t_clips)
            # done clips reported their frames while running; the rest of their share is skipped work
            reported = res.frames if res.status == "done" else 0
            progress.advance(t_frames, max(0, job.needed_last + 1 - reported))
            if res.status == "failed":
                msg = f"[red]failed[/red] {escape(res.clip_uid)}: {escape(res.message)}"
                console.print(msg, soft_wrap=True)
                return strict
            return False

        if ray:
            _run_ray(tasks, executor, done, lambda n: progress.advance(t_frames, n), summary, out)
        elif workers == 1:
            _run_serial(tasks, done, lambda n: progress.advance(t_frames, n), summary)
        else:
            _run_pool(tasks, pool or start_worker_pool(1), done, lambda n: progress.advance(t_frames, n),
                      summary, out)
    for j in jobs:
        summary.results.append(by_uid.get(j.clip_uid) or ClipResult(
            j.clip_uid, "interrupted" if summary.interrupted else "not run",
            message="interrupted" if summary.interrupted else "not run (--strict stopped the batch)"))
    atomic_write_json(out / summary_name, {"finished_unix": time.time(), **summary.to_dict()}, indent=1)
    return summary


def _ray_task(args: tuple) -> ClipResult:
    """One clip as a Ray task (no progress queue: the driver counts finished clips)."""
    from eagle_cli.scale.executor import fault_point

    job, video, cache_dir, cfg_dict, threads, offset = args

    def report(n: int) -> None:
        fault_point("preprocess_mid_clip")  # tests: a worker lost with the clip half written

    limit_opencv_threads(threads)  # the task's --cpus-per-task
    return process_clip(job, video, cache_dir, PreprocessConfig(**cfg_dict), threads, offset, report)


def _run_ray(tasks: list[tuple], executor: Any, done: Callable, advance: Callable[[int], None],
             summary: BatchSummary, out: Path) -> None:
    from eagle_cli.scale.executor import run_remote

    stop = False

    def on_done(k: int, res: ClipResult) -> bool:
        nonlocal stop
        if res.status == "done":
            advance(res.frames)  # the task's frames, counted when it finishes
        stop = bool(done(res, tasks[k][0]))
        return stop

    try:
        run_remote(_ray_task, [(t,) for t in tasks], executor, on_done)
    except KeyboardInterrupt:
        summary.interrupted = True
    if stop:
        summary.stopped_early = True
    if stop or summary.interrupted:
        _cleanup(out, [t[0] for t in tasks])  # partial folders of the cancelled tasks


def _run_serial(
    tasks: list[tuple], done: Callable, advance: Callable[[int], None], summary: BatchSummary
) -> None:
    try:
        for t in tasks:
            job, video, cache_dir, cfg_dict, threads, offset = t
            res = process_clip(job, video, cache_dir, PreprocessConfig(**cfg_dict), threads, offset, advance)
            if done(res, job):
                summary.stopped_early = True
                return
    except KeyboardInterrupt:
        summary.interrupted = True


# The environment of the spawned workers. They never call BLAS, but numpy's OpenBLAS starts a thread
# per CPU at import, and those threads spin for a while: about 0.13 CPU-s per worker here, taken from
# the other workers (one worker per CPU). A value the user has set is kept.
WORKER_ENV = {"OPENBLAS_NUM_THREADS": "1"}


def start_worker_pool(workers: int) -> tuple[Any, Any]:
    """(pool, progress queue): spawned workers (no inherited threads or locks) that stay up for the run's
    clips; each gets a no-op first so that its imports start at once."""
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    added = {k: v for k, v in WORKER_ENV.items() if k not in os.environ}
    os.environ.update(added)  # a spawned process gets this process's environment when it starts
    try:
        pool = ctx.Pool(workers, initializer=init_worker, initargs=(q,))  # starts the workers now
    finally:
        for k in added:
            os.environ.pop(k, None)
    for _ in range(workers):
        pool.apply_async(warm_up)
    return pool, q


def _run_pool(tasks: list[tuple], started: tuple[Any, Any], done: Callable, advance: Callable[[int], None],
              summary: BatchSummary, out: Path) -> None:
    """Clips on the pool; the driver waits for events (frames reported, clips finished), not on a timer.
    Workers hand back `written` clips, and one driver thread commits them (fsync + rename): the fsyncs
    wait on the disk there, not in a worker whose CPU would idle meanwhile."""
    pool, q = started
    events: queue.Queue = queue.Queue()  # ("frames", n) | ("clip", job, result) | ("error", job, exc)
    committer = ThreadPoolExecutor(1, thread_name_prefix="eagle-commit")

    def forward_progress() -> None:
        while (n := q.get()) is not None:
            events.put(("frames", n))

    def committed(job: ClipJob, res: ClipResult) -> None:
        events.put(("clip", job, commit_written(res, out)))

    def finished(job: ClipJob, res: ClipResult) -> None:  # the pool's result thread
        if res.status == "written":
            committer.submit(committed, job, res)
        else:
            events.put(("clip", job, res))

    forwarder = threading.Thread(target=forward_progress, name="eagle-progress", daemon=True)
    forwarder.start()
    remaining = {t[0].clip_uid: t[0] for t in tasks}
    try:
        for t in tasks:
            pool.apply_async(run_task, (t,), callback=lambda r, j=t[0]: finished(j, r),
                             error_callback=lambda e, j=t[0]: events.put(("error", j, e)))
        while remaining:
            try:
                ev = events.get(timeout=0.5)  # a timeout keeps Ctrl-C responsive
            except queue.Empty:
                continue
            if ev[0] == "frames":
                advance(ev[1])
                continue
            if ev[0] == "error":  # clip errors come back as results: this is a bug or a lost worker
                _stop(pool, committer, out, list(remaining.values()))
                raise ev[2]
            job, res = ev[1], ev[2]
            remaining.pop(job.clip_uid, None)
            if done(res, job):
                summary.stopped_early = True
                _stop(pool, committer, out, list(remaining.values()))
                return
        pool.close()
        pool.join()
    except KeyboardInterrupt:
        summary.interrupted = True
        _stop(pool, committer, out, list(remaining.values()))
    finally:
        committer.shutdown(wait=True)
        q.put(None)
        forwarder.join(timeout=5)


def _stop(pool: Any, committer: ThreadPoolExecutor, out: Path, unfinished: list[ClipJob]) -> None:
    """Stop the workers; clips already written are committed (they are complete), the rest removed."""
    pool.terminate()
    pool.join()
    committer.shutdown(wait=True)
    _cleanup(out, unfinished)


def _cleanup(out: Path, jobs: list[ClipJob]) -> None:
    leftovers = leftover_dirs(out)
    for j in jobs:
        if j.clip_uid in leftovers:
            remove_stale_partials(out, j.clip_uid, leftovers[j.clip_uid])


def summary_table(summary: BatchSummary, max_rows: int = 50) -> Table:
    """Per-clip table (all clips if few, else only the failed ones) with totals in the caption."""
    rows = summary.results if len(summary.results) <= max_rows else summary.failed[:max_rows]
    table = Table(title="eagle preprocess")
    for col in ("clip_uid", "status", "frames", "mapping", "MB", "s", "message"):
        table.add_column(col, overflow="fold")
    for r in rows:
        style = {"failed": "red", "interrupted": "yellow", "not run": "yellow"}.get(r.status, "")
        table.add_row(escape(r.clip_uid), r.status, str(r.frames), r.mapping, f"{r.bytes / 1e6:.2f}",
                      f"{r.seconds:.1f}", escape(r.message[:300]), style=style)
    c = summary.counts()
    frames = sum(r.frames for r in summary.results if r.status == "done")
    cpu = sum(r.cpu_seconds for r in summary.results if r.status == "done")
    rate = f", {frames / cpu:.1f} frames per CPU-second" if cpu else ""
    table.caption = ", ".join(f"{k}: {v}" for k, v in sorted(c.items())) + f"; {frames} frames written{rate}"
    return table
