"""`postprocess.rule = presence`: the two-class split, calibrated P(present), windows that end at absence,
and the calibration fit (hand-worked cases, brute force, a round trip)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from eagle_cli.config import EagleConfig, PostprocessConfig
from eagle_cli.vq2d.calibration import fit_presence_calibration, log_loss
from eagle_cli.vq2d.postprocess import (
    crop_occurrence,
    curve_units,
    present_runs,
    select_presence_window,
    select_response_window,
    two_class_split,
)

REPO = Path(__file__).resolve().parents[1]


def cfg(**kw: object) -> PostprocessConfig:
    # median filter off so that each hand-worked curve is what the rule sees
    base = {"rule": "presence", "median_window": 1, "presence_slope": 8.0, "presence_offset": 0.0,
            "presence_threshold": 0.5, "presence_extend": 0.5, "absent_gap": 2, "crop_exclusion": -1}
    return PostprocessConfig(**{**base, **kw})


def test_two_class_split_is_otsus_by_brute_force() -> None:
    rng = np.random.default_rng(3)
    for _ in range(300):
        x = rng.integers(0, 7, rng.integers(2, 12)).astype(float)
        t, lo, hi = two_class_split(x)
        between = {c: (x <= c).sum() * (x > c).sum() * (x[x > c].mean() - x[x <= c].mean()) ** 2
                   for c in np.unique(x)[:-1]}
        if not between:
            assert (t, lo, hi) == (x[0], x[0], x[0])
            continue
        assert between[t] >= max(between.values()) * (1 - 1e-12)
        assert lo == pytest.approx(x[x <= t].mean()) and hi == pytest.approx(x[x > t].mean())


def test_two_class_split_hand_worked() -> None:
    # {0.1, 0.1, 0.2} against {0.8, 0.9}: the split after 0.2; class means 0.4/3 and 0.85
    t, lo, hi = two_class_split(np.array([0.8, 0.1, 0.9, 0.2, 0.1]))
    assert (t, lo, hi) == (0.2, pytest.approx(0.4 / 3), pytest.approx(0.85))


def test_units_put_the_class_means_at_minus_and_plus_one_half() -> None:
    s = np.array([0.1, 0.1, 0.2, 0.8, 0.9])
    u, split = curve_units(s, np.arange(5), cfg())
    lo, hi = 0.4 / 3, 0.85
    assert (split["low_mean"], split["high_mean"]) == (pytest.approx(lo), pytest.approx(hi))
    assert u == pytest.approx((s - (lo + hi) / 2) / (hi - lo))
    assert np.mean(u[:3]) == pytest.approx(-0.5) and np.mean(u[3:]) == pytest.approx(0.5)


def test_the_crop_occurrence_does_not_set_the_split() -> None:
    # frames 0-4 hold the crop's own occurrence (1.0); elsewhere 0.2 (absent) and 0.6 (the target)
    s = np.array([1.0] * 5 + [0.2] * 4 + [0.6] * 2 + [0.2] * 4)
    u_all, all_split = curve_units(s, np.arange(15), cfg(crop_exclusion=-1))
    u_far, split = curve_units(s, np.arange(15), cfg(crop_exclusion=4), crop_frame=2)
    # left out, the target is the high class alone: its mean, 0.6, sits at +1/2
    assert (split["low_mean"], split["high_mean"]) == (pytest.approx(0.2), pytest.approx(0.6))
    assert u_far[9] == pytest.approx(0.5)
    # kept, the crop's 1.0 pulls the high mean to 6.2 / 7 and the target's u down to about 0.08
    assert all_split["high_mean"] == pytest.approx(6.2 / 7)
    assert u_all[9] == pytest.approx((0.6 - (0.2 + 6.2 / 7) / 2) / (6.2 / 7 - 0.2))


def test_crop_occurrence_is_the_run_above_the_split_through_the_crop() -> None:
    s = np.array([0.1, 0.9, 0.8, 0.7, 0.1, 0.9, 0.1])
    fr = np.arange(7)
    assert crop_occurrence(s, fr, 0.5, crop_frame=2, reach=3).tolist() == [0, 1, 1, 1, 0, 0, 0]
    # the crop before the first searched frame: the nearest one (0) is below the split
    assert not crop_occurrence(s, fr, 0.5, crop_frame=-1, reach=3).any()
    # the crop beyond the searched frames by more than `reach`: nothing is its occurrence
    assert not crop_occurrence(s, fr, 0.5, crop_frame=12, reach=3).any()
    assert crop_occurrence(s, fr, 0.5, crop_frame=5, reach=3).tolist() == [0, 0, 0, 0, 0, 1, 0]
    # the crop 2 frames past the last searched frame, which is below the split
    assert not crop_occurrence(s, fr, 0.5, crop_frame=8, reach=3).any()
    # a hole in the processed frame numbers ends the run
    assert crop_occurrence(s, np.array([0, 1, 2, 9, 10, 11, 12]), 0.5, 1, 3).tolist() == [0, 1, 1, 0, 0, 0, 0]


# frames 2-11: the crop's own occurrence (1.0), longer than the crop_exclusion of 2 around its frame 6;
# frames 16-18: the target's last occurrence (0.5), weaker; 0.2 elsewhere (absent)
CROP_RUN = np.array([0.2] * 2 + [1.0] * 10 + [0.2] * 4 + [0.5] * 3 + [0.2] * 3)


def test_the_whole_crop_occurrence_is_left_out_of_the_split() -> None:
    # near: frames 4-8 are left out; of the other 17, splitting {0.2 x 9, 0.5 x 3} from {1.0 x 5} (between-
    # class 12 x 5 x 0.725^2 = 31.5) beats {0.2 x 9} from {0.5 x 3, 1.0 x 5} (9 x 8 x 0.6125^2 = 27.0), so the
    # target falls in the low class
    u_near, near = curve_units(CROP_RUN, np.arange(22), cfg(crop_exclusion=2, presence_crop_split="near"), 6)
    assert (near["low_mean"], near["high_mean"]) == (pytest.approx(3.3 / 12), pytest.approx(1.0))
    # occurrence: frames 2-11 are left out, and the target is the high class alone
    u_occ, occ = curve_units(CROP_RUN, np.arange(22), cfg(crop_exclusion=2), 6)
    assert (occ["split"], occ["low_mean"], occ["high_mean"]) == (0.2, pytest.approx(0.2), pytest.approx(0.5))
    assert u_occ[16] == pytest.approx(0.5) and u_occ[0] == pytest.approx(-0.5)
    assert u_near[16] == pytest.approx((0.5 - (3.3 / 12 + 1.0) / 2) / (1.0 - 3.3 / 12))


def test_a_weaker_last_occurrence_survives_a_strong_crop_occurrence() -> None:
    fr = np.arange(22)
    lo, hi, *_ = select_presence_window(fr, CROP_RUN, cfg(crop_exclusion=2), query_frame=22, crop_frame=6)
    assert (lo, hi) == (16, 18)
    # near: the target's P = sigmoid(8 x -0.19) = 0.18 reads absent, and the crop's occurrence is the window
    lo, hi, *_ = select_presence_window(fr, CROP_RUN, cfg(crop_exclusion=2, presence_crop_split="near"),
                                        query_frame=22, crop_frame=6)
    assert (lo, hi) == (2, 11)
    # without a crop frame nothing is left out, whatever the setting
    a = curve_units(CROP_RUN, fr, cfg(crop_exclusion=2))
    b = curve_units(CROP_RUN, fr, cfg(crop_exclusion=2, presence_crop_split="near"))
    assert a[1] == b[1] and np.array_equal(a[0], b[0])


def test_a_crop_occurrence_that_is_the_only_one_keeps_the_first_split() -> None:
    # the crop (frame 15) inside the only occurrence, 10-19 (0.9); elsewhere background noise 0.1 / 0.2
    s = np.where(np.arange(40) % 2 == 0, 0.1, 0.2)
    s[10:20] = 0.9
    fr = np.arange(40)
    # the first split is the occurrence against the background: spread 0.9 - 0.15 = 0.75; without the
    # occurrence, the background splits into 0.1 against 0.2, spread 0.1: 0.13 of the first, under 0.3
    u, split = curve_units(s, fr, cfg(crop_exclusion=2), 15)
    assert (split["low_mean"], split["high_mean"]) == (pytest.approx(0.15), pytest.approx(0.9))
    lo, hi, *_ = select_presence_window(fr, s, cfg(crop_exclusion=2), query_frame=40, crop_frame=15)
    assert (lo, hi) == (10, 19)
    # with no contrast asked of the rest, the noise's 0.2 frames read present (u = +1/2, P = 0.98), one
    # frame apart, and the window runs through the whole background: frames 1-39
    off = cfg(crop_exclusion=2, presence_crop_contrast=0.0)
    assert curve_units(s, fr, off, 15)[1]["high_mean"] == pytest.approx(0.2)
    lo, hi, *_ = select_presence_window(fr, s, off, query_frame=40, crop_frame=15)
    assert (lo, hi) == (1, 39)


def test_present_runs_merge_across_short_gaps_only() -> None:
    on = np.array([1, 1, 0, 0, 1, 0, 0, 0, 1, 1], bool)
    assert present_runs(on, np.arange(10), gap=2) == [(0, 4), (8, 9)]
    assert present_runs(on, np.arange(10), gap=3) == [(0, 9)]
    assert present_runs(on, np.arange(10), gap=0) == [(0, 1), (4, 4), (8, 9)]
    # a hole in the processed frame numbers is never bridged
    assert present_runs(np.array([1, 0, 1], bool), np.array([0, 1, 5]), gap=2) == [(0, 0), (2, 2)]


def test_a_run_of_absent_frames_ends_the_window() -> None:
    # present 10-19, then 5 absent frames, then a 3-frame tail that looks present again: the window is
    # the tail alone (most recent), never 10-27 across the 5 absent frames
    s = np.full(30, 0.1)
    s[10:20] = 0.9
    s[25:28] = 0.9
    lo, hi, score, _, info = select_presence_window(np.arange(30), s, cfg(), query_frame=30)
    assert (lo, hi) == (25, 27) and info["fallback"] is None
    # with a gap limit of 5 the two runs are one occurrence
    lo, hi, _, _, _ = select_presence_window(np.arange(30), s, cfg(absent_gap=5), query_frame=30)
    assert (lo, hi) == (10, 27)


def test_a_later_weak_occurrence_beats_an_earlier_strong_one() -> None:
    s = np.full(40, 0.1)
    s[5:15] = 0.95  # strong
    s[30:34] = 0.6  # weak, later, but above the split
    lo, hi, score, _, _ = select_presence_window(np.arange(40), s, cfg(), query_frame=40)
    assert (lo, hi) == (30, 33)
    # the paper's relative rule keeps only peaks above 0.8 x max and so returns the strong one
    rel = PostprocessConfig(median_window=1, crop_exclusion=-1)
    lo_r, hi_r, _, _, _ = select_response_window(np.arange(40), s, rel, query_frame=40)
    assert (lo_r, hi_r) == (5, 14)
    # the window's mean P is sigmoid(8 u) with u = (0.6 - (0.1 + m_hi) / 2) / (m_hi - 0.1); the default
    # query score ('contrast') multiplies it by the split's spread m_hi - 0.1, 'mean_p' is P alone
    m_hi = (10 * 0.95 + 4 * 0.6) / 14
    u = (0.6 - (0.1 + m_hi) / 2) / (m_hi - 0.1)
    p = 1 / (1 + np.exp(-8 * u))
    assert score == pytest.approx(p * (m_hi - 0.1))
    *_, score_p, _, _ = select_presence_window(np.arange(40), s, cfg(presence_score="mean_p"), query_frame=40)
    assert score_p == pytest.approx(p)


def test_the_contrast_score_ranks_the_clearer_query_first() -> None:
    # two queries whose windows sit at the same place on their own scales (u = +1/2, the same P), one
    # standing out by 0.8 from its background, the other by 0.1
    clear, faint = np.full(30, 0.1), np.full(30, 0.5)
    clear[20:25], faint[20:25] = 0.9, 0.6
    p = 1 / (1 + np.exp(-8 * 0.5))
    scores = {}
    for kind in ("contrast", "mean_p"):
        for name, curve in (("clear", clear), ("faint", faint)):
            lo, hi, scores[kind, name], _, _ = select_presence_window(
                np.arange(30), curve, cfg(presence_score=kind), query_frame=30)
            assert (lo, hi) == (20, 24)
    assert scores["mean_p", "clear"] == pytest.approx(p) and scores["mean_p", "faint"] == pytest.approx(p)
    assert scores["contrast", "clear"] == pytest.approx(0.8 * p)
    assert scores["contrast", "faint"] == pytest.approx(0.1 * p)


def test_hysteresis_extends_an_occurrence_but_never_starts_one() -> None:
    s = np.full(30, 0.1)
    s[10:13] = 0.3  # weak shoulder
    s[13:16] = 0.9  # the seed
    s[22:24] = 0.3  # weak alone: extends nothing, starts nothing
    c = cfg(presence_extend=0.05, presence_offset=0.0)
    lo, hi, _, _, _ = select_presence_window(np.arange(30), s, c, query_frame=30)
    assert (lo, hi) == (10, 15)


def test_nothing_present_and_empty_inputs() -> None:
    lo, hi, score, _, info = select_presence_window(np.arange(5), np.zeros(5), cfg(), query_frame=5)
    assert hi < lo and score == 0.0 and info["fallback"] == "no_signal"
    lo, hi, _, _, info = select_presence_window(np.arange(5), np.ones(5), cfg(), query_frame=0)
    assert hi < lo and info["fallback"] == "no_frames"
    # a flat curve has no split: u = 0 everywhere, P = sigmoid(offset) < threshold -> the likeliest frame
    lo, hi, _, _, info = select_presence_window(np.arange(5), np.ones(5), cfg(presence_offset=-1.0),
                                                query_frame=5)
    assert lo == hi and info["fallback"] == "none_present"


def test_the_window_stops_before_the_query_frame() -> None:
    s = np.full(20, 0.1)
    s[12:20] = 0.9
    lo, hi, _, _, _ = select_presence_window(np.arange(20), s, cfg(), query_frame=16)
    assert (lo, hi) == (12, 15)


def test_calibration_fit_recovers_a_known_logistic() -> None:
    rng = np.random.default_rng(0)
    u = rng.normal(0.0, 1.0, 200_000)
    y = (rng.random(u.size) < 1 / (1 + np.exp(-(4.0 * u - 0.5)))).astype(float)
    slope, offset = fit_presence_calibration(u, y)
    assert slope == pytest.approx(4.0, abs=0.06) and offset == pytest.approx(-0.5, abs=0.03)
    # the fit is the likelihood's minimum: nudging either parameter costs
    best = log_loss(u, y, slope, offset)
    for ds, do in ((0.05, 0), (-0.05, 0), (0, 0.05), (0, -0.05)):
        assert log_loss(u, y, slope + ds, offset + do) > best


def test_calibration_fit_refuses_one_class() -> None:
    with pytest.raises(ValueError):
        fit_presence_calibration(np.arange(3.0), np.ones(3))


def test_the_config_defaults_are_the_shipped_calibration() -> None:
    """The defaults of postprocess.presence_slope / presence_offset are the file `make calibrate-presence`
    writes, which names the dev sets it was fitted on (and no held-out set)."""
    shipped = json.loads((REPO / "eagle_cli" / "vq2d" / "presence_calibration.json").read_text())
    pp = EagleConfig().postprocess
    assert (pp.presence_slope, pp.presence_offset) == (shipped["slope"], shipped["offset"])
    names = [s["dataset"] for s in shipped["fitted_on"]]
    assert names and all("heldout" not in n for n in names)
