"""data_schemas: the Ego4D VQ file models, their error messages (file, JSON path, expected, found),
the fast TypedDict mirrors and the GT -> prediction conversion."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

import data_schemas as ds
from eagle_cli.errors import InputError
from eagle_cli.vq2d.challenge import annotations_to_predictions

EX = Path(__file__).resolve().parents[1] / "examples"


def box(f=3, **kw):
    b = {
        "frame_number": f,
        "x": 10.5,
        "y": 20.0,
        "width": 30.25,
        "height": 40.0,
        "rotation": 0,
        "original_width": 1920,
        "original_height": 1080,
        "video_frame_number": 6 * f,
    }
    b.update(kw)
    return b


def qs(valid=True, track=True):
    q = {
        "is_valid": valid,
        "errors": [],
        "warnings": [],
        "query_frame": 50,
        "query_video_frame": 300,
        "object_title": "mug",
        "visual_crop": box(60),
    }
    if track:
        q["response_track"] = [box(f) for f in range(10, 17)]
    return q


def gt_file(n_videos=4, version="1.0.5", uid=True, track=True):
    videos = []
    for v in range(n_videos):
        anns = [
            {"warnings": [], "query_sets": {"1": qs(track=track), "2": qs(track=track), "3": qs(False)}}
            for _ in range(2)
        ]
        if uid:
            for i, a in enumerate(anns):
                a["annotation_uid"] = f"a{v}{i}"
        videos.append(
            {
                "video_uid": f"v{v}",
                "split": "val",
                "clips": [
                    {"clip_uid": f"c{v}", "clip_fps": 5.0, "annotation_complete": True, "annotations": anns}
                ],
            }
        )
    return {
        "version": version,
        "date": "220927",
        "description": "VQ Annotations (val)",
        "manifest": "m",
        "videos": videos,
    }


def problems(obj, kind, source="f.json"):
    with pytest.raises(InputError) as ei:
        ds.validate(obj, kind, source)
    return ei.value.problems


def test_json_path_of_a_bad_width_is_exact():
    gt = gt_file()
    gt["videos"][3]["clips"][0]["annotations"][1]["query_sets"]["2"]["response_track"][5]["width"] = "wide"
    (p,) = problems(gt, "vq2d_annotations", "vq_val.json")
    assert p.file == "vq_val.json"
    assert p.path == 'videos[3].clips[0].annotations[1].query_sets["2"].response_track[5].width'
    assert p.expected == "a number" and p.found == '"wide"'
    assert str(p) == (
        'vq_val.json: videos[3].clips[0].annotations[1].query_sets["2"].response_track[5].width: '
        'expected a number, found "wide"'
    )


def test_one_problem_per_issue():
    gt = gt_file()
    a = gt["videos"][0]["clips"][0]["annotations"][0]
    a["query_sets"]["1"]["response_track"][0]["frame_number"] = 1.5
    del a["query_sets"]["2"]["visual_crop"]["x"]
    a["query_sets"]["1"]["is_valid"] = "yes"
    gt["videos"][1]["video_uid"] = 7
    got = {(p.path, p.expected, p.found) for p in problems(gt, "vq2d_annotations")}
    assert got == {
        (
            'videos[0].clips[0].annotations[0].query_sets["1"].response_track[0].frame_number',
            "an integer",
            "1.5",
        ),
        (
            'videos[0].clips[0].annotations[0].query_sets["2"].visual_crop.x',
            "a value (required field)",
            "nothing (field missing)",
        ),
        ('videos[0].clips[0].annotations[0].query_sets["1"].is_valid', "true or false", '"yes"'),
        ("videos[1].video_uid", "a string", "7"),
    }


@pytest.mark.parametrize("variant", ["v1", "v1.0.5", "v2", "test_unannotated"])
def test_annotation_versions_validate(variant):
    gt = {
        "v1": gt_file(version="1", uid=False),
        "v1.0.5": gt_file(),
        "v2": gt_file(version="2"),
        "test_unannotated": gt_file(track=False),
    }[variant]
    gt["videos"][0]["clips"][0]["extra_key_real_files_carry"] = {"anything": [1, 2]}
    m = ds.validate(gt, "vq2d_annotations")
    assert isinstance(m, ds.VQ2DAnnotations)
    ds.check(gt, "vq2d_annotations")


def test_invalid_query_sets_are_not_type_checked_but_is_valid_is():
    gt = gt_file(1)
    gt["videos"][0]["clips"][0]["annotations"][0]["query_sets"]["3"] = {
        "is_valid": False,
        "query_frame": None,
        "visual_crop": None,
    }
    ds.validate(gt, "vq2d_annotations")
    gt["videos"][0]["clips"][0]["annotations"][0]["query_sets"]["3"] = {"query_frame": 1}
    paths = [p.path for p in problems(gt, "vq2d_annotations")]  # without is_valid it is checked as valid
    assert paths == [
        'videos[0].clips[0].annotations[0].query_sets["3"].is_valid',
        'videos[0].clips[0].annotations[0].query_sets["3"].visual_crop',
    ]


def test_prediction_file_schema():
    gt = gt_file(2)
    pred = annotations_to_predictions(gt)
    ds.validate(pred, "vq2d_predictions")
    del pred["results"]["videos"][0]["clips"][0]["predictions"][0]["annotation_uid"]  # optional
    ds.validate(pred, "vq2d_predictions")
    q = pred["results"]["videos"][1]["clips"][0]["predictions"][1]["query_sets"]["2"]
    q["score"], q["bboxes"][0]["x1"] = True, "3"
    del pred["challenge"]
    got = {(p.path, p.expected) for p in problems(pred, "vq2d_predictions")}
    assert got == {
        ("challenge", "a value (required field)"),
        ('results.videos[1].clips[0].predictions[1].query_sets["2"].score', "a number"),
        ('results.videos[1].clips[0].predictions[1].query_sets["2"].bboxes[0].x1', "a number"),
    }


def test_non_finite_numbers_are_rejected():
    pred = annotations_to_predictions(gt_file(1))
    pred["results"]["videos"][0]["clips"][0]["predictions"][0]["query_sets"]["1"]["score"] = float("nan")
    (p,) = problems(pred, "vq2d_predictions")
    assert p.expected == "a finite number" and p.found == "NaN"


MUTATIONS = [
    lambda g: g["videos"][0]["clips"][0]["annotations"][0]["query_sets"]["1"].update(query_frame="5"),
    lambda g: g["videos"][0]["clips"][0]["annotations"][1]["query_sets"]["2"]["response_track"].append(None),
    lambda g: g["videos"][1]["clips"][0].pop("annotations"),
    lambda g: g.update(version=1),
    lambda g: g["videos"][0]["clips"][0]["annotations"][0].update(query_sets=[]),
    lambda g: g["videos"][1]["clips"][0]["annotations"][0]["query_sets"]["2"]["visual_crop"].update(
        height=float("inf"), original_width=1.0
    ),
]


@pytest.mark.parametrize("i", range(len(MUTATIONS)))
def test_fast_check_reports_the_same_problems_as_the_models(i):
    gt = gt_file(2)
    MUTATIONS[i](gt)
    with pytest.raises(InputError) as slow:
        ds.validate(gt, "vq2d_annotations", "g.json")
    with pytest.raises(InputError) as fast:
        ds.check(gt, "vq2d_annotations", "g.json")
    assert sorted(map(str, slow.value.problems)) == sorted(map(str, fast.value.problems))
    assert slow.value.problems


def test_vq3d_annotations_results_and_mapping():
    res = json.loads((EX / "vq3d_results_example.json").read_text())
    ds.validate(res, "vq3d_results")
    ds.validate(res, "vq3d_annotations")
    template = {
        "videos": [
            {
                "video_uid": "v",
                "clips": [
                    {
                        "clip_uid": "c",
                        "annotations": [{}, {"annotation_uid": "a", "query_sets": {"1": {}, "2": {}}}],
                    }
                ],
            }
        ]
    }
    ds.validate(template, "vq3d_annotations")
    ds.validate(template, "vq3d_results")
    bad = copy.deepcopy(res)
    bad["videos"][0]["clips"][0]["annotations"][0]["query_sets"]["1"]["3d_annotation_1"]["position"]["x"] = (
        None
    )
    (p,) = problems(bad, "vq3d_results")
    assert p.path == 'videos[0].clips[0].annotations[0].query_sets["1"].3d_annotation_1.position.x'
    mapping = {"v": {"c": {"1": {"1": {"ai": 0, "qset_id": "2"}}}}}
    ds.validate(mapping, "vq2d_vq3d_mapping")
    mapping["v"]["c"]["1"]["1"]["ai"] = "0"
    (p,) = problems(mapping, "vq2d_vq3d_mapping")
    assert p.path == '["v"]["c"]["1"]["1"].ai' and p.expected == "an integer"


def test_load_names_the_file_and_rejects_unknown_kinds(tmp_path):
    f = tmp_path / "pred.json"
    f.write_text(json.dumps({"version": "1"}))
    with pytest.raises(InputError) as ei:
        ds.load(f, "vq2d_predictions")
    assert str(f) in ei.value.render() and "results" in ei.value.render()
    with pytest.raises(InputError, match="unknown schema kind"):
        ds.validate({}, "vq4d")


def test_annotations_to_predictions_converts_xywh_to_corners():
    gt = gt_file(1)
    pred = annotations_to_predictions(gt, score=0.5)
    p = pred["results"]["videos"][0]["clips"][0]["predictions"][0]
    assert p["annotation_uid"] == "a00" and set(p["query_sets"]) == {"1", "2"}  # invalid "3" left out
    b = p["query_sets"]["1"]["bboxes"][0]
    assert b == {"fno": 10, "x1": 10.5, "y1": 20.0, "x2": 10.5 + 30.25, "y2": 60.0}
    assert p["query_sets"]["1"]["score"] == 0.5
    assert pred["version"] == "1.0.5" and pred["challenge"] == "ego4d_vq2d_challenge"


def test_exported_schemas_describe_the_models(tmp_path):
    paths = ds.export_schemas(tmp_path)
    assert len(paths) == 5
    s = json.loads((tmp_path / "vq2d_annotations.schema.json").read_text())
    text = json.dumps(s)
    assert s["$schema"].endswith("2020-12/schema") and "response_track" in text and "frame_number" in text
