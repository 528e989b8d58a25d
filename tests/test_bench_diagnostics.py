"""The benchmark's rows of diagnostics against frame truth (bench/bench_predict.py frame_truth_rows) on a
hand-made annotation, record and frame-truth file, every value worked out by hand.

One query, query frame 5, frames 0..4 searched; the target is present at 2, 3, 4 (the GT track) and at 6
(after the query frame: never searched). Scores 0.3, 0.1 on the absent frames 0, 1 and 0.9, 0.8, 0.2 on
the GT frames: of the 6 (positive, negative) pairs, 0.9 and 0.8 beat both and 0.2 beats 0.1 only, so the
presence AUC is 5 / 6. The predicted window is 1..3: 2 of its 3 frames on the GT track (precision 2 / 3),
2 of the 3 GT frames covered (recall 2 / 3); its one absent frame is 1 / 3 > 25 % of it: "ran into absent
frames". Per-frame boxes on the GT frames: exact (2), none (3), 80 x 60 around the GT box (4: centre in,
IoU 1 / 4, area ratio 4). The frame is 200 x 100 = 20,000 px, the GT box 40 x 30 = 6 % of it.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

from bench_predict import frame_truth_rows  # noqa: E402

from data_schemas.frame_truth import write_frame_truth  # noqa: E402
from eagle_cli.errors import InputError  # noqa: E402
from eagle_cli.vq2d.queries import iter_query_specs  # noqa: E402
from eagle_cli.vq2d.records import record_path  # noqa: E402

GT = [10.0, 20.0, 50.0, 50.0]


def _gt(frame: int) -> dict:
    return {"frame_number": frame, "x": 10, "y": 20, "width": 40, "height": 30, "original_width": 200,
            "original_height": 100}


def _write(tmp_path: Path) -> tuple[Path, Path]:
    qs = {"is_valid": True, "query_frame": 5, "visual_crop": _gt(6),
          "response_track": [_gt(2), _gt(3), _gt(4)]}
    clip = {"clip_uid": "c", "annotations": [{"query_sets": {"1": qs}}]}
    ann = {"videos": [{"video_uid": "v", "clips": [clip]}]}
    ann_path = tmp_path / "vq_val.json"
    ann_path.write_text(json.dumps(ann))
    out = tmp_path / "pred.json"
    path = record_path(out, next(iter_query_specs(ann)))
    path.parent.mkdir(parents=True)
    window = [{"fno": f, "x1": 10, "y1": 20, "x2": 50, "y2": 50} for f in (1, 2, 3)]
    path.write_text(json.dumps({
        "frames": [0, 1, 2, 3, 4], "scores": [0.3, 0.1, 0.9, 0.8, 0.2],
        "boxes": [None, None, GT, None, [-10.0, 5.0, 70.0, 65.0]],
        "response_track": {"bboxes": window, "score": 0.9},
    }))
    return ann_path, out


def _truth(tmp_path: Path, n: int = 8) -> Path:
    present = [0, 0, 1, 1, 1, 0, 1, 0][:n]
    path = tmp_path / "frame_truth.json"
    write_frame_truth(path, {"c/0_1": {"present": present, "boxes": [GT if p else None for p in present]}})
    return path


def test_frame_truth_rows_hand_worked(tmp_path):
    ann, out = _write(tmp_path)
    rows = frame_truth_rows(ann, out, _truth(tmp_path), "eagle", {"bench": "predict", "variant": "eagle"})
    got = {r["metric"]: r["value"] for r in rows}
    units = {r["metric"]: r["unit"] for r in rows}
    assert all(r["variant"] == "eagle" and r["metric"].startswith("eagle.") for r in rows)
    assert got["eagle.presence_auc"] == pytest.approx(5 / 6)
    assert got["eagle.presence_auc_pooled"] == pytest.approx(5 / 6)
    assert got["eagle.window_precision"] == pytest.approx(200 / 3) and units["eagle.window_precision"] == "%"
    assert got["eagle.window_recall"] == pytest.approx(200 / 3)
    assert got["eagle.window_empty"] == 0
    assert got["eagle.frames.gt_frames"] == 3
    assert got["eagle.frames.centre_in_box"] == pytest.approx(200 / 3)
    assert got["eagle.frames.iou50"] == pytest.approx(100 / 3)
    assert got["eagle.frames.iou50_given_centre"] == pytest.approx(50.0)
    # area ratios 1 and 4 (frame 3 has no box): linear quartiles 1.75, 2.5, 3.25
    assert [got[f"eagle.frames.area_ratio_{q}"] for q in ("q1", "median", "q3")] == [1.75, 2.5, 3.25]
    assert got["eagle.frames.area_gt2pct.gt_frames"] == 3
    assert got["eagle.frames.area_gt2pct.iou50"] == pytest.approx(100 / 3)
    assert got["eagle.frames.area_lt0.5pct.gt_frames"] == 0
    assert math.isnan(got["eagle.frames.area_lt0.5pct.iou50"])
    assert got["eagle.cause.ran_into_absent"] == 100.0
    assert sum(v for k, v in got.items() if k.startswith("eagle.cause.")) == 100.0


def test_frame_truth_rows_refuse_a_short_truth(tmp_path):
    ann, out = _write(tmp_path)
    with pytest.raises(InputError) as exc:
        frame_truth_rows(ann, out, _truth(tmp_path, n=4), "eagle", {})
    assert 'queries["c/0_1"].present' in exc.value.render() and "up to frame 4" in exc.value.render()


def test_frame_truth_rows_with_in_view(tmp_path):
    """Frame 1 (absent, in the window, scoring 0.1) marked in view: it leaves the AUC's negatives, so only
    frame 0 (0.3) is left, which 0.9 and 0.8 beat and 0.2 does not: AUC 2 / 3; of the window's 3 frames 2
    are on the GT track and 1 in view; the cause is good (no absent frame left, the window boxes are the
    GT box)."""
    ann, out = _write(tmp_path)
    present = [0, 0, 1, 1, 1, 0, 1, 0]
    path = tmp_path / "frame_truth.json"
    write_frame_truth(path, {"c/0_1": {"present": present, "boxes": [GT if p else None for p in present],
                                       "in_view": [0, 1, 0, 0, 0, 0, 0, 0]}})
    got = {r["metric"]: r["value"] for r in frame_truth_rows(ann, out, path, "eagle", {})}
    assert got["eagle.presence_auc"] == pytest.approx(5 / 6)  # the plain number does not change
    assert got["eagle.in_view.presence_auc"] == pytest.approx(2 / 3)
    assert got["eagle.in_view.frames_left_out"] == 1
    assert got["eagle.in_view.window_in_view"] == pytest.approx(100 / 3)
    assert got["eagle.in_view.window_other"] == 0.0 and got["eagle.in_view.window_absent"] == 0.0
    assert got["eagle.cause.ran_into_absent"] == 100.0 and got["eagle.in_view.cause.good"] == 100.0
    assert "eagle.in_view.presence_auc" not in {
        r["metric"] for r in frame_truth_rows(ann, out, _truth(tmp_path), "eagle", {})}


def test_rescored_paired_rows_against_itself_and_a_shifted_window(tmp_path):
    """A rescored variant paired against its base: identical predictions differ by nothing; a window
    moved off the GT track loses the query (success 1 worse, stAP25 and tAP25 differences of -1)."""
    from bench_predict import rescored_paired_rows

    from eagle_cli.vq2d.challenge import build_predictions

    ann, _ = _write(tmp_path)
    gt = {"version": "1.0.5", **json.loads(ann.read_text())}
    key = next(iter_query_specs(gt)).key
    on = {"bboxes": [{"fno": f, "x1": 10, "y1": 20, "x2": 50, "y2": 50} for f in (2, 3, 4)], "score": 0.9}
    off = {"bboxes": [{"fno": 0, "x1": 10, "y1": 20, "x2": 50, "y2": 50}], "score": 0.9}
    base, same, moved = tmp_path / "base.json", tmp_path / "same.json", tmp_path / "moved.json"
    base.write_text(json.dumps(build_predictions(gt, {key: on})))
    same.write_text(json.dumps(build_predictions(gt, {key: on})))
    moved.write_text(json.dumps(build_predictions(gt, {key: off})))
    got = {r["metric"]: r["value"] for r in rescored_paired_rows(gt, base, same, "v", "b")}
    assert got["v.vs_b.same_window"] == 1 and got["v.vs_b.stap25_diff"] == 0.0
    assert got["v.vs_b.success_better"] == got["v.vs_b.success_worse"] == 0
    got = {r["metric"]: r["value"] for r in rescored_paired_rows(gt, base, moved, "v", "b")}
    assert got["v.vs_b.same_window"] == 0 and got["v.vs_b.success_worse"] == 1
    assert got["v.vs_b.tap25_diff"] == pytest.approx(-1.0)
    assert got["v.vs_b.stap25_diff"] == pytest.approx(-1.0)
