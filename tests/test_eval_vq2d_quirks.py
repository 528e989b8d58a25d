"""Hand-worked examples, one per quirk of the official VQ2D scorer (evaluation reference 2.9, Q1-Q12)."""

from __future__ import annotations

import numpy as np
import pytest

from eval.ap import interpolated_prec_rec
from eval.iou import segment_iou
from eval.pairwise_sum import pairwise_sum
from eval.vq2d import evaluate_vq2d
from tests.test_eval_vq2d_reference import files_from_case

SQ = (0, 0, 10, 10)  # a 10x10 GT box at the origin, as (x, y, w, h)


def gt_track(start, length, box=SQ):
    return [(f, *box) for f in range(start, start + length)]


def pred_track(start, length, box=(0, 0, 10, 10)):
    return [(f, *box) for f in range(start, start + length)]


def score(queries, **kw):
    gt, pred = files_from_case(queries)
    return evaluate_vq2d(gt, pred, **kw)


TP = (gt_track(0, 4), pred_track(0, 4))  # perfect prediction
FP = (gt_track(0, 4), pred_track(20, 4))  # temporally disjoint


def test_q1_ties_come_out_in_reverse_file_order():
    # both scored 1.0; legacy argsort of 2 equal values is [0, 1], reversed -> the FP is ranked first
    tp_fp = score([(*TP, 1.0), (*FP, 1.0)]).metrics
    assert tp_fp["tAP_25"] == 0.25  # ranks: FP, TP -> precision 1/2 at recall 1/2
    fp_tp = score([(*FP, 1.0), (*TP, 1.0)]).metrics
    assert fp_tp["tAP_25"] == 0.5  # ranks: TP, FP -> precision 1 at recall 1/2
    # --ties stable keeps file order instead
    assert score([(*TP, 1.0), (*FP, 1.0)], ties="stable").metrics["tAP_25"] == 0.5


def test_q1_ties_with_more_than_16_predictions_follow_numpy_1_23():
    # numpy 1.23.5 argsort of 17 equal values, reversed (tests/data fixture): 16, 7, 1, 2, ...
    import json
    from pathlib import Path

    path = Path(__file__).parent / "eval_fixtures" / "legacy_argsort_numpy1235.json"
    fixture = json.loads(path.read_text())
    order = next(c for c in fixture["cases"] if c["name"] == "all_equal_17")["argsort"][::-1]
    assert order[:3] == [16, 7, 1]
    for pos, expected in ((7, 1 / 2), (1, 1 / 3), (16, 1.0), (0, 1 / 17)):
        queries = [(*FP, 1.0)] * 17
        queries[pos] = (*TP, 1.0)  # the only TP, ranked at order.index(pos)
        assert score(queries).metrics["tAP_25"] == expected * (1 / 17), pos


def test_q4_ap_area_sum_is_pairwise_not_sequential():
    # a precision/recall curve whose rectangle areas sum differently left-to-right
    rng = np.random.default_rng(3)
    for _ in range(200):
        n = int(rng.integers(9, 300))
        tp = rng.random(n) < 0.4
        tp_c = np.cumsum(tp).astype(float)
        prec, rec = tp_c / np.arange(1, n + 1), tp_c / n
        mprec = np.maximum.accumulate(np.concatenate(([0.0], prec, [0.0]))[::-1])[::-1]
        mrec = np.concatenate(([0.0], rec, [1.0]))
        idx = np.nonzero(mrec[1:] != mrec[:-1])[0] + 1
        terms = (mrec[idx] - mrec[idx - 1]) * mprec[idx]
        if sum(terms.tolist()) != np.sum(terms):
            assert interpolated_prec_rec(prec, rec) == np.sum(terms) == pairwise_sum(terms)
            return
    pytest.fail("no curve with a pairwise/sequential difference found")


def test_q4_tap_is_mean_of_four_left_to_right():
    r = score([(gt_track(0, 4), pred_track(0, 2), 1.0)])  # tIoU = 2/4 -> TP at 0.25 and 0.5 only
    assert r.metrics["tAP"] == (((1.0 + 1.0) + 0.0) + 0.0) / 4 == 0.5


def test_q5_ranking_is_global_across_queries():
    # the FP of query 0 outranks the TP of query 1; per-query AP would average 0 and 1 to 0.5
    r = score([(*FP, 0.9), (*TP, 0.1)]).metrics
    assert r["tAP_25"] == 0.25


def test_q6_temporal_iou_is_inclusive():
    assert segment_iou(15, 24, 10, 19) == 1 / 3  # inter = 5 frames, union = 15 frames
    assert segment_iou(5, 5, 5, 5) == 1.0  # a one-frame match (exclusive frames would give 0/0)
    assert segment_iou(0, -1, 3, 9) == 0.0  # empty prediction
    r = score([(gt_track(10, 10), pred_track(15, 10), 1.0)])
    assert r.per_query.iou.tiou[0] == 1 / 3


def test_q6_areas_are_signed_and_unclipped():
    # frame 0 matches exactly (inter 100); frame 1 is inverted in x (x1=10, x2=5): area -50, no overlap.
    # official: volume(pred) = 100 + (-50) = 50, union = 50 + 200 - 100 = 150 -> stIoU = 2/3
    # (clipped areas would give 100 / (100 + 200 - 100) = 0.5)
    q = (gt_track(0, 2), [(0, 0, 0, 10, 10), (1, 10, 0, 5, 10)], 1.0)
    r = score([q])
    assert r.per_query.iou.stiou[0] == 100 / 150
    # a box inverted in one axis with the same |area| as its GT box makes the per-frame union 0:
    # official ZeroDivisionError, here an error naming the frame
    from eagle_cli.errors import InputError

    with pytest.raises(InputError) as ei:
        score([(gt_track(0, 2), [(0, 0, 0, 10, 10), (1, 10, 0, 0, 10)], 1.0)])
    assert "0/0 at frame 1" in ei.value.render()


def test_q7_thresholds_are_inclusive():
    # tIoU exactly 0.25 (1 of 4 frames) is a TP at 0.25
    r = score([(gt_track(0, 4), pred_track(0, 1), 1.0)])
    assert r.per_query.iou.tiou[0] == 0.25 and r.metrics["tAP_25"] == 1.0
    # stIoU exactly 0.05: one 1x1 box of twenty -> success
    r = score([(gt_track(0, 20, (0, 0, 1, 1)), pred_track(0, 1, (0, 0, 1, 1)), 1.0)])
    assert r.per_query.iou.stiou[0] == 0.05 and r.metrics["success"] == 100.0
    # per-frame IoU exactly 0.5 is recovered: GT 2x1, prediction 1x1 inside it
    r = score([(gt_track(0, 1, (0, 0, 2, 1)), pred_track(0, 1, (0, 0, 1, 1)), 1.0)])
    assert r.metrics["recovery"] == 100.0


def test_recovery_is_micro_averaged_over_gt_frames():
    # query 0: 1/1 frame recovered; query 1: 0/3 -> 100 * 1 / 4 = 25 (a mean of ratios would be 50)
    r = score([(gt_track(0, 1), pred_track(0, 1), 1.0), (gt_track(0, 3), pred_track(10, 3), 0.5)])
    assert r.metrics["recovery"] == 25.0
    assert r.metrics["success"] == 50.0  # success is a macro mean over queries


def test_duplicate_frames_pass_the_length_test_and_later_boxes_win():
    # frames [0, 0, 2]: 3 boxes == 2 - 0 + 1, so the official contiguity test passes
    gt = [(0, 0, 0, 10, 10), (1, 0, 0, 10, 10), (2, 0, 0, 10, 10)]
    pred = [(0, 50, 50, 60, 60), (0, 0, 0, 10, 10), (2, 0, 0, 10, 10)]  # the 2nd box at frame 0 overwrites
    r = score([(gt, pred, 1.0)])
    # inter = 100 (frame 0, the later box) + 0 (frame 1 unmatched) + 100 (frame 2) = 200
    # volumes: pred 300 (all three boxes count), GT 300 -> 200 / (600 - 200) = 0.5
    assert r.per_query.iou.stiou[0] == 0.5
    assert r.per_query.iou.recovered[0] == 2 and r.per_query.iou.gt_frames[0] == 3


def test_q9_query_order_is_gt_order_including_query_set_key_order():
    gt, pred = files_from_case([(*TP, 1.0)])
    qs = gt["videos"][0]["clips"][0]["annotations"][0]["query_sets"]
    fp_qs = {
        "is_valid": True,
        "query_frame": 100,
        "visual_crop": qs["1"]["visual_crop"],
        "response_track": qs["1"]["response_track"],
    }
    gt["videos"][0]["clips"][0]["annotations"][0]["query_sets"] = {"2": fp_qs, "1": qs["1"]}  # "2" first
    pq = pred["results"]["videos"][0]["clips"][0]["predictions"][0]["query_sets"]
    pq["2"] = {"bboxes": [{"fno": 50, "x1": 0, "y1": 0, "x2": 10, "y2": 10}], "score": 1.0}
    # GT order: "2" (FP), "1" (TP); tie reversed -> TP ranked first -> 0.5
    assert evaluate_vq2d(gt, pred).metrics["tAP_25"] == 0.5


def test_q11_integer_scores_rank_like_floats():
    a = score([(*TP, 1), (*FP, 1)]).metrics
    b = score([(*TP, 1.0), (*FP, 1.0)]).metrics
    assert a == b


def test_invalid_query_sets_are_skipped_and_extra_predictions_for_them_allowed():
    gt, pred = files_from_case([(*TP, 1.0)])
    gt["videos"][0]["clips"][0]["annotations"][0]["query_sets"]["2"] = {"is_valid": False}
    pred["results"]["videos"][0]["clips"][0]["predictions"][0]["query_sets"]["2"] = {
        "bboxes": [],
        "score": 1.0,
    }
    r = evaluate_vq2d(gt, pred)
    assert r.metrics["num_queries"] == 1 and r.metrics["tAP"] == 1.0


def test_area_stratification_drops_huge_boxes():
    r = score([(*TP, 1.0), (gt_track(0, 2, (0, 0, 1e5, 1e5)), pred_track(0, 2), 1.0)])
    assert r.metrics["num_queries"] == 1 and any("stratification" in w for w in r.warnings)


def test_missing_prediction_scored_as_empty_track_at_score_zero():
    gt, pred = files_from_case([(*TP, 0.0), (*TP, 0.5), (*TP, 0.7)])
    del pred["results"]["videos"][1]["clips"][0]["predictions"][0]["query_sets"]["1"]
    r = evaluate_vq2d(gt, pred, allow_missing=True)
    # scores [0.0, 0.0 (filled), 0.7]: ranks q2 (TP), then the 0.0 tie reversed: q1 (empty, FP), q0 (TP)
    # precision 1, 1/2, 2/3 at recall 1/3, 1/3, 2/3 -> AP = 1/3 * 1 + (2/3 - 1/3) * 2/3 + (1 - 2/3) * 0
    assert r.metrics["tAP_25"] == (1 / 3) * 1.0 + ((2 / 3) - (1 / 3)) * (2 / 3) + (1.0 - 2 / 3) * 0.0
    assert r.metrics["success"] == (2 / 3) * 100  # the empty track fails
    assert r.metrics["recovery"] == 100.0 * 8 / 12  # its 4 GT frames stay in the denominator
    assert r.metrics["num_queries"] == 3 and r.per_query.queries[1].missing
    assert any("missing" in w for w in r.warnings)


def test_gt_given_as_predictions_scores_perfectly_on_the_example_file():
    from eagle_cli.utils.io import read_json
    from eagle_cli.vq2d.challenge import annotations_to_predictions

    gt = read_json("examples/vq2d_val_example.json")
    m = evaluate_vq2d(gt, annotations_to_predictions(gt)).metrics
    assert (m["tAP"], m["tAP_25"], m["stAP"], m["stAP_25"], m["recovery"], m["success"]) == (
        1,
        1,
        1,
        1,
        100,
        100,
    )
