"""eval/diagnostics.py: the presence AUC against a brute-force count over pairs and hand-worked cases, the
window precision / recall, the per-GT-frame box statistics and size bins, and every failure cause on a
hand-made clip."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from eval.diagnostics import (
    EARLIER,
    GOOD,
    LOOSE_BOX,
    MISSED,
    ONLY_ABSENT,
    RAN_INTO_ABSENT,
    answer_vs_absent,
    box_centre_inside,
    box_summary,
    diagnose_query,
    failure_cause,
    frame_box_stats,
    longest_run,
    presence_auc,
    size_bins,
    summarize_diagnoses,
    window_composition,
    window_precision_recall,
    window_summary,
)


def brute_auc(scores, labels) -> float:
    """Every (positive, negative) pair: 1 when the positive scores higher, 1/2 on a tie."""
    pos = [s for s, y in zip(scores, labels, strict=True) if y]
    neg = [s for s, y in zip(scores, labels, strict=True) if not y]
    if not pos or not neg:
        return math.nan
    wins = sum(1.0 if p > n else 0.5 if p == n else 0.0 for p in pos for n in neg)
    return wins / (len(pos) * len(neg))


@pytest.mark.parametrize("seed", range(12))
def test_presence_auc_is_the_pairwise_count(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 60))
    scores = rng.integers(0, 6, n).astype(float) / 5  # few distinct values: many ties
    if seed % 3 == 0:
        scores = rng.normal(size=n)  # no ties
    labels = rng.random(n) < rng.uniform(0.1, 0.9)
    want = brute_auc(scores.tolist(), labels.tolist())
    got = presence_auc(scores, labels)
    assert (math.isnan(want) and math.isnan(got)) or got == pytest.approx(want, abs=1e-12)


def test_presence_auc_hand_worked():
    # positives 0.35, 0.8 against negatives 0.1, 0.4: 0.35 beats 0.1 only, 0.8 beats both -> 3 of 4 pairs
    assert presence_auc([0.1, 0.4, 0.35, 0.8], [0, 0, 1, 1]) == 0.75
    # positive 1 ties negative 1 (1/2) and loses to 2 (0): 0.5 / 2 pairs
    assert presence_auc([1, 1, 2], [1, 0, 0]) == 0.25
    assert presence_auc([3, 3, 3, 3], [1, 0, 1, 0]) == 0.5  # all tied
    assert presence_auc([0, 1, 2, 3], [0, 0, 1, 1]) == 1.0
    assert presence_auc([0, 1, 2, 3], [1, 1, 0, 0]) == 0.0
    assert math.isnan(presence_auc([0.2, 0.3], [1, 1]))  # no negative
    assert math.isnan(presence_auc([0.2, 0.3], [0, 0]))  # no positive
    assert math.isnan(presence_auc([], []))


def test_presence_auc_depends_on_the_order_only():
    rng = np.random.default_rng(5)
    s, y = rng.normal(size=40), rng.random(40) < 0.4
    assert presence_auc(np.exp(3 * s) + 7, y) == pytest.approx(presence_auc(s, y), abs=1e-15)
    assert presence_auc(-s, y) == pytest.approx(1 - presence_auc(s, y), abs=1e-12)


def test_presence_auc_bad_input():
    with pytest.raises(ValueError, match="finite"):
        presence_auc([0.1, float("nan")], [1, 0])
    with pytest.raises(ValueError, match="differ in length"):
        presence_auc([0.1, 0.2], [1])


# the hand-made clip: 30 frames, the target shown at 3..6 (an earlier occurrence) and 15..20 (the GT
# response track, the last occurrence before the query frame 25)
PRESENT = np.zeros(30, bool)
PRESENT[3:7] = True
PRESENT[15:21] = True
GT = list(range(15, 21))


def test_answer_vs_absent_leaves_out_the_earlier_occurrence():
    frames = list(range(0, 25, 2))  # every other frame searched: 0, 2, ..., 24
    scores = [float(f) for f in frames]
    s, y = answer_vs_absent(frames, scores, GT, PRESENT)
    # 4 and 6 show the earlier occurrence: dropped; 16, 18, 20 on the GT track; the rest absent
    assert s.tolist() == [0, 2, 8, 10, 12, 14, 16, 18, 20, 22, 24]
    assert y.tolist() == [False] * 6 + [True] * 3 + [False] * 2
    # positives 16, 18, 20 beat the 6 negatives below them and lose to 22, 24: 18 of 24 pairs
    assert presence_auc(s, y) == 18 / 24
    with pytest.raises(ValueError, match="outside the 30 frames"):
        answer_vs_absent([29, 30], [0.0, 0.0], GT, PRESENT)


def test_window_precision_recall_hand_worked():
    assert window_precision_recall(range(13, 21), GT) == (6 / 8, 1.0)
    assert window_precision_recall([18, 19, 20, 21, 22], GT) == (3 / 5, 3 / 6)
    p, r = window_precision_recall([], GT)
    assert math.isnan(p) and r == 0.0
    assert window_precision_recall([1, 2], GT) == (0.0, 0.0)


@pytest.mark.parametrize("seed", range(6))
def test_window_precision_recall_brute_force(seed):
    rng = np.random.default_rng(seed)
    w = set(rng.integers(0, 20, rng.integers(1, 12)).tolist())
    g = set(rng.integers(0, 20, rng.integers(1, 12)).tolist())
    both = sum(1 for f in w if f in g)
    assert window_precision_recall(sorted(w), sorted(g)) == (both / len(w), both / len(g))


def test_window_summary_mean_pooled_and_empty():
    # (window, searched GT, overlap): 3 of 5 and all 3 GT; an empty window with 4 GT; 1 of 4 and 1 of 2 GT
    s = window_summary([5, 0, 4], [3, 4, 2], [3, 0, 1])
    assert s["precision"] == pytest.approx((3 / 5 + 1 / 4) / 2)
    assert s["recall"] == pytest.approx((1 + 1 / 2) / 2)  # the empty window is left out of the mean
    assert s["precision_pooled"] == pytest.approx(4 / 9)
    assert s["recall_pooled"] == pytest.approx(4 / 9)  # its 4 GT frames count here
    assert (s["empty_windows"], s["queries"]) == (1, 3)
    s = window_summary([0, 0], [3, 1], [0, 0])
    assert math.isnan(s["precision"]) and math.isnan(s["recall"]) and s["recall_pooled"] == 0.0


G = [10.0, 20.0, 50.0, 50.0]  # 40 x 30


def test_frame_box_stats_hand_worked():
    pred = np.array([
        G,                         # exact: centre in, IoU 1, ratio 1
        [-10.0, 5.0, 70.0, 65.0],  # 80 x 60 around it: centre (30, 35) in, IoU 1200 / 4800, ratio 4
        [30.0, 20.0, 70.0, 50.0],  # 20 px right: centre (50, 35) on the right edge (in), IoU 600 / 1800
        [60.0, 20.0, 100.0, 50.0],  # beside it: centre (80, 35) out, IoU 0, ratio 1
        [np.nan] * 4,              # no box
    ])
    st = frame_box_stats(pred, np.array([G] * 5))
    assert st["centre_in"].tolist() == [True, True, True, False, False]
    assert st["iou"] == pytest.approx([1.0, 0.25, 1 / 3, 0.0, 0.0])
    assert st["area_ratio"][:4] == pytest.approx([1.0, 4.0, 1.0, 1.0]) and np.isnan(st["area_ratio"][4])
    assert box_centre_inside(np.array([[50.0, 50.0, 52.0, 52.0]]), np.array([G])).tolist() == [False]


def test_box_summary_hand_worked():
    c = np.array([True, True, True, False, False])
    iou = np.array([1.0, 0.25, 0.6, 0.7, 0.0])
    ratio = np.array([1.0, 2.0, 3.0, 4.0, np.nan])
    s = box_summary(c, iou, ratio)
    assert s["frames"] == 5 and s["centre_in_box"] == 3 / 5 and s["iou50"] == 3 / 5
    assert s["iou50_given_centre"] == 2 / 3  # 1.0 and 0.6 of the three centre-in frames
    # linear quartiles of 1, 2, 3, 4: positions 0.75, 1.5, 2.25
    assert (s["area_ratio_q1"], s["area_ratio_median"], s["area_ratio_q3"]) == (1.75, 2.5, 3.25)
    e = box_summary(np.zeros(0, bool), np.zeros(0), np.zeros(0))
    assert e["frames"] == 0 and all(math.isnan(v) for k, v in e.items() if k != "frames")


def test_size_bins_edges():
    # a 100 x 100 frame (10,000 px): 49 px < 0.5 %; 50 px = 0.5 % and 200 px = 2 % are the middle bin
    gt = np.array([[0, 0, 7, 7], [0, 0, 5, 10], [0, 0, 20, 10], [0, 0, 201, 1], [0, 0, 50, 50]], float)
    assert size_bins(gt, 10_000.0).tolist() == [0, 1, 1, 2, 2]
    assert size_bins(gt[:2], [np.nan, 10_000.0]).tolist() == [-1, 1]


@pytest.mark.parametrize("seed", range(5))
def test_longest_run_brute_force(seed):
    m = (np.random.default_rng(seed).random(40) < 0.6).tolist()
    want = max((len(list(g)) for k, g in itertools.groupby(m) if k), default=0)
    assert longest_run(m) == want


def test_longest_run_hand_worked():
    assert longest_run([]) == 0 and longest_run([0, 0]) == 0
    assert longest_run([1, 1, 0, 1, 1, 1, 0]) == 3 and longest_run([1, 1, 1]) == 3


def _ious(window, good=()):
    return [0.8 if f in good else (0.2 if f in GT else np.nan) for f in window]


def test_failure_cause_each_rule():
    w = list(range(15, 21))
    assert failure_cause([], GT, PRESENT, []) == MISSED
    assert failure_cause([9, 10, 11], GT, PRESENT, _ious([9, 10, 11])) == ONLY_ABSENT
    # 2..7: the earlier occurrence (3..6) and absent frames, not one GT frame
    assert failure_cause(range(2, 8), GT, PRESENT, _ious(range(2, 8))) == EARLIER
    # 12..20: three absent frames in a row (12, 13, 14) before the GT track
    win = list(range(12, 21))
    assert failure_cause(win, GT, PRESENT, _ious(win, good=GT)) == RAN_INTO_ABSENT
    # 13..20: two absent (13, 14): a run of 2 and 2 / 8 = 25 %, neither above its limit
    win = list(range(13, 21))
    assert failure_cause(win, GT, PRESENT, _ious(win, good=GT)) == GOOD
    # the GT track is right, 2 of its 6 frames with IoU >= 0.5: loose; 3 of 6 is half: good
    assert failure_cause(w, GT, PRESENT, _ious(w, good=(15, 16))) == LOOSE_BOX
    assert failure_cause(w, GT, PRESENT, _ious(w, good=(15, 16, 17))) == GOOD


def test_failure_cause_absent_share_without_a_long_run():
    present = np.zeros(30, bool)
    present[12] = True  # another sighting of the target
    present[15:18] = True
    gt = [15, 16, 17]
    # 10..17: absent 10, 11, 13, 14 (runs of 2): 4 of 8 = 50 % > 25 %
    win = list(range(10, 18))
    assert failure_cause(win, gt, present, [0.9 if f in gt else np.nan for f in win]) == RAN_INTO_ABSENT


def test_failure_cause_gt_frames_count_as_present():
    present = np.zeros(30, bool)  # frame truth that misses the GT track: the annotation wins
    assert failure_cause(GT, GT, present, [0.9] * len(GT)) == GOOD
    with pytest.raises(ValueError, match="outside the 30 frames"):
        failure_cause([30], GT, present, [0.9])


def _hand_query():
    """The hand-made clip's query with a score curve, per-frame boxes and a predicted window."""
    frames = list(range(25))  # every frame before the query frame 25
    scores = np.full(25, 0.1)
    scores[3:7] = 0.9  # high on the earlier occurrence (left out of the AUC)
    scores[15:21] = 0.8
    scores[22] = 0.8  # one absent frame ties the GT frames
    boxes = np.full((25, 4), np.nan)
    boxes[15:21] = G
    boxes[17] = [-10.0, 5.0, 70.0, 65.0]  # 4x the area, IoU 0.25
    gt_boxes = np.array([G] * 6)
    window = list(range(16, 23))  # 16..22: five GT frames and two absent (21, 22)
    window_boxes = np.array([G] * 7)
    return diagnose_query(frames, scores, boxes, window, window_boxes, GT, gt_boxes, PRESENT, 1200.0 / 0.01)


def test_diagnose_query_hand_worked():
    d = _hand_query()
    # 6 positives (0.8) against 15 negatives: 14 at 0.1 (won), one at 0.8 (tied): (6 * 14 + 6 * 0.5) / 90
    assert d.presence_auc == pytest.approx((84 + 3) / 90)
    assert d.auc_labels.sum() == 6 and d.auc_labels.size == 21
    assert (d.window, d.gt, d.overlap) == (7, 6, 5)
    assert (d.precision, d.recall) == (5 / 7, 5 / 6)
    assert d.centre_in.all() and d.iou.tolist() == pytest.approx([1, 1, 0.25, 1, 1, 1])
    assert d.area_ratio.tolist() == pytest.approx([1, 1, 4, 1, 1, 1])
    assert d.size_bin.tolist() == [1] * 6  # 1200 px of 120,000 = 1 %
    assert d.cause == RAN_INTO_ABSENT  # absent 21, 22: a run of 2, but 2 of 7 frames = 29 % > 25 %


def test_summarize_diagnoses_mean_and_pooled():
    first = _hand_query()
    # a second query: GT 2..3 of a 6-frame clip, scores reversed (AUC 0), the window empty, no frame area
    present = np.array([0, 0, 1, 1, 0, 0], bool)
    scores = [0.9, 0.9, 0.1, 0.1, 0.9, 0.9]
    boxes = np.full((6, 4), np.nan)
    second = diagnose_query(range(6), scores, boxes, [], np.zeros((0, 4)), [2, 3], np.array([G, G]),
                            present, np.nan)
    assert second.presence_auc == 0.0 and second.cause == MISSED and second.size_bin.tolist() == [-1, -1]
    s = summarize_diagnoses([first, second])
    assert s["queries"] == 2 and s["presence"]["queries"] == 2
    assert s["presence"]["auc"] == pytest.approx((87 / 90 + 0.0) / 2)
    pooled = brute_auc(np.r_[first.auc_scores, second.auc_scores].tolist(),
                       np.r_[first.auc_labels, second.auc_labels].tolist())
    assert s["presence"]["auc_pooled"] == pytest.approx(pooled)
    assert s["window"]["precision"] == pytest.approx(5 / 7) and s["window"]["empty_windows"] == 1
    assert s["window"]["recall_pooled"] == pytest.approx(5 / 8)
    # 6 + 2 searched GT frames; the second query's have no box and no size bin
    assert s["frames"]["all"]["frames"] == 8 and s["frames"]["all"]["centre_in_box"] == 6 / 8
    assert s["frames"]["area_0.5to2pct"]["frames"] == 6 and s["frames"]["area_gt2pct"]["frames"] == 0
    assert s["frames"]["area_0.5to2pct"]["iou50"] == 5 / 6
    assert s["causes"] == {MISSED: 1, ONLY_ABSENT: 0, EARLIER: 0, RAN_INTO_ABSENT: 1, LOOSE_BOX: 0, GOOD: 0}


def _in_view(*frames: int) -> np.ndarray:
    m = np.zeros(30, bool)
    m[list(frames)] = True
    return m


def test_answer_vs_absent_leaves_out_in_view_frames():
    frames = list(range(0, 25, 2))
    scores = [float(f) for f in frames]
    # 22 and 24 (absent, but the target half in view) leave the negatives; GT frames stay whatever it says
    s, y = answer_vs_absent(frames, scores, GT, PRESENT, _in_view(16, 22, 24))
    assert s.tolist() == [0, 2, 8, 10, 12, 14, 16, 18, 20]
    assert y.tolist() == [False] * 6 + [True] * 3
    assert presence_auc(s, y) == 1.0  # the two negatives above the positives were the in-view ones
    with pytest.raises(ValueError, match="in_view has 29 frames"):
        answer_vs_absent(frames, scores, GT, PRESENT, np.zeros(29, bool))


def test_window_composition_hand_worked():
    # 2..22: on GT 15..20 (6), the earlier occurrence 3..6 (4), in view 7, 8, 21 (3), absent the rest (8)
    assert window_composition(range(2, 23), GT, PRESENT, _in_view(7, 8, 21, 25)) == (6, 4, 3, 8)
    assert window_composition([], GT, PRESENT, _in_view()) == (0, 0, 0, 0)


def test_failure_cause_in_view_frames_show_the_target():
    win = list(range(12, 21))  # 12, 13, 14 absent before the GT track: ran into absent frames
    ious = _ious(win, good=GT)
    assert failure_cause(win, GT, PRESENT, ious) == RAN_INTO_ABSENT
    assert failure_cause(win, GT, PRESENT, ious, _in_view(12, 13, 14)) == GOOD
    assert failure_cause(win, GT, PRESENT, ious, _in_view(13)) == GOOD  # runs of 1 and 1, 2 of 9 absent
    assert failure_cause([9, 10], GT, PRESENT, _ious([9, 10]), _in_view(9)) == EARLIER  # shown, not on GT


def test_diagnose_query_with_in_view():
    d = _hand_query()
    assert d.cause_in_view_out == "" and math.isnan(d.presence_auc_in_view_out)
    frames, scores = list(range(25)), np.full(25, 0.1)
    scores[15:21] = 0.8
    scores[22] = 0.8  # ties the GT frames: in view, so it leaves the AUC's negatives
    boxes = np.full((25, 4), np.nan)
    boxes[15:21] = G
    window = list(range(16, 23))
    d = diagnose_query(frames, scores, boxes, window, np.array([G] * 7), GT, np.array([G] * 6), PRESENT,
                       1200.0 / 0.01, _in_view(21, 22))
    assert d.presence_auc == pytest.approx(87 / 90)  # the plain number does not read in_view
    assert d.presence_auc_in_view_out == 1.0 and d.auc_left_out == 2  # 21 and 22 leave the 15 negatives
    assert (d.window_other, d.window_in_view, d.window_absent) == (0, 2, 0)
    assert d.cause == RAN_INTO_ABSENT and d.cause_in_view_out == GOOD
    s = summarize_diagnoses([d])
    iv = s["in_view"]
    assert iv["queries"] == 1 and iv["auc"] == 1.0 and iv["frames_left_out"] == 2
    assert (iv["window_other"], iv["window_in_view"], iv["window_absent"]) == (0.0, 2 / 7, 0.0)
    assert iv["causes"][GOOD] == 1
    assert "in_view" not in summarize_diagnoses([_hand_query()])
