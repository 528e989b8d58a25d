"""The scale-out flags shared by `eagle preprocess` and `eagle predict vq2d|vq3d|all` (docs/scale-out.md)."""

from __future__ import annotations

import math
from typing import Annotated, Any

import typer

ShardOpt = Annotated[
    str | None,
    typer.Option("--shard", help="I/N: only shard I (0..N-1) of a by-clip partition balanced by frame count"),
]
ExecutorOpt = Annotated[
    str, typer.Option("--executor", help="local (this machine's processes) | ray (one Ray task per clip)")
]
RayAddressOpt = Annotated[
    str | None, typer.Option("--ray-address", help="Ray cluster address, e.g. ray://head:10001 or auto")
]
CpusOpt = Annotated[float | None, typer.Option("--cpus-per-task", help="Ray CPUs per clip task (default 1)")]
GpusOpt = Annotated[float | None, typer.Option("--gpus-per-task", help="Ray GPUs per clip task (default 0)")]


# the most CPUs / GPUs one clip task may ask Ray for (a typo such as `inf` or 1e9 would never schedule)
MAX_TASK_RESOURCES = 1024


def _resource_problems(cpus: float | None, gpus: float | None) -> list:
    """--cpus-per-task / --gpus-per-task: finite and at most MAX_TASK_RESOURCES (check_executor reports
    the values below its own lower bounds, and NaN)."""
    from eagle_cli.errors import Problem

    out = []
    for opt, v, low in (("--cpus-per-task", cpus, "> 0"), ("--gpus-per-task", gpus, ">= 0")):
        if v is not None and v >= 0 and not (math.isfinite(v) and v <= MAX_TASK_RESOURCES):
            out.append(Problem("command line", opt, f"a number {low} and <= {MAX_TASK_RESOURCES}", str(v)))
    return out


def parse_scale(
    shard: str | None, executor: str, address: str | None, cpus: float | None, gpus: float | None
) -> tuple[Any, Any, list]:
    """(Shard | None, ExecutorOptions, problems) from the flags; nothing imported from Ray, nothing
    created: every problem comes back, for the command's one checking pass."""
    from eagle_cli.errors import InputError, Problem
    from eagle_cli.scale.executor import check_executor, make_options
    from eagle_cli.scale.shard import MAX_SHARDS, parse_shard

    problems = check_executor(executor, address, cpus, gpus) + _resource_problems(cpus, gpus)
    sh = None
    try:
        sh = parse_shard(shard)
    except InputError as exc:
        problems.append(Problem("command line", "--shard", f"I/N with 0 <= I < N <= {MAX_SHARDS}",
                                exc.message))
    return sh, make_options(executor, address, cpus, gpus), problems
