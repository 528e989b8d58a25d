"""`eagle compare A.json B.json --gt GT.json`: paired per-query comparison of two VQ2D runs (thin)."""

from __future__ import annotations

from pathlib import Path

import typer


def compare_cmd(
    a: Path = typer.Argument(..., help="Prediction file A (the baseline)."),
    b: Path = typer.Argument(..., help="Prediction file B (the change)."),
    gt: Path = typer.Option(..., "--gt", help="VQ2D annotations both were predicted on."),
    json_out: Path | None = typer.Option(None, "--json", help="Write the comparison as JSON here."),
    bootstrap: int = typer.Option(1000, "--bootstrap", min=0, help="Paired bootstrap resamples."),
    seed: int = typer.Option(0, "--seed", help="Bootstrap seed."),
    top: int = typer.Option(5, "--top", min=0, help="How many most-changed queries to list each way."),
    match: str = typer.Option("position", "--match", help="position (official) or uid."),
    allow_missing: bool = typer.Option(False, "--allow-missing", help="Missing predictions = empty tracks."),
    ties: str = typer.Option("legacy", "--ties", help="legacy (official) or stable tie order."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing --json file."),
) -> None:
    """B - A per metric: paired bootstrap CI, sign-test and Wilcoxon p over queries, the queries
    that changed most both ways."""
    from eval.run import compare_vq2d_files

    compare_vq2d_files(gt, a, b, json_out=json_out, n_boot=bootstrap, seed=seed, top=top, match=match,
                       allow_missing=allow_missing, ties=ties, overwrite=overwrite)


def register(app: typer.Typer) -> None:
    app.command("compare")(compare_cmd)
