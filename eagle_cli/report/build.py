"""`eagle report`: score one VQ2D run and write OUT/index.html with its pictures under OUT/img/.

Inputs: the challenge file PRED.json and its per-query records (PRED.json.queries/<clip>/<ai>_<q>.json,
written by `eagle predict vq2d`; without them the page has the tables but no curves), the GT, and
optionally the frame cache (visual crops, frame strips), a merged VQ3D results file (3D metrics and a
top-down plot), a second prediction file to compare against, and frame truth (`frame_truth.json`, next
to the GT by default: the diagnostics of eval/diagnostics.py, and presence shading on the score curves).
"""

from __future__ import annotations

import json
import os
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from eagle_cli.errors import InputError
from eagle_cli.report import render as html
from eagle_cli.report.categories import CATEGORIES, failure_categories

PathLike = str | os.PathLike[str]


@dataclass
class ReportOptions:
    panels: int = 5  # worst N and best N queries get a panel (all when there are at most 2N)
    n_boot: int = 1000
    seed: int = 0
    match: str = "position"
    allow_missing: bool = False


def _postprocess_config(pred: Path) -> tuple[Any, str]:
    """The post-processing settings the run used (PRED.json.config.json), or (None, why not)."""
    from pydantic import ValidationError

    from eagle_cli.config import PostprocessConfig

    path = Path(f"{pred}.config.json")
    try:
        cfg = json.loads(path.read_text(encoding="utf-8"))
        return PostprocessConfig(**cfg["config"]["postprocess"]), ""
    except (OSError, ValueError, KeyError, TypeError, ValidationError) as exc:
        return None, f"{path}: run settings unreadable ({type(exc).__name__}); thresholds shown at defaults"


def panel_queries(rows: list[dict[str, Any]], n: int) -> list[int]:
    """Query indices of the worst n then the best n by (stIoU, tIoU) (each query once, worst first)."""
    if n <= 0:
        return []
    order = sorted(range(len(rows)), key=lambda i: (rows[i]["stiou"], rows[i]["tiou"], i))
    if len(order) <= 2 * n:
        return order
    return order[:n] + order[-n:]


def _open_cache(cache_dir: Path | None, clip: str, caches: dict[str, Any]) -> tuple[Any, str]:
    if cache_dir is None:
        return None, "no --cache: no visual crop or frames"
    if clip not in caches:
        from eagle_cli.preprocess.cache import ClipCache

        try:
            caches[clip] = ClipCache.open(cache_dir, clip)
        except InputError as exc:
            caches[clip] = exc
    got = caches[clip]
    return (None, str(got)) if isinstance(got, InputError) else (got, "")


def frame_truth_path(frame_truth: PathLike | None, gt: PathLike) -> Path | None:
    """The frame-truth file to use: the one given, else frame_truth.json next to the GT when it exists."""
    from data_schemas.frame_truth import FRAME_TRUTH_FILE

    if frame_truth is not None:
        return Path(frame_truth)
    near = Path(gt).parent / FRAME_TRUTH_FILE
    return near if near.is_file() else None


def query_key(q: Any) -> str:
    """QuerySpec.key of a scored query (clip_uid/annotation_index_qset_id)."""
    return f"{q.clip_uid}/{q.annotation_index}_{q.qset_id}"


def read_records(pred: Path, gt: PathLike, queries: list[Any], which: list[int]
                 ) -> dict[int, dict[str, Any] | None]:
    """The per-query records of the queries `which` (None: no record, or a query without a clip uid).
    A damaged record (not JSON, wrong types, another query's) or a clip uid that is not a plain name
    raises one InputError listing every one."""
    from eagle_cli.report.records import clip_uid_problems, read_record
    from eagle_cli.vq2d.records import query_record_path

    out: dict[int, dict[str, Any] | None] = {}
    uids, problems = [], []
    for i in which:
        q = queries[i]
        bad = clip_uid_problems(q, str(gt))
        uids += bad
        if bad or q.clip_uid is None:
            out[i] = None
            continue
        out[i], bad = read_record(query_record_path(pred, q.clip_uid, q.annotation_index, q.qset_id), q)
        problems += bad
    if uids or problems:
        what = [f"{len(uids)} clip uid(s) of {gt} that cannot name a folder"] if uids else []
        if problems:
            what.append(f"{len({p.file for p in problems})} unusable per-query record(s) of {pred}")
        raise InputError(f"{'; '.join(what)}; nothing written", uids + problems)
    return out


def frame_truth_diagnoses(path: Path, records: dict[int, dict[str, Any] | None], queries: list[Any]
                          ) -> tuple[dict[int, Any], dict[int, Any]]:
    """Read and check the frame truth against every scored query with a per-query record (`records`,
    from read_records) -> (query index -> eval.diagnostics.QueryDiagnosis, query index -> its frame-truth
    entry: "present" and, where the file has it, "in_view"). A bad file, a missing entry or an entry
    shorter than the frames a record or GT track names raises one InputError listing them all."""
    from data_schemas.frame_truth import read_frame_truth
    from eagle_cli.vq2d.diagnose import diagnose_record, truth_problems

    entries = read_frame_truth(path)["queries"]
    diags, truth, problems = {}, {}, []
    for i, q in enumerate(queries):
        record = records.get(i)
        if record is None or not q.gt.get("response_track"):
            continue
        entry = entries.get(query_key(q))
        bad = truth_problems(query_key(q), entry, record, q.gt, str(path))
        problems += bad
        if not bad:
            diags[i] = diagnose_record(record, q.gt, entry["present"], entry.get("in_view"))
            truth[i] = entry
    if problems:
        raise InputError(f"{path}: frame truth does not cover the queries of the run", problems)
    return diags, truth


def _panel_images(r: dict[str, Any], q: Any, pred: Path, img: Path, post: Any, cache_dir: Path | None,
                  caches: dict[str, Any], record: dict[str, Any] | None, truth: Any = None
                  ) -> tuple[dict[str, str], list[str]]:
    from eagle_cli.report import figures
    from eagle_cli.vq2d.records import query_record_path

    i, notes, images = r["query_index"], [], {}
    stem = f"q{i:05d}"
    if q.clip_uid is None:
        notes.append("no clip_uid in the GT: no visual crop, frames or per-query record")
        return images, notes
    cache, why = _open_cache(cache_dir, str(q.clip_uid), caches)
    if cache is not None:
        try:
            figures.visual_crop_png(cache, q.annotation_index, q.qset_id, img / f"{stem}_crop.png")
            images["crop"] = f"img/{stem}_crop.png"
        except InputError as exc:
            notes.append(str(exc))
    elif why:
        notes.append(why)
    if record is None:
        rec_path = query_record_path(pred, q.clip_uid, q.annotation_index, q.qset_id)
        notes.append(f"{rec_path}: no per-query record: no score curve")
        return images, notes
    from eagle_cli.vq2d.plots import run_config, score_label

    crop_frame = (q.gt.get("visual_crop") or {}).get("frame_number")
    saved = run_config(pred)
    label = score_label(saved if isinstance(saved, dict) else None, record.get("method", "eagle"))
    figures.score_curve_png(record, q.gt, post, crop_frame, img / f"{stem}_curve.png", label=label,
                            present=None if truth is None else truth["present"],
                            in_view=None if truth is None else truth.get("in_view"))
    images["curve"] = f"img/{stem}_curve.png"
    if cache is not None and figures.frame_strip_png(record, q.gt, cache, img / f"{stem}_strip.png"):
        images["strip"] = f"img/{stem}_strip.png"
    return images, notes


def build_report(
    pred: PathLike,
    gt: PathLike,
    out: PathLike,
    *,
    cache: PathLike | None = None,
    vq3d: PathLike | None = None,
    compare: PathLike | None = None,
    frame_truth: PathLike | None = None,
    options: ReportOptions | None = None,
) -> Path:
    """Write OUT/index.html and OUT/img/*.png; returns the index path. Bad inputs raise InputError (the
    GT, the predictions and the frame truth before anything is written). `frame_truth`: frame_truth.json
    (default: the one next to `gt`, when it exists). Every input and output path is checked before anything
    is written (report/output.py); a run that fails leaves OUT as it was."""
    from eval.bootstrap import bootstrap_vq2d
    from eval.report_io import LABELS, LABELS_3D
    from eval.run import evaluate_vq2d_files, evaluate_vq3d_file
    from eval.vq2d import METRIC_KEYS

    opt = options or ReportOptions()
    pred, out = Path(pred), Path(out)
    cache_dir = Path(cache) if cache is not None else None
    truth_path = frame_truth_path(frame_truth, gt)
    # one checking pass over the options and every output path, then over every input file, before the
    # report is written (into a staging folder, moved into OUT at the end: output.staged_output)
    from eagle_cli import inputs
    from eagle_cli.report.output import output_problems, staged_output
    from eagle_cli.vq2d.records import queries_dir

    given = [("--pred", pred), ("--gt", gt), ("--cache", cache_dir), ("--vq3d", vq3d), ("--compare", compare),
             ("--frame-truth", truth_path), ("--pred (its records)", queries_dir(pred)),
             ("--pred (its run config)", f"{pred}.config.json")]
    problems = output_problems(out, [(o, Path(p)) for o, p in given if p is not None],
                               [(o, Path(p)) for o, p in (("--cache", cache_dir),
                                                          ("--pred (its records)", queries_dir(pred)))
                                if p is not None])
    if cache_dir is not None:
        problems += inputs.check_input_folder("--cache", cache_dir)
    problems += inputs.check_input_file("--vq3d", Path(vq3d) if vq3d is not None else None)
    problems += inputs.check_input_file("--compare", Path(compare) if compare is not None else None)
    inputs.raise_problems(problems)
    kw: dict[str, Any] = {"match": opt.match, "allow_missing": opt.allow_missing, "show": False}
    rep = evaluate_vq2d_files(gt, pred, **kw)
    queries = rep.per_query.queries
    rows = rep.per_query_rows()
    cats = failure_categories(*(
        [r[k] for r in rows] for k in ("pred_start", "pred_end", "gt_start", "gt_end", "recovered_frames")
    ))
    for r, c, q in zip(rows, cats, queries, strict=True):
        r["category"] = c
        r["object_title"] = q.gt.get("object_title")
    shown = panel_queries(rows, opt.panels)
    records = read_records(pred, gt, queries, list(range(len(queries))) if truth_path is not None else shown)
    diags, truth = ({}, {}) if truth_path is None else frame_truth_diagnoses(truth_path, records, queries)
    for i, d in diags.items():
        rows[i].update(cause=d.cause, presence_auc=d.presence_auc, window_precision=100 * d.precision,
                       window_recall=100 * d.recall)
    r3 = results3d = b3 = None
    if vq3d is not None:
        from eagle_cli.utils.io import read_json
        from eval.bootstrap import bootstrap_vq3d

        r3 = evaluate_vq3d_file(vq3d, show=False)
        results3d = read_json(vq3d)
        b3 = bootstrap_vq3d(r3, opt.n_boot, opt.seed) if opt.n_boot > 0 else None
    cmp = None
    if compare is not None:
        from eval.stats import compare_vq2d

        other = evaluate_vq2d_files(gt, compare, **kw)
        cmp = compare_vq2d(other, rep, n_boot=opt.n_boot, seed=opt.seed, a_name=str(compare),
                           b_name=str(pred))
    boot = bootstrap_vq2d(rep, opt.n_boot, opt.seed) if opt.n_boot > 0 else None
    post, post_note = _postprocess_config(pred)

    with staged_output(out) as stage:
        img = stage / "img"
        img.mkdir()
        ci_note = (f" 95% CI: percentile bootstrap over queries, {opt.n_boot} resamples, seed {opt.seed}."
                   if boot else "")
        sections = [(
            "VQ2D metrics",
            f"<p>{len(rows)} query sets; GT {html.escape(str(gt))}.{ci_note}</p>"
            + html.metric_table(rep.metrics, METRIC_KEYS, LABELS, boot["ci95"] if boot else None),
        )]
        counts = Counter(cats)
        sections.append(("Failure categories",
                         html.category_table({k: counts.get(k, 0) for k in CATEGORIES}, len(rows))))
        if truth_path is not None:
            from eval.diagnostics import summarize_diagnoses

            summary = summarize_diagnoses([diags[i] for i in sorted(diags)])
            sections.append(("Diagnostics against frame truth",
                             html.diagnostics_section(summary, str(truth_path), len(rows))))
        if r3 is not None:
            from eagle_cli.report.figures import vq3d_topdown_png
            from eval.vq3d import METRIC_KEYS as KEYS_3D

            vq3d_topdown_png(results3d, r3.per_query, img / "vq3d_topdown.png")
            sections.append(("VQ3D", f"<p>{html.escape(str(vq3d))}</p>"
                             + html.metric_table(r3.metrics, KEYS_3D, LABELS_3D, b3["ci95"] if b3 else None)
                             + '<img src="img/vq3d_topdown.png" alt="VQ3D top-down view">'))
        if cmp is not None:
            sections.append((f"Compared with {compare}", html.compare_section(cmp, set(shown))))

        sections.append((
            "Per query",
            "<p>Click a header to sort. Queries with a panel below are linked.</p>"
            + html.query_table(rows, set(shown), html.DIAGNOSTIC_COLUMNS if truth_path else ()),
        ))
        caches: dict[str, Any] = {}
        panels = []
        try:
            for i in shown:
                images, notes = _panel_images(rows[i], queries[i], pred, img, post, cache_dir, caches,
                                              records.get(i), truth.get(i))
                panels.append(html.panel(rows[i], images, "; ".join(notes)))
        finally:
            for c in caches.values():
                if hasattr(c, "close"):
                    c.close()
        what = "every query" if len(shown) == len(rows) else f"the {opt.panels} worst and {opt.panels} best"
        if post is not None and post.rule == "presence":
            curve = ("presence curve (grey), median filtered (blue), its calibrated P(present) (green, "
                     "dashed) and the two P levels of the presence rule")
        else:
            curve = ("raw score (grey), median filtered (blue), local maxima, surviving peaks and the chosen "
                     "peak, the peak-ratio and window-ratio thresholds")
        intro = (f"<p>{what} by stIoU. Score curve: {curve}, the GT interval (green) and the predicted track "
                 "(red)"
                 + ("; yellow: the frames where the target is present (frame truth, every occurrence)"
                    if truth_path else "")
                 + ("; violet: annotated absent, but part of the target in view"
                    if any(any(t.get("in_view") or ()) for t in truth.values()) else "")
                 + ". Frames: GT box green, prediction red.</p>")
        if post_note:
            intro += f'<p class="muted">{html.escape(post_note)}</p>'
        sections.append(("Query panels", intro + "".join(panels)))
        from eagle_cli.utils.io import atomic_write_text

        atomic_write_text(stage / "index.html", html.page(f"eagle report: {pred.name}", sections))
    return out / "index.html"
