"""`eagle merge` (thin: parse arguments, call eagle_cli.vq2d.merge)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def register(app: typer.Typer) -> None:
    """Add this module's commands to the top-level app."""
    app.command("merge")(merge)


def merge(
    parts: Annotated[list[Path], typer.Argument(help="part files of `eagle predict vq2d --shard I/N` runs")],
    annotations: Annotated[Path, typer.Option("--annotations", help="the VQ2D annotation file of the run")],
    out: Annotated[Path, typer.Option("--out", help="the complete challenge file FULL.json")],
    allow_missing: Annotated[
        bool,
        typer.Option("--allow-missing", help="write query sets that no part has as empty tracks (score 0)"),
    ] = False,
    overwrite: Annotated[bool, typer.Option("--overwrite", help="replace an existing --out")] = False,
) -> None:
    """Assemble shard part files into the complete, ordered VQ2D challenge file."""
    from eagle_cli.vq2d.merge import merge_parts

    s = merge_parts(parts, annotations, out, allow_missing=allow_missing, overwrite=overwrite)
    filled = f", {s.missing} missing written as empty tracks" if s.missing else ""
    config = f", config {s.config_hash}" if s.config_hash else ""
    typer.echo(f"wrote {s.out}: {s.queries} query sets from {s.parts} part file(s){filled}{config}")
