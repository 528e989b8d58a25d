"""`--method template`: multi-scale normalised cross-correlation, the floor EAGLE must beat.

Per processed frame (every frame of [0, query_frame), like EAGLE): the visual crop, cut from the
letterboxed crop frame, is matched with OpenCV `TM_CCOEFF_NORMED` at each scale of `cfg.template.scales`
(relative to the crop box size) on the frame downscaled to `work_size`; the best correlation over
positions and scales gives the frame's box and score = clip((ncc - floor) / (1 - floor), 0, 1)
(`score_floor`, default 0). It has no mask, so the mask statistics (p_av, p_lambda, p_max) equal the
score and the centre is the box centre. The same temporal
post-processing as EAGLE turns the scores into the response track (done by eagle_cli/vq2d). Timings are
CPU seconds per stage.
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from eagle_cli.config import EagleConfig
from eagle_cli.model.interfaces import LocalizationResult, ProgressFn, QueryInput
from eagle_cli.model.query_match import ncc_to_score

_CHUNK = 32  # frames fetched from the cache per call


class TemplateLocalizer:
    """api.Localizer. Boxes in letterboxed pixels (x1, y1, x2, y2)."""

    def __init__(self, cfg: EagleConfig) -> None:
        self.cfg = cfg
        self.tcfg = cfg.template

    def templates(self, crop_frame: np.ndarray, crop_box: np.ndarray, f: float) -> list[np.ndarray]:
        """Templates at each scale, cut from the (S, S, 3) crop frame and resized for a frame scaled by f."""
        s = crop_frame.shape[0]
        x1, y1, x2, y2 = np.asarray(crop_box, dtype=np.float64)
        c0, c1 = int(np.clip(np.floor(x1), 0, s - 1)), int(np.clip(np.ceil(x2), 1, s))
        r0, r1 = int(np.clip(np.floor(y1), 0, s - 1)), int(np.clip(np.ceil(y2), 1, s))
        patch = self._prep(crop_frame[r0 : max(r1, r0 + 1), c0 : max(c1, c0 + 1)])
        work = int(round(s * f))
        out = []
        for sc in self.tcfg.scales:
            tw, th = round(patch.shape[1] * f * sc), round(patch.shape[0] * f * sc)
            if min(tw, th) < self.tcfg.min_side or tw > work or th > work:
                continue
            out.append(
                cv2.resize(patch, (tw, th), interpolation=cv2.INTER_AREA if sc * f < 1 else cv2.INTER_LINEAR)
            )
        if not out:  # every scale out of range: match the crop at the closest legal size
            side = max(self.tcfg.min_side, 1)
            tw = int(np.clip(round(patch.shape[1] * f), side, work))
            th = int(np.clip(round(patch.shape[0] * f), side, work))
            out.append(cv2.resize(patch, (tw, th), interpolation=cv2.INTER_AREA))
        return out

    def _prep(self, img: np.ndarray) -> np.ndarray:
        img = np.ascontiguousarray(img)
        if not self.tcfg.color:
            img = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
        return img.astype(np.float32)

    def match(self, frame_small: np.ndarray, templates: list[np.ndarray]) -> tuple[float, np.ndarray]:
        """Best NCC over positions and templates -> (score, box xyxy in frame_small pixels)."""
        best, box = -np.inf, np.full(4, np.nan)
        for t in templates:
            r = cv2.matchTemplate(frame_small, t, cv2.TM_CCOEFF_NORMED)
            r = np.nan_to_num(r, nan=-1.0, posinf=-1.0, neginf=-1.0)  # flat windows give 0/0
            _, mx, _, loc = cv2.minMaxLoc(r)
            if mx > best:
                best = mx
                box = np.array([loc[0], loc[1], loc[0] + t.shape[1], loc[1] + t.shape[0]], dtype=np.float64)
        return float(best), box

    def localize(self, query: QueryInput, progress: ProgressFn | None = None) -> LocalizationResult:
        t0 = time.process_time()
        s = query.crop_frame.shape[0]
        f = min(1.0, self.tcfg.work_size / s)
        work = int(round(s * f))
        templates = self.templates(query.crop_frame, query.crop_box, f)
        n = max(0, min(int(query.query_frame), int(query.frames.num_frames)))
        scores = np.zeros(n)
        boxes = np.full((n, 4), np.nan)
        timings = {"template_init": time.process_time() - t0, "decode": 0.0, "match": 0.0}
        for a in range(0, n, _CHUNK):
            idx = list(range(a, min(n, a + _CHUNK)))
            t1 = time.process_time()
            frames = query.frames.frames(idx)
            timings["decode"] += time.process_time() - t1
            t1 = time.process_time()
            for k, i in enumerate(idx):
                img = frames[k]
                if work != s:
                    img = cv2.resize(img, (work, work), interpolation=cv2.INTER_AREA)
                score, box = self.match(self._prep(img), templates)
                scores[i] = ncc_to_score(score, self.tcfg.score_floor)
                boxes[i] = box / f
            timings["match"] += time.process_time() - t1
            if progress is not None:
                progress(len(idx))
        return box_only_result(scores, boxes, timings)


def box_only_result(
    scores: np.ndarray, boxes: np.ndarray, timings: dict[str, float], presence: np.ndarray | None = None
) -> LocalizationResult:
    """A maskless localizer's result for frames 0..n-1: scores (n,), boxes (n, 4) xyxy letterboxed; the
    mask statistics (p_av, p_lambda, p_max) equal the score and the centre is the box centre; `presence`
    (n,) the per-frame presence curve when the localizer has one (None: it has none)."""
    n = len(scores)
    centres = np.stack([(boxes[:, 0] + boxes[:, 2]) / 2, (boxes[:, 1] + boxes[:, 3]) / 2], axis=1)
    return LocalizationResult(
        frames=np.arange(n, dtype=np.int64),
        scores=scores,
        boxes=boxes,
        centers=centres.reshape(n, 2),
        p_av=scores.copy(),
        p_lambda=scores.copy(),
        p_max=scores.copy(),
        timings=timings,
        presence=presence,
    )
