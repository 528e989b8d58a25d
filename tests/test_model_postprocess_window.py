"""Temporal post-processing on hand-made curves; every expected value below is derived by hand."""

from __future__ import annotations

import numpy as np
import pytest

from eagle_cli.config import PostprocessConfig
from eagle_cli.vq2d.postprocess import fill_window_boxes, local_maxima, median_smooth, select_response_window

RAW = PostprocessConfig(median_window=1)  # isolates the peak / window rules from the filter


def _sel(scores, cfg=RAW, query_frame=None, frames=None):
    scores = np.asarray(scores, dtype=float)
    frames = np.arange(scores.size) if frames is None else np.asarray(frames)
    qf = int(frames[-1]) + 1 if query_frame is None else query_frame
    return select_response_window(frames, scores, cfg, qf)


def test_median_nearest_edges_hand_derived():
    # padded with the end values: [0 0 | 0 1 0 0 1 1 1 0 0 | 0 0], medians of each 5-window
    x = [0, 1, 0, 0, 1, 1, 1, 0, 0]
    assert median_smooth(x, 5, "nearest").tolist() == [0, 0, 0, 1, 1, 1, 1, 0, 0]


def test_median_zero_padding_drops_a_rising_end_but_nearest_keeps_it():
    x = [0, 0, 0, 1, 1]
    assert median_smooth(x, 5, "nearest").tolist() == [0, 0, 0, 1, 1]  # [0 0 1 1 1], [0 1 1 1 1]
    assert median_smooth(x, 5, "zeros").tolist() == [0, 0, 0, 0, 0]  # [0 0 1 1 0], [0 1 1 0 0]


def test_local_maxima_runs_and_edges():
    assert local_maxima(np.array([0, 0.5, 0.5, 0.5, 0])).tolist() == [3]  # plateau -> its last index
    assert local_maxima(np.array([1.0, 0, 1.0, 0])).tolist() == [0, 2]
    assert local_maxima(np.array([0, 0.2, 0.5])).tolist() == [2]  # rising to the end
    assert local_maxima(np.array([0.3, 0.3, 0.3])).tolist() == [2]  # flat = one plateau
    assert local_maxima(np.array([0.5, 0.5, 0.2, 0.2, 0.7])).tolist() == [1, 4]  # 0.2 run is a valley


def test_full_rule_with_median_older_higher_peak_loses():
    # smoothed (hand-derived, nearest padding): [0 0 1 1 1 0 0 0 .9 .9 .9 0]
    x = [0, 0, 1, 1, 1, 0, 0, 0, 0.9, 0.9, 0.9, 0]
    lo, hi, peak, s, info = _sel(x, PostprocessConfig())
    assert s.tolist() == [0, 0, 1, 1, 1, 0, 0, 0, 0.9, 0.9, 0.9, 0]
    assert info["peaks"] == [4, 10] and info["surviving_peaks"] == [4, 10]
    assert (lo, hi, peak) == (8, 10, 0.9)


def test_two_peaks_recent_one_survives_and_window_threshold():
    # max 0.9, peak bar 0.72: both 0.9 (idx 1) and 0.8 (idx 5) survive; window bar 0.7*0.8 = 0.56
    lo, hi, peak, _, info = _sel([0, 0.9, 0.2, 0, 0.75, 0.8, 0.2])
    assert info["surviving_peaks"] == [1, 5]
    assert (lo, hi, peak) == (4, 5, 0.8)


def test_recent_low_peak_is_dropped():
    # 0.5 <= 0.8 * 1.0: only the older peak survives; window grows while >= 0.7
    lo, hi, peak, _, info = _sel([0.1, 0.7, 1.0, 0.75, 0.69, 0, 0.5, 0])
    assert info["surviving_peaks"] == [2]
    assert (lo, hi, peak) == (1, 3, 1.0)


def test_peak_bar_is_strict():
    assert _sel([1.0, 0, 0.8, 0])[:3] == (0, 0, 1.0)  # 0.8 is not above 0.8 * 1.0
    assert _sel([1.0, 0, 0.81, 0])[:3] == (2, 2, 0.81)


def test_ties_take_most_recent_and_plateau_window():
    assert _sel([1.0, 0, 1.0, 0])[:3] == (2, 2, 1.0)
    assert _sel([0, 0.5, 0.5, 0.5, 0])[:3] == (1, 3, 0.5)


def test_window_is_inclusive_at_the_bar():
    # bar 0.7 * 1.0 = 0.7: 0.7 stays in, 0.69 stops the growth
    assert _sel([0.69, 0.7, 1.0, 0.7, 0.69])[:2] == (1, 3)


def test_edge_at_query_frame():
    lo, hi, peak, _, _ = _sel([0, 0, 0.2, 0.5, 0.9, 1.0], query_frame=6)
    assert (lo, hi, peak) == (4, 5, 1.0)
    # frame 5 is the query frame itself: ignored, the curve now rises to frame 4
    lo, hi, peak, s, _ = _sel([0, 0, 0.2, 0.5, 0.9, 1.0], query_frame=5)
    assert (lo, hi, peak) == (4, 4, 0.9)
    assert np.isnan(s[5])


def test_gap_in_frame_numbers_stops_the_window():
    lo, hi, _, _, _ = _sel([0.9, 0.9, 1.0, 0.9], frames=[0, 1, 3, 4], query_frame=10)
    assert (lo, hi) == (2, 3)


@pytest.mark.parametrize(
    ("scores", "fallback", "expected"),
    [
        ([], "no_frames", (0, -1, 0.0)),
        ([0, 0, 0], "no_signal", (0, -1, 0.0)),
        ([np.nan, 0, np.nan], "no_signal", (0, -1, 0.0)),
        ([0.4, 0.4, 0.4, 0.4], "flat", (0, 3, 0.4)),
        ([0.3], "single_frame", (0, 0, 0.3)),
        ([0.1, 0.3], None, (1, 1, 0.3)),
    ],
)
def test_fallbacks(scores, fallback, expected):
    frames = np.arange(len(scores))
    lo, hi, peak, _, info = select_response_window(
        frames, np.asarray(scores, float), RAW, max(len(scores), 0)
    )
    assert info["fallback"] == fallback
    assert (lo, hi, peak) == expected


def test_unsorted_frames_rejected():
    with pytest.raises(ValueError):
        select_response_window(np.array([0, 2, 1]), np.zeros(3), RAW, 5)


A, B, C = [0, 0, 1, 1], [10, 10, 12, 12], [20, 20, 22, 22]
NAN = [np.nan] * 4


def test_fill_nearest():
    boxes = np.array([A, NAN, NAN, B, C], float)
    s, e, out = fill_window_boxes(boxes, 0, 3, 3, "nearest")
    assert (s, e) == (0, 3)
    assert out.tolist() == [A, A, B, B]
    s, e, out = fill_window_boxes(np.array([A, NAN, B], float), 0, 2, 0, "nearest")
    assert out.tolist() == [A, A, B]  # tie -> the earlier box


def test_fill_shrink():
    boxes = np.array([A, NAN, B, C], float)
    assert fill_window_boxes(boxes, 0, 3, 2, "shrink")[:2] == (2, 3)
    assert fill_window_boxes(boxes, 0, 3, 0, "shrink")[:2] == (0, 0)
    assert fill_window_boxes(boxes, 0, 3, 1, "shrink")[:2] == (2, 3)  # peak box missing: longest run


def test_fill_empty_window_without_boxes():
    s, e, out = fill_window_boxes(np.array([NAN, NAN], float), 0, 1, 0, "nearest")
    assert e < s and out.shape == (0, 4)


def test_crop_occurrence_does_not_set_the_peak_bar():
    # the crop's own occurrence (frames 1-2, crop_frame 1) scores 1.0; the true last occurrence 0.7.
    # Without the crop frame: bar 0.8 * 1.0 drops 0.7 and the window is the crop's [1, 2].
    # With crop_frame=1 and exclusion 2: frames 0-3 do not set the max; max elsewhere 0.7 -> bar
    # 0.56; peaks 2 (1.0) and 6 (0.7) survive; the most recent is 6; window bar 0.49 -> [5, 7].
    x = [0.1, 1.0, 1.0, 0.1, 0.1, 0.5, 0.7, 0.6, 0.1, 0.1]
    cfg = PostprocessConfig(median_window=1, crop_exclusion=2)
    frames = np.arange(len(x))
    lo, hi, peak, _, info = select_response_window(frames, np.asarray(x), cfg, len(x))
    assert (lo, hi, peak) == (1, 2, 1.0)
    lo, hi, peak, _, info = select_response_window(frames, np.asarray(x), cfg, len(x), crop_frame=1)
    assert info["peak_reference"] == 0.7 and info["surviving_peaks"] == [2, 6]
    assert (lo, hi, peak) == (5, 7, 0.7)
    # -1 switches the rule off; a crop frame after the query frame excludes nothing in the window
    off = PostprocessConfig(median_window=1, crop_exclusion=-1)
    assert select_response_window(frames, np.asarray(x), off, len(x), crop_frame=1)[:3] == (1, 2, 1.0)
    assert select_response_window(frames, np.asarray(x), cfg, len(x), crop_frame=40)[:3] == (1, 2, 1.0)


def test_crop_exclusion_covering_every_frame_falls_back_to_the_global_max():
    # every processed frame is within 5 of the crop: the rule has nothing to compare with
    x = np.array([0.2, 1.0, 0.3, 0.75, 0.2])
    cfg = PostprocessConfig(median_window=1, crop_exclusion=5)
    lo, hi, peak, _, info = select_response_window(np.arange(5), x, cfg, 5, crop_frame=2)
    assert info["peak_reference"] == 1.0 and (lo, hi, peak) == (1, 1, 1.0)
