"""The scale-out flags shared by `eagle preprocess` and `eagle predict vq2d|vq3d|all` (docs/scale-out.md)."""

from __future__ import annotations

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


def parse_scale(
    shard: str | None, executor: str, address: str | None, cpus: float | None, gpus: float | None
) -> tuple[Any, Any, list]:
    """(Shard | None, ExecutorOptions, problems) from the flags; nothing imported from Ray."""
    from eagle_cli.errors import InputError, Problem
    from eagle_cli.scale.executor import check_executor, make_options
    from eagle_cli.scale.shard import parse_shard

    problems = check_executor(executor, address, cpus, gpus)
    sh = None
    try:
        sh = parse_shard(shard)
    except InputError as exc:
        problems.append(Problem("command line", "--shard", "I/N with 0 <= I < N", exc.message))
    return sh, make_options(executor, address, cpus, gpus), problems
