"""Initial query mask M0 from the visual crop (paper appendix "SAM settings").

Prompts: the crop centre point plus a box 2/3 the crop's size, centred on it.
- SAM (`segment_anything`, optional, not a project dependency) when `cfg.sam_weights` is given:
  point (label 1) + prompt box, the highest-scoring of SAM's multimask outputs.
- Otherwise OpenCV GrabCut with the same prompts, run in the crop box grown by `grabcut_margin`:
  outside the crop box = sure background, crop box minus prompt box = probable background, prompt
  box = probable foreground, a disc around the centre = sure foreground.
- Fallback when GrabCut collapses (mask below `min_area_ratio` of the prompt box, or above
  `max_area_ratio` of the crop box): the ellipse inscribed in the prompt box.
The mask is always restricted to the crop box (the crop is a box around the object).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import cv2
import numpy as np

from eagle_cli.config import MaskConfig
from eagle_cli.errors import DependencyError, InputError


def prompt_box(crop_box: np.ndarray, ratio: float) -> np.ndarray:
    """(4,) xyxy crop box -> (4,) xyxy box of `ratio` times its width and height, same centre."""
    x1, y1, x2, y2 = np.asarray(crop_box, dtype=np.float64)
    cx, cy = (x1 + x2) / 2, (y1 + y2) / 2
    hw, hh = (x2 - x1) * ratio / 2, (y2 - y1) * ratio / 2
    return np.array([cx - hw, cy - hh, cx + hw, cy + hh])


def ellipse_mask(shape: tuple[int, int], box: np.ndarray) -> np.ndarray:
    """(H, W) float32 {0, 1}: pixels whose centre lies inside the ellipse inscribed in box (xyxy)."""
    h, w = shape
    x1, y1, x2, y2 = box
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64) + 0.5
    rx, ry = max((x2 - x1) / 2, 0.5), max((y2 - y1) / 2, 0.5)
    inside = ((xs - (x1 + x2) / 2) / rx) ** 2 + ((ys - (y1 + y2) / 2) / ry) ** 2 <= 1.0
    return inside.astype(np.float32)


def _box_pixels(box: np.ndarray, w: int, h: int) -> tuple[int, int, int, int]:
    """Continuous xyxy -> integer pixel bounds [c0, c1) x [r0, r1) of pixels whose centre is inside."""
    x1, y1, x2, y2 = box
    c0, c1 = int(np.clip(np.ceil(x1 - 0.5), 0, w)), int(np.clip(np.ceil(x2 - 0.5), 0, w))
    r0, r1 = int(np.clip(np.ceil(y1 - 0.5), 0, h)), int(np.clip(np.ceil(y2 - 0.5), 0, h))
    return c0, max(c1, c0 + 1), r0, max(r1, r0 + 1)


def grabcut_mask(frame: np.ndarray, crop_box: np.ndarray, cfg: MaskConfig) -> tuple[np.ndarray, str]:
    """(S, S, 3) uint8 RGB, (4,) crop box -> ((S, S) float32 {0,1} mask, 'grabcut' | 'ellipse')."""
    h, w = frame.shape[:2]
    box = np.asarray(crop_box, dtype=np.float64)
    pbox = prompt_box(box, cfg.prompt_box_ratio)
    bw, bh = box[2] - box[0], box[3] - box[1]
    m = cfg.grabcut_margin
    roi = np.array([box[0] - m * bw, box[1] - m * bh, box[2] + m * bw, box[3] + m * bh])
    rc0, rc1, rr0, rr1 = _box_pixels(roi, w, h)
    sub = np.ascontiguousarray(frame[rr0:rr1, rc0:rc1, ::-1])  # GrabCut models BGR or RGB alike
    # GrabCut costs grow with the pixel count: work on a downscaled ROI, upscale the result.
    scale = min(1.0, cfg.grabcut_max_side / max(sub.shape[:2]))
    if scale < 1.0:
        sub = cv2.resize(
            sub,
            (max(2, round(sub.shape[1] * scale)), max(2, round(sub.shape[0] * scale))),
            interpolation=cv2.INTER_AREA,
        )
    sh, sw = sub.shape[:2]
    sx, sy = sw / (rc1 - rc0), sh / (rr1 - rr0)

    def to_sub(b: np.ndarray) -> np.ndarray:
        return (b - np.array([rc0, rr0, rc0, rr0])) * np.array([sx, sy, sx, sy])

    labels = np.full((sh, sw), cv2.GC_BGD, np.uint8)
    c0, c1, r0, r1 = _box_pixels(to_sub(box), sw, sh)
    labels[r0:r1, c0:c1] = cv2.GC_PR_FGD if cfg.ring_label == "probable_fg" else cv2.GC_PR_BGD
    p0, p1, q0, q1 = _box_pixels(to_sub(pbox), sw, sh)
    labels[q0:q1, p0:p1] = cv2.GC_PR_FGD
    cx, cy = ((box[0] + box[2]) / 2 - rc0) * sx, ((box[1] + box[3]) / 2 - rr0) * sy
    radius = max(1, int(round(cfg.center_radius_ratio * min(bw * sx, bh * sy))))
    cv2.circle(labels, (int(cx), int(cy)), radius, int(cv2.GC_FGD), thickness=-1)
    crop_area = max((c1 - c0) * (r1 - r0), 1)
    prompt_area = max((p1 - p0) * (q1 - q0), 1)
    fg = None
    has_bg = (labels == cv2.GC_BGD).any() or (labels == cv2.GC_PR_BGD).any()
    if has_bg and min(sh, sw) >= 2:
        bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
        try:
            # GrabCut's k-means draws from OpenCV's process-wide RNG: without a reset a query's mask
            # would depend on which queries the same process segmented before
            cv2.setRNGSeed(0)
            cv2.grabCut(sub, labels, None, bgd, fgd, int(cfg.grabcut_iters), cv2.GC_INIT_WITH_MASK)
            fg = (labels == cv2.GC_FGD) | (labels == cv2.GC_PR_FGD)
        except cv2.error:
            fg = None
    out = np.zeros((h, w), np.float32)
    if fg is not None:
        inside = np.zeros(fg.shape, np.uint8)
        inside[r0:r1, c0:c1] = fg[r0:r1, c0:c1]
        area = int(inside.sum())
        if cfg.min_area_ratio * prompt_area <= area <= cfg.max_area_ratio * crop_area:
            if scale < 1.0:
                inside = cv2.resize(inside, (rc1 - rc0, rr1 - rr0), interpolation=cv2.INTER_NEAREST)
            out[rr0:rr1, rc0:rc1] = inside
            c0, c1, r0, r1 = _box_pixels(box, w, h)
            out[:r0], out[r1:], out[:, :c0], out[:, c1:] = 0, 0, 0, 0
            return out, "grabcut"
    return ellipse_mask((h, w), pbox), "ellipse"


def sam_mask(frame: np.ndarray, crop_box: np.ndarray, cfg: MaskConfig) -> np.ndarray:
    """SAM with the centre point + prompt box; (S, S) float32 {0, 1}."""
    if importlib.util.find_spec("segment_anything") is None:
        raise DependencyError(
            f"--sam-weights {cfg.sam_weights} given but the segment_anything package is not installed "
            "(pip install segment-anything, or leave out --sam-weights to use GrabCut)"
        )
    path = Path(str(cfg.sam_weights))
    if not path.is_file():
        raise DependencyError(
            f"{path}: SAM checkpoint not found (e.g. sam_vit_b_01ec64.pth from the SAM release)"
        )
    from segment_anything import SamPredictor, sam_model_registry  # optional dependency

    if cfg.sam_model_type not in sam_model_registry:
        raise InputError(
            f"mask.sam_model_type {cfg.sam_model_type!r}: expected one of {sorted(sam_model_registry)}"
        )
    predictor = _SAM_CACHE.get(str(path))
    if predictor is None:
        predictor = SamPredictor(sam_model_registry[cfg.sam_model_type](checkpoint=str(path)))
        _SAM_CACHE[str(path)] = predictor
    box = np.asarray(crop_box, dtype=np.float64)
    centre = np.array([[(box[0] + box[2]) / 2, (box[1] + box[3]) / 2]])
    predictor.set_image(np.ascontiguousarray(frame))
    masks, scores, _ = predictor.predict(
        point_coords=centre,
        point_labels=np.array([1]),
        box=prompt_box(box, cfg.prompt_box_ratio),
        multimask_output=True,
    )
    return masks[int(np.argmax(scores))].astype(np.float32)


_SAM_CACHE: dict[str, object] = {}


def initial_query_mask(crop_frame: np.ndarray, crop_box: np.ndarray, cfg: MaskConfig) -> np.ndarray:
    """(S, S, 3) uint8 RGB letterboxed crop frame, (4,) xyxy crop box -> (S, S) float32 mask in {0, 1}."""
    frame = np.asarray(crop_frame)
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
        raise ValueError(f"crop_frame must be (S, S, 3) uint8, got {frame.shape} {frame.dtype}")
    if cfg.sam_weights:
        return sam_mask(frame, crop_box, cfg)
    return grabcut_mask(frame, crop_box, cfg)[0]
