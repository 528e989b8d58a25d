"""Pictures of 2D predictions: per-query score curves and response-track overlays (PNG).

Reads the per-query records that `eagle predict vq2d` writes (PRED.json.queries/) and, when given,
the GT annotations and the frame cache. Boxes in records and annotations are original pixels;
overlays are drawn on the cached letterboxed frames after mapping boxes with the letterbox.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from eagle_cli.geometry.letterbox import boxes_original_to_letterbox, boxes_xywh_to_xyxy
from eagle_cli.preprocess.cache import ClipCache
from eagle_cli.utils.io import atomic_path, read_json
from eagle_cli.vq2d.queries import crop_frame_of, iter_query_specs
from eagle_cli.vq2d.records import queries_dir
from eval.iou import box_iou_xyxy


def gt_interval(qs: dict[str, Any]) -> tuple[int, int] | None:
    """Inclusive (start, end) frame numbers of a GT response track, None without one."""
    rt = qs.get("response_track") or []
    if not rt:
        return None
    f = [int(b["frame_number"]) for b in rt]
    return min(f), max(f)


SCORE_LABELS = {"geometric": "sqrt(s_conf x v)", "verify": "v (verification)", "s_conf": "s_conf"}


def score_label(run_config: dict[str, Any] | None, method: str) -> str:
    """What a record's per-frame `scores` are, from the run's saved config (fusion.score)."""
    if method == "template":
        return "template match"
    kind = ((run_config or {}).get("fusion") or {}).get("score")
    return SCORE_LABELS.get(kind, "score") if kind else "score"


def no_detection_reason(record: dict[str, Any]) -> str | None:
    """Why a query's predicted track is empty (None when it is not)."""
    if record["response_track"]["bboxes"]:
        return None
    fallback = (record.get("postprocess") or {}).get("fallback")
    if fallback == "no_frames" or not record["frames"]:
        return "no detection: no frame before the query frame to search"
    if fallback == "no_signal":
        boxes = record.get("boxes") or []
        if boxes and all(b is None for b in boxes):
            return "no detection: no frame produced a box (the response never reached fusion.min_peak)"
        return "no detection: every per-frame score is 0"
    return "no detection: the frames around the chosen peak have no box"


def presence_series(record: dict[str, Any], postprocess: Any, crop_frame: int | None
                    ) -> dict[str, Any] | None:
    """What the presence window rule read, for a record of a `postprocess.rule = presence` run (else None):
    "curve" (n,) the record's presence curve, "smoothed" (n,) its median filter and "p" (n,) the calibrated
    P(present) (vq2d/postprocess.py; NaN from the query frame on), "threshold" and "extend" the levels of
    P that start and extend an occurrence."""
    from eagle_cli.vq2d.postprocess import presence_probability, smooth_before_query

    if postprocess is None or postprocess.rule != "presence" or record.get("presence") is None:
        return None
    curve = np.asarray([np.nan if v is None else v for v in record["presence"]], dtype=np.float64)
    frames, n, s, smoothed, _ = smooth_before_query(np.asarray(record["frames"]), np.nan_to_num(curve),
                                                    postprocess, int(record["query_frame"]))
    p = np.full(frames.shape, np.nan)
    if n:
        p[:n] = presence_probability(s, frames[:n], postprocess, crop_frame)[0]
    return {"curve": curve, "smoothed": smoothed, "p": p, "threshold": float(postprocess.presence_threshold),
            "extend": float(min(postprocess.presence_extend, postprocess.presence_threshold))}


def present_runs(present: Any, last: int) -> list[tuple[int, int]]:
    """Inclusive (start, end) runs of frames 0..last where `present` (one 0/1 per clip frame) is set."""
    m = np.asarray(present, dtype=bool)[: max(0, last + 1)]
    edges = np.diff(np.r_[0, m.astype(np.int8), 0])
    return [(int(a), int(b) - 1) for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1),
                                                  strict=True)]


def plot_score_curve(record: dict[str, Any], gt: tuple[int, int] | None, peak_ratio: float,
                     window_ratio: float, out: Path, peaks: dict[str, Any] | None = None,
                     label: str = "score", present: Any = None, in_view: Any = None,
                     presence: dict[str, Any] | None = None) -> None:
    """Raw and smoothed per-frame scores, the post-processing thresholds, predicted and GT intervals;
    `label` names the scores (SCORE_LABELS); a query without a detection says why on the plot.

    peaks: the post-processing info of `select_response_window` (peaks, surviving_peaks, peak_idx,
    peak_reference; indexes into record["frames"]) to mark the local maxima and the chosen peak.
    present: frame truth, one 0/1 per clip frame; its present frames up to the query frame (every
    occurrence of the target) are shaded; in_view (same form): the frames annotated absent that show part
    of the target, shaded apart. presence (`presence_series`, a presence-rule run): the presence curve, its
    median filter and P(present) with the rule's two levels take the place of the score, the peaks and the
    ratio thresholds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frames = np.asarray(record["frames"], float)
    fig, ax = plt.subplots(figsize=(8, 2.6), dpi=100)
    if present is not None:
        for k, (a, b) in enumerate(present_runs(present, int(record["query_frame"]))):
            ax.axvspan(a - 0.5, b + 0.5, color="gold", alpha=0.3, lw=0,
                       label="target present (frame truth)" if k == 0 else None)
    if in_view is not None:
        for k, (a, b) in enumerate(present_runs(in_view, int(record["query_frame"]))):
            ax.axvspan(a - 0.5, b + 0.5, color="plum", alpha=0.4, lw=0,
                       label="annotated absent, partly in view" if k == 0 else None)
    if gt is not None:
        ax.axvspan(gt[0] - 0.5, gt[1] + 0.5, color="tab:green", alpha=0.25, label="GT response track")
    track = record["response_track"]["bboxes"]
    if track:
        ax.axvspan(track[0]["fno"] - 0.5, track[-1]["fno"] + 0.5, color="tab:red", alpha=0.18,
                   label="predicted track")
    if len(frames) and presence is not None:
        ax.plot(frames, presence["curve"], color="0.6", lw=0.8, label="presence curve")
        ax.plot(frames, presence["smoothed"], color="tab:blue", lw=1.4, label="median filtered")
        ax.plot(frames, presence["p"], color="tab:green", ls="--", lw=1.2, label="P(present)")
        ax.axhline(presence["threshold"], color="tab:purple", ls="--", lw=0.8,
                   label=f"P {presence['threshold']:g}: starts an occurrence")
        ax.axhline(presence["extend"], color="tab:orange", ls=":", lw=0.8,
                   label=f"P {presence['extend']:g}: extends one")
    elif len(frames):
        ax.plot(frames, record["scores"], color="0.6", lw=0.8, label=f"score: {label}")
        ax.plot(frames, record["smoothed"], color="tab:blue", lw=1.4, label="median filtered")
        top = float(np.nanmax(np.asarray(record["smoothed"], float))) if len(record["smoothed"]) else 0.0
        if peaks is not None and peaks.get("peak_reference") is not None:
            top = float(peaks["peak_reference"])  # the max the rule used (crop frames excluded)
        sm = np.asarray(record["smoothed"], float)
        for key, style in (("peaks", dict(marker="o", s=14, c="0.4", label="local maxima")),
                           ("surviving_peaks", dict(marker="o", s=22, c="tab:orange",
                                                    label="surviving peaks"))):
            idx = np.asarray((peaks or {}).get(key) or [], dtype=np.int64)
            if idx.size:
                ax.scatter(frames[idx], sm[idx], zorder=4, **style)
        if peaks is not None and peaks.get("peak_idx") is not None:
            i = int(peaks["peak_idx"])
            ax.scatter([frames[i]], [sm[i]], marker="*", s=90, c="tab:red", zorder=5, label="chosen peak")
        ax.axhline(peak_ratio * top, color="tab:purple", ls="--", lw=0.8, label=f"{peak_ratio} x max")
        peak = record["response_track"]["score"]
        ax.axhline(window_ratio * peak, color="tab:orange", ls=":", lw=0.8, label=f"{window_ratio} x peak")
    ax.axvline(record["query_frame"], color="k", lw=1.0, label="query frame")
    reason = no_detection_reason(record)
    if reason:
        ax.text(0.99, 0.5, reason, transform=ax.transAxes, ha="right", va="center", fontsize=8,
                color="tab:red", bbox=dict(boxstyle="round", fc="white", ec="tab:red"))
    ax.set_xlabel("clip frame (5 fps)")
    ax.set_ylabel("score")
    ax.set_ylim(-0.02, 1.05)
    ax.set_title(f"{record['clip_uid'][:8]} ann {record['annotation_index']} q{record['qset_id']}"
                 f" ({record['method']}), query score {record['response_track']['score']:.3f}", fontsize=9)
    ax.legend(fontsize=6, ncol=4, loc="upper left")
    fig.tight_layout()
    with atomic_path(out, suffix=".png") as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)


GT_BGR, PRED_BGR = (60, 200, 60), (40, 40, 230)
TILE = 200


def _zoom_window(boxes: list[np.ndarray], w: int, h: int, grow: float = 3.5, min_side: float = 56.0) -> tuple:
    """A square window (x0, y0, side) around the union of `boxes` (image pixels), grown `grow` x, kept
    inside the w x h image."""
    b = np.stack(boxes)
    x1, y1, x2, y2 = b[:, 0].min(), b[:, 1].min(), b[:, 2].max(), b[:, 3].max()
    side = min(float(min(w, h)), max(min_side, grow * max(x2 - x1, y2 - y1)))
    cx, cy = (x1 + x2) / 2, (y1 + y2) / 2
    x0 = float(np.clip(cx - side / 2, 0, w - side))
    y0 = float(np.clip(cy - side / 2, 0, h - side))
    return x0, y0, side


def _label(img: np.ndarray, text: str, y: int, colour: tuple = (255, 255, 255)) -> None:
    (tw, th), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.45, 1)
    cv2.rectangle(img, (0, y - th - 5), (tw + 8, y + 4), (0, 0, 0), -1)
    cv2.putText(img, text, (4, y), cv2.FONT_HERSHEY_SIMPLEX, 0.45, colour, 1, cv2.LINE_AA)


def track_overlay(record: dict[str, Any], gt_boxes: dict[int, np.ndarray], cache: Any, out: Path,
                  max_tiles: int = 6) -> None:
    """A strip of frames spanning the GT and predicted tracks: the visual crop first, then each frame cut
    to the image (no letterbox bars) and zoomed around its GT (green) and predicted (red) boxes, with the
    frame number (and the IoU where both exist) and a legend bar on top."""
    pred = {int(b["fno"]): np.array([b["x1"], b["y1"], b["x2"], b["y2"]], float)
            for b in record["response_track"]["bboxes"]}
    frames = sorted(set(pred) | set(gt_boxes))
    frames = [f for f in frames if 0 <= f < cache.num_frames]
    if not frames:
        return
    lb = cache.letterbox
    pick = sorted(set(_spread([f for f in frames if f in gt_boxes], max_tiles // 2)
                      + _spread([f for f in frames if f in pred], max_tiles - max_tiles // 2)))
    if len(pick) < min(max_tiles, len(frames)):  # one track is short: fill from both
        pick = sorted(set(pick) | set(_spread(frames, max_tiles - len(pick))))[:max_tiles]
    tiles = [_crop_tile(record, cache)]
    for f in dict.fromkeys(pick):
        img = cv2.cvtColor(cache.frame(f), cv2.COLOR_RGB2BGR)[lb.pad_y:lb.pad_y + lb.new_h,
                                                              lb.pad_x:lb.pad_x + lb.new_w]
        shown = {name: boxes_original_to_letterbox(boxes[f], lb) - [lb.pad_x, lb.pad_y, lb.pad_x, lb.pad_y]
                 for name, boxes in (("gt", gt_boxes), ("pred", pred)) if f in boxes}
        x0, y0, side = _zoom_window(list(shown.values()), lb.new_w, lb.new_h)
        zoom = TILE / side
        x, y, s_ = int(round(x0)), int(round(y0)), int(round(side))
        tile = cv2.resize(img[y:y + s_, x:x + s_], (TILE, TILE), interpolation=cv2.INTER_LINEAR)
        for name, colour in (("gt", GT_BGR), ("pred", PRED_BGR)):
            if name in shown:
                bx = ((shown[name] - [x, y, x, y]) * zoom).round().astype(int)
                cv2.rectangle(tile, (bx[0], bx[1]), (bx[2], bx[3]), colour, 2)
        text = f"frame {f}"
        if "gt" in shown and "pred" in shown:
            text += f"  IoU {box_iou_xyxy(gt_boxes[f], pred[f]):.2f}"
        _label(tile, text, TILE - 6)
        tiles.append(tile)
    strip = np.concatenate(tiles, axis=1)
    strip = np.concatenate([_legend_bar(record, strip.shape[1]), strip], axis=0)
    ok, buf = cv2.imencode(".png", strip)
    with atomic_path(out, suffix=".png") as tmp:
        tmp.write_bytes(buf.tobytes())


def _spread(frames: list[int], n: int) -> list[int]:
    """n frames spread evenly over `frames` (first and last included)."""
    if not frames or n <= 0:
        return []
    return [frames[int(round(i))] for i in np.linspace(0, len(frames) - 1, min(n, len(frames)))]


def _crop_tile(record: dict[str, Any], cache: Any) -> np.ndarray:
    """The query's visual crop, fitted into a TILE x TILE tile (grey when the cache has none)."""
    tile = np.full((TILE, TILE, 3), 60, np.uint8)
    try:
        crop, _ = cache.visual_crop(record["annotation_index"], record["qset_id"])
    except Exception:  # noqa: BLE001 - a picture without the crop is still useful
        _label(tile, "no visual crop", TILE // 2)
        return tile
    h, w = crop.shape[:2]
    scale = (TILE - 28) / max(h, w)
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    small = cv2.resize(cv2.cvtColor(crop, cv2.COLOR_RGB2BGR), size, interpolation=cv2.INTER_AREA)
    y0, x0 = (TILE - 22 - small.shape[0]) // 2 + 20, (TILE - small.shape[1]) // 2
    tile[y0:y0 + small.shape[0], x0:x0 + small.shape[1]] = small
    _label(tile, "visual crop", 16)
    return tile


def _legend_bar(record: dict[str, Any], width: int) -> np.ndarray:
    bar = np.full((26, width, 3), 245, np.uint8)
    x = 8
    for text, colour in (("ground truth", GT_BGR), ("prediction", PRED_BGR)):
        cv2.rectangle(bar, (x, 7), (x + 22, 19), colour, 2)
        cv2.putText(bar, text, (x + 28, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (30, 30, 30), 1, cv2.LINE_AA)
        x += 40 + cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.45, 1)[0][0]
    title = (f"query {record['clip_uid'][:8]} ann {record['annotation_index']} q{record['qset_id']}, "
             f"query frame {record['query_frame']}; tiles zoomed around the boxes")
    cv2.putText(bar, title, (x + 10, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (30, 30, 30), 1, cv2.LINE_AA)
    return bar


def plot_predictions(annotations_path: Path, pred_path: Path, out_dir: Path, cache_dir: Path | None = None,
                     peak_ratio: float = 0.8, window_ratio: float = 0.7, limit: int | None = None) -> int:
    """Write <out_dir>/<clip>_<ann>_<q>_scores.png (and _track.png with a cache) per query; returns count."""

    ann = read_json(annotations_path)
    qdir = queries_dir(pred_path)
    saved = run_config(pred_path)
    post = (saved or {}).get("postprocess") or {}
    peak_ratio = float(post.get("peak_ratio", peak_ratio))  # the thresholds the run used
    window_ratio = float(post.get("window_ratio", window_ratio))
    post_cfg = saved_postprocess(post)
    caches: dict[str, Any] = {}
    written = 0
    for spec in iter_query_specs(ann):
        if limit is not None and written >= limit:
            break
        rec_path = qdir / spec.clip_uid / f"{spec.annotation_index}_{spec.qset_id}.json"
        if not rec_path.is_file():
            continue
        record = json.loads(rec_path.read_text(encoding="utf-8"))
        qs = _query_set(ann, spec)
        stem = f"{spec.clip_uid[:8]}_{spec.annotation_index}_{spec.qset_id}"
        plot_score_curve(record, gt_interval(qs), peak_ratio, window_ratio, out_dir / f"{stem}_scores.png",
                         label=score_label(saved, record.get("method", "eagle")),
                         presence=presence_series(record, post_cfg, crop_frame_of(spec)))
        if cache_dir is not None:
            if spec.clip_uid not in caches:
                caches[spec.clip_uid] = ClipCache.open(cache_dir, spec.clip_uid)
            xywh = ("x", "y", "width", "height")
            gt_boxes = {
                int(b["frame_number"]): boxes_xywh_to_xyxy(np.array([b[k] for k in xywh], float))
                for b in qs.get("response_track") or []
            }
            track_overlay(record, gt_boxes, caches[spec.clip_uid], out_dir / f"{stem}_track.png")
        written += 1
    return written


def saved_postprocess(post: dict[str, Any]) -> Any:
    """A run's saved postprocess section -> its PostprocessConfig (None when it does not validate)."""
    from pydantic import ValidationError

    from eagle_cli.config import PostprocessConfig

    try:
        return PostprocessConfig(**post)
    except (TypeError, ValidationError):
        return None


def run_config(pred_path: Path) -> dict[str, Any] | None:
    """The saved config of a run (PRED.json.config.json), or None when it is missing or unreadable."""
    path = Path(f"{pred_path}.config.json")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data.get("config") if isinstance(data, dict) else None


def _query_set(ann: dict[str, Any], spec: Any) -> dict[str, Any]:
    for video in ann["videos"]:
        for clip in video["clips"]:
            if clip.get("clip_uid") == spec.clip_uid:
                return clip["annotations"][spec.annotation_index]["query_sets"][spec.qset_id]
    raise KeyError(spec.key)
