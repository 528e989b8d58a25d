"""`eagle report`: a static HTML report of one VQ2D run, opened from disk (thin)."""

from __future__ import annotations

from pathlib import Path

import typer


def report_cmd(
    pred: Path = typer.Option(..., "--pred", help="PRED.json written by `eagle predict vq2d`."),
    gt: Path = typer.Option(..., "--gt", help="VQ2D annotations the run predicted."),
    out: Path = typer.Option(..., "--out", help="Folder for index.html and img/."),
    cache: Path | None = typer.Option(None, "--cache", help="Frame cache: visual crops and frame strips."),
    vq3d: Path | None = typer.Option(None, "--vq3d", help="Merged VQ3D results: 3D metrics, top-down plot."),
    compare: Path | None = typer.Option(None, "--compare", help="Another prediction file to compare with."),
    frame_truth: Path | None = typer.Option(
        None, "--frame-truth",
        help="Per-frame presence of each target (frame_truth.json): presence AUC, window precision/recall, "
        "boxes by object size, causes. Default: frame_truth.json next to --gt when it exists."),
    panels: int = typer.Option(5, "--panels", min=0, help="Pictures for the N worst and N best queries."),
    bootstrap: int = typer.Option(1000, "--bootstrap", min=0, help="Bootstrap resamples for the CIs."),
    seed: int = typer.Option(0, "--seed", help="Bootstrap seed."),
    allow_missing: bool = typer.Option(False, "--allow-missing", help="Missing predictions = empty tracks."),
) -> None:
    """Metric tables with bootstrap CIs, a sortable per-query table, failure categories and per-query
    pictures (visual crop, score curve with peaks, frames with boxes) in OUT/index.html; with frame truth,
    the diagnostics of docs/evaluation.md and the target's presence shaded on the score curves."""
    from eagle_cli.report.build import ReportOptions, build_report

    opt = ReportOptions(panels=panels, n_boot=bootstrap, seed=seed, allow_missing=allow_missing)
    index = build_report(pred, gt, out, cache=cache, vq3d=vq3d, compare=compare, frame_truth=frame_truth,
                         options=opt)
    typer.echo(f"wrote {index}")


def register(app: typer.Typer) -> None:
    app.command("report")(report_cmd)
