"""`eagle predict vq2d` end to end on a tiny `eagle synth` set: files, validity, resume, errors."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from eagle_cli.cli.main import run_cli
from eagle_cli.config import EagleConfig
from eagle_cli.errors import InputError
from eagle_cli.geometry.letterbox import make_letterbox
from eagle_cli.inputs import Interrupted
from eagle_cli.model.interfaces import LocalizationResult
from eagle_cli.vq2d.challenge import boxes_to_challenge_ints
from eagle_cli.vq2d.queries import QuerySpec, iter_query_specs
from eagle_cli.vq2d.records import config_hash, make_record, record_path
from eagle_cli.vq2d.run import predict_vq2d


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("tiny")
    ds = root / "ds"
    assert (
        run_cli(
            [
                "synth",
                "--out",
                str(ds),
                "--clips",
                "2",
                "--queries-per-clip",
                "2",
                "--frames",
                "40",
                "--resolution",
                "320x180",
                "--workers",
                "1",
                "--difficulty",
                "easy",
                "--seed",
                "3",
            ]
        )
        == 0
    )
    assert (
        run_cli(
            [
                "preprocess",
                "--annotations",
                str(ds / "vq_val.json"),
                "--clips",
                str(ds / "clips"),
                "--out",
                str(ds / "cache"),
                "--workers",
                "1",
                "--quiet",
            ]
        )
        == 0
    )
    return ds


def _predict(ds: Path, out: Path, *extra: str) -> int:
    return run_cli(
        [
            "predict",
            "vq2d",
            "--annotations",
            str(ds / "vq_val.json"),
            "--cache",
            str(ds / "cache"),
            "--out",
            str(out),
            "--method",
            "template",
            "--quiet",
            *extra,
        ]
    )


def _specs(ds: Path) -> list[QuerySpec]:
    return list(iter_query_specs(json.loads((ds / "vq_val.json").read_text())))


def test_template_run_writes_valid_files(tiny, tmp_path, capsys):
    out = tmp_path / "pred.json"
    assert _predict(tiny, out) == 0
    assert "frames/s" in capsys.readouterr().out
    assert run_cli(["validate", "--gt", str(tiny / "vq_val.json"), "--pred", str(out)]) == 0
    gt = json.loads((tiny / "vq_val.json").read_text())
    pred = json.loads(out.read_text())
    assert pred["version"] == gt["version"] and pred["challenge"] == "ego4d_vq2d_challenge"
    saved = json.loads(Path(f"{out}.config.json").read_text())
    chash = config_hash(EagleConfig.model_validate(saved["config"]))
    assert saved["config_hash"] == chash
    for gv, pv in zip(gt["videos"], pred["results"]["videos"], strict=True):
        assert gv["video_uid"] == pv["video_uid"]
        for gc, pc in zip(gv["clips"], pv["clips"], strict=True):
            assert gc["clip_uid"] == pc["clip_uid"]
            assert len(gc["annotations"]) == len(pc["predictions"])
    for spec in _specs(tiny):
        rec = json.loads(record_path(out, spec).read_text())
        assert rec["config_hash"] == chash and rec["method"] == "template"
        assert rec["frames"] == list(range(min(spec.query_frame, 40)))[: len(rec["frames"])]
        assert len(rec["scores"]) == len(rec["boxes"]) == len(rec["smoothed"]) == len(rec["frames"])
        track = rec["response_track"]["bboxes"]
        fnos = [b["fno"] for b in track]
        assert fnos == list(range(fnos[0], fnos[0] + len(fnos))) and fnos[-1] < spec.query_frame
        for b in track:
            assert all(isinstance(b[k], int) for k in ("x1", "y1", "x2", "y2"))
            assert 0 <= b["x1"] < b["x2"] <= 320 and 0 <= b["y1"] < b["y2"] <= 180
        ann_pred = pred["results"]["videos"]
        found = [
            p
            for v in ann_pred
            for c in v["clips"]
            if c["clip_uid"] == spec.clip_uid
            for p in [c["predictions"][spec.annotation_index]]
        ]
        assert found[0]["query_sets"][spec.qset_id] == rec["response_track"]
    assert run_cli(["evaluate", "vq2d", "--gt", str(tiny / "vq_val.json"), "--pred", str(out)]) == 0


def test_resume_after_a_crash_recomputes_nothing_done(tiny, tmp_path):
    out = tmp_path / "pred.json"
    cfg = EagleConfig(method="template")
    ann, cache = tiny / "vq_val.json", tiny / "cache"
    with pytest.raises(Interrupted, match="1 of 4 query records are saved") as err:
        predict_vq2d(ann, cache, out, cfg, show_progress=False, stop_after=1)
    assert err.value.exit_code == 130 and "Rerun the same command to resume" in err.value.message
    assert not out.exists()
    specs = _specs(tiny)
    first = record_path(out, specs[0])
    assert first.is_file() and not record_path(out, specs[1]).exists()
    stamp = first.stat().st_mtime_ns
    s = predict_vq2d(ann, cache, out, cfg, show_progress=False)
    assert (s.reused, s.computed, s.num_queries) == (1, len(specs) - 1, len(specs))
    assert first.stat().st_mtime_ns == stamp
    # a finished file is never overwritten silently
    with pytest.raises(InputError, match="already exists"):
        predict_vq2d(ann, cache, out, cfg, show_progress=False)
    # records made under another config (hash) are not reused
    out.unlink()
    s2 = predict_vq2d(
        ann, cache, out, cfg.with_overrides(["postprocess.window_ratio=0.5"]), show_progress=False
    )
    assert s2.computed == len(specs)
    out.unlink()
    s3 = predict_vq2d(
        ann, cache, out, cfg.with_overrides(["postprocess.window_ratio=0.5"]), show_progress=False
    )
    assert (s3.computed, s3.reused) == (0, len(specs))


def test_overwrite_flag_and_refusal_through_cli(tiny, tmp_path, capsys):
    out = tmp_path / "p.json"
    assert _predict(tiny, out, "--limit", "1") == 0
    capsys.readouterr()
    assert _predict(tiny, out, "--limit", "1") == 2
    assert "--overwrite" in capsys.readouterr().err
    assert _predict(tiny, out, "--limit", "1", "--overwrite") == 0


def test_limit_fills_the_rest_with_empty_tracks(tiny, tmp_path):
    out = tmp_path / "p.json"
    assert _predict(tiny, out, "--limit", "1") == 0
    pred = json.loads(out.read_text())
    tracks = [
        qs
        for v in pred["results"]["videos"]
        for c in v["clips"]
        for p in c["predictions"]
        for qs in p["query_sets"].values()
    ]
    assert len(tracks) == len(_specs(tiny))
    assert sum(1 for t in tracks if t == {"bboxes": [], "score": 0.0}) == len(tracks) - 1
    assert run_cli(["validate", "--gt", str(tiny / "vq_val.json"), "--pred", str(out)]) == 0


def test_test_unannotated_and_invalid_query_sets(tiny, tmp_path):
    gt = json.loads((tiny / "vq_val.json").read_text())
    unann = copy.deepcopy(gt)
    first_clip = unann["videos"][0]["clips"][0]
    for ann in first_clip["annotations"]:
        for qs in ann["query_sets"].values():
            qs.pop("response_track", None)
    first_qid = next(iter(first_clip["annotations"][0]["query_sets"]))
    first_clip["annotations"][0]["query_sets"][first_qid]["is_valid"] = False
    path = tmp_path / "vq_test_unannotated.json"
    path.write_text(json.dumps(unann))
    out = tmp_path / "p.json"
    assert (
        run_cli(
            [
                "predict",
                "vq2d",
                "--annotations",
                str(path),
                "--cache",
                str(tiny / "cache"),
                "--out",
                str(out),
                "--method",
                "template",
                "--quiet",
            ]
        )
        == 0
    )
    pred = json.loads(out.read_text())
    assert first_qid not in pred["results"]["videos"][0]["clips"][0]["predictions"][0]["query_sets"]
    assert run_cli(["validate", "--gt", str(path), "--pred", str(out)]) == 0


def test_two_workers_match_one(tiny, tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    assert _predict(tiny, a) == 0
    assert _predict(tiny, b, "--workers", "2") == 0
    assert json.loads(a.read_text()) == json.loads(b.read_text())


def test_missing_clip_is_a_clear_error(tiny, tmp_path, capsys):
    gt = json.loads((tiny / "vq_val.json").read_text())
    gt["videos"][0]["clips"][0]["clip_uid"] = "no-such-clip"
    path = tmp_path / "vq.json"
    path.write_text(json.dumps(gt))
    rc = run_cli(
        [
            "predict",
            "vq2d",
            "--annotations",
            str(path),
            "--cache",
            str(tiny / "cache"),
            "--out",
            str(tmp_path / "p.json"),
            "--method",
            "template",
            "--quiet",
        ]
    )
    assert rc == 2
    err = capsys.readouterr().err
    assert "no-such-clip" in err and "eagle preprocess" in err


def test_eagle_method_runs_through_the_runner(tiny, tmp_path):
    out = tmp_path / "e.json"
    rc = run_cli(
        [
            "predict",
            "vq2d",
            "--annotations",
            str(tiny / "vq_val.json"),
            "--cache",
            str(tiny / "cache"),
            "--out",
            str(out),
            "--limit",
            "1",
            "--quiet",
        ]
    )
    assert rc == 0
    spec = _specs(tiny)[0]
    rec = json.loads(record_path(out, spec).read_text())
    assert rec["method"] == "eagle" and len(rec["frames"]) == min(spec.query_frame, 40)
    assert run_cli(["validate", "--gt", str(tiny / "vq_val.json"), "--pred", str(out)]) == 0


def test_boxes_to_challenge_ints_hand_checked():
    b = np.array([[10.4, 20.6, 30.5, 40.49], [-3.0, 5.0, 400.0, 5.2], [319.7, 0.0, 330.0, 1.0]])
    out = boxes_to_challenge_ints(b, 320, 180).tolist()
    # rint (half to even): 30.5 -> 30; clipped to the 320x180 frame; degenerate boxes widened to 1 px
    assert out == [[10, 21, 30, 40], [0, 5, 320, 6], [319, 0, 320, 1]]


def test_record_maps_boxes_back_and_fills_missing_window_boxes():
    lb = make_letterbox(640, 360, 448)  # scale 0.7, pad_y = (448 - 252) / 2 = 98
    assert (lb.new_w, lb.new_h, lb.pad_x, lb.pad_y) == (448, 252, 0, 98)
    n = 6
    boxes = np.full((n, 4), np.nan)
    boxes[2] = [70.0, 168.0, 140.0, 238.0]  # original (100, 100, 200, 200)
    boxes[4] = [7.0, 105.0, 14.0, 112.0]  # original (10, 10, 20, 20)
    res = LocalizationResult(
        frames=np.arange(n),
        scores=np.array([0, 0, 0.9, 0.9, 0.9, 0]),
        boxes=boxes,
        centers=np.full((n, 2), np.nan),
        p_av=np.zeros(n),
        p_lambda=np.zeros(n),
        p_max=np.zeros(n),
    )
    spec = QuerySpec("v", "c", 0, "1", 6, {}, "x")
    cfg = EagleConfig(postprocess={"median_window": 1})
    rec = make_record(spec, res, lb, cfg, "h", {})
    np.testing.assert_allclose(rec["boxes"][2], [100, 100, 200, 200])
    assert rec["boxes"][3] is None
    track = rec["response_track"]
    assert [b["fno"] for b in track["bboxes"]] == [2, 3, 4]
    # frame 3 has no box: nearest valid box in the window, tie -> the earlier one (frame 2)
    assert [(b["x1"], b["y1"], b["x2"], b["y2"]) for b in track["bboxes"]] == [
        (100, 100, 200, 200),
        (100, 100, 200, 200),
        (10, 10, 20, 20),
    ]
    assert track["score"] == 0.9


def test_record_sorts_a_backward_scan():
    lb = make_letterbox(448, 448, 448)
    frames = np.array([3, 2, 1, 0])  # backward scan order
    boxes = np.array([[30, 30, 40, 40], [20, 20, 30, 30], [10, 10, 20, 20], [0, 0, 10, 10]], float)
    res = LocalizationResult(
        frames=frames,
        scores=np.array([0.0, 0.9, 0.9, 0.0]),
        boxes=boxes,
        centers=np.zeros((4, 2)),
        p_av=np.array([3.0, 2.0, 1.0, 0.0]),
        p_lambda=np.zeros(4),
        p_max=np.zeros(4),
    )
    rec = make_record(
        QuerySpec("v", "c", 0, "1", 4, {}, "x"),
        res,
        lb,
        EagleConfig(postprocess={"median_window": 1}),
        "h",
        {},
    )
    assert rec["frames"] == [0, 1, 2, 3] and rec["p_av"] == [0.0, 1.0, 2.0, 3.0]
    assert [(b["fno"], b["x1"]) for b in rec["response_track"]["bboxes"]] == [(1, 10), (2, 20)]
