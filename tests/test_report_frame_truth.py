"""`eagle report --frame-truth`: the diagnostics section, the per-query columns and the presence shading of
the score curves on a hand-made run (annotations, per-query records, prediction file and frame truth
written here, no model), whose every number is worked out by hand below; and the checks of a bad
frame-truth file (a clear error, nothing written).

One clip of 30 frames (640 x 480 = 307,200 px), query frame 25 for both query sets, every frame 0..24
searched:
- q1: the target at 3..6 (an earlier occurrence) and 15..20 (the GT track), GT box 40 x 30 = 1200 px
  (0.39 % of the frame). Score 0.9 on the earlier occurrence, 0.8 on the GT track, 0.1 elsewhere;
  per-frame boxes exact on the GT track; the predicted window is 15..20 with the GT box: presence AUC 1
  (6 positives at 0.8 above 15 absent frames at 0.1; 3..6 left out), precision = recall = 1, "good".
- q2: the target at 10..12 only (the GT track), box 100 x 100 = 10,000 px (3.3 %). Score 0.2 there, 0.5
  elsewhere; no per-frame box; the window is 20..22, where the target is absent: AUC 0 (3 positives below
  22 negatives), precision = recall = 0, "fired only where absent".
Over both: mean AUC 0.5; pooled: the 6 + 3 positives against the 15 + 22 negatives, 333 pairs, of which
the 6 q1 positives (0.8) beat all 37 and the 3 q2 positives (0.2) beat the 15 q1 negatives (0.1):
(222 + 45) / 333. Window precision and recall: means 50 %, pooled 6 / 9. GT frames: 9, 6 with the centre
in the box (q1's); the small bin (< 0.5 %) holds q1's 6 (100 %), the large bin (> 2 %) q2's 3 (0 %).
"""

from __future__ import annotations

import json
from html.parser import HTMLParser
from pathlib import Path

import cv2
import numpy as np
import pytest

from data_schemas.frame_truth import write_frame_truth
from eagle_cli.cli.main import run_cli
from eagle_cli.vq2d.challenge import build_predictions
from eagle_cli.vq2d.records import query_record_path

W, H, N, QF = 640, 480, 30, 25
BOX1 = [100.0, 100.0, 140.0, 130.0]
BOX2 = [0.0, 0.0, 100.0, 100.0]


def _box(f: int, b: list[float]) -> dict:
    return {"frame_number": f, "x": b[0], "y": b[1], "width": b[2] - b[0], "height": b[3] - b[1],
            "rotation": 0, "original_width": W, "original_height": H}


def _qs(track: range, box: list[float]) -> dict:
    return {"is_valid": True, "query_frame": QF, "object_title": "cup", "visual_crop": _box(track[0], box),
            "response_track": [_box(f, box) for f in track]}


def _record(qid: str, scores: np.ndarray, boxes: dict[int, list[float]], window: range, box: list[float]
            ) -> dict:
    bb = [{"fno": f, "x1": int(box[0]), "y1": int(box[1]), "x2": int(box[2]), "y2": int(box[3])}
          for f in window]
    return {"clip_uid": "c1", "video_uid": "v1", "annotation_index": 0, "qset_id": qid, "query_frame": QF,
            "method": "template", "frames": list(range(QF)), "scores": scores.tolist(),
            "smoothed": scores.tolist(), "boxes": [boxes.get(f) for f in range(QF)],
            "response_track": {"bboxes": bb, "score": 0.8}, "postprocess": {"peak_idx": window[0]}}


def _present(*runs: range) -> list[int]:
    p = [0] * N
    for r in runs:
        for f in r:
            p[f] = 1
    return p


def _entry(present: list[int], box: list[float]) -> dict:
    return {"present": present, "boxes": [box if v else None for v in present]}


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("truth")
    ann = {"version": "1.0.5", "videos": [{"video_uid": "v1", "clips": [{"clip_uid": "c1", "annotations": [
        {"annotation_uid": "a0", "query_sets": {"1": _qs(range(15, 21), BOX1), "2": _qs(range(10, 13), BOX2)}}
    ]}]}]}
    ann_path = root / "data" / "vq_val.json"
    ann_path.parent.mkdir()
    ann_path.write_text(json.dumps(ann))
    s1 = np.full(QF, 0.1)
    s1[3:7], s1[15:21] = 0.9, 0.8
    s2 = np.full(QF, 0.5)
    s2[10:13] = 0.2
    records = {"1": _record("1", s1, {f: BOX1 for f in range(15, 21)}, range(15, 21), BOX1),
               "2": _record("2", s2, {}, range(20, 23), BOX2)}
    pred = root / "pred.json"
    for qid, rec in records.items():
        path = query_record_path(pred, "c1", 0, qid)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(rec))
    pred.write_text(json.dumps(build_predictions(ann, {f"c1/0_{q}": r["response_track"]
                                                       for q, r in records.items()})))
    truth = {"c1/0_1": _entry(_present(range(3, 7), range(15, 21)), BOX1),
             "c1/0_2": _entry(_present(range(10, 13)), BOX2)}
    return {"root": root, "ann": ann_path, "pred": pred, "truth": truth}


class Tables(HTMLParser):
    """The text of every cell of every table with an id, and the #queries header keys."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: dict[str, list[list[str]]] = {}
        self.keys: list[str] = []
        self._id: str | None = None
        self._cell: list[str] | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table":
            self._id = a.get("id")
            if self._id:
                self.tables[self._id] = []
        elif self._id and tag == "tr":
            self.tables[self._id].append([])
        elif self._id and tag in ("td", "th"):
            self._cell = []
            if tag == "th" and self._id == "queries":
                self.keys.append(a["data-key"])

    def handle_endtag(self, tag):
        if tag in ("td", "th") and self._cell is not None and self._id:
            self.tables[self._id][-1].append("".join(self._cell).strip())
            self._cell = None
        elif tag == "table":
            self._id = None

    def handle_data(self, data):
        if self._cell is not None:
            self._cell.append(data)


def _report(run: dict, out: Path, *extra: str) -> int:
    return run_cli(["report", "--pred", str(run["pred"]), "--gt", str(run["ann"]), "--out", str(out),
                    "--bootstrap", "0", *extra])


def _parse(out: Path) -> Tables:
    t = Tables()
    t.feed((out / "index.html").read_text(encoding="utf-8"))
    return t


def _gold_pixels(png: Path) -> int:
    """Pixels of the presence shading alone (gold at alpha 0.3 over white: RGB about 255, 242, 179)."""
    bgr = cv2.imread(str(png)).astype(int)
    return int((np.abs(bgr - [179, 242, 255]).max(axis=2) <= 6).sum())


def _violet_pixels(png: Path) -> int:
    """Pixels of the in-view shading alone (plum at alpha 0.4 over white: RGB about 241, 217, 241)."""
    bgr = cv2.imread(str(png)).astype(int)
    return int((np.abs(bgr - [241, 217, 241]).max(axis=2) <= 6).sum())


def test_report_with_frame_truth_hand_worked(run, tmp_path):
    truth = tmp_path / "truth.json"
    write_frame_truth(truth, run["truth"])
    out = tmp_path / "rep"
    assert _report(run, out, "--frame-truth", str(truth)) == 0
    t = _parse(out)
    summary = {r[0]: r[1:] for r in t.tables["diag-summary"][1:]}
    assert summary["presence AUC"] == ["0.500", f"{267 / 333:.3f}"]
    assert summary["window precision %"] == ["50.0", f"{100 * 6 / 9:.1f}"]
    assert summary["window recall %"] == ["50.0", f"{100 * 6 / 9:.1f}"]
    assert summary["empty windows (queries)"][0] == "0"
    boxes = {r[0]: r[1:5] for r in t.tables["diag-boxes"][1:]}
    assert boxes["all"] == ["9", f"{100 * 6 / 9:.1f}", f"{100 * 6 / 9:.1f}", "100.0"]
    assert boxes["< 0.5 % of the frame"] == ["6", "100.0", "100.0", "100.0"]
    assert boxes["0.5-2 % of the frame"] == ["0", "n/a", "n/a", "n/a"]
    assert boxes["> 2 % of the frame"] == ["3", "0.0", "0.0", "n/a"]
    causes = {r[0]: r[1] for r in t.tables["diag-causes"][1:]}
    assert causes == {"missed": "0", "fired only where absent": "1", "earlier occurrence": "0",
                      "ran into absent frames": "0", "loose box": "0", "good": "1"}
    # per query, in GT order: q1 then q2
    col = {k: i for i, k in enumerate(t.keys)}
    rows = t.tables["queries"][1:]
    assert [r[col["cause"]] for r in rows] == ["good", "fired only where absent"]
    assert [r[col["presence_auc"]] for r in rows] == ["1.000", "0.000"]
    assert [r[col["window_precision"]] for r in rows] == ["100.0", "0.0"]
    assert [r[col["window_recall"]] for r in rows] == ["100.0", "0.0"]
    # q1's curve shades the earlier occurrence 3..6, where nothing else is drawn behind the curves
    assert _gold_pixels(out / "img" / "q00000_curve.png") > 500


def test_frame_truth_next_to_the_gt_is_the_default_and_without_it_nothing_changes(run, tmp_path):
    bare = tmp_path / "bare"
    assert _report(run, bare) == 0  # no frame_truth.json next to the GT: today's page
    t = _parse(bare)
    assert "diag-summary" not in t.tables and "cause" not in t.keys and len(t.keys) == 11
    html = (bare / "index.html").read_text(encoding="utf-8")
    assert "frame truth" not in html
    assert _gold_pixels(bare / "img" / "q00000_curve.png") == 0
    near = run["ann"].parent / "frame_truth.json"
    write_frame_truth(near, run["truth"])
    try:
        out = tmp_path / "near"
        assert _report(run, out) == 0
        t = _parse(out)
        assert str(near) in (out / "index.html").read_text(encoding="utf-8")
        causes = [r[t.keys.index("cause")] for r in t.tables["queries"][1:]]
        assert causes == ["good", "fired only where absent"]
    finally:
        near.unlink()


def _bad_version(truth: dict) -> dict:
    return {"version": 2, "queries": truth}


def _short(truth: dict) -> dict:
    e = truth["c1/0_2"]
    cut = {"present": e["present"][:21], "boxes": e["boxes"][:21]}
    return {"version": 1, "queries": {**truth, "c1/0_2": cut}}


def _missing(truth: dict) -> dict:
    return {"version": 1, "queries": {"c1/0_1": truth["c1/0_1"]}}


def _bad_value(truth: dict) -> dict:
    e = truth["c1/0_1"]
    bad = {**e, "present": [*e["present"][:4], 2, *e["present"][5:]]}
    return {"version": 1, "queries": {**truth, "c1/0_1": bad}}


@pytest.mark.parametrize(("make", "where"), [
    (_bad_version, "version"),
    (_bad_value, 'queries["c1/0_1"].present[4]'),
    (_missing, 'queries["c1/0_2"]: expected an entry for every query set'),
    (_short, 'queries["c1/0_2"].present: expected a value per clip frame up to frame 24'),
], ids=["version", "value", "missing-entry", "too-short"])
def test_bad_frame_truth_is_a_clear_error_and_writes_nothing(run, tmp_path, capsys, make, where):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(make(run["truth"])))
    out = tmp_path / "rep"
    assert _report(run, out, "--frame-truth", str(bad)) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and where in err and "Traceback" not in err
    assert not out.exists()
    assert _report(run, out, "--frame-truth", str(tmp_path / "none.json")) == 2
    assert "none.json: file not found" in capsys.readouterr().err and not out.exists()


def test_present_runs_hand_worked():
    from eagle_cli.vq2d.plots import present_runs

    p = [0, 1, 1, 0, 1, 0, 1, 1]
    assert present_runs(p, 7) == [(1, 2), (4, 4), (6, 7)]
    assert present_runs(p, 6) == [(1, 2), (4, 4), (6, 6)]  # cut at the query frame
    assert present_runs([0, 0], 1) == [] and present_runs([1, 1], 5) == [(0, 1)]


def test_in_view_frames_get_their_own_table(run, tmp_path):
    """q2's window 20..22 lies on absent frames marked in view: the plain tables stay as they are, the
    in-view table counts those frames apart and calls q2 an earlier occurrence (shown, not on the GT)."""
    entries = {k: {**e, "in_view": [0] * N} for k, e in run["truth"].items()}
    entries["c1/0_2"]["in_view"][20:23] = [1, 1, 1]
    truth = tmp_path / "truth.json"
    write_frame_truth(truth, entries)
    out = tmp_path / "rep"
    assert _report(run, out, "--frame-truth", str(truth)) == 0
    t = _parse(out)
    summary = {r[0]: r[1:] for r in t.tables["diag-summary"][1:]}
    assert summary["presence AUC"] == ["0.500", f"{267 / 333:.3f}"]  # as without in_view
    iv = {r[0]: r[1] for r in t.tables["diag-in-view"]}
    assert iv["presence AUC, in-view frames left out"] == "0.500"  # q2's GT frames still score lowest
    assert iv["in-view frames left out of the AUC"] == "3"
    assert iv["window frames absent but in view %"] == f"{100 * 3 / 9:.1f}"
    assert iv["window frames on another occurrence %"] == "0.0" and iv["window frames absent %"] == "0.0"
    causes = {r[0]: r[1] for r in t.tables["diag-in-view-causes"][1:]}
    assert causes["earlier occurrence"] == "1" and causes["good"] == "1"
    assert causes["fired only where absent"] == "0"
    assert _violet_pixels(out / "img" / "q00000_curve.png") == 0  # q1 has no in-view frame
    assert "violet: annotated absent" in (out / "index.html").read_text(encoding="utf-8")
    # every in_view 0: the section is left out
    zeros = {k: {**e, "in_view": [0] * N} for k, e in run["truth"].items()}
    write_frame_truth(truth, zeros)
    assert _report(run, tmp_path / "zeros", "--frame-truth", str(truth)) == 0
    assert "diag-in-view" not in _parse(tmp_path / "zeros").tables
    assert _violet_pixels(tmp_path / "zeros" / "img" / "q00001_curve.png") == 0
    # in-view frames 14..17 of q2, clear of its GT track and window: shaded across their 4 frames
    entries["c1/0_2"]["in_view"] = [1 if 14 <= f <= 17 else 0 for f in range(N)]
    write_frame_truth(truth, entries)
    assert _report(run, tmp_path / "apart", "--frame-truth", str(truth)) == 0
    assert _violet_pixels(tmp_path / "apart" / "img" / "q00001_curve.png") > 2000
