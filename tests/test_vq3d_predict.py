"""End to end on an `eagle synth` set: `eagle predict vq3d` -> official merged results -> evaluator.

The expected 3D positions come from the generator's own object centres (dataset.json), not from the
code under test; GT response tracks stand in for perfect 2D predictions.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from data_schemas import validate
from eagle_cli.cli.main import run_cli
from eagle_cli.synth.generate import generate_dataset
from eagle_cli.vq2d.challenge import annotations_to_predictions
from eval.vq3d import evaluate_vq3d


@pytest.fixture(scope="module")
def synth(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("synth")
    generate_dataset(
        d,
        clips=2,
        clips_per_video=2,
        queries_per_clip=2,
        resolution=(320, 180),
        num_frames=60,
        seed=0,
        overwrite=True,
    )
    gt = json.loads((d / "vq_val.json").read_text())
    (d / "pred2d.json").write_text(json.dumps(annotations_to_predictions(gt)))
    return d


def _args(d: Path, out: Path, *extra: str) -> list[str]:
    return [
        "predict",
        "vq3d",
        "--annotations",
        str(d / "vq3d_val.json"),
        "--mapping",
        str(d / "mapping_vq2d_to_vq3d_queries_annotations_val.json"),
        "--vq2d-pred",
        str(d / "pred2d.json"),
        "--vq2d-annotations",
        str(d / "vq_val.json"),
        "--geometry-dir",
        str(d / "geometry"),
        "--out",
        str(out),
        "--quiet",
        *extra,
    ]


def _true_centres(d: Path) -> dict[tuple[str, int, str], np.ndarray]:
    ds = json.loads((d / "dataset.json").read_text())
    out = {}
    for c in ds["clips"]:
        objs = {o["object_id"]: np.array(o["center_world"]) for o in c["objects"]}
        for q in c["queries"]:
            out[(c["clip_uid"], q["annotation_index"], q["qset_id"])] = objs[q["object_id"]]
    return out


def test_given_geometry_with_perfect_tracks(synth: Path, tmp_path: Path) -> None:
    out = tmp_path / "res.json"
    assert run_cli(_args(synth, out, "--geometry", "given", "--plots", str(tmp_path / "plots"))) == 0
    res = json.loads(out.read_text())
    validate(res, "vq3d_results", str(out))  # round trip through the schema
    details = json.loads((tmp_path / "res.json.details.json").read_text())
    truth = _true_centres(synth)
    assert len(details["queries"]) == len(truth)
    for q in details["queries"]:
        p = np.array(q["pred_3d_vec_world"])
        t = truth[(q["clip_uid"], q["vq2d"]["annotation_index"], q["vq2d"]["qset_id"])]
        assert np.linalg.norm(p - t) < 0.15, q  # objects are 5-30 cm; truth is the exact box centre
        used = [v for v in q["views"] if v["used"]]
        assert len(used) >= 1 and sum(v["weight"] for v in used) == pytest.approx(1.0)
    # pred_3d_vec is the world prediction seen from the query-frame camera (sidecar pose, numpy inverse)
    for v in res["videos"]:
        for c in v["clips"]:
            sc = np.load(synth / "geometry" / f"{c['clip_uid']}.npz")
            for ai, a in enumerate(c["annotations"]):
                for qid, qs in a["query_sets"].items():
                    d = next(
                        x
                        for x in details["queries"]
                        if x["clip_uid"] == c["clip_uid"]
                        and x["annotation_index"] == ai
                        and x["query_set"] == qid
                    )
                    T = np.linalg.inv(sc["c2w"][d["query_frame"]])
                    expect = T[:3, :3] @ np.array(qs["pred_3d_vec_world"]) + T[:3, 3]
                    assert np.allclose(qs["pred_3d_vec"], expect, atol=1e-9)
                    assert "gt_3d_vec_world_1" in qs and "gt_3d_vec_1" in qs
    report = evaluate_vq3d(res)
    m = report.metrics
    assert m["num_queries"] == len(truth) and m["qwp"] == 100.0 and m["success"] == 100.0
    assert m["L2"] < 0.1
    assert (tmp_path / "plots").is_dir() and len(list((tmp_path / "plots").glob("*.png"))) == 2
    assert len(list((tmp_path / "plots").glob("*.ply"))) == 2


def test_ablation_last_and_resume(synth: Path, tmp_path: Path) -> None:
    out = tmp_path / "last.json"
    assert run_cli(_args(synth, out, "--weighting", "last")) == 0
    det = json.loads((tmp_path / "last.json.details.json").read_text())
    for q in det["queries"]:
        used = [v for v in q["views"] if v["used"]]
        valid = [v for v in q["views"] if v["valid"]]
        assert len(used) == 1 and used[0]["frame"] == max(v["frame"] for v in valid)
        assert q["pred_3d_vec_world"] == used[0]["point_world"]
    # finished results are never overwritten silently; with --overwrite the per-clip parts are reused
    assert run_cli(_args(synth, out, "--weighting", "last")) == 2
    parts = sorted((tmp_path / "last.json.parts").glob("*.json"))
    stamps = [p.stat().st_mtime_ns for p in parts]
    assert run_cli(_args(synth, out, "--weighting", "last", "--overwrite")) == 0
    assert [p.stat().st_mtime_ns for p in parts] == stamps
    assert json.loads((tmp_path / "last.json.details.json").read_text())["queries"] == det["queries"]


def test_changed_2d_predictions_are_not_served_from_old_parts(synth: Path, tmp_path: Path) -> None:
    d = tmp_path / "inputs"
    d.mkdir()
    for name in ("vq3d_val.json", "mapping_vq2d_to_vq3d_queries_annotations_val.json", "vq_val.json"):
        (d / name).write_text((synth / name).read_text())
    (d / "geometry").symlink_to(synth / "geometry")
    pred = json.loads((synth / "pred2d.json").read_text())
    (d / "pred2d.json").write_text(json.dumps(pred))
    out = tmp_path / "r.json"
    assert run_cli(_args(d, out)) == 0
    first = json.loads(out.read_text())
    # same path, new contents: every 2D track emptied, so no query can be lifted any more
    for r in pred["results"]["videos"]:
        for c in r["clips"]:
            for p in c["predictions"]:
                for q in p["query_sets"].values():
                    q["bboxes"] = []
    (d / "pred2d.json").write_text(json.dumps(pred))
    assert run_cli(_args(d, out, "--overwrite")) == 0
    second = json.loads(out.read_text())
    assert evaluate_vq3d(first).metrics["success"] > 0.0  # GT 2D tracks lift to the right places
    assert evaluate_vq3d(second).metrics["success"] == 0.0


def test_bad_inputs_give_clear_errors(synth: Path, tmp_path: Path, capsys) -> None:
    assert (
        run_cli(
            _args(
                synth, tmp_path / "r.json", "--geometry", "given", "--geometry-dir", str(tmp_path / "nowhere")
            )
        )
        == 2
    )
    assert "--geometry-dir: expected an existing folder, found nothing" in capsys.readouterr().err
    bad = tmp_path / "bad.npz"
    np.savez(bad, K=np.eye(3), c2w=np.zeros((3, 4, 4)), valid=np.ones(2, bool))
    from eagle_cli.errors import InputError
    from eagle_cli.vq3d.given import Sidecar

    with pytest.raises(InputError) as exc:
        Sidecar(bad)
    assert "valid" in exc.value.render() and "(3,)" in exc.value.render()
    assert run_cli(_args(synth, tmp_path / "r.json", "--geometry", "vggt")) == 2
    err = capsys.readouterr().err
    assert "vggt" in err and "pip install" in err
