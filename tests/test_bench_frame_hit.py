"""The benchmark's per-frame localisation metric (bench/bench_predict.py frame_hit_rate) on a
hand-made annotation and record."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

from bench_predict import box_iou_xyxy, frame_hit_rate, frame_outcome, frame_outcomes  # noqa: E402

from eagle_cli.vq2d.queries import iter_query_specs  # noqa: E402
from eagle_cli.vq2d.records import record_path  # noqa: E402


def _gt(frame: int) -> dict:
    return {"frame_number": frame, "x": 10, "y": 20, "width": 40, "height": 30}


def _write(tmp_path: Path, boxes: list[list[float] | None]) -> tuple[Path, Path]:
    ann = {
        "videos": [
            {
                "video_uid": "v",
                "clips": [
                    {
                        "clip_uid": "c",
                        "annotations": [
                            {
                                "query_sets": {
                                    "1": {
                                        "is_valid": True,
                                        "query_frame": 5,
                                        "visual_crop": _gt(9),
                                        # frame 6 is after the query frame: never searched, not counted
                                        "response_track": [_gt(2), _gt(3), _gt(4), _gt(6)],
                                    }
                                }
                            }
                        ],
                    }
                ],
            }
        ]
    }
    ann_path = tmp_path / "vq_val.json"
    ann_path.write_text(json.dumps(ann))
    out = tmp_path / "pred.json"
    spec = next(iter_query_specs(ann))
    rec_path = record_path(out, spec)
    rec_path.parent.mkdir(parents=True)
    rec_path.write_text(json.dumps({"frames": [0, 1, 2, 3, 4], "boxes": boxes}))
    return ann_path, out


def test_box_iou_hand_worked():
    # 40 x 30 box and the same box shifted 20 px right: overlap 20 x 30 = 600, union 2400 - 600 = 1800
    assert box_iou_xyxy([10, 20, 50, 50], [30, 20, 70, 50]) == pytest.approx(600 / 1800)
    assert box_iou_xyxy([0, 0, 1, 1], [2, 2, 3, 3]) == 0.0
    assert box_iou_xyxy([0, 0, 0, 0], [0, 0, 0, 0]) == 0.0


def test_frame_hit_rate_counts_searched_gt_frames(tmp_path):
    exact = [10.0, 20.0, 50.0, 50.0]
    shifted = [30.0, 20.0, 70.0, 50.0]  # IoU 1/3 with the GT box
    ann, out = _write(tmp_path, [exact, None, exact, shifted, None])
    # GT frames 2 (hit), 3 (IoU 1/3), 4 (no box); frame 6 is not searched
    assert frame_hit_rate(ann, out) == pytest.approx(1 / 3)
    assert frame_hit_rate(ann, out, threshold=0.3) == pytest.approx(2 / 3)


def test_frame_outcome_hand_worked():
    gt = [10.0, 20.0, 50.0, 50.0]  # 40 x 30, area 1200
    assert frame_outcome(gt, gt) == "hit"
    # 80 x 60 around it: holds all of the GT box, IoU 1200 / 4800 = 0.25
    assert frame_outcome([-10.0, 5.0, 70.0, 65.0], gt) == "big"
    # 16 x 12 inside it: IoU 192 / 1200 = 0.16
    assert frame_outcome([20.0, 30.0, 36.0, 42.0], gt) == "small"
    # shifted 20 px right: IoU 1/3, holds half of the GT box and is half inside it
    assert frame_outcome([30.0, 20.0, 70.0, 50.0], gt) == "shifted"
    assert frame_outcome([60.0, 20.0, 100.0, 50.0], gt) == "away"  # touches nothing (x from 60 > 50)
    assert frame_outcome(None, gt) == "none"


def test_frame_outcomes_share_the_searched_gt_frames(tmp_path):
    big = [-10.0, 5.0, 70.0, 65.0]
    exact = [10.0, 20.0, 50.0, 50.0]
    ann, out = _write(tmp_path, [exact, None, big, exact, None])
    # searched GT frames 2 (big), 3 (hit), 4 (no box); frame 6 lies after the query frame
    shares = frame_outcomes(ann, out)
    assert shares == pytest.approx({"hit": 100 / 3, "big": 100 / 3, "small": 0.0, "shifted": 0.0,
                                    "away": 0.0, "none": 100 / 3})
