"""The benchmark's per-frame localisation metric (bench/bench_predict.py frame_hit_rate) on a
hand-made annotation and record."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "bench"))

from bench_predict import box_iou_xyxy, frame_hit_rate  # noqa: E402

from eagle_cli.model.runner import iter_query_specs, record_path  # noqa: E402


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
