"""Pictures of one query (visual crop, score curve with peaks, frame strip) and of the VQ3D results.

The score curve and the frame strip are eagle_cli.vq2d.plots's; this module only feeds them the
record, the GT and the post-processing peaks, and adds the two pictures visualize has no equal for.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from eagle_cli.utils.io import atomic_path

XYWH = ("x", "y", "width", "height")


def write_png_rgb(img_rgb: np.ndarray, out: Path) -> None:
    """(h, w, 3) uint8 RGB -> PNG file."""
    import cv2

    ok, buf = cv2.imencode(".png", cv2.cvtColor(img_rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError(f"{out}: PNG encoding failed for an image of shape {img_rgb.shape}")
    with atomic_path(out, suffix=".png") as tmp:
        tmp.write_bytes(buf.tobytes())


def visual_crop_png(cache: Any, annotation_index: int, qset_id: str, out: Path, min_side: int = 96) -> None:
    """The cached visual crop, upscaled (nearest) so its short side is at least `min_side` pixels."""
    import cv2

    crop, _ = cache.visual_crop(annotation_index, qset_id)
    h, w = crop.shape[:2]
    f = max(1, int(np.ceil(min_side / max(1, min(h, w)))))
    if f > 1:
        crop = cv2.resize(crop, (w * f, h * f), interpolation=cv2.INTER_NEAREST)
    write_png_rgb(crop, out)


def recomputed_peaks(record: dict[str, Any], postprocess: Any, crop_frame: int | None) -> dict[str, Any]:
    """Peaks of the record's curve as post-processing saw them (select_response_window on the stored
    scores); the chosen peak is the record's own."""
    from eagle_cli.vq2d.postprocess import select_response_window

    frames = np.asarray(record["frames"], dtype=np.int64)
    scores = np.asarray(record["scores"], dtype=np.float64)
    info: dict[str, Any] = {}
    if postprocess is not None and frames.size:
        *_, info = select_response_window(frames, scores, postprocess, int(record["query_frame"]), crop_frame)
    return {**info, "peak_idx": (record.get("postprocess") or {}).get("peak_idx")}


def score_curve_png(
    record: dict[str, Any], gt_qs: dict[str, Any], postprocess: Any, crop_frame: int | None, out: Path,
    label: str = "score", present: Any = None, in_view: Any = None,
) -> None:
    """The record's score curve; `present` (frame truth, 0/1 per clip frame) shades the frames where the
    target is present, `in_view` (same) those annotated absent with the target partly in view."""
    from eagle_cli.vq2d.plots import gt_interval, plot_score_curve, presence_series

    peak_ratio = postprocess.peak_ratio if postprocess is not None else 0.8
    window_ratio = postprocess.window_ratio if postprocess is not None else 0.7
    presence = presence_series(record, postprocess, crop_frame)
    peaks = None if presence is not None else recomputed_peaks(record, postprocess, crop_frame)
    plot_score_curve(record, gt_interval(gt_qs), peak_ratio, window_ratio, out, peaks=peaks, label=label,
                     present=present, in_view=in_view, presence=presence)


def frame_strip_png(record: dict[str, Any], gt_qs: dict[str, Any], cache: Any, out: Path) -> bool:
    """Frames across the GT and predicted tracks with both boxes; False when there is no frame to show."""
    from eagle_cli.geometry.letterbox import boxes_xywh_to_xyxy
    from eagle_cli.vq2d.plots import track_overlay

    gt_boxes = {
        int(b["frame_number"]): boxes_xywh_to_xyxy(np.array([b[k] for k in XYWH], float))
        for b in gt_qs.get("response_track") or []
    }
    track_overlay(record, gt_boxes, cache, out)
    return out.is_file()


def vq3d_topdown_png(results: dict[str, Any], rows: list[dict[str, Any]], out: Path) -> None:
    """Top-down (x, y) view, world frame: each query's GT centre (Rz_90 @ mean of the two annotated
    boxes, as the official success test uses) and its predicted position, joined by a line (green:
    success, red: failure)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from eagle_cli.vq3d.visualize import gt_world_positions

    preds: dict[tuple[str, int, str], list[float]] = {}
    for v in results.get("videos", []):
        for c in v.get("clips", []):
            for ai, a in enumerate(c.get("annotations", [])):
                for qid, qs in (a.get("query_sets") or {}).items():
                    if "pred_3d_vec_world" in qs:
                        preds[(c.get("clip_uid"), ai, str(qid))] = qs["pred_3d_vec_world"]
    gts: dict[str, dict] = {}
    fig, ax = plt.subplots(figsize=(6, 5), dpi=90)
    shown = set()
    for r in rows:
        clip, key = r["clip_uid"], (r["clip_uid"], r["annotation_index"], str(r["qset_id"]))
        if clip not in gts:
            gts[clip] = gt_world_positions(results, clip)
        g = gts[clip].get((r["annotation_index"], str(r["qset_id"])))
        p = preds.get(key)
        if g is None:
            continue
        lab = "GT centre" if "g" not in shown else None
        shown.add("g")
        ax.scatter([g[0]], [g[1]], marker="*", s=160, c="tab:green", edgecolors="k", zorder=3, label=lab)
        if p is not None:
            ok = r.get("success") == 1
            colour = "tab:green" if ok else "tab:red"
            ax.plot([g[0], p[0]], [g[1], p[1]], "-", c=colour, lw=1, zorder=2)
            name = "prediction (success)" if ok else "prediction (failure)"
            ax.scatter([p[0]], [p[1]], marker="X", s=50, c=colour, edgecolors="k", zorder=4,
                       label=name if name not in shown else None)
            shown.add(name)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m, world)")
    ax.set_ylabel("y (m, world)")
    ax.set_title(f"VQ3D top-down: {len(preds)} predictions, {len(rows)} queries", fontsize=10)
    if shown:
        ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    with atomic_path(out, suffix=".png") as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
