"""`eagle evaluate`, `eagle validate`, `eagle schema export` through run_cli: outputs and every error case."""

from __future__ import annotations

import copy
import csv
import json
from pathlib import Path

import pytest

from eagle_cli.cli.main import run_cli
from eval.vq2d import evaluate_vq2d
from tests.test_eval_vq2d_reference import files_from_case

EX = Path(__file__).resolve().parents[1] / "examples"
GT, PRED, RES3D = (
    EX / "vq2d_val_example.json",
    EX / "vq2d_predictions_example.json",
    EX / "vq3d_results_example.json",
)
VQ2D_KEYS = ["tAP", "tAP_25", "stAP", "stAP_25", "recovery", "success", "num_queries"]
VQ3D_KEYS = ["L2", "angle", "success", "success_star", "qwp", "num_queries"]


def write(tmp_path, name, obj):
    p = tmp_path / name
    p.write_text(json.dumps(obj))
    return p


def pair(tmp_path, gt, pred):
    return write(tmp_path, "gt.json", gt), write(tmp_path, "pred.json", pred)


def small_case():
    tp = ([(f, 0, 0, 10, 10) for f in range(4)], [(f, 0, 0, 10, 10) for f in range(4)], 1.0)
    fp = ([(f, 0, 0, 10, 10) for f in range(4)], [(f, 0, 0, 10, 10) for f in range(20, 24)], 0.5)
    return files_from_case([tp, fp, tp])


def run_err(argv, capsys):
    rc = run_cli(argv)
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "Traceback" not in err
    return err


def test_evaluate_vq2d_json_and_per_query(tmp_path, capsys):
    out, pq = tmp_path / "m.json", tmp_path / "pq.csv"
    assert (
        run_cli(
            [
                "evaluate",
                "vq2d",
                "--gt",
                str(GT),
                "--pred",
                str(PRED),
                "--json",
                str(out),
                "--per-query",
                str(pq),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    m = json.loads(out.read_text())
    assert list(m) == VQ2D_KEYS
    expected = evaluate_vq2d(json.loads(GT.read_text()), json.loads(PRED.read_text())).metrics
    assert m == expected  # full precision survives the JSON round trip
    assert "tAP_25" in text and repr(m["stAP"]) in text
    rows = list(csv.DictReader(pq.open()))
    assert len(rows) == m["num_queries"]
    assert sum(int(r["success"]) for r in rows) / len(rows) * 100 == m["success"]


def test_evaluate_vq2d_bootstrap(tmp_path, capsys):
    out = tmp_path / "m.json"
    args = [
        "evaluate",
        "vq2d",
        "--gt",
        str(GT),
        "--pred",
        str(PRED),
        "--json",
        str(out),
        "--bootstrap",
        "50",
        "--seed",
        "3",
    ]
    assert run_cli(args) == 0
    a = json.loads(out.read_text())
    assert run_cli([*args, "--overwrite"]) == 0  # an existing --json is replaced only with --overwrite
    assert json.loads(out.read_text()) == a  # seeded
    assert list(a)[:7] == VQ2D_KEYS and a["bootstrap"]["n"] == 50
    for k in VQ2D_KEYS[:-1]:
        lo, hi = a["bootstrap"]["ci95"][k]
        assert lo <= hi
    assert "95% CI" in capsys.readouterr().out


def test_evaluate_vq3d_json(tmp_path, capsys):
    out = tmp_path / "m3.json"
    pq = tmp_path / "pq3.csv"
    assert (
        run_cli(
            [
                "evaluate",
                "vq3d",
                "--results",
                str(RES3D),
                "--json",
                str(out),
                "--per-query",
                str(pq),
                "--bootstrap",
                "20",
            ]
        )
        == 0
    )
    m = json.loads(out.read_text())
    assert list(m)[:6] == VQ3D_KEYS and m["num_queries"] == len(list(csv.DictReader(pq.open())))
    assert "Succ*" in capsys.readouterr().out


def test_missing_predictions_are_listed_and_allow_missing_scores_them(tmp_path, capsys):
    gt, pred = small_case()
    del pred["results"]["videos"][1]["clips"][0]["predictions"][0]["query_sets"]["1"]
    g, p = pair(tmp_path, gt, pred)
    err = run_err(["evaluate", "vq2d", "--gt", str(g), "--pred", str(p)], capsys)
    assert "1 valid query set(s) have no prediction" in err and "--allow-missing" in err
    assert 'results.videos[1].clips[0].predictions[0].query_sets["1"]' in err and "clip c1" in err
    out = tmp_path / "m.json"
    assert (
        run_cli(["evaluate", "vq2d", "--gt", str(g), "--pred", str(p), "--allow-missing", "--json", str(out)])
        == 0
    )
    assert "missing prediction(s) scored as empty tracks" in capsys.readouterr().err
    assert json.loads(out.read_text())["num_queries"] == 3


def test_non_contiguous_track_is_an_error(tmp_path, capsys):
    gt, pred = small_case()
    pred["results"]["videos"][0]["clips"][0]["predictions"][0]["query_sets"]["1"]["bboxes"].pop(1)
    g, p = pair(tmp_path, gt, pred)
    err = run_err(["evaluate", "vq2d", "--gt", str(g), "--pred", str(p)], capsys)
    assert "non-contiguous" in err and "3 boxes over frames 0..3" in err
    assert 'results.videos[0].clips[0].predictions[0].query_sets["1"].bboxes' in err
    assert "non-contiguous" in run_err(["validate", "--gt", str(g), "--pred", str(p)], capsys)


def test_zero_area_zero_over_zero_is_an_error(tmp_path, capsys):
    gt, pred = files_from_case([([(0, 5, 5, 0, 0)], [(0, 5, 5, 5, 5)], 1.0)])  # both boxes zero-area
    g, p = pair(tmp_path, gt, pred)
    err = run_err(["evaluate", "vq2d", "--gt", str(g), "--pred", str(p)], capsys)
    assert "0/0" in err and "ZeroDivisionError" in err and "videos[0]" in err


def test_a_visual_crop_beyond_a_double_is_an_error_not_a_traceback(tmp_path, capsys):
    gt, pred = small_case()
    crop = gt["videos"][1]["clips"][0]["annotations"][0]["query_sets"]["1"]["visual_crop"]
    crop["x"] = crop["width"] = 10**308  # x + width = 2e308 > the largest double
    g, p = pair(tmp_path, gt, pred)
    for extra in ([], ["--per-query", str(tmp_path / "pq.csv")]):  # numpy-free path / numpy paths
        err = run_err(["evaluate", "vq2d", "--gt", str(g), "--pred", str(p), *extra], capsys)
        assert "videos[1]" in err and "visual_crop" in err and "range of a double" in err
        assert "an integer of 309 digits" in err


def test_version_and_challenge_mismatch(tmp_path, capsys):
    gt, pred = small_case()
    pred["version"], pred["challenge"] = "1.0", "ego4d_vq3d_challenge"
    g, p = pair(tmp_path, gt, pred)
    err = run_err(["evaluate", "vq2d", "--gt", str(g), "--pred", str(p)], capsys)
    assert "challenge: expected \"ego4d_vq2d_challenge\", found 'ego4d_vq3d_challenge'" in err
    assert "version: expected the GT version '1.0.5'" in err and "found '1.0'" in err
    run_err(["validate", "--gt", str(g), "--pred", str(p)], capsys)


def test_position_mismatch_and_match_uid(tmp_path, capsys):
    gt, pred = small_case()
    shuffled = copy.deepcopy(pred)
    shuffled["results"]["videos"].reverse()
    g, p = pair(tmp_path, gt, shuffled)
    err = run_err(["evaluate", "vq2d", "--gt", str(g), "--pred", str(p)], capsys)
    assert "results.videos[0].video_uid: expected 'v0', found 'v2'" in err
    out = tmp_path / "m.json"
    assert (
        run_cli(["evaluate", "vq2d", "--gt", str(g), "--pred", str(p), "--match", "uid", "--json", str(out)])
        == 0
    )
    assert json.loads(out.read_text()) == evaluate_vq2d(gt, pred).metrics


def test_match_uid_needs_annotation_uids(tmp_path, capsys):
    gt, pred = small_case()
    for v in gt["videos"]:  # a v1 file: no annotation_uid
        del v["clips"][0]["annotations"][0]["annotation_uid"]
    g, p = pair(tmp_path, gt, pred)
    err = run_err(["evaluate", "vq2d", "--gt", str(g), "--pred", str(p), "--match", "uid"], capsys)
    assert "v1 files have none" in err
    assert run_cli(["evaluate", "vq2d", "--gt", str(g), "--pred", str(p)]) == 0  # position still works


def test_unknown_query_set_and_count_mismatch(tmp_path, capsys):
    gt, pred = small_case()
    pred["results"]["videos"][0]["clips"][0]["predictions"][0]["query_sets"]["7"] = {"bboxes": [], "score": 1}
    pred["results"]["videos"][2]["clips"][0]["predictions"].append({"query_sets": {}})
    g, p = pair(tmp_path, gt, pred)
    err = run_err(["evaluate", "vq2d", "--gt", str(g), "--pred", str(p)], capsys)
    assert "query_sets[\"7\"]: expected a query-set id of GT annotation ['1']" in err
    assert "results.videos[2].clips[0].predictions: expected 1 predictions" in err


def test_bad_types_give_json_paths(tmp_path, capsys):
    gt, pred = small_case()
    pq = pred["results"]["videos"][0]["clips"][0]["predictions"][0]["query_sets"]["1"]
    pq["score"] = None
    pq["bboxes"][2]["fno"] = 2.0
    g, p = pair(tmp_path, gt, pred)
    err = run_err(["evaluate", "vq2d", "--gt", str(g), "--pred", str(p)], capsys)
    assert (
        'results.videos[0].clips[0].predictions[0].query_sets["1"].score: expected a number, found null'
        in err
    )
    assert 'query_sets["1"].bboxes[2].fno: expected an integer, found 2.0' in err


def test_unannotated_gt_validates_but_cannot_be_scored(tmp_path, capsys):
    gt, pred = small_case()
    for v in gt["videos"]:
        del v["clips"][0]["annotations"][0]["query_sets"]["1"]["response_track"]
    g, p = pair(tmp_path, gt, pred)
    assert run_cli(["validate", "--gt", str(g), "--pred", str(p)]) == 0
    assert "OK" in capsys.readouterr().out
    err = run_err(["evaluate", "vq2d", "--gt", str(g), "--pred", str(p)], capsys)
    assert "test-unannotated" in err


def test_empty_gt_track_is_an_error(tmp_path, capsys):
    gt, pred = small_case()
    gt["videos"][1]["clips"][0]["annotations"][0]["query_sets"]["1"]["response_track"] = []
    g, p = pair(tmp_path, gt, pred)
    assert "a non-empty GT response track" in run_err(
        ["evaluate", "vq2d", "--gt", str(g), "--pred", str(p)], capsys
    )


def test_bad_files_and_options(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text("{")
    assert "not valid JSON" in run_err(["evaluate", "vq2d", "--gt", str(bad), "--pred", str(PRED)], capsys)
    assert "file not found" in run_err(
        ["evaluate", "vq2d", "--gt", str(tmp_path / "x.json"), "--pred", str(PRED)], capsys
    )
    assert "--ties" in run_err(
        ["evaluate", "vq2d", "--gt", str(GT), "--pred", str(PRED), "--ties", "x"], capsys
    )
    assert "--match" in run_err(
        ["evaluate", "vq2d", "--gt", str(GT), "--pred", str(PRED), "--match", "x"], capsys
    )


def test_ties_stable_option(tmp_path, capsys):
    gt, pred = small_case()
    g, p = pair(tmp_path, gt, pred)
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert run_cli(["evaluate", "vq2d", "--gt", str(g), "--pred", str(p), "--json", str(a)]) == 0
    assert (
        run_cli(["evaluate", "vq2d", "--gt", str(g), "--pred", str(p), "--ties", "stable", "--json", str(b)])
        == 0
    )
    # queries 0 and 2 are tied TPs, so the order among them does not matter here; query 1 is lower
    assert json.loads(a.read_text()) == json.loads(b.read_text())


def test_schema_export(tmp_path, capsys):
    assert run_cli(["schema", "export", str(tmp_path / "schemas")]) == 0
    files = sorted(p.name for p in (tmp_path / "schemas").iterdir())
    assert files == sorted(
        f"{k}.schema.json"
        for k in (
            "vq2d_annotations",
            "vq2d_predictions",
            "vq3d_annotations",
            "vq3d_results",
            "vq2d_vq3d_mapping",
        )
    )
    s = json.loads((tmp_path / "schemas" / "vq3d_results.schema.json").read_text())
    assert "3d_annotation_1" in json.dumps(s) and "pred_3d_vec_world" in json.dumps(s)


@pytest.mark.parametrize("cmd", [["evaluate", "--help"], ["validate", "--help"], ["schema", "--help"]])
def test_help(cmd, capsys):
    assert run_cli(cmd) == 0


def test_evaluate_does_not_import_heavy_libraries():
    # the whole-process time of `eagle evaluate` is mostly imports: keep torch / cv2 / open3d out of it
    import subprocess
    import sys

    code = (
        "import sys; from eagle_cli.cli.main import run_cli; "
        f"rc = run_cli(['evaluate', 'vq2d', '--gt', {str(GT)!r}, '--pred', {str(PRED)!r}]); "
        "heavy = [m for m in ('torch', 'cv2', 'open3d', 'pycolmap', 'av', 'matplotlib', 'scipy', 'pydantic', "
        "'pydantic_core', 'typer', 'rich') "
        "if m in sys.modules]; "
        "print('HEAVY', heavy); sys.exit(rc)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "HEAVY []" in out


def test_evaluate_process_writes_prints_and_exits_like_typer(tmp_path):
    """The `eagle` entry point ends an `evaluate vq2d` process early (no freeing of the parsed files): the
    table, the JSON and the exit code are all there; an error still exits 2 with its message."""
    import subprocess
    import sys

    out = tmp_path / "m.json"
    cmd = [sys.executable, "-m", "eagle_cli.cli.main", "evaluate", "vq2d", "--gt", str(GT),
           "--pred", str(PRED)]
    done = subprocess.run([*cmd, "--json", str(out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    m = json.loads(out.read_text())
    assert m == evaluate_vq2d(json.loads(GT.read_text()), json.loads(PRED.read_text())).metrics
    assert "num_queries" in done.stdout and repr(m["stAP"]) in done.stdout
    bad = subprocess.run([*cmd[:-1], str(tmp_path / "none.json")], capture_output=True, text=True)
    assert bad.returncode == 2 and "error:" in bad.stderr and "none.json" in bad.stderr
