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


MATCHES = ("position", "uid")
TIES = ("legacy", "stable")


def check_first(
    *,
    inputs: dict[str, PathLike | None],
    outputs: dict[str, PathLike | None],
    overwrite: bool = False,
    match: str | None = None,
    ties: str | None = None,
) -> None:
    """The checking pass of `eagle evaluate` / `eagle compare`, before any file is read: --match and
    --ties, and every output path (eagle_cli.inputs.check_outputs_vs_inputs: writable, not an existing file
    unless overwrite, never one of the inputs), all reported in one InputError. Nothing to write and valid
    options: returns without importing anything (the scorer's start-up)."""
    bad = [(opt, allowed, v) for opt, allowed, v in (("--match", MATCHES, match), ("--ties", TIES, ties))
           if v is not None and v not in allowed]
    if not bad and all(p is None for p in outputs.values()):
        return
    from eagle_cli import inputs as checks
    from eagle_cli.errors import Problem

    problems = [Problem(checks.OPTIONS, opt, " or ".join(allowed), repr(v)) for opt, allowed, v in bad]
    problems += checks.check_outputs_vs_inputs(outputs, inputs, overwrite=overwrite)
    checks.raise_problems(problems)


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
    light: bool = False,
    metrics_only: bool = False,
    keep: list[Any] | None = None,
    overwrite: bool = False,
) -> Any:
    """Score the files (eval.vq2d.evaluate_vq2d). light: the report's Query records may come without their
    GT / prediction dicts (qr.gt and qr.pred None), which lets well-formed files take the fast path
    (eval.vq2d_fast: same report, bit for bit); anything else takes the reference path. metrics_only (with
    light, no bootstrap, no per_query): the caller reads only the report's metrics and warnings, which lets
    well-formed files take the numpy-free path (eval.vq2d_pure: same metrics, bit for bit; per_query None).
    keep: a list that receives the parsed files instead of freeing them here (for a process about to end
    anyway). json_out / per_query are checked before anything is read (`check_first`): an existing file is
    replaced only with overwrite, an input never."""
    check_first(inputs={"--gt": gt, "--pred": pred}, outputs={"--json": json_out, "--per-query": per_query},
                overwrite=overwrite, match=match, ties=ties)
    report = None
    if light and match == "position" and ties in ("legacy", "stable"):
        from eval import vq2d_decode

        with no_gc():
            decoded = vq2d_decode.decode(gt, pred)
            if decoded is not None:
                if metrics_only and bootstrap == 0 and per_query is None:
                    from eval import vq2d_pure

                    report = vq2d_pure.score_metrics(*decoded, ties)
                if report is None:
                    from eval import vq2d_fast

                    report = vq2d_fast.score_files(*decoded, ties)
                if keep is not None:
                    keep.append(decoded)
            del decoded
    if report is None:
        report = _evaluate_vq2d_reference(gt, pred, match, allow_missing, ties)
    from eval.constants import METRIC_KEYS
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


def _evaluate_vq2d_reference(gt: PathLike, pred: PathLike, match: str, allow_missing: bool, ties: str) -> Any:
    from eval.vq2d import evaluate_vq2d

    gt_obj, pred_obj = read_json_fast(gt), read_json_fast(pred)
    with no_gc():
        return evaluate_vq2d(
            gt_obj,
            pred_obj,
            match=match,
            allow_missing=allow_missing,
            ties=ties,
            gt_file=str(gt),
            pred_file=str(pred),
        )


def evaluate_vq3d_file(
    results: PathLike,
    *,
    json_out: PathLike | None = None,
    per_query: PathLike | None = None,
    bootstrap: int = 0,
    seed: int = 0,
    show: bool = True,
    overwrite: bool = False,
) -> Any:
    check_first(inputs={"--results": results}, outputs={"--json": json_out, "--per-query": per_query},
                overwrite=overwrite)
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


def compare_vq2d_files(
    gt: PathLike,
    a: PathLike,
    b: PathLike,
    *,
    json_out: PathLike | None = None,
    n_boot: int = 1000,
    seed: int = 0,
    top: int = 5,
    match: str = "position",
    allow_missing: bool = False,
    ties: str = "legacy",
    show: bool = True,
    overwrite: bool = False,
) -> dict[str, Any]:
    """Score A and B against GT and compare them per query (eval.stats.compare_vq2d). json_out is checked
    before anything is read (`check_first`): an existing file is replaced only with overwrite, never GT, A
    or B."""
    check_first(inputs={"--gt": gt, "A": a, "B": b}, outputs={"--json": json_out}, overwrite=overwrite,
                match=match, ties=ties)
    from eval.stats import compare_vq2d

    kw: dict[str, Any] = {"match": match, "allow_missing": allow_missing, "ties": ties, "show": False,
                          "light": True}
    ra = evaluate_vq2d_files(gt, a, **kw)
    rb = evaluate_vq2d_files(gt, b, **kw)
    cmp = compare_vq2d(ra, rb, n_boot=n_boot, seed=seed, top=top, a_name=str(a), b_name=str(b))
    if json_out is not None:
        from eagle_cli.utils.io import atomic_write_json

        atomic_write_json(json_out, cmp, indent=2)
    if show:
        print_comparison(cmp)
    return cmp


def print_comparison(cmp: dict[str, Any]) -> None:
    """Plain text (fits 100 columns; rich tables squeeze it unreadably in a narrow terminal)."""
    boot = cmp["bootstrap"]
    print(f"A = {cmp['a']}\nB = {cmp['b']}\n{cmp['num_queries']} queries, "
          f"95% CI from {boot['n']} paired bootstrap resamples (seed {boot['seed']})")
    print(f"{'metric':<9}{'A':>10}{'B':>10}{'B - A':>10}  {'95% CI of B - A':<22}"
          f"{'better/worse/tied':>18}{'sign p':>9}{'Wilcoxon p':>11}")
    for k, m in cmp["metrics"].items():
        st = m["sign_test"]
        ci = f"[{m['ci95'][0]:+.4f}, {m['ci95'][1]:+.4f}]" if m["ci95"] else "-"
        bwt = f"{st['better']}/{st['worse']}/{st['tied']}"
        print(f"{k:<9}{m['a']:>10.4f}{m['b']:>10.4f}{m['diff']:>+10.4f}  {ci:<22}{bwt:>18}"
              f"{st['p']:>9.3g}{m['wilcoxon_p']:>11.3g}")
    for title, rows in (("improved most", cmp["improved"]), ("worsened most", cmp["worsened"])):
        print(f"\n{title} (stIoU, tIoU and rank A -> B):")
        for r in rows:
            print(f"  #{r['query_index']:<5} {r['clip_uid']} ann {r['annotation_index']} q{r['qset_id']}: "
                  f"stIoU {r['stiou_a']:.3f} -> {r['stiou_b']:.3f}, tIoU {r['tiou_a']:.3f} -> "
                  f"{r['tiou_b']:.3f}, rank {r['rank_a']} -> {r['rank_b']}")
        if not rows:
            print("  none")
