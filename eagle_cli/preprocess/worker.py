"""What a preprocess worker process runs. Kept light on purpose: a spawned worker imports this module
(PyAV, OpenCV, numpy and the per-clip code), not the driver's progress bars or the pydantic config,
which halves a worker's start-up (about 0.4 s instead of 0.9 s here); on short runs of many clips the
start-up is most of what `eagle preprocess` spends beyond decoding, resizing and encoding."""

from __future__ import annotations

import signal
from types import SimpleNamespace
from typing import Any

from eagle_cli.preprocess.clip import ClipResult, limit_opencv_threads, process_clip

_progress_queue: Any = None


def init_worker(q: Any) -> None:
    global _progress_queue
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and terminates the pool
    _progress_queue = q


def run_task(args: tuple) -> ClipResult:
    """One clip: args = (job, video, cache_dir, cfg fields as a dict, decoder threads, time offset).
    The clip comes back `written`, not yet synced: the driver commits it (`clip.commit_written`) while
    this worker decodes its next clip, instead of the worker's CPU idling through the fsyncs."""
    job, video, cache_dir, cfg_dict, threads, offset = args
    q = _progress_queue

    def report(n: int) -> None:
        if q is not None:
            q.put(n)

    limit_opencv_threads(threads)
    return process_clip(job, video, cache_dir, SimpleNamespace(**cfg_dict), threads, offset, report,
                        commit=False)


def warm_up() -> None:
    """A no-op task: lets the pool's workers finish importing while the driver prepares the run."""
