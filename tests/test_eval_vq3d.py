"""VQ3D scorer: hand-computed cases, the reference's V1 table numbers, the Rz_90 success test, NaN angles."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from eagle_cli.errors import InputError
from eval.vq3d import RZ_90, evaluate_vq3d

DIM = {"x": 0.1, "y": 0.2, "z": 0.2}  # diagonal 0.3 -> delta = exp(-0.3)


def box(p, dim=DIM):
    return {
        "position": dict(zip("xyz", p, strict=True)),
        "rotation": {"x": 0, "y": 0, "z": 0},
        "dimension": dim,
    }


def qset(pos, pred_world=None, pred_qf=None, gt_qf=None, dim=DIM):
    pos = np.asarray(pos, dtype=float)
    q = {
        "object_title": "mug",
        "3d_annotation_1": box(pos.tolist(), dim),
        "3d_annotation_2": box(pos.tolist(), dim),
        "gt_3d_vec_world_1": (RZ_90[:3, :3] @ pos).tolist(),
        "gt_3d_vec_world_2": (RZ_90[:3, :3] @ pos).tolist(),
    }
    if gt_qf is not None:
        q["gt_3d_vec_1"] = list(gt_qf)
        q["gt_3d_vec_2"] = list(gt_qf)
    if pred_world is not None:
        q["pred_3d_vec_world"] = list(pred_world)
    if pred_qf is not None:
        q["pred_3d_vec"] = list(pred_qf)
    return q


def results(qsets_per_annotation, empty_annotations=0):
    anns = [{}] * empty_annotations + [
        {"query_sets": {str(i + 1): q for i, q in enumerate(qs)}} for qs in qsets_per_annotation
    ]
    return {
        "version": "1",
        "videos": [{"video_uid": "v", "scan_uid": "s", "clips": [{"clip_uid": "c", "annotations": anns}]}],
    }


def test_rz90_matrix_is_built_with_cos_and_sin():
    assert RZ_90[0, 0] == np.cos(-np.pi / 2) == 6.123233995736766e-17
    assert RZ_90[0, 1] == 1.0 and RZ_90[1, 0] == -1.0


def test_hand_computed_l2_angle_and_success():
    # GT at position (1, 0, 0) -> world Rz_90 p = (6.1e-17, -1, 0); prediction 3 m away in world frame
    g = RZ_90[:3, :3] @ np.array([1.0, 0, 0])
    q = qset([1, 0, 0], pred_world=(g + [1.0, 2.0, 2.0]).tolist(), pred_qf=[1, 0, 0], gt_qf=[0, 1, 0])
    m = evaluate_vq3d(results([[q]])).metrics
    assert m["L2"] == np.linalg.norm(np.array([1.0, 2.0, 2.0])) == 3.0
    assert m["angle"] == np.arccos(0.0) == math.pi / 2
    # radius = 6 * (0 + exp(-0.3)) = 4.44 > 3 -> success
    assert 6 * math.exp(-0.3) > 3.0
    assert (m["success"], m["success_star"], m["qwp"], m["num_queries"]) == (100.0, 100.0, 100.0, 1)


def test_success_is_strictly_inside_the_radius():
    zero_dim = {"x": 0.0, "y": 0.0, "z": 0.0}  # delta = exp(0) = 1 -> radius 6 (d_gt = 0)
    inside = qset([0, 0, 0], pred_world=[5.999, 0, 0], dim=zero_dim)
    edge = qset([0, 0, 0], pred_world=[6.0, 0, 0], dim=zero_dim)
    m = evaluate_vq3d(results([[inside, edge]])).metrics
    assert m["success_star"] == 50.0


def test_success_uses_rz90_rotated_centres():
    # a prediction at the *unrotated* position (what pre-819da1f GT vectors held) fails for a far object
    p = [10.0, 0.0, 0.0]
    rotated = (RZ_90[:3, :3] @ np.array(p)).tolist()
    ok = evaluate_vq3d(results([[qset(p, pred_world=rotated)]])).metrics
    stale = evaluate_vq3d(results([[qset(p, pred_world=p)]])).metrics
    assert ok["success_star"] == 100.0 and stale["success_star"] == 0.0


def test_v1_table_ratios_and_succ_over_all_queries():
    # the reference's V1 table: 164 queries, 13 with a world prediction (4 successes), 3 with both poses
    # (1 success) -> Succ* = 4/13, Succ = 1/164 over ALL queries, QwP = 3/164
    far = [50.0, 50.0, 0.0]
    qs = []
    for i in range(164):
        if i < 13:
            target = (RZ_90[:3, :3] @ np.array([1.0, 2.0, 0.0])).tolist()
            pred_world = target if i < 4 else far
            both = i in (0, 5, 6)  # one success among the three with query-frame poses
            qs.append(
                qset(
                    [1.0, 2.0, 0.0],
                    pred_world=pred_world,
                    pred_qf=[1, 1, 0] if both else None,
                    gt_qf=[1, 0, 0] if both else None,
                )
            )
        else:
            qs.append(qset([1.0, 2.0, 0.0]))
    m = evaluate_vq3d(results([qs[:80], qs[80:]], empty_annotations=2)).metrics
    assert m["num_queries"] == 164
    assert m["success_star"] == 30.76923076923077
    assert m["success"] == 0.6097560975609756
    assert m["qwp"] == 1.8292682926829267


def test_nan_angle_warns_with_official_and_clipped_values():
    rng = np.random.default_rng(0)
    for _ in range(1000):  # identical vectors whose cosine rounds above 1 (about a quarter of them)
        v = rng.normal(size=3)
        if np.dot(v, v) / (np.linalg.norm(v) * np.linalg.norm(v)) > 1:
            break
    else:
        pytest.fail("no vector with cosine > 1 found")
    q = qset([1, 0, 0], pred_world=[0, -1, 0], pred_qf=v.tolist(), gt_qf=v.tolist())
    r = evaluate_vq3d(results([[q]]))
    assert math.isnan(r.metrics["angle"])
    w = " ".join(r.warnings)
    assert "official angle is NaN" in w and "clipped value 0.0 rad" in w and "outside [-1, 1]" in w
    zero = qset([1, 0, 0], pred_world=[0, -1, 0], pred_qf=[0, 0, 0], gt_qf=[1, 0, 0])
    r = evaluate_vq3d(results([[zero]]))
    assert math.isnan(r.metrics["angle"]) and "zero-length vector" in " ".join(r.warnings)


def test_empty_annotations_skipped_and_queries_without_predictions_counted():
    template = results([[{}, qset([1, 1, 1], pred_world=[0, 0, 0])]], empty_annotations=3)
    r = evaluate_vq3d(template)
    assert r.metrics["num_queries"] == 2 and r.metrics["qwp"] == 0.0
    assert math.isnan(r.metrics["angle"]) and any("empty list is NaN" in w for w in r.warnings)


def test_no_predictions_at_all_gives_nan_like_official():
    m = evaluate_vq3d(results([[qset([1, 1, 1])]])).metrics
    assert math.isnan(m["L2"]) and math.isnan(m["success_star"]) and m["success"] == 0.0


def test_prediction_without_gt_vectors_is_an_error():
    q = qset([1, 0, 0], pred_world=[0, 0, 0], pred_qf=[1, 0, 0])  # no gt_3d_vec_1
    with pytest.raises(InputError) as ei:
        evaluate_vq3d(results([[q]]), source="r.json")
    assert 'videos[0].clips[0].annotations[0].query_sets["1"]' in ei.value.render()
    assert "gt_3d_vec_1" in ei.value.render()
    q2 = copy.deepcopy(q)
    q2["pred_3d_vec_world"] = [0, 0]
    with pytest.raises(InputError) as ei:
        evaluate_vq3d(results([[q2]]))
    assert (
        'query_sets["1"].pred_3d_vec_world: expected a list of 3 numbers, found [0, 0]' in ei.value.render()
    )


def test_v4_key_names_are_exact():
    # a fork's key names (EgoLoc: pred_3d_vec_query_frame) are not read: QwP = 0 and Succ = 0, like official
    q = qset([1, 0, 0], pred_world=(RZ_90[:3, :3] @ np.array([1.0, 0, 0])).tolist(), gt_qf=[1, 0, 0])
    q["pred_3d_vec_query_frame"] = [1, 0, 0]
    m = evaluate_vq3d(results([[q]])).metrics
    assert (m["qwp"], m["success"], m["success_star"]) == (0.0, 0.0, 100.0)
