"""Where per-clip work runs: `--executor local` (this machine's processes) or `--executor ray`.

Ray is an optional extra (`pip install 'eagle-vq[ray]'`): nothing in the core imports it; only
`run_remote` does, when `--executor ray` is asked for. A Ray task is one clip (preprocess: the clip's
frame cache; predict: the clip's queries). Its results go to the same resumable files as a local run
(the clip's cache folder, the per-query records), written atomically by the task itself, so a task
retried after a lost worker simply redoes its clip (predict: only the queries without a record).

Paths (annotations, clips, cache, outputs) must be visible under the same names on every node: a
shared file system, as for any multi-node job.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from eagle_cli.errors import DependencyError, InputError, Problem

EXECUTORS = ("local", "ray")
RAY_INSTALL = "pip install 'eagle-vq[ray]' (or: pip install ray) on the driver and on every worker node"
FAULT_ENV = "EAGLE_FAULT_DIR"
# joining a cluster at --ray-address: a TCP probe first (nothing listening fails at once, an address that
# does not answer after this many seconds), then one connection attempt by Ray (its own ~40 s timeout,
# unless RAY_gcs_server_port_wait_time_s is set) instead of its default 20 retries of ~40 s each
RAY_PROBE_TIMEOUT_S = 10.0
RAY_CONNECT_LIMIT_S = 60  # stated bound: an address that does not answer fails within this
RAY_RETRIES_ENV = "RAY_gcs_server_port_wait_time_s"


@dataclass(frozen=True)
class ExecutorOptions:
    kind: str = "local"  # local | ray
    address: str | None = None  # None: the cluster this process joined, else a new local one
    cpus_per_task: float = 1.0
    gpus_per_task: float = 0.0
    max_retries: int = 3  # Ray retries of a task whose worker died

    @property
    def is_ray(self) -> bool:
        return self.kind == "ray"


def check_executor(kind: str, address: str | None, cpus: float | None, gpus: float | None) -> list[Problem]:
    """Problems with the --executor flags (no Ray import: that comes when the run starts)."""
    out: list[Problem] = []
    where = "command line"
    if kind not in EXECUTORS:
        out.append(Problem(where, "--executor", " or ".join(EXECUTORS), repr(kind)))
    if kind != "ray":
        for opt, v in (("--ray-address", address), ("--cpus-per-task", cpus), ("--gpus-per-task", gpus)):
            if v is not None:
                out.append(Problem(where, opt, "only with --executor ray", f"{v} with --executor {kind}"))
    if cpus is not None and not cpus > 0:
        out.append(Problem(where, "--cpus-per-task", "a number > 0", str(cpus)))
    if gpus is not None and not gpus >= 0:
        out.append(Problem(where, "--gpus-per-task", "a number >= 0", str(gpus)))
    return out


def make_options(kind: str, address: str | None, cpus: float | None, gpus: float | None) -> ExecutorOptions:
    return ExecutorOptions(kind, address, 1.0 if cpus is None else float(cpus), float(gpus or 0.0))


def require_ray() -> Any:
    """The `ray` module, or a DependencyError saying how to install it."""
    try:
        import ray
    except ImportError:
        raise DependencyError(f"--executor ray needs Ray, an optional extra: {RAY_INSTALL}") from None
    return ray


def _host_port(address: str) -> tuple[str, int] | None:
    """'HOST:PORT' or 'ray://HOST:PORT' (IPv6 as [::1]:PORT) -> (host, port); None for the addresses Ray
    resolves itself ('auto', 'local', an address without a port)."""
    rest = address.strip()
    if "://" in rest:
        rest = rest.split("://", 1)[1]
    host, sep, port = rest.rpartition(":")
    if not sep or not host or not port.isdigit():
        return None
    return host.strip("[]"), int(port)


def probe_ray_address(address: str, timeout: float = RAY_PROBE_TIMEOUT_S) -> None:
    """InputError naming `address` when nothing accepts a TCP connection there within `timeout` seconds
    (Ray itself would retry for many minutes)."""
    import socket

    hp = _host_port(address)
    if hp is None:
        return
    try:
        with socket.create_connection(hp, timeout=timeout):
            pass
    except OSError as exc:
        timed_out = isinstance(exc, TimeoutError)
        why = f"no answer within {timeout:g} s" if timed_out else (exc.strerror or str(exc))
        raise InputError(
            f"cannot join the Ray cluster at --ray-address {address}: nothing answers at {hp[0]}:{hp[1]} "
            f"({why}). Start it there (`ray start --head --port {hp[1]}`) or give the address that "
            "`ray start` printed"
        ) from None


@contextmanager
def _bounded_ray_retries() -> Iterator[None]:
    """While joining a cluster: one connection attempt by Ray, not its default 20 (unless the user set
    RAY_gcs_server_port_wait_time_s)."""
    if RAY_RETRIES_ENV in os.environ:
        yield
        return
    os.environ[RAY_RETRIES_ENV] = "1"
    try:
        yield
    finally:
        os.environ.pop(RAY_RETRIES_ENV, None)


@contextmanager
def ray_session(opts: ExecutorOptions) -> Iterator[Any]:
    """Connect to (or start) a Ray cluster for one run; a cluster this process had already joined is
    reused and left running. An address that does not answer fails within RAY_CONNECT_LIMIT_S seconds
    (at once when nothing listens there), with an InputError naming it."""
    ray = require_ray()
    started = False
    if not ray.is_initialized():
        kw: dict[str, Any] = {"logging_level": "WARNING"}
        if opts.address:
            kw["address"] = opts.address
            probe_ray_address(opts.address)
        else:  # a new local cluster: no dashboard process on this machine
            kw["include_dashboard"] = False
        try:
            if opts.address:
                with _bounded_ray_retries():
                    ray.init(**kw)
            else:
                ray.init(**kw)
        except (ConnectionError, ValueError, RuntimeError, TimeoutError) as exc:
            where = f"the Ray cluster at --ray-address {opts.address}" if opts.address else "a local cluster"
            raise InputError(f"cannot start or join {where}: {exc}") from None
        started = True
    try:
        yield ray
    finally:
        if started:
            ray.shutdown()


def run_remote(
    fn: Callable[..., Any],
    args: Sequence[tuple],
    opts: ExecutorOptions,
    on_done: Callable[[int, Any], bool | None],
    max_in_flight: int | None = None,
) -> None:
    """Run fn(*args[k]) as Ray tasks; on_done(k, result) as each finishes (True: stop, cancel the rest).

    At most `max_in_flight` tasks are submitted at a time (default 4 per cluster CPU, at least 16), so
    the driver's memory stays flat however many clips there are. A worker that dies is replaced and its
    task retried (`max_retries`); an exception raised by a task is re-raised here.
    """
    with ray_session(opts) as ray:
        remote = ray.remote(fn).options(
            num_cpus=opts.cpus_per_task, num_gpus=opts.gpus_per_task, max_retries=opts.max_retries
        )
        if max_in_flight is None:
            cpus = float(ray.cluster_resources().get("CPU", 1.0))
            max_in_flight = max(16, int(4 * cpus / max(opts.cpus_per_task, 1e-9)))
        nxt = 0
        pending: dict[Any, int] = {}
        try:
            while nxt < len(args) or pending:
                while nxt < len(args) and len(pending) < max_in_flight:
                    pending[remote.remote(*args[nxt])] = nxt
                    nxt += 1
                done, _ = ray.wait(list(pending), num_returns=1, timeout=1.0)
                for ref in done:
                    k = pending.pop(ref)
                    try:
                        res = ray.get(ref)
                    except ray.exceptions.RayTaskError as exc:  # the task's own error, e.g. an InputError
                        cause = getattr(exc, "cause", None)
                        if isinstance(cause, Exception):
                            raise cause from None
                        raise
                    if on_done(k, res):
                        return
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)


def fault_point(name: str) -> None:
    """Test hook for the retry tests: when $EAGLE_FAULT_DIR/<name>.armed exists, the first task to reach
    this point renames it to <name>.fired and kills its own process (a lost worker). No-op otherwise."""
    d = os.environ.get(FAULT_ENV)
    if not d:
        return
    armed = Path(d) / f"{name}.armed"
    try:
        os.rename(armed, Path(d) / f"{name}.fired")
    except OSError:
        return
    os._exit(17)
