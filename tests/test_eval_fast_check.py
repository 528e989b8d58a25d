"""`eagle evaluate vq2d` checks the values it scores as it reads them and falls back to the full schema
check for the message: every wrong type it reads is still an exit-2 error naming the JSON path."""

from __future__ import annotations

import json

import pytest

from eagle_cli.cli.main import run_cli
from tests.test_eval_vq2d_reference import files_from_case

BOX = [(f, 0, 0, 10, 10) for f in range(4)]
PQ = 'results.videos[0].clips[0].predictions[0].query_sets["1"]'
GQ = 'videos[0].clips[0].annotations[0].query_sets["1"]'


def _set(obj, path, value):
    *head, last = path
    for k in head:
        obj = obj[k]
    obj[last] = value


P = ["results", "videos", 0, "clips", 0, "predictions", 0, "query_sets", "1"]
G = ["videos", 0, "clips", 0, "annotations", 0, "query_sets", "1"]


@pytest.mark.parametrize(
    "which, path, value, where",
    [
        ("pred", [*P, "bboxes", 1, "x1"], True, f"{PQ}.bboxes[1].x1"),
        ("pred", [*P, "bboxes", 1, "y2"], "10", f"{PQ}.bboxes[1].y2"),
        ("pred", [*P, "bboxes", 0, "fno"], 0.0, f"{PQ}.bboxes[0].fno"),
        ("pred", [*P, "score"], float("nan"), f"{PQ}.score"),
        ("pred", [*P, "score"], "0.5", f"{PQ}.score"),
        ("pred", [*P, "bboxes"], {}, f"{PQ}.bboxes"),
        ("gt", [*G, "response_track", 2, "width"], None, f"{GQ}.response_track[2].width"),
        ("gt", [*G, "response_track", 2, "frame_number"], 2.0, f"{GQ}.response_track[2].frame_number"),
        ("gt", [*G, "visual_crop", "x"], "1", f"{GQ}.visual_crop.x"),
        ("gt", [*G, "is_valid"], 1, f"{GQ}.is_valid"),
        ("gt", ["videos", 0, "video_uid"], 7, "videos[0].video_uid"),
    ],
)
def test_wrong_types_that_the_scorer_reads_are_named(tmp_path, capsys, which, path, value, where):
    gt, pred = files_from_case([(BOX, BOX, 0.9), (BOX, BOX, 0.5)])
    _set(gt if which == "gt" else pred, path, value)
    g, p = tmp_path / "gt.json", tmp_path / "pred.json"
    g.write_text(json.dumps(gt))
    p.write_text(json.dumps(pred))
    rc = run_cli(["evaluate", "vq2d", "--gt", str(g), "--pred", str(p)])
    err = capsys.readouterr().err
    assert rc == 2 and "Traceback" not in err
    assert f"{where}: expected" in err, err


def test_fields_the_scorer_does_not_read_are_left_to_validate(tmp_path, capsys):
    gt, pred = files_from_case([(BOX, BOX, 0.9)])
    gt["videos"][0]["clips"][0]["annotations"][0]["query_sets"]["1"]["response_track"][0]["rotation"] = "x"
    g, p = tmp_path / "gt.json", tmp_path / "pred.json"
    g.write_text(json.dumps(gt))
    p.write_text(json.dumps(pred))
    assert run_cli(["evaluate", "vq2d", "--gt", str(g), "--pred", str(p)]) == 0
    capsys.readouterr()
    assert run_cli(["validate", "--gt", str(g), "--pred", str(p)]) == 2
    assert f"{GQ}.response_track[0].rotation: expected" in capsys.readouterr().err


def test_fast_command_line_parser_takes_only_plain_command_lines():
    from pathlib import Path

    from eagle_cli.cli.fast_evaluate import parse

    assert parse(["--gt", "g.json", "--pred=p.json", "--bootstrap", "5", "--allow-missing"]) == {
        "gt": Path("g.json"), "pred": Path("p.json"), "bootstrap": 5, "allow_missing": True}
    gp = ["--gt", "g", "--pred", "p"]
    for argv in ([*gp, "--help"], ["--gt", "g"], [*gp, "-x"], [*gp, "--bootstrap", "-1"],
                 [*gp, "--seed", "x"],
                 ["--gt", "--pred", "p"], [*gp, "--allow-missing=1"]):
        assert parse(argv) is None, argv


def test_malformed_evaluate_command_lines_get_typer_messages(tmp_path, capsys):
    gt, pred = files_from_case([(BOX, BOX, 0.9)])
    g, p = tmp_path / "gt.json", tmp_path / "pred.json"
    g.write_text(json.dumps(gt))
    p.write_text(json.dumps(pred))
    assert run_cli(["evaluate", "vq2d", "--gt", str(g), "--pred", str(p), "--bootstrap", "-1"]) == 2
    assert "--bootstrap" in capsys.readouterr().err
    assert run_cli(["evaluate", "vq2d", "--gt", str(g)]) == 2
    assert "--pred" in capsys.readouterr().err
    assert run_cli(["evaluate", "vq2d", "--help"]) == 0
    assert "--per-query" in capsys.readouterr().out
