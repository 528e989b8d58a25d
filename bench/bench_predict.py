"""Accuracy and speed of `eagle predict vq2d` on an `eagle synth` set (issue 5 item 11).

For EAGLE (default config), each ablation of the paper's tables (config flags), the backward/forward
scan, and the template baseline: tAP25, stAP25, recovery, success (eval.vq2d.evaluate_vq2d, official
semantics), processed frames per CPU-second and per wall second (single process), and per-stage CPU
ms per frame from the per-query records. The machine is shared, so CPU time is the speed to read.

Full: 14 clips x 3 query sets (>= 40 valid queries), 150-250 frames at 5 fps. Quick: 3 x 3, 60-90 frames
and only the main variants. Usage:
    python bench/bench_predict.py [--quick] [--keep DIR] [--variants eagle template ...]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from eval.iou import box_iou_xyxy  # noqa: E402  (the scorer's per-frame IoU; the repo root is on sys.path now)

BENCH = "predict"

# name -> config overrides (the paper's ablation switches)
VARIANTS: dict[str, list[str]] = {
    "eagle": [],
    "eagle_trained": ["fusion.checkpoint=default"],  # the shipped trained model, same backbone
    "eagle_forward_scan": ["schedule.scan=forward"],
    # the crop's features matched over each whole frame as the presence curve, the calibrated window rule
    "eagle_presence": ["fusion.presence=query_match", "postprocess.rule=presence"],
    # the same with the presence curve on the memories' own features (s4+s8), the split leaving out only the
    # frames near the crop and the calibration fitted to both on the dev sets: the presence rule before
    # `fusion.presence_taps` (default s8+s16) and `postprocess.presence_crop_split` (default occurrence)
    "presence_backbone_taps": ["fusion.presence=query_match", "postprocess.rule=presence",
                               "fusion.presence_taps=backbone", "postprocess.presence_crop_split=near",
                               "postprocess.presence_slope=6.3945", "postprocess.presence_offset=0.6232"],
    # the same with the early stop of the backward scan (schedule.early_stop)
    "eagle_presence_early": ["fusion.presence=query_match", "postprocess.rule=presence",
                             "schedule.early_stop=true"],
    # the GLM response normalised on the filter's tap maps instead of the features (glm.response_norm)
    "glm_taps": ["glm.response_norm=taps"],
    "eagle_presence_glm_taps": ["fusion.presence=query_match", "postprocess.rule=presence",
                                "glm.response_norm=taps"],
    # features kept exact (the default rounds them to float16 once: backbone.feature_dtype)
    "float32": ["backbone.feature_dtype=float32"],
    "eagle_presence_float32": ["fusion.presence=query_match", "postprocess.rule=presence",
                               "backbone.feature_dtype=float32"],
    "no_amm_memory": ["amm.enabled=false"],
    "no_glm_memory": ["glm.enabled=false"],
    "amm_query_fifo": ["amm.query_permanent=false"],
    "glm_query_fifo": ["glm.static_permanent=false"],
    "no_modulator_P": ["amm.use_modulator=false"],
    "no_reweighting_W": ["amm.use_reweighting=false"],
    "crop_ratio_1.0": ["amm.crop_area_ratios=[1.0]"],
    "crop_ratio_1.2": ["amm.crop_area_ratios=[1.44, 1.0]"],
    "crop_ratio_2.0": ["amm.crop_area_ratios=[4.0, 2.25, 1.44, 1.0]"],
    "s_conf_0.2": ["amm.admit_conf=0.2"],
    "s_conf_0.4": ["amm.admit_conf=0.4"],
    "s_conf_0.8": ["amm.admit_conf=0.8"],
    "single_candidate": ["fusion.candidates=1"],
    "no_verify_gate": ["amm.admit_verify=0"],
    "no_verification": ["fusion.score=s_conf"],  # no v at all: s_conf ranks, and the v gate is off
    # the weight-free model on the weight-free backbone
    "eagle_fhog": ["backbone.name=fhog", "glm.response_floor=0.4", "fusion.checkpoint=none"],
    "template_features": ["method=template", "template.features=backbone"],  # same features as EAGLE
    # the template on the features EAGLE's presence curve matches (fusion.presence_taps)
    "template_presence_taps": ["method=template", "template.features=backbone",
                               "backbone.mobilenet_taps=s8+s16"],
    "template": ["method=template"],  # pixel NCC
}
# the paper's ablations again on top of the shipped trained model (paired against `eagle_trained`); not in
# a default run, which they would double: name them with --variants
TRAINED_ABLATIONS = ("no_amm_memory", "no_glm_memory", "no_modulator_P", "no_reweighting_W", "crop_ratio_1.0",
                     "crop_ratio_1.2", "crop_ratio_2.0", "s_conf_0.2", "s_conf_0.4", "s_conf_0.8")
TRAINED_VARIANTS: dict[str, list[str]] = {
    f"trained_{v}": [*VARIANTS["eagle_trained"], *VARIANTS[v]] for v in TRAINED_ABLATIONS
}
ALL_VARIANTS = {**VARIANTS, **TRAINED_VARIANTS}
# variants that change only the temporal ranking or the post-processing of the base variant's per-frame
# detections (boxes, s_conf, v; the candidate each frame keeps and what the memories learn are the base
# run's, chosen by its default score), so they are scored from its records at no model run.
# name -> (base variant, per-frame score from a record, post-processing overrides)
POST_VARIANTS: dict[str, tuple[str, str, list[str]]] = {
    "score_s_conf": ("eagle", "s_conf", []),
    "score_verify": ("eagle", "verify", []),
    "no_crop_exclusion": ("eagle", "scores", ["postprocess.crop_exclusion=-1"]),
    "template_no_crop_exclusion": ("template", "scores", ["postprocess.crop_exclusion=-1"]),
    # the presence rule with the P(present) calibration fitted without the frames the frame truth marks
    # in_view (`scripts/fit_presence.py --leave-out-in-view` on the dev sets): measured, not shipped
    "presence_in_view_calibration": ("eagle_presence", "presence", [
        "fusion.presence=query_match", "postprocess.rule=presence", "postprocess.presence_slope=10.6803",
        "postprocess.presence_offset=2.1964"]),
    # the presence rule with the query's split leaving out only the frames near the crop, not its whole
    # occurrence, and the calibration fitted to that on the dev sets (postprocess.presence_crop_split)
    "presence_crop_near": ("eagle_presence", "presence", [
        "fusion.presence=query_match", "postprocess.rule=presence", "postprocess.presence_crop_split=near",
        "postprocess.presence_slope=7.316", "postprocess.presence_offset=1.369"]),
    # the presence rule ranking queries by the window's mean P alone (`postprocess.presence_score`)
    "presence_mean_p_score": ("eagle_presence", "presence", [
        "fusion.presence=query_match", "postprocess.rule=presence", "postprocess.presence_score=mean_p"]),
}
# post-processing variants paired against the run whose records they rescore
POST_PAIRED = ("presence_in_view_calibration", "presence_mean_p_score", "presence_crop_near")
# variants paired against another than EAGLE's default (what the one switch changes)
PAIRED_WITH = {"eagle_presence_early": "eagle_presence", "eagle_presence_glm_taps": "eagle_presence",
               "eagle_presence_float32": "eagle_presence", "presence_backbone_taps": "eagle_presence"}
QUICK_VARIANTS = ["eagle", "no_amm_memory", "no_glm_memory", "template_features", "template"]
METRICS = {"tAP_25": "", "stAP_25": "", "recovery": "%", "success": "%"}


# benchmark sets: name -> (clips, frames, seed) of `eagle synth`, or the spliced real plans
SETS = {
    "synth42": ("14", "150-250", "7"),  # the 42-query accuracy report
    "quick": ("3", "60-90", "7"),
    "ablation105": ("35", "100-150", "23"),  # >= 100 queries, for paired tests of the ablations
    "real_heldout": "heldout",  # 22 queries on DAVIS sequences no setting was tuned on
    "real_dev": "dev",  # the 7 default real plans (tuned on)
    "real_val": "val",  # 6 plans on 3 training sequences, for models trained without them
    "synth_dev": ("10", "100-150", "11"),  # 30 queries to choose settings on (the CI gate's seed)
    # the tracking sequences (eagle_cli/datasets/real_tracking.py): real leave-and-return and small objects
    "track_dev": "track:dev",  # 24 queries: ltmu_yamaha's first half, otb_lemming / coke / mountainbike
    "track_heldout": "track:heldout",  # 32 queries: ltmu_yamaha's second half, otb_human3 / crossing / deer
}


def make_dataset(root: Path, quick: bool, kind: str | None = None) -> Path:
    from eagle_cli.cli.main import run_cli

    kind = kind or ("quick" if quick else "synth42")
    ds = root / "synth"
    if isinstance(SETS[kind], str):
        import os

        from eagle_cli.datasets import build_spliced_dataset, build_tracking_dataset

        real = Path(os.environ.get("EAGLE_SHARED", HERE.parent.parent / "shared")) / "data" / "real"
        plan_set = SETS[kind]
        if plan_set.startswith("track:"):
            build_tracking_dataset(real, ds, seed=0, plan_set=plan_set.removeprefix("track:"))
        else:
            build_spliced_dataset(real, ds, seed=0, plan_set=plan_set)
    else:
        clips, frames, seed = SETS[kind]
        # --workers 1: in-process generation (a spawned pool hung here once under heavy machine load)
        synth = f"synth --out {ds} --clips {clips} --queries-per-clip 3 --frames {frames}"
        synth += " --resolution 640x360"
        rc = run_cli([*synth.split(), "--difficulty", "medium", "--seed", seed, "--workers", "1"])
        if rc != 0:
            raise RuntimeError("eagle synth failed")
    ann, cache = ds / "vq_val.json", ds / "cache"
    rc = run_cli(["preprocess", "--annotations", str(ann), "--clips", str(ds / "clips"), "--out", str(cache),
                  "--workers", "1", "--quiet"])
    if rc != 0:
        raise RuntimeError("eagle preprocess failed")
    return ds


def stage_ms_per_frame(out: Path) -> dict[str, float]:
    """Sum of each timing stage over the per-query records / processed frames, in ms."""
    totals: dict[str, float] = defaultdict(float)
    frames = 0
    for f in sorted(Path(f"{out}.queries").glob("*/*.json")):
        rec = json.loads(f.read_text())
        frames += len(rec["frames"])
        for k, v in rec.get("timings", {}).items():
            if k not in ("frames", "updates", "reverts"):  # counters, not seconds
                totals[k] += float(v)
    return {k: 1e3 * v / max(frames, 1) for k, v in totals.items()}


def gt_frame_boxes(ann: Path, out: Path) -> Iterator[tuple[str, list[float] | None, list[float]]]:
    """Per GT response-track frame in a query's search window: (QuerySpec.key, the per-frame box in the
    records of `out` (xyxy, or None), the GT box (xyxy))."""
    from eagle_cli.vq2d.queries import iter_query_specs
    from eagle_cli.vq2d.records import record_path

    annotations = json.loads(ann.read_text())
    paths = {spec.key: record_path(out, spec) for spec in iter_query_specs(annotations)}
    for video in annotations["videos"]:
        for clip in video["clips"]:
            for ai, a in enumerate(clip["annotations"]):
                for qid, qs in a["query_sets"].items():
                    key = f"{clip['clip_uid']}/{ai}_{qid}"
                    if key not in paths:
                        continue
                    rec = json.loads(paths[key].read_text())
                    boxes = dict(zip(rec["frames"], rec["boxes"], strict=True))
                    for r in qs["response_track"]:
                        if r["frame_number"] in boxes:  # else at or after the query frame: never searched
                            gt = [r["x"], r["y"], r["x"] + r["width"], r["y"] + r["height"]]
                            yield key, boxes[r["frame_number"]], gt


def query_frame_hits(ann: Path, out: Path, threshold: float = 0.5) -> dict[str, tuple[int, int]]:
    """Per query (QuerySpec.key) with GT frames in its search window: (GT response-track frames in its
    search window whose per-frame box in the records of `out` has IoU >= threshold with the GT box, GT
    frames in its search window)."""
    counts: dict[str, tuple[int, int]] = {}
    for key, box, gt in gt_frame_boxes(ann, out):
        hits, total = counts.get(key, (0, 0))
        counts[key] = (hits + (box is not None and box_iou_xyxy(box, gt) >= threshold), total + 1)
    return counts


# what a GT frame's per-frame box is: IoU >= 0.5 (hit), contains >= 80 % of the GT box but is larger (big),
# lies >= 80 % inside it but is smaller (small), overlaps otherwise (shifted), misses it (away), or is absent
OUTCOMES = ("hit", "big", "small", "shifted", "away", "none")


def frame_outcome(box: list[float] | None, gt: list[float]) -> str:
    """One GT frame's per-frame box (xyxy or None) against its GT box (xyxy) -> an OUTCOMES name."""
    if box is None or any(v is None for v in box):
        return "none"
    ga = (gt[2] - gt[0]) * (gt[3] - gt[1])
    pa = max(0.0, box[2] - box[0]) * max(0.0, box[3] - box[1])
    iw = max(0.0, min(box[2], gt[2]) - max(box[0], gt[0]))
    ih = max(0.0, min(box[3], gt[3]) - max(box[1], gt[1]))
    inter = iw * ih
    if box_iou_xyxy(box, gt) >= 0.5:
        return "hit"
    if inter == 0:
        return "away"
    if inter >= 0.8 * ga and pa > ga:
        return "big"
    if inter >= 0.8 * pa and pa < ga:
        return "small"
    return "shifted"


def frame_outcomes(ann: Path, out: Path) -> dict[str, float]:
    """Share (%) of each outcome over the GT frames in the queries' search windows (pooled)."""
    counts = dict.fromkeys(OUTCOMES, 0)
    for _, box, gt in gt_frame_boxes(ann, out):
        counts[frame_outcome(box, gt)] += 1
    n = max(1, sum(counts.values()))
    return {k: 100.0 * v / n for k, v in counts.items()}


def frame_hit_rate(ann: Path, out: Path, threshold: float = 0.5) -> float:
    """Fraction of ground-truth response-track frames (pooled over queries) whose per-frame box in
    the records of `out` has IoU >= threshold with the GT box: how well the model localises the object
    in the frames that show it, before the temporal post-processing picks a window."""
    counts = query_frame_hits(ann, out, threshold).values()
    hits, total = sum(h for h, _ in counts), sum(t for _, t in counts)
    return hits / total if total else float("nan")


def query_hit_rates(ann: Path, out: Path, threshold: float = 0.5) -> dict[str, float]:
    """Per query with GT frames in its search window: its share of hit frames (the per-query form of
    `frame_hit_rate`, for paired tests)."""
    return {k: h / t for k, (h, t) in query_frame_hits(ann, out, threshold).items() if t}


BOX_SHARES = ("centre_in_box", "iou50", "iou50_given_centre")
AREA_QUARTILES = ("area_ratio_q1", "area_ratio_median", "area_ratio_q3")


def diagnostic_values(summary: dict) -> dict[str, tuple[float, str]]:
    """eval.diagnostics.summarize_diagnoses -> metric suffix -> (value, unit): shares in %, AUCs and area
    ratios as they are, counts of queries and frames."""
    from eval.diagnostics import CAUSE_SLUGS, SIZE_BINS

    w, n = summary["window"], max(1, summary["queries"])
    values = {
        "presence_auc": (summary["presence"]["auc"], "AUC"),  # mean over queries: the primary number
        "presence_auc_pooled": (summary["presence"]["auc_pooled"], "AUC"),
        "presence_auc_queries": (summary["presence"]["queries"], "queries"),
        "window_precision": (100 * w["precision"], "%"),
        "window_recall": (100 * w["recall"], "%"),
        "window_precision_pooled": (100 * w["precision_pooled"], "%"),
        "window_recall_pooled": (100 * w["recall_pooled"], "%"),
        "window_empty": (w["empty_windows"], "queries"),
    }
    for part in ("all", *SIZE_BINS):
        f = summary["frames"][part]
        pre = "frames" if part == "all" else f"frames.{part}"
        values[f"{pre}.gt_frames"] = (f["frames"], "frames")
        values.update({f"{pre}.{k}": (100 * f[k], "%") for k in BOX_SHARES})
        values.update({f"{pre}.{k}": (f[k], "ratio") for k in AREA_QUARTILES})
    for cause, slug in CAUSE_SLUGS.items():
        values[f"cause.{slug}"] = (100 * summary["causes"][cause] / n, "%")
    iv = summary.get("in_view")
    if iv is not None:  # frame truth marks absent frames that show part of the target (ltmu_yamaha)
        values["in_view.presence_auc"] = (iv["auc"], "AUC")
        values["in_view.frames_left_out"] = (iv["frames_left_out"], "frames")
        for k in ("window_other", "window_in_view", "window_absent"):
            values[f"in_view.{k}"] = (100 * iv[k], "%")
        for cause, slug in CAUSE_SLUGS.items():
            values[f"in_view.cause.{slug}"] = (100 * iv["causes"][cause] / max(1, iv["queries"]), "%")
    return values


def frame_truth_rows(ann: Path, out: Path, truth: Path, name: str, base: dict,
                     tracks: dict | None = None) -> list[dict]:
    """Rows of the diagnostics against frame truth (eval/diagnostics.py) of the records of `out`: presence
    AUC, window precision / recall, the per-GT-frame boxes overall and by object size, the failure
    causes; `truth` is the dataset's frame_truth.json; `tracks` (QuerySpec.key -> response track) in
    place of the records' windows (a post-processing variant)."""
    from data_schemas.frame_truth import read_frame_truth
    from eagle_cli.vq2d.diagnose import diagnose_run
    from eval.diagnostics import summarize_diagnoses

    queries = read_frame_truth(truth)["queries"]
    diags = diagnose_run(json.loads(ann.read_text()), out, queries, str(truth), tracks)
    values = diagnostic_values(summarize_diagnoses(list(diags.values())))
    return [{**base, "metric": f"{name}.{k}", "value": float(v), "unit": u} for k, (v, u) in values.items()]


def _paired(gt: dict, base: Path, other: Path, name: str, base_name: str
            ) -> tuple[dict, dict[str, tuple[float, str]]]:
    """What every paired comparison of `other` against `base` reports: (compare_vq2d's result, the sign
    test on success and the stAP25 / tAP25 differences with their paired bootstrap 95 % intervals)."""
    from eval.stats import compare_vq2d
    from eval.vq2d import evaluate_vq2d

    ra = evaluate_vq2d(gt, json.loads(base.read_text()))
    rb = evaluate_vq2d(gt, json.loads(other.read_text()))
    cmp = compare_vq2d(ra, rb, n_boot=1000, seed=0, a_name=base_name, b_name=name)
    succ = cmp["metrics"]["success"]["sign_test"]
    values = {"success_better": (succ["better"], "queries"), "success_worse": (succ["worse"], "queries"),
              "success_sign_p": (succ["p"], "p")}
    for key, label in (("stAP_25", "stap25"), ("tAP_25", "tap25")):
        mt = cmp["metrics"][key]
        values[f"{label}_diff"] = (mt["diff"], "")
        if mt["ci95"] is not None:  # paired bootstrap over queries, 1000 resamples
            values[f"{label}_ci_lo"], values[f"{label}_ci_hi"] = (mt["ci95"][0], ""), (mt["ci95"][1], "")
    return cmp, values


def _paired_row_dicts(cmp: dict, values: dict[str, tuple[float, str]], name: str, base_name: str
                      ) -> list[dict]:
    row = {"bench": BENCH, "variant": name, "versus": base_name, "queries": cmp["num_queries"]}
    return [{**row, "metric": f"{name}.vs_{base_name}.{k}", "value": float(v), "unit": u}
            for k, (v, u) in values.items()]


def paired_rows(ann: Path, base: Path, other: Path, name: str, base_name: str = "eagle") -> list[dict]:
    """Paired tests of `other` against `base` over queries: the sign test on success (stIoU >= 0.05) and
    Wilcoxon on stIoU (eval.stats, as `eagle compare`), Wilcoxon on the per-query GT-frame hit rate (from
    both runs' records), the queries whose window and boxes stayed, and the stAP25 / tAP25 differences with
    their paired bootstrap 95 % intervals."""
    import numpy as np
    from bench_float16 import compare_predictions

    from eval.stats import wilcoxon_p

    cmp, values = _paired(json.loads(ann.read_text()), base, other, name, base_name)
    ha, hb = query_hit_rates(ann, base), query_hit_rates(ann, other)
    dh = np.array([hb[k] - ha[k] for k in sorted(set(ha) & set(hb))])
    same = compare_predictions(base, other)  # queries whose window (and boxes) the switch left as they were
    values |= {
        "stiou_wilcoxon_p": (cmp["metrics"]["stAP"]["wilcoxon_p"], "p"),
        "hits_diff": (100 * float(dh.mean()) if dh.size else 0.0, "pts"),
        "hits_wilcoxon_p": (wilcoxon_p(dh), "p"),
        "same_window": (same["same_window"], "queries"),
        "same_boxes": (same["same_boxes"], "queries"),
    }
    return _paired_row_dicts(cmp, values, name, base_name)


def rescored_paired_rows(gt: dict, base: Path, other: Path, name: str, base_name: str) -> list[dict]:
    """A post-processing variant (`other`, challenge predictions rescored from the records of `base`, so
    without records of its own) against `base`: the rows of `_paired` and the queries whose window stayed."""
    from bench_float16 import compare_predictions

    cmp, values = _paired(gt, base, other, name, base_name)
    values["same_window"] = (compare_predictions(base, other)["same_window"], "queries")
    return _paired_row_dicts(cmp, values, name, base_name)


# the EAGLE variants paired against the template on the same features (what EAGLE adds to it)
VERSUS_TEMPLATE = ("eagle", "eagle_presence", "eagle_trained")


# and the presence rule against the template on its presence curve's features
VERSUS_PRESENCE_TEMPLATE = ("eagle_presence",)


def versus_template_rows(ann: Path, pred_dir: Path, names: list[str]) -> list[dict]:
    """paired_rows of each run VERSUS_TEMPLATE variant against `template_features`, and of each run
    VERSUS_PRESENCE_TEMPLATE variant against `template_presence_taps`, when both ran."""
    rows = []
    pairs = (("template_features", VERSUS_TEMPLATE), ("template_presence_taps", VERSUS_PRESENCE_TEMPLATE))
    for base_name, of in pairs:
        base = pred_dir / f"{base_name}.json"
        if base_name not in names or not base.is_file():
            continue
        rows += [row for name in names if name in of and (pred_dir / f"{name}.json").is_file()
                 for row in paired_rows(ann, base, pred_dir / f"{name}.json", name, base_name)]
    return rows


def rescore_records(ann: Path, cache: Path, out: Path, score_key: str, overrides: list[str]
                    ) -> tuple[dict, dict]:
    """(challenge predictions, QuerySpec.key -> response track) from the per-query records of `out`,
    ranking `score_key` with the default post-processing changed by `overrides` (the response_track step
    of eagle_cli/vq2d/postprocess.py)."""
    import numpy as np

    from eagle_cli.config import EagleConfig
    from eagle_cli.preprocess.cache import ClipCache
    from eagle_cli.vq2d.challenge import build_predictions
    from eagle_cli.vq2d.postprocess import response_track
    from eagle_cli.vq2d.queries import iter_query_specs
    from eagle_cli.vq2d.records import record_path

    cfg = EagleConfig().with_overrides(overrides)
    annotations = json.loads(ann.read_text())
    sizes: dict[str, tuple[int, int]] = {}
    tracks = {}
    for spec in iter_query_specs(annotations):
        rec = json.loads(record_path(out, spec).read_text())
        frames = np.asarray(rec["frames"], dtype=np.int64)
        scores = np.asarray([np.nan if v is None else v for v in rec[score_key]], dtype=np.float64)
        boxes = np.asarray([[np.nan] * 4 if b is None else b for b in rec["boxes"]], dtype=np.float64)
        if spec.clip_uid not in sizes:
            with ClipCache.open(cache, spec.clip_uid) as c:
                sizes[spec.clip_uid] = (c.letterbox.src_w, c.letterbox.src_h)
        w, h = sizes[spec.clip_uid]
        tracks[spec.key] = response_track(frames, scores, boxes, cfg.postprocess, spec, w, h)[0]
    return build_predictions(annotations, tracks), tracks


def backbone_rows(quick: bool) -> list[dict]:
    """CPU ms per 448x448 frame of each shipped backbone (fhog; mobilenetv2 at each tap), one torch
    thread, batches of 1 and 8."""
    import time

    import cv2
    import numpy as np
    import torch

    from eagle_cli.config import BackboneConfig
    from eagle_cli.model.backbones import build_backbone

    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    base = cv2.resize(rng.uniform(0, 1, (28, 28, 3)).astype(np.float32), (448, 448))
    img = np.clip(base + rng.normal(0, 0.05, base.shape), 0, 1).astype(np.float32)
    rows = []
    reps = 5 if quick else 20
    backbones = {"fhog": BackboneConfig(name="fhog")}
    for taps in ("s8", "s16", "s8+s16", "s4+s8"):
        backbones[f"mobilenetv2_{taps}"] = BackboneConfig(name="mobilenetv2", mobilenet_taps=taps)
    for name, bcfg in backbones.items():
        bb = build_backbone(bcfg)
        for b in (1, 8):
            x = torch.from_numpy(np.repeat(img[None], b, 0)).permute(0, 3, 1, 2).contiguous()
            w0 = time.process_time()
            while time.process_time() - w0 < 1.0:  # short warm-ups left the first timed loop ~50% slow
                bb(x)
            t0 = time.process_time()
            for _ in range(reps):
                bb(x)
            ms = 1e3 * (time.process_time() - t0) / (reps * b)
            metric = f"{name}.cpu_ms_per_frame.batch{b}"
            rows.append({"bench": BENCH, "metric": metric, "value": ms, "unit": "ms"})
    return rows


def run(
    quick: bool,
    keep: str | None = None,
    variants: list[str] | None = None,
    workers: int = 1,
    dataset: str | None = None,
    resume: bool = False,
) -> list[dict]:
    """Rows for every variant; `resume`: a variant whose finished PRED.json in `keep` was made with the
    same config hash is scored from its files, not rerun (its CPU speed then comes from the records'
    timings, and it has no wall-clock row)."""
    from eagle_cli.config import EagleConfig
    from eagle_cli.vq2d.queries import iter_query_specs
    from eagle_cli.vq2d.records import config_hash
    from eagle_cli.vq2d.run import predict_vq2d
    from eval.vq2d import evaluate_vq2d

    tmp = Path(keep) if keep else Path(tempfile.mkdtemp(prefix="bench_predict_"))
    tmp.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = backbone_rows(quick)
    try:
        ds = tmp / "synth" if (tmp / "synth" / "cache").is_dir() else make_dataset(tmp, quick, dataset)
        gt = json.loads((ds / "vq_val.json").read_text())
        default = QUICK_VARIANTS if quick else list(VARIANTS)
        names = [v for v in variants if v in ALL_VARIANTS] if variants else default
        for name in names:
            cfg = EagleConfig().with_overrides([*ALL_VARIANTS[name], f"runner.workers={workers}"])
            out = tmp / "pred" / f"{name}.json"
            saved = Path(f"{out}.config.json")
            done = resume and out.is_file() and saved.is_file() and (
                json.loads(saved.read_text()).get("config_hash") == config_hash(cfg)
            )
            s = None
            if not done:
                s = predict_vq2d(
                    ds / "vq_val.json", ds / "cache", out, cfg, overwrite=True, show_progress=False
                )
            m = evaluate_vq2d(gt, json.loads(out.read_text())).metrics
            stages = stage_ms_per_frame(out)
            n_q = s.num_queries if s else len(list(iter_query_specs(gt)))
            base = {"bench": BENCH, "variant": name, "queries": n_q}
            for k, unit in METRICS.items():
                rows.append({**base, "metric": f"{name}.{k}", "value": float(m[k]), "unit": unit})
            records = Path(f"{out}.queries").glob("*/*.json")
            scanned = float(sum(len(json.loads(f.read_text())["frames"]) for f in records))
            rows.append({**base, "metric": f"{name}.frames_scanned", "value": scanned, "unit": "frames"})
            per_cpu = s.frames_per_cpu_second if s else 1e3 / max(stages.get("total_cpu", 0.0), 1e-9)
            rows.append({**base, "metric": f"{name}.frames_per_cpu_s", "value": per_cpu, "unit": "frames/s"})
            if s is not None:
                wall = s.frames_per_second
                metric = f"{name}.frames_per_wall_s"
                rows.append({**base, "metric": metric, "value": wall, "unit": "frames/s"})
            hit = frame_hit_rate(ds / "vq_val.json", out)
            rows.append({**base, "metric": f"{name}.gt_frame_hit50", "value": 100 * hit, "unit": "%"})
            for k, v in frame_outcomes(ds / "vq_val.json", out).items():
                rows.append({**base, "metric": f"{name}.frames.{k}", "value": v, "unit": "%"})
            truth = ds / "frame_truth.json"  # real sets: the target's presence in every frame
            if truth.is_file():
                rows += frame_truth_rows(ds / "vq_val.json", out, truth, name, base)
            for stage, ms in sorted(stages.items()):
                rows.append({**base, "metric": f"{name}.ms_per_frame.{stage}", "value": ms, "unit": "ms"})
            ref_name = PAIRED_WITH.get(name, "eagle_trained" if name in TRAINED_VARIANTS else "eagle")
            ref = tmp / "pred" / f"{ref_name}.json"
            if name != ref_name and ref.is_file():
                rows += paired_rows(ds / "vq_val.json", ref, out, name, ref_name)
        rows += versus_template_rows(ds / "vq_val.json", tmp / "pred", names)
        for name, (base_name, key, overrides) in POST_VARIANTS.items():
            out = tmp / "pred" / f"{base_name}.json"
            if variants is not None and name not in variants and base_name not in variants:
                continue
            if not out.is_file():
                continue
            pred, tracks = rescore_records(ds / "vq_val.json", ds / "cache", out, key, overrides)
            m = evaluate_vq2d(gt, pred).metrics
            base = {"bench": BENCH, "variant": name, "queries": len(list(iter_query_specs(gt))),
                    "from_records_of": base_name}
            for k, unit in METRICS.items():
                rows.append({**base, "metric": f"{name}.{k}", "value": float(m[k]), "unit": unit})
            truth = ds / "frame_truth.json"
            if truth.is_file():
                rows += frame_truth_rows(ds / "vq_val.json", out, truth, name, base, tracks)
            if name in POST_PAIRED:
                rescored = tmp / "pred" / f"{name}.rescored.json"
                rescored.write_text(json.dumps(pred))
                rows += rescored_paired_rows(gt, out, rescored, name, base_name)
    finally:
        if not keep:
            shutil.rmtree(tmp, ignore_errors=True)
    return rows


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--keep", default=None, help="work folder to keep (and reuse its synth set)")
    ap.add_argument(
        "--variants", nargs="*", default=None, choices=[*ALL_VARIANTS, *POST_VARIANTS], help="subset to run"
    )
    ap.add_argument("--workers", type=int, default=1, help="query processes per variant")
    ap.add_argument("--dataset", choices=list(SETS), default=None, help="set to build (default synth42)")
    ap.add_argument("--json", default=None, help="also write the rows to this file")
    ap.add_argument("--resume", action="store_true", help="score finished variants in --keep, do not rerun")
    args = ap.parse_args()
    rows = run(args.quick, args.keep, args.variants, args.workers, args.dataset, args.resume)
    for r in rows:
        print(f"{r['metric']:<48s} {r['value']:>10.3f} {r['unit']}")
    if args.json:
        from eagle_cli.utils.io import atomic_write_json

        atomic_write_json(Path(args.json), {"bench": BENCH, "dataset": args.dataset, "rows": rows}, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
