"""File-level entry points behind `eagle evaluate` and `eagle validate` (the CLI only parses options)."""

from __future__ import annotations

import os
import sys
from typing import Any

from eval.report_io import (
    LABELS,
    LABELS_3D,
    no_gc,
    print_table,
    read_json_fast,
    write_metrics_json,
    write_per_query_csv,
)

PathLike = str | os.PathLike[str]


def _warn(warnings: list[str]) -> None:
    for w in warnings:
        print(f"warning: {w}", file=sys.stderr)


def evaluate_vq2d_files(
    gt: PathLike,
    pred: PathLike,
    *,
    json_out: PathLike | None = None,
    per_query: PathLike | None = None,
    match: str = "position",
    allow_missing: bool = False,
    ties: str = "legacy",
    bootstrap: int = 0,
    seed: int = 0,
    show: bool = True,
) -> Any:
    from eval.vq2d import METRIC_KEYS, evaluate_vq2d

    gt_obj, pred_obj = read_json_fast(gt), read_json_fast(pred)
    with no_gc():
        report = evaluate_vq2d(
            gt_obj,
            pred_obj,
            match=match,
            allow_missing=allow_missing,
            ties=ties,
            gt_file=str(gt),
            pred_file=str(pred),
        )
    if bootstrap > 0:
        from eval.bootstrap import bootstrap_vq2d

        report.bootstrap = bootstrap_vq2d(report, bootstrap, seed)
    _finish(
        report,
        METRIC_KEYS,
        LABELS,
        f"VQ2D: {gt} vs {pred} (ties={ties}, match={match})",
        json_out,
        per_query,
        show,
    )
    return report


def evaluate_vq3d_file(
    results: PathLike,
    *,
    json_out: PathLike | None = None,
    per_query: PathLike | None = None,
    bootstrap: int = 0,
    seed: int = 0,
    show: bool = True,
) -> Any:
    from eval.vq3d import METRIC_KEYS, evaluate_vq3d

    obj = read_json_fast(results)
    report = evaluate_vq3d(obj, source=str(results))
    if bootstrap > 0:
        from eval.bootstrap import bootstrap_vq3d

        report.bootstrap = bootstrap_vq3d(report, bootstrap, seed)
    _finish(report, METRIC_KEYS, LABELS_3D, f"VQ3D: {results}", json_out, per_query, show)
    return report


def _finish(
    report: Any,
    keys: tuple[str, ...],
    labels: dict[str, str],
    title: str,
    json_out: PathLike | None,
    per_query: PathLike | None,
    show: bool,
) -> None:
    _warn(report.warnings)
    if json_out is not None:
        write_metrics_json(json_out, report.metrics, keys, report.bootstrap)
    if per_query is not None:
        write_per_query_csv(per_query, report.per_query_rows())
    if show:
        print_table(title, report.metrics, keys, labels, report.bootstrap)


def validate_submission(gt: PathLike, pred: PathLike, *, match: str = "position") -> dict[str, Any]:
    """Check a challenge prediction file against the format and the annotations, without scoring.

    Format (schema), header (version, challenge), structure (videos / clips / annotations order and
    uids, or uid lookup), one prediction per valid query set, no unknown query sets, contiguous tracks.
    Raises InputError listing every problem; returns a summary."""
    from data_schemas import check
    from eagle_cli.errors import InputError
    from eval.tracks import tracks_from_rows
    from eval.vq2d import contiguity_problems, pred_rows
    from eval.vq2d_match import match_predictions

    gt_obj, pred_obj = read_json_fast(gt), read_json_fast(pred)
    with no_gc():
        check(gt_obj, "vq2d_annotations", str(gt))
        check(pred_obj, "vq2d_predictions", str(pred))
        m = match_predictions(
            gt_obj, pred_obj, match=match, allow_missing=False, gt_file=str(gt), pred_file=str(pred)
        )
    rows, _ = pred_rows(m.queries)
    tr = tracks_from_rows(rows, len(m.queries))
    probs = contiguity_problems(tr, m.queries, str(pred), "predicted", "boxes")
    if probs:
        raise InputError(f"{pred}: {len(probs)} non-contiguous predicted track(s)", probs)
    empty = int((tr.count == 0).sum())
    annotated = all(qr.gt.get("response_track") is not None for qr in m.queries)
    return {
        "queries": len(m.queries),
        "empty_tracks": empty,
        "boxes": int(tr.count.sum()),
        "gt_annotated": annotated,
    }
