"""Property tests of the VQ2D scorer (hypothesis)."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from eagle_cli.vq2d.challenge import annotations_to_predictions
from eval.vq2d import evaluate_vq2d
from tests.test_eval_vq2d_reference import files_from_case

pos_coord = st.floats(0, 1500, allow_nan=False).map(lambda v: round(v, 2))
size = st.floats(1, 300, allow_nan=False).map(lambda v: round(v, 2))


@st.composite
def gt_tracks(draw, max_queries=25):
    n = draw(st.integers(1, max_queries))
    out = []
    for _ in range(n):
        s, L = draw(st.integers(0, 500)), draw(st.integers(1, 25))
        out.append([(f, draw(pos_coord), draw(pos_coord), draw(size), draw(size)) for f in range(s, s + L)])
    return out


def case_from(tracks, preds, scores):
    return [(g, p, s) for g, p, s in zip(tracks, preds, scores, strict=True)]


@settings(max_examples=60, deadline=None)
@given(gt_tracks(), st.sampled_from([1.0, 0.3]))
def test_gt_as_predictions_scores_perfectly(tracks, score):
    gt, _ = files_from_case(case_from(tracks, [[] for _ in tracks], [0.0] * len(tracks)))
    m = evaluate_vq2d(gt, annotations_to_predictions(gt, score=score)).metrics
    # Every detection is a TP at precision 1, so AP is the sum of the recall steps 1/N. Summed in
    # floating point (numpy pairwise, as the official scorer does) that is 1 only up to rounding:
    # e.g. N = 24 gives 0.9999999999999999 in the official scorer too.
    n = len(tracks)
    mrec = np.concatenate([[0.0], np.arange(1, n + 1) / n])
    expected_ap = float(np.sum(mrec[1:] - mrec[:-1]))
    assert m["tAP_25"] == expected_ap and m["stAP_25"] == expected_ap
    assert m["tAP"] == pytest.approx(1.0, abs=1e-12) and m["stAP"] == pytest.approx(1.0, abs=1e-12)
    assert (m["recovery"], m["success"], m["num_queries"]) == (100.0, 100.0, n)


@st.composite
def scored_case(draw):
    tracks = draw(gt_tracks())
    preds = []
    for t in tracks:
        s = max(0, t[0][0] + draw(st.integers(-6, 6)))
        L = draw(st.integers(0, 25))
        dx = draw(st.integers(-30, 30))
        preds.append(
            [
                (f, int(t[0][1]) + dx, int(t[0][2]), int(t[0][1] + t[0][3]) + dx, int(t[0][2] + t[0][4]))
                for f in range(s, s + L)
            ]
        )
    scores = draw(
        st.lists(st.floats(0, 1, allow_nan=False), min_size=len(tracks), max_size=len(tracks), unique=True)
    )
    perm = draw(st.permutations(range(len(tracks))))
    return case_from(tracks, preds, scores), perm


@settings(max_examples=60, deadline=None)
@given(scored_case())
def test_permuting_queries_with_distinct_scores_changes_nothing(case_perm):
    case, perm = case_perm
    gt, pred = files_from_case(case)
    gt2, pred2 = files_from_case([case[i] for i in perm])
    assert evaluate_vq2d(gt, pred).metrics == evaluate_vq2d(gt2, pred2).metrics


@settings(max_examples=40, deadline=None)
@given(scored_case())
def test_match_uid_finds_shuffled_predictions(case_perm):
    case, perm = case_perm
    gt, pred = files_from_case(case)
    shuffled = copy.deepcopy(pred)
    shuffled["results"]["videos"] = [pred["results"]["videos"][i] for i in perm]
    assert evaluate_vq2d(gt, shuffled, match="uid").metrics == evaluate_vq2d(gt, pred).metrics


@settings(max_examples=60, deadline=None)
@given(gt_tracks(), st.integers(1, 3))
def test_frame_shifts_change_tiou_as_the_inclusive_formula_says(tracks, k):
    # shifting a track of L frames by k: inter = max(L - k, 0) frames, union = L + k (if overlapping)
    shifted = [[(f + k, x, y, x + w, y + h) for f, x, y, w, h in t] for t in tracks]
    gt, pred = files_from_case(case_from(tracks, shifted, [1.0] * len(tracks)))
    r = evaluate_vq2d(gt, pred)
    for i, t in enumerate(tracks):
        L = len(t)
        expected = (L - k) / (L + k) if k < L else 0.0
        assert r.per_query.iou.tiou[i] == expected


def test_scores_only_matter_through_their_order():
    rng = np.random.default_rng(0)
    tracks = [[(f, 10.0, 10.0, 50.0, 50.0) for f in range(s, s + 5)] for s in rng.integers(0, 50, 30)]
    preds = [
        [(f, 10, 10, 60, 60) for f in range(s + int(rng.integers(-3, 3)), s + 5)]
        for s in (t[0][0] for t in tracks)
    ]
    scores = rng.random(30)
    a = evaluate_vq2d(*files_from_case(case_from(tracks, preds, scores.tolist()))).metrics
    b = evaluate_vq2d(*files_from_case(case_from(tracks, preds, (scores**3 * 7 + 1).tolist()))).metrics
    assert a == b
