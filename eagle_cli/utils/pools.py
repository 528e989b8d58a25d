"""Stopping process pools on Ctrl-C without waiting for queued work."""

from __future__ import annotations

import signal
from concurrent.futures import Future, ProcessPoolExecutor


def ignore_sigint() -> None:
    """Worker initializer: the parent handles Ctrl-C and stops the workers (no worker tracebacks)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def abort_pool(pool: ProcessPoolExecutor, futures: list[Future]) -> None:
    """Cancel queued work and end the worker processes now (shutdown(wait=True) would run it all)."""
    for f in futures:
        f.cancel()
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        if p.is_alive():
            p.terminate()
    for p in procs:
        p.join(timeout=5)
