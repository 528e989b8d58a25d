"""`eagle plot vq2d`: score curves and track overlays of a prediction run (thin)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

plot_app = typer.Typer(help="Pictures of predictions (PNG).", no_args_is_help=True)


def register(app: typer.Typer) -> None:
    app.add_typer(plot_app, name="plot")


@plot_app.command("vq2d")
def plot_vq2d_cmd(
    annotations: Annotated[Path, typer.Option("--annotations", help="vq_<split>.json the run used")],
    pred: Annotated[Path, typer.Option("--pred", help="PRED.json written by `eagle predict vq2d`")],
    out: Annotated[Path, typer.Option("--out", help="folder for the PNG files")],
    cache: Annotated[Path | None, typer.Option("--cache", help="frame cache, for track overlays")] = None,
    limit: Annotated[int | None, typer.Option(help="at most N queries")] = None,
) -> None:
    """Per query: the score curve with GT / predicted intervals, and a strip of frames with both boxes."""
    from eagle_cli.errors import InputError
    from eagle_cli.vq2d.plots import plot_predictions
    from eagle_cli.vq2d.records import queries_dir

    if not queries_dir(pred).is_dir():
        raise InputError(f"{queries_dir(pred)}: no per-query records (run `eagle predict vq2d --out {pred}`)")
    n = plot_predictions(annotations, pred, out, cache, limit=limit)
    typer.echo(f"wrote pictures of {n} queries to {out}")
