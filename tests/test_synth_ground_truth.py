"""`add_ground_truth_vectors` on hand-worked examples (official prepare_ground_truth semantics)."""

from __future__ import annotations

import numpy as np
import pytest

from eagle_cli.errors import InputError
from eagle_cli.vq3d.ground_truth import add_ground_truth_vectors


def _box(x: float, y: float, z: float) -> dict:
    return {
        "position": {"x": x, "y": y, "z": z},
        "rotation": {"x": 0, "y": 0, "z": 0},
        "dimension": {"x": 0.1, "y": 0.1, "z": 0.1},
    }


def _files() -> tuple[dict, dict, dict]:
    vq2d = {
        "videos": [
            {
                "video_uid": "v",
                "clips": [
                    {
                        "clip_uid": "c",
                        "annotations": [
                            {"query_sets": {"1": {"query_frame": 2}, "2": {"query_frame": 0}}},
                            {"query_sets": {"1": {"query_frame": 1}}},
                        ],
                    }
                ],
            }
        ]
    }
    # VQ3D lists the clip's annotations in another order, with an empty entry first
    vq3d = {
        "videos": [
            {
                "video_uid": "v",
                "scan_uid": "s",
                "clips": [
                    {
                        "clip_uid": "c",
                        "annotations": [
                            {},
                            {
                                "query_sets": {
                                    "1": {
                                        "object_title": "mug",
                                        "3d_annotation_1": _box(1, 2, 3),
                                        "3d_annotation_2": _box(1, 2, 3.2),
                                    }
                                }
                            },
                            {
                                "query_sets": {
                                    "1": {
                                        "object_title": "cup",
                                        "3d_annotation_1": _box(0, 0, 0),
                                        "3d_annotation_2": _box(0, 0, 0),
                                    }
                                }
                            },
                        ],
                    }
                ],
            }
        ]
    }
    mapping = {"v": {"c": {"1": {"1": {"ai": 0, "qset_id": "1"}}, "2": {"1": {"ai": 1, "qset_id": "1"}}}}}
    return vq2d, vq3d, mapping


def _poses() -> tuple[np.ndarray, np.ndarray]:
    c2w = np.tile(np.eye(4), (3, 1, 1))
    c2w[2, :3, 3] = [0.0, 0.0, 1.0]  # frame 2: camera translated by +1 in z, no rotation
    c2w[1, :3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # frame 1: rotated +90 deg about z
    valid = np.array([True, False, True])
    return c2w, valid


def test_hand_worked_vectors() -> None:
    vq2d, vq3d, mapping = _files()
    out = add_ground_truth_vectors(vq3d, mapping, vq2d, lambda uid: _poses())
    q = out["videos"][0]["clips"][0]["annotations"][1]["query_sets"]["1"]
    # Rz_90 @ (1, 2, 3) = (2, -1, 3): rows [0, 1, 0], [-1, 0, 0], [0, 0, 1]
    np.testing.assert_allclose(q["gt_3d_vec_world_1"], [2, -1, 3], atol=1e-15)
    np.testing.assert_allclose(q["gt_3d_vec_world_2"], [2, -1, 3.2], atol=1e-15)
    # query frame 2: camera at z = 1, so the point sits at z - 1 in camera coordinates
    np.testing.assert_allclose(q["gt_3d_vec_1"], [2, -1, 2], atol=1e-15)
    np.testing.assert_allclose(q["gt_3d_vec_2"], [2, -1, 2.2], atol=1e-12)
    # annotation mapped to VQ2D query frame 1, whose pose is invalid: world vectors only
    q2 = out["videos"][0]["clips"][0]["annotations"][2]["query_sets"]["1"]
    assert q2["gt_3d_vec_world_1"] == pytest.approx([0, 0, 0])
    assert "gt_3d_vec_1" not in q2 and "gt_3d_vec_2" not in q2
    # the input is untouched (deep copy) and the empty annotation stays empty
    assert "gt_3d_vec_world_1" not in vq3d["videos"][0]["clips"][0]["annotations"][1]["query_sets"]["1"]
    assert out["videos"][0]["clips"][0]["annotations"][0] == {}


def test_rotated_query_pose_uses_the_inverse() -> None:
    vq2d, vq3d, mapping = _files()
    vq2d["videos"][0]["clips"][0]["annotations"][1]["query_sets"]["1"]["query_frame"] = 1
    c2w, valid = _poses()
    valid[1] = True
    out = add_ground_truth_vectors(vq3d, mapping, vq2d, lambda uid: (c2w, valid))
    q = out["videos"][0]["clips"][0]["annotations"][2]["query_sets"]["1"]
    assert q["gt_3d_vec_1"] == pytest.approx([0, 0, 0])
    vq3d["videos"][0]["clips"][0]["annotations"][2]["query_sets"]["1"]["3d_annotation_1"] = _box(1, 0, 0)
    out = add_ground_truth_vectors(vq3d, mapping, vq2d, lambda uid: (c2w, valid))
    q = out["videos"][0]["clips"][0]["annotations"][2]["query_sets"]["1"]
    # world (Rz_90 @ (1,0,0)) = (0, -1, 0); camera rotated +90 deg about z sees it at R^T p = (-1, 0, 0)
    np.testing.assert_allclose(q["gt_3d_vec_world_1"], [0, -1, 0], atol=1e-15)
    np.testing.assert_allclose(q["gt_3d_vec_1"], [-1, 0, 0], atol=1e-15)


def test_no_poses_gives_world_vectors_only() -> None:
    vq2d, vq3d, mapping = _files()
    out = add_ground_truth_vectors(vq3d, mapping, vq2d, lambda uid: None)
    q = out["videos"][0]["clips"][0]["annotations"][1]["query_sets"]["1"]
    assert "gt_3d_vec_world_1" in q and "gt_3d_vec_1" not in q


def test_missing_mapping_entry_is_a_clear_error() -> None:
    vq2d, vq3d, mapping = _files()
    del mapping["v"]["c"]["2"]
    with pytest.raises(InputError) as ei:
        add_ground_truth_vectors(vq3d, mapping, vq2d, lambda uid: _poses())
    assert "mapping" in ei.value.render() and "'2'" in ei.value.render()
