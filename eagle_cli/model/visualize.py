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
from eagle_cli.model.runner import iter_query_specs, queries_dir
from eagle_cli.utils.io import atomic_path, read_json


def gt_interval(qs: dict[str, Any]) -> tuple[int, int] | None:
    """Inclusive (start, end) frame numbers of a GT response track, None without one."""
    rt = qs.get("response_track") or []
    if not rt:
        return None
    f = [int(b["frame_number"]) for b in rt]
    return min(f), max(f)


def plot_score_curve(record: dict[str, Any], gt: tuple[int, int] | None, peak_ratio: float,
                     window_ratio: float, out: Path, peaks: dict[str, Any] | None = None) -> None:
    """Raw and smoothed per-frame scores, the post-processing thresholds, predicted and GT intervals.

    peaks: the post-processing info of `select_response_window` (peaks, surviving_peaks, peak_idx,
    peak_reference; indexes into record["frames"]) to mark the local maxima and the chosen peak."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frames = np.asarray(record["frames"], float)
    fig, ax = plt.subplots(figsize=(8, 2.6), dpi=100)
    if gt is not None:
        ax.axvspan(gt[0] - 0.5, gt[1] + 0.5, color="tab:green", alpha=0.25, label="GT response track")
    track = record["response_track"]["bboxes"]
    if track:
        ax.axvspan(track[0]["fno"] - 0.5, track[-1]["fno"] + 0.5, color="tab:red", alpha=0.18,
                   label="predicted track")
    if len(frames):
        ax.plot(frames, record["scores"], color="0.6", lw=0.8, label="score (s_conf)")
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


def track_overlay(record: dict[str, Any], gt_boxes: dict[int, np.ndarray], cache: Any, out: Path,
                  max_tiles: int = 6) -> None:
    """A strip of letterboxed frames spanning GT and predicted tracks: GT green, prediction red."""
    pred = {int(b["fno"]): np.array([b["x1"], b["y1"], b["x2"], b["y2"]], float)
            for b in record["response_track"]["bboxes"]}
    frames = sorted(set(pred) | set(gt_boxes))
    frames = [f for f in frames if 0 <= f < cache.num_frames]
    if not frames:
        return
    pick = [frames[int(round(i))] for i in np.linspace(0, len(frames) - 1, min(max_tiles, len(frames)))]
    tiles = []
    for f in dict.fromkeys(pick):
        img = cv2.cvtColor(cache.frame(f), cv2.COLOR_RGB2BGR)
        for boxes, colour in ((gt_boxes, (60, 200, 60)), (pred, (40, 40, 230))):
            if f in boxes:
                x1, y1, x2, y2 = boxes_original_to_letterbox(boxes[f], cache.letterbox).round().astype(int)
                cv2.rectangle(img, (x1, y1), (x2, y2), colour, 2)
        cv2.putText(img, f"frame {f}", (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 2)
        tiles.append(cv2.resize(img, (224, 224), interpolation=cv2.INTER_AREA))
    ok, buf = cv2.imencode(".png", np.concatenate(tiles, axis=1))
    with atomic_path(out, suffix=".png") as tmp:
        tmp.write_bytes(buf.tobytes())


def plot_predictions(annotations_path: Path, pred_path: Path, out_dir: Path, cache_dir: Path | None = None,
                     peak_ratio: float = 0.8, window_ratio: float = 0.7, limit: int | None = None) -> int:
    """Write <out_dir>/<clip>_<ann>_<q>_scores.png (and _track.png with a cache) per query; returns count."""
    from eagle_cli.preprocess.cache import ClipCache

    ann = read_json(annotations_path)
    qdir = queries_dir(pred_path)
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
        plot_score_curve(record, gt_interval(qs), peak_ratio, window_ratio, out_dir / f"{stem}_scores.png")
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


def _query_set(ann: dict[str, Any], spec: Any) -> dict[str, Any]:
    for video in ann["videos"]:
        for clip in video["clips"]:
            if clip.get("clip_uid") == spec.clip_uid:
                return clip["annotations"][spec.annotation_index]["query_sets"][spec.qset_id]
    raise KeyError(spec.key)
