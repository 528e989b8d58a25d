"""Temporal post-processing: per-frame scores -> the response window (paper: Inference; VQLoC).

Rule (all ratios in `PostprocessConfig`):
1. median filter of length `median_window` (5) over the processed frames, padded per `median_edge`
   ('nearest' repeats the end values; 'zeros' is scipy.signal.medfilt, as VQLoC uses);
2. local maxima: maximal runs of equal values whose neighbours on both sides (where they exist) are
   lower; a run touching the end of the curve counts (a curve rising to the query frame peaks there);
   a plateau's position is its most recent frame;
3. keep peaks strictly above `peak_ratio` (0.8) x the highest smoothed value; with the visual-crop
   frame given, that maximum is taken over the frames more than `crop_exclusion` frames from it
   (over all frames when there are none): the crop's own occurrence matches the query trivially and
   would otherwise set a bar the true last occurrence cannot reach. Frames near the crop stay peaks;
4. take the most recent surviving peak;
5. grow a window backwards and forwards from it while the smoothed score stays >= `window_ratio` (0.7)
   x that peak, never past a gap in the frame numbers and never at or past `query_frame`;
6. response track = the window's boxes; query score = the peak's smoothed value.

Fallbacks (recorded in `info["fallback"]`):
- no processed frame (query_frame == 0): empty track, score 0 ("no_frames");
- every score 0 or non-finite (NaN counts as 0): empty track, score 0 ("no_signal");
- a flat non-zero curve is one plateau, hence one peak: the window covers all of it ("flat");
- a single processed frame with a non-zero score is its own window ("single_frame").
Missing boxes inside the window (NaN rows) are handled by `fill_window_boxes` (`missing_box`).

`rule = presence` replaces steps 3-5 (`select_presence_window`): the curve is calibrated per query to
P(present) and the window is the most recent run of present-looking frames, never bridging more than
`absent_gap` absent-looking ones.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.ndimage import median_filter

from eagle_cli.config import PostprocessConfig, ScheduleConfig
from eagle_cli.vq2d.challenge import boxes_to_challenge_ints
from eagle_cli.vq2d.queries import QuerySpec, crop_frame_of


def median_smooth(scores: np.ndarray, window: int, edge: str = "nearest") -> np.ndarray:
    """(n,) scores -> (n,) running median of length `window` (odd), padded per `edge`."""
    x = np.nan_to_num(np.asarray(scores, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    if window <= 1 or x.size == 0:
        return x.copy()
    if window % 2 == 0:
        raise ValueError(f"median window must be odd, got {window}")
    if edge == "zeros":
        return median_filter(x, size=window, mode="constant", cval=0.0)
    return median_filter(x, size=window, mode=edge)


def local_maxima(x: np.ndarray) -> np.ndarray:
    """Indices of local maxima of (n,) x: the last index of each maximal equal-valued run that is
    higher than its existing neighbours (an end of the curve counts as a lower neighbour)."""
    n = x.size
    peaks: list[int] = []
    i = 0
    while i < n:
        j = i
        while j + 1 < n and x[j + 1] == x[i]:
            j += 1
        left_ok = i == 0 or x[i - 1] < x[i]
        right_ok = j == n - 1 or x[j + 1] < x[i]
        if left_ok and right_ok:
            peaks.append(j)
        i = j + 1
    return np.asarray(peaks, dtype=np.int64)


def smooth_before_query(
    frames: np.ndarray, scores: np.ndarray, cfg: PostprocessConfig, query_frame: int
) -> tuple[np.ndarray, int, np.ndarray, np.ndarray, dict[str, Any]]:
    """The start both window rules share: frames (n,) ascending and raw scores (n,) -> (frames as int64,
    m = how many frames lie before query_frame, the median-filtered curve of those m frames, the (n,)
    smoothed curve with NaN from m on, info with fallback "no_frames" (m = 0) or "no_signal" (the
    curve's max <= 0), else None). ValueError for mismatched shapes or frames not strictly ascending."""
    frames = np.asarray(frames, dtype=np.int64)
    scores = np.asarray(scores, dtype=np.float64)
    if frames.shape != scores.shape:
        raise ValueError(f"frames {frames.shape} and scores {scores.shape} differ")
    if np.any(np.diff(frames) <= 0):
        raise ValueError("frames must be strictly ascending")
    n = int(np.searchsorted(frames, query_frame, side="left"))  # frames >= query_frame are ignored
    smoothed = np.full(frames.shape, np.nan)
    s = median_smooth(scores[:n], cfg.median_window, cfg.median_edge)
    smoothed[:n] = s
    info: dict[str, Any] = {"fallback": None, "peak_idx": None, "peaks": [], "surviving_peaks": []}
    if n == 0:
        info["fallback"] = "no_frames"
    elif float(s.max()) <= 0.0:
        info["fallback"] = "no_signal"
    return frames, n, s, smoothed, info


def select_response_window(
    frames: np.ndarray,
    scores: np.ndarray,
    cfg: PostprocessConfig,
    query_frame: int,
    crop_frame: int | None = None,
) -> tuple[int, int, float, np.ndarray, dict[str, Any]]:
    """Choose the response window among the processed frames.

    frames: (n,) int ascending frame numbers; scores: (n,) raw per-frame scores; crop_frame: the
    visual crop's frame number (None: no crop exclusion).
    Returns (start_idx, end_idx, peak_score, smoothed, info): inclusive indexes into the processed
    arrays (end_idx = start_idx - 1 = -1 for an empty window), the query score, the (n,) smoothed curve
    (NaN for frames >= query_frame, which are ignored: the window never reaches the query frame) and
    diagnostics (peak index, peaks, surviving peaks, fallback name or None).
    """
    frames, n, s, smoothed, info = smooth_before_query(frames, scores, cfg, query_frame)
    if info["fallback"] is not None:
        return 0, -1, 0.0, smoothed, info
    top = float(s.max())
    if n == 1:
        info["fallback"] = "single_frame"
    elif np.all(s == top):
        info["fallback"] = "flat"
    ref = top
    if crop_frame is not None and cfg.crop_exclusion >= 0:
        far = np.abs(frames[:n] - int(crop_frame)) > cfg.crop_exclusion
        if far.any():
            ref = min(top, float(s[far].max()))
    info["peak_reference"] = ref
    peaks = local_maxima(s)
    # the global maximum is a peak and top >= ref, so at least one peak survives
    surviving = peaks[s[peaks] > cfg.peak_ratio * ref]
    info["peaks"] = peaks.tolist()
    info["surviving_peaks"] = surviving.tolist()
    p = int(surviving.max())  # frames ascend, so the largest index is the most recent
    peak = float(s[p])
    thr = cfg.window_ratio * peak
    lo = p
    while lo - 1 >= 0 and s[lo - 1] >= thr and frames[lo] - frames[lo - 1] == 1:
        lo -= 1
    hi = p
    while hi + 1 < n and s[hi + 1] >= thr and frames[hi + 1] - frames[hi] == 1:
        hi += 1
    info["peak_idx"] = p
    return lo, hi, peak, smoothed, info


def two_class_split(x: np.ndarray) -> tuple[float, float, float]:
    """(n,) finite values -> (t, low mean, high mean): Otsu's split, the threshold t that maximises the
    between-class variance n_lo n_hi (m_hi - m_lo)^2 with the low class x <= t; (x[0], x[0], x[0]) for
    fewer than two distinct values. O(n log n)."""
    v = np.sort(np.asarray(x, dtype=np.float64))
    n = v.size
    if n == 0:
        raise ValueError("two_class_split needs at least one value")
    last = np.nonzero(np.diff(v) > 0)[0]  # the low class may end after index k only where values change
    if last.size == 0:
        return float(v[0]), float(v[0]), float(v[0])
    csum = np.cumsum(v)
    k = last + 1  # sizes of the low class
    m_lo = csum[last] / k
    m_hi = (csum[-1] - csum[last]) / (n - k)
    between = k * (n - k) * (m_hi - m_lo) ** 2
    b = int(np.argmax(between))  # the first maximum: the lowest such threshold
    return float(v[last[b]]), float(m_lo[b]), float(m_hi[b])


def crop_occurrence(smoothed: np.ndarray, frames: np.ndarray, split: float, crop_frame: int, reach: int
                    ) -> np.ndarray:
    """(n,) smoothed scores, (n,) ascending frame numbers, a first split value and the visual-crop frame ->
    (n,) bool: the crop's occurrence, the maximal run of consecutive frames above `split` through the
    searched frame nearest the crop; all False when that frame is more than `reach` frames from the crop
    (the crop lies outside the searched frames) or not above the split."""
    s = np.asarray(smoothed, dtype=np.float64)
    fr = np.asarray(frames, dtype=np.int64)
    run = np.zeros(s.shape, dtype=bool)
    if s.size == 0:
        return run
    ci = int(np.argmin(np.abs(fr - int(crop_frame))))
    if abs(int(fr[ci]) - int(crop_frame)) > reach:
        return run
    for lo, hi in present_runs(s > split, fr, 0):
        if lo <= ci <= hi:
            run[lo : hi + 1] = True
    return run


def curve_units(
    smoothed: np.ndarray,
    frames: np.ndarray,
    cfg: PostprocessConfig,
    crop_frame: int | None = None,
) -> tuple[np.ndarray, dict[str, float]]:
    """(n,) smoothed per-frame scores of one query -> (n,) u, each frame on its query's own scale, and the
    split used: t, m_lo, m_hi = two_class_split of the frames more than `crop_exclusion` frames from the
    visual-crop frame (all frames when fewer than 2 are that far: the crop's own occurrence matches
    trivially and would pull the split up); with `presence_crop_split = occurrence` the split is taken
    again without the rest of the crop's occurrence (`crop_occurrence` of the first split), when at least
    2 frames remain, and used when its spread m_hi - m_lo is at least `presence_crop_contrast` times the
    first split's (else the crop's occurrence is the only one and the rest is background);
    u = (s - (m_lo + m_hi) / 2) / (m_hi - m_lo): the class means sit at -1/2 and +1/2; u = 0 when the curve
    has one value."""
    s = np.asarray(smoothed, dtype=np.float64)
    fr = np.asarray(frames, dtype=np.int64)
    use = np.ones(s.shape, dtype=bool)
    if crop_frame is not None and cfg.crop_exclusion >= 0:
        far = np.abs(fr - int(crop_frame)) > cfg.crop_exclusion
        if far.sum() >= 2:
            use = far
    t, m_lo, m_hi = two_class_split(s[use])
    if crop_frame is not None and cfg.crop_exclusion >= 0 and cfg.presence_crop_split == "occurrence":
        # a strong crop occurrence lifts the high class above a weaker last one, which then reads absent
        run = crop_occurrence(s, fr, t, crop_frame, cfg.crop_exclusion)
        rest = use & ~run
        if (run & use).any() and rest.sum() >= 2:
            t2, lo2, hi2 = two_class_split(s[rest])
            # a rest with no occurrence of its own splits its background noise: keep the first split
            if hi2 - lo2 >= cfg.presence_crop_contrast * (m_hi - m_lo):
                t, m_lo, m_hi = t2, lo2, hi2
    spread = m_hi - m_lo
    u = (s - 0.5 * (m_lo + m_hi)) / spread if spread > 0 else np.zeros_like(s)
    return u, {"split": t, "low_mean": m_lo, "high_mean": m_hi}


def presence_probability(
    smoothed: np.ndarray,
    frames: np.ndarray,
    cfg: PostprocessConfig,
    crop_frame: int | None = None,
) -> tuple[np.ndarray, dict[str, float]]:
    """(n,) smoothed per-frame scores of one query -> (n,) calibrated P(present) = sigmoid(presence_slope
    x u + presence_offset) with u from `curve_units`, and the split used."""
    u, split = curve_units(smoothed, frames, cfg, crop_frame)
    return 1.0 / (1.0 + np.exp(-(cfg.presence_slope * u + cfg.presence_offset))), split


def present_runs(present: np.ndarray, frames: np.ndarray, gap: int) -> list[tuple[int, int]]:
    """(n,) bool, (n,) ascending frame numbers -> inclusive index runs of present frames; two runs are
    one when at most `gap` frames lie between them and the frame numbers there are consecutive."""
    runs: list[list[int]] = []
    for i in np.nonzero(np.asarray(present, dtype=bool))[0]:
        i = int(i)
        if runs and i - runs[-1][1] - 1 <= gap and frames[i] - frames[runs[-1][1]] == i - runs[-1][1]:
            runs[-1][1] = i
        else:
            runs.append([i, i])
    return [(a, b) for a, b in runs]


def presence_runs(
    smoothed: np.ndarray, frames: np.ndarray, cfg: PostprocessConfig, crop_frame: int | None = None
) -> tuple[np.ndarray, list[tuple[int, int]], dict[str, float]]:
    """(n,) smoothed scores before the query frame, (n,) their frame numbers -> (P(present) (n,), the
    occurrences as inclusive index runs in time order, the split): frames with P >= presence_extend look
    present; runs of them separated by at most `absent_gap` absent-looking frames are one occurrence, kept
    when one of its frames reaches presence_threshold (hysteresis: a weak frame extends an occurrence,
    never starts one)."""
    p, split = presence_probability(smoothed, frames, cfg, crop_frame)
    low = min(cfg.presence_extend, cfg.presence_threshold)
    runs = [
        (a, b) for a, b in present_runs(p >= low, frames, cfg.absent_gap)
        if float(p[a : b + 1].max()) >= cfg.presence_threshold
    ]
    return p, runs, split


def select_presence_window(
    frames: np.ndarray,
    scores: np.ndarray,
    cfg: PostprocessConfig,
    query_frame: int,
    crop_frame: int | None = None,
) -> tuple[int, int, float, np.ndarray, dict[str, Any]]:
    """`postprocess.rule = presence`: the most recent occurrence that looks present.

    Same inputs and outputs as `select_response_window`. The median-filtered curve is calibrated to
    P(present) (`presence_probability`) and cut into occurrences (`presence_runs`); the window is the most
    recent occurrence (a later weak occurrence beats an earlier strong one once it passes the threshold),
    so it never spans more than `absent_gap` absent-looking frames. The query score (`presence_query_score`)
    is the window's mean P, times the split's spread with presence_score='contrast'. No frame passes: the
    single most likely frame ("none_present")."""
    frames, n, s, smoothed, info = smooth_before_query(frames, scores, cfg, query_frame)
    if info["fallback"] is not None:
        return 0, -1, 0.0, smoothed, info
    p, runs, split = presence_runs(s, frames[:n], cfg, crop_frame)
    info.update(split)
    if runs:
        lo, hi = runs[-1]
    else:
        info["fallback"] = "none_present"
        lo = hi = int(np.argmax(p))
    info["peak_idx"] = lo + int(np.argmax(p[lo : hi + 1]))
    info["surviving_peaks"] = [int(b) for _, b in runs]
    return lo, hi, presence_query_score(p[lo : hi + 1], split, cfg.presence_score), smoothed, info


def presence_query_score(p_window: np.ndarray, split: dict[str, float], kind: str) -> float:
    """(k,) P(present) of a window's frames and its query's split (`curve_units`) -> the query score:
    'mean_p' = mean P; 'contrast' = mean P x (high_mean - low_mean). P is on each query's own scale, so a
    clear window reads P near 1 in every query; the spread is in the curve's units, the same for all
    queries, and says how far this query's present frames stand out from its absent ones."""
    mean_p = float(np.mean(p_window))
    if kind == "mean_p":
        return mean_p
    if kind != "contrast":
        raise ValueError(f"unknown presence_score {kind!r}")
    return mean_p * max(0.0, float(split["high_mean"] - split["low_mean"]))


def early_stop_reached(
    frames: np.ndarray,
    scores: np.ndarray,
    cfg: PostprocessConfig,
    sch: ScheduleConfig,
    query_frame: int,
    crop_frame: int | None = None,
) -> bool:
    """Whether a backward scan may end (`schedule.early_stop`): frames (n,) ascending, the frames scanned
    so far ([f0, query_frame)), scores (n,) their presence. True when at least `early_stop_min_frames` are
    scanned, the most recent occurrence on the partial curve (`presence_runs`, the window rule=presence
    would pick) peaks at P >= `early_stop_presence`, and the `early_stop_absent` frames right before it all
    look absent (P < presence_extend): earlier frames can then only add earlier occurrences, which the
    rule does not pick."""
    if len(frames) < sch.early_stop_min_frames:
        return False
    frames, n, s, _, info = smooth_before_query(frames, scores, cfg, query_frame)
    if info["fallback"] is not None or n < sch.early_stop_min_frames:
        return False
    p, runs, _ = presence_runs(s, frames[:n], cfg, crop_frame)
    if not runs:
        return False
    a, b = runs[-1]
    if float(p[a : b + 1].max()) < sch.early_stop_presence or a < sch.early_stop_absent:
        return False
    before = p[a - sch.early_stop_absent : a]
    return bool((before < min(cfg.presence_extend, cfg.presence_threshold)).all())


def early_stop_fn(
    cfg: PostprocessConfig, sch: ScheduleConfig, spec: QuerySpec
) -> Callable[[list[int], np.ndarray], bool] | None:
    """The localizer's stop test for one query (`early_stop_reached` on the frames scanned so far, handed
    over in scan order), or None when `schedule.early_stop` is off."""
    if not sch.early_stop:
        return None
    crop = crop_frame_of(spec)

    def stop(order: list[int], values: np.ndarray) -> bool:
        fr = np.asarray(order, dtype=np.int64)
        k = np.argsort(fr, kind="stable")
        return early_stop_reached(fr[k], np.asarray(values, dtype=np.float64)[k], cfg, sch, spec.query_frame,
                                  crop)

    return stop


def fill_window_boxes(
    boxes: np.ndarray, start: int, end: int, peak_idx: int | None, mode: str
) -> tuple[int, int, np.ndarray]:
    """Make every frame of the window [start, end] carry a box.

    boxes: (n, 4) xyxy with NaN rows where nothing was found.
    mode 'nearest': a missing box copies the nearest valid box inside the window (ties: the earlier);
    mode 'shrink': the window shrinks to the longest run of valid boxes, preferring the run holding
    the peak. Returns (start, end, (end - start + 1, 4) boxes); an empty window (end < start) when the
    window holds no valid box at all.
    """
    if end < start:
        return start, end, np.zeros((0, 4))
    win = np.asarray(boxes[start : end + 1], dtype=np.float64)
    ok = np.all(np.isfinite(win), axis=1)
    if not ok.any():
        return start, start - 1, np.zeros((0, 4))
    if mode == "nearest":
        good = np.flatnonzero(ok)
        pos = np.arange(win.shape[0])
        nearest = good[np.argmin(np.abs(pos[:, None] - good[None, :]), axis=1)]  # argmin: first = earlier
        return start, end, win[nearest]
    if mode != "shrink":
        raise ValueError(f"unknown missing_box mode {mode!r}")
    runs: list[tuple[int, int]] = []
    i = 0
    while i < ok.size:
        if ok[i]:
            j = i
            while j + 1 < ok.size and ok[j + 1]:
                j += 1
            runs.append((i, j))
            i = j + 1
        else:
            i += 1
    rel_peak = None if peak_idx is None else peak_idx - start
    holding = [r for r in runs if rel_peak is not None and r[0] <= rel_peak <= r[1]]
    a, b = holding[0] if holding else max(runs, key=lambda r: (r[1] - r[0], r[1]))
    return start + a, start + b, win[a : b + 1]


def response_track(
    frames: np.ndarray,
    scores: np.ndarray,
    boxes: np.ndarray,
    cfg: PostprocessConfig,
    spec: QuerySpec,
    w: int,
    h: int,
) -> tuple[dict[str, Any], np.ndarray, dict[str, Any]]:
    """Per-frame curves -> the challenge response track {bboxes, score} (post-processing, box filling,
    int boxes at original resolution w x h), the smoothed curve and the post-processing info
    (with `window_idx` = [lo, hi], the final inclusive window; hi < lo when empty).

    frames (n,) ascending, scores (n,), boxes (n, 4) xyxy original pixels with NaN rows."""
    select = select_presence_window if cfg.rule == "presence" else select_response_window
    lo, hi, peak, smoothed, info = select(frames, scores, cfg, spec.query_frame, crop_frame_of(spec))
    lo, hi, win = fill_window_boxes(boxes, lo, hi, info["peak_idx"], cfg.missing_box)
    if hi < lo:
        peak = 0.0  # nothing to show: an empty track must not rank high
    ints = boxes_to_challenge_ints(win, w, h) if hi >= lo else np.zeros((0, 4), np.int64)
    bboxes = [
        {"fno": int(frames[lo + k]), "x1": int(b[0]), "y1": int(b[1]), "x2": int(b[2]), "y2": int(b[3])}
        for k, b in enumerate(ints)
    ]
    info["window_idx"] = [int(lo), int(hi)]
    return {"bboxes": bboxes, "score": float(peak)}, smoothed, info
