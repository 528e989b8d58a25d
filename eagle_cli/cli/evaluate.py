"""`eagle evaluate vq2d|vq3d`, `eagle validate` and `eagle schema export` (thin: parse, call the library)."""

from __future__ import annotations

from pathlib import Path

import typer

evaluate_app = typer.Typer(
    name="evaluate",
    help="Score VQ2D / VQ3D predictions exactly as the official Ego4D scorer does.",
    no_args_is_help=True,
)
schema_app = typer.Typer(name="schema", help="JSON Schemas of the Ego4D VQ files.", no_args_is_help=True)


@evaluate_app.command("vq2d")
def evaluate_vq2d_cmd(
    gt: Path = typer.Option(..., "--gt", help="VQ2D annotations (vq_val.json, v1 / v1.0.5 / v2)."),
    pred: Path = typer.Option(..., "--pred", help="Challenge prediction file."),
    json_out: Path | None = typer.Option(None, "--json", help="Write the metrics as JSON here."),
    per_query: Path | None = typer.Option(None, "--per-query", help="Write one CSV row per query here."),
    allow_missing: bool = typer.Option(
        False, "--allow-missing", help="Score missing predictions as empty tracks with score 0.0."
    ),
    match: str = typer.Option("position", "--match", help="position (official) or uid."),
    ties: str = typer.Option("legacy", "--ties", help="legacy (official numpy<=1.23 tie order) or stable."),
    bootstrap: int = typer.Option(0, "--bootstrap", min=0, help="Resamples for 95% confidence intervals."),
    seed: int = typer.Option(0, "--seed", help="Bootstrap seed."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace existing --json / --per-query files."),
) -> None:
    """Score a VQ2D challenge prediction file (tAP, tAP_25, stAP, stAP_25, recovery, success)."""
    from eval.run import evaluate_vq2d_files

    evaluate_vq2d_files(
        gt,
        pred,
        json_out=json_out,
        per_query=per_query,
        match=match,
        allow_missing=allow_missing,
        ties=ties,
        bootstrap=bootstrap,
        seed=seed,
        light=True,
        metrics_only=True,  # the command prints and writes; it reads nothing else of the report
        overwrite=overwrite,
    )


@evaluate_app.command("vq3d")
def evaluate_vq3d_cmd(
    results: Path = typer.Option(..., "--results", help="Merged VQ3D results file (annotations + vectors)."),
    json_out: Path | None = typer.Option(None, "--json", help="Write the metrics as JSON here."),
    per_query: Path | None = typer.Option(None, "--per-query", help="Write one CSV row per query here."),
    bootstrap: int = typer.Option(0, "--bootstrap", min=0, help="Resamples for 95% confidence intervals."),
    seed: int = typer.Option(0, "--seed", help="Bootstrap seed."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace existing --json / --per-query files."),
) -> None:
    """Score a merged VQ3D results file (L2, angle, success, success_star, qwp)."""
    from eval.run import evaluate_vq3d_file

    evaluate_vq3d_file(results, json_out=json_out, per_query=per_query, bootstrap=bootstrap, seed=seed,
                       overwrite=overwrite)


def validate_cmd(
    gt: Path = typer.Option(..., "--gt", help="VQ2D annotations or vq_test_unannotated.json."),
    pred: Path = typer.Option(..., "--pred", help="Challenge prediction file to check."),
    match: str = typer.Option("position", "--match", help="position (official) or uid."),
) -> None:
    """Check a VQ2D challenge submission against the format and the annotations, without scoring."""
    from eval.run import validate_submission

    s = validate_submission(gt, pred, match=match)
    typer.echo(
        f"OK: {pred} matches {gt}: {s['queries']} valid query sets predicted, {s['boxes']} boxes, "
        f"{s['empty_tracks']} empty track(s)"
    )


@schema_app.command("export")
def schema_export_cmd(
    directory: Path = typer.Argument(..., help="Folder for the *.schema.json files."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace *.schema.json files already in DIR."),
) -> None:
    """Write the JSON Schemas of the VQ2D / VQ3D files into DIR."""
    from data_schemas import KINDS, export_schemas
    from eagle_cli import inputs

    problems = inputs.check_output("DIR", directory, "folder")
    if not problems:  # the files it writes: none may be a folder, none replaced without --overwrite
        files = [("DIR", Path(directory) / f"{kind}.schema.json") for kind in KINDS]
        problems = inputs.check_outputs_vs_inputs(files, overwrite=overwrite)
    inputs.raise_problems(problems)
    for p in export_schemas(directory):
        typer.echo(str(p))


def register(app: typer.Typer) -> None:
    """Add this module's commands to the top-level app."""
    app.add_typer(evaluate_app, name="evaluate")
    app.add_typer(schema_app, name="schema")
    app.command("validate")(validate_cmd)
