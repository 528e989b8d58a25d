"""The scorer's fast path (eval.vq2d_fast) gives the reference path's report bit for bit, and hands every
input it does not take back to the reference path (which owns the messages and warnings)."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from eagle_cli.errors import InputError
from eval import vq2d_fast, vq2d_pure
from eval.run import evaluate_vq2d_files
from eval.vq2d import evaluate_vq2d
from tests.test_eval_vq2d_reference import ORACLE, files_from_case, vq2d_case

EX = Path(__file__).resolve().parents[1] / "examples"
QUERY_FIELDS = ("index", "video_index", "clip_index", "video_uid", "clip_uid", "annotation_index",
                "annotation_uid", "qset_id", "gt_path", "pred_path", "missing")
IOU_FIELDS = ("tiou", "stiou", "recovered", "gt_frames", "stiou_zero_union", "frame_zero_union",
              "first_bad_frame")


def _write(tmp: Path, gt: object, pred: object) -> tuple[Path, Path]:
    g, p = tmp / "gt.json", tmp / "pred.json"
    g.write_text(json.dumps(gt))
    p.write_text(json.dumps(pred))
    return g, p


def _fast(g: Path, p: Path, ties: str = "legacy"):
    decoded = vq2d_fast.decode(g, p)
    return None if decoded is None else vq2d_fast.score_files(*decoded, ties)


def _same_array(a: np.ndarray, b: np.ndarray) -> bool:
    """Same dtype, shape and bits (NaN equal to NaN)."""
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def assert_same_report(fast, ref) -> None:
    assert list(fast.metrics) == list(ref.metrics)
    for k, v in ref.metrics.items():
        got = fast.metrics[k]
        assert type(got) is type(v), k
        assert got == v or (math.isnan(v) and math.isnan(got)), (k, got, v)
    assert fast.warnings == ref.warnings == []
    fp, rp = fast.per_query, ref.per_query
    for name in ("score", "rank"):
        assert _same_array(getattr(fp, name), getattr(rp, name)), name
    for name in IOU_FIELDS:
        assert _same_array(getattr(fp.iou, name), getattr(rp.iou, name)), name
    for f, r in zip(fp.pred_extent + fp.gt_extent, rp.pred_extent + rp.gt_extent, strict=True):
        assert _same_array(f, r)
    assert len(fp.queries) == len(rp.queries)
    for qf, qr in zip(fp.queries, rp.queries, strict=True):
        assert [getattr(qf, a) for a in QUERY_FIELDS] == [getattr(qr, a) for a in QUERY_FIELDS]
    assert fast.per_query_rows() == ref.per_query_rows()


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                   HealthCheck.function_scoped_fixture])
@given(vq2d_case(), st.sampled_from(["legacy", "stable"]))
def test_fast_path_equals_reference_on_random_files(tmp_path, queries, ties):
    gt, pred = files_from_case(queries)
    g, p = _write(tmp_path, gt, pred)
    fast = _fast(g, p, ties)
    try:
        ref = evaluate_vq2d(gt, pred, ties=ties)
    except InputError:  # 0/0 IoU and the like: the fast path leaves it to the reference path
        assert fast is None
        return
    assert fast is not None
    assert_same_report(fast, ref)


@pytest.mark.parametrize("case", ORACLE["cases"], ids=[c["name"] for c in ORACLE["cases"]])
def test_fast_path_metrics_equal_those_computed_under_numpy_1_23_5(tmp_path, case):
    queries = [(tuple(map(tuple, g)), tuple(map(tuple, p)), s) for g, p, s in case["queries"]]
    fast = _fast(*_write(tmp_path, *files_from_case(queries)))
    assert fast is not None and fast.metrics == case["metrics"]


def _large_case(n: int, seed: int):
    """Many queries, tied {0, 1} scores (the legacy introsort partitions), float GT, int predictions,
    a few videos with several clips, annotations and query sets (one invalid)."""
    rng = np.random.default_rng(seed)
    gt, pred = files_from_case([
        (
            [(f, float(rng.uniform(0, 50)), float(rng.uniform(0, 50)), float(rng.uniform(5, 30)), 20)
             for f in range(gs, gs + gl)],
            [(f, int(rng.integers(0, 40)), int(rng.integers(0, 40)), int(rng.integers(40, 80)), 60)
             for f in range(ps, ps + int(rng.integers(0, 10)))],
            float(rng.integers(0, 2)),
        )
        for gs, gl, ps in ((int(rng.integers(0, 40)), int(rng.integers(1, 10)), int(rng.integers(0, 45)))
                           for _ in range(n))
    ])
    # fold the one-query videos into a nested layout: video 0 gets two clips, clip 0 two annotations
    # and annotation 0 a second (valid) and a third (invalid) query set
    v0, v1, v2 = gt["videos"][:3]
    p0, p1, p2 = pred["results"]["videos"][:3]
    v0["clips"].append(dict(v1["clips"][0], clip_uid="c0b"))
    p0["clips"].append(dict(p1["clips"][0], clip_uid="c0b"))
    v0["clips"][0]["annotations"].append(v2["clips"][0]["annotations"][0])
    p0["clips"][0]["predictions"].append(p2["clips"][0]["predictions"][0])
    qs = v0["clips"][0]["annotations"][0]["query_sets"]
    qs["2"] = copy.deepcopy(qs["1"])
    qs["3"] = {"is_valid": False, "errors": ["bad"], "warnings": []}
    pq = p0["clips"][0]["predictions"][0]["query_sets"]
    pq["2"] = dict(pq["1"], score=0.5)
    del gt["videos"][1:3], pred["results"]["videos"][1:3]
    return gt, pred


@pytest.mark.parametrize("ties", ["legacy", "stable"])
def test_fast_path_equals_reference_on_a_large_nested_file(tmp_path, ties):
    gt, pred = _large_case(600, seed=3)
    fast = _fast(*_write(tmp_path, gt, pred), ties)
    assert fast is not None
    assert_same_report(fast, evaluate_vq2d(gt, pred, ties=ties))


def test_fast_path_equals_reference_on_the_example_files():
    gt, pred = EX / "vq2d_val_example.json", EX / "vq2d_predictions_example.json"
    fast = _fast(gt, pred)
    assert fast is not None
    assert_same_report(fast, evaluate_vq2d(json.loads(gt.read_text()), json.loads(pred.read_text())))


def _edit(path: str, value):
    def edit(gt, pred):
        obj = {"gt": gt, "pred": pred}
        keys = path.split("/")
        for k in keys[:-1]:
            obj = obj[int(k)] if isinstance(obj, list) else obj[k]
        last = int(keys[-1]) if isinstance(obj, list) else keys[-1]
        if value is KeyError:
            del obj[last]
        else:
            obj[last] = value
    return edit


def _first(gt, pred):
    """GT and predicted query set "1" of the first annotation."""
    return (gt["videos"][0]["clips"][0]["annotations"][0]["query_sets"]["1"],
            pred["results"]["videos"][0]["clips"][0]["predictions"][0]["query_sets"]["1"])


def _zero_area(gt, pred):
    g, p = _first(gt, pred)
    for b in g["response_track"]:
        b["width"] = 0
    for b in p["bboxes"]:
        b["x2"] = b["x1"]


GQ = "gt/videos/0/clips/0/annotations/0/query_sets/1"
PQ = "pred/results/videos/0/clips/0/predictions/0/query_sets/1"
LEAVES = {
    "bool frame number": _edit(f"{GQ}/response_track/0/frame_number", True),
    "float frame number": _edit(f"{PQ}/bboxes/0/fno", 3.0),
    "string coordinate": _edit(f"{PQ}/bboxes/0/x1", "3"),
    "huge coordinate": _edit(f"{GQ}/response_track/0/x", 10**400),
    "huge integer score": _edit(f"{PQ}/score", 10**30),
    "null score": _edit(f"{PQ}/score", None),
    "no score": _edit(f"{PQ}/score", KeyError),
    "missing prediction": _edit(PQ, KeyError),
    "unknown query set": _edit("pred/results/videos/0/clips/0/predictions/0/query_sets/7",
                               {"bboxes": [], "score": 0.1}),
    "version mismatch": _edit("pred/version", "1.0.4"),
    "challenge": _edit("pred/challenge", "other"),
    "clip uid mismatch": _edit("pred/results/videos/1/clips/0/clip_uid", "elsewhere"),
    "null response track": _edit(f"{GQ}/response_track", None),
    "empty response track": _edit(f"{GQ}/response_track", []),
    "no visual crop": _edit(f"{GQ}/visual_crop", KeyError),
    "no query frame": _edit(f"{GQ}/query_frame", KeyError),
    "invalid set with odd fields": _edit("gt/videos/0/clips/0/annotations/0/query_sets/9",
                                         {"is_valid": False, "visual_crop": "n/a", "response_track": 3}),
    "non-contiguous prediction": _edit(f"{PQ}/bboxes/1/fno", 50),
    "zero-area boxes": lambda gt, pred: _zero_area(gt, pred),
    "visual crop area out of range": _edit(f"{GQ}/visual_crop/width", 1e12),
}


@pytest.mark.parametrize("name", list(LEAVES))
@pytest.mark.parametrize("allow_missing", [False, True])
@pytest.mark.parametrize("metrics_only", [False, True])  # True: the numpy-free path (eval.vq2d_pure) first
def test_inputs_the_fast_path_leaves_get_the_reference_answer(tmp_path, name, allow_missing, metrics_only):
    gt, pred = _large_case(40, seed=1)
    g0, p0 = _first(gt, pred)  # three predicted boxes from the first GT frame, for the edits to reach
    f0 = g0["response_track"][0]["frame_number"]
    p0["bboxes"] = [{"fno": f0 + k, "x1": 1, "y1": 2, "x2": 30, "y2": 40} for k in range(3)]
    LEAVES[name](gt, pred)
    g, p = _write(tmp_path, gt, pred)
    assert _fast(g, p) is None
    decoded = vq2d_fast.decode(g, p)
    assert decoded is None or vq2d_pure.score_metrics(*decoded, "legacy") is None
    kw = {"allow_missing": allow_missing, "show": False}
    try:
        ref = evaluate_vq2d_files(g, p, **kw)
    except InputError as exc:
        with pytest.raises(InputError) as got:
            evaluate_vq2d_files(g, p, light=True, metrics_only=metrics_only, **kw)
        assert got.value.render() == exc.render()
        return
    light = evaluate_vq2d_files(g, p, light=True, metrics_only=metrics_only, **kw)
    assert light.metrics == ref.metrics and light.warnings == ref.warnings
    assert light.per_query_rows() == ref.per_query_rows()


def test_nan_literals_take_the_reference_path(tmp_path):
    gt, pred = _large_case(10, seed=2)
    g, p = _write(tmp_path, gt, pred)
    p.write_text(p.read_text().replace('"score": 1.0', '"score": NaN', 1))
    assert "NaN" in p.read_text() and _fast(g, p) is None
    with pytest.raises(InputError) as a:
        evaluate_vq2d_files(g, p, show=False)
    with pytest.raises(InputError) as b:
        evaluate_vq2d_files(g, p, light=True, show=False)
    assert a.value.render() == b.value.render()


def test_unreadable_files_take_the_reference_path(tmp_path):
    g, p = _write(tmp_path, *_large_case(5, seed=4))
    (tmp_path / "bad.json").write_text("{not json")
    for args in ((tmp_path / "none.json", p), (g, tmp_path / "bad.json")):
        assert vq2d_fast.decode(*args) is None
        with pytest.raises(InputError) as a:
            evaluate_vq2d_files(*args, show=False)
        with pytest.raises(InputError) as b:
            evaluate_vq2d_files(*args, light=True, show=False)
        assert a.value.render() == b.value.render()


def test_light_reports_equal_full_ones_through_the_files_api(tmp_path):
    g, p = _write(tmp_path, *_large_case(200, seed=6))
    full = evaluate_vq2d_files(g, p, show=False, bootstrap=50, seed=1)
    light = evaluate_vq2d_files(g, p, show=False, bootstrap=50, seed=1, light=True)
    assert light.per_query.queries[0].gt is None and full.per_query.queries[0].gt is not None
    assert light.metrics == full.metrics and light.bootstrap == full.bootstrap
    assert light.per_query_rows() == full.per_query_rows()
