"""End-to-end checks of `eagle synth` datasets against independent derivations and the scorers."""

from __future__ import annotations

import json
from pathlib import Path

import av
import numpy as np
import pytest

import data_schemas
from eagle_cli.cli.main import run_cli
from eagle_cli.synth.generate import generate_dataset
from eagle_cli.synth.video import read_clip_frames
from eagle_cli.vq2d.challenge import annotations_to_predictions
from eagle_cli.vq3d.ground_truth import add_ground_truth_vectors
from tests.synth_fixtures import TINY, box_corners, make_tiny, ray_box_depth

SPLIT = "val"


@pytest.fixture(scope="module")
def ds(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_tiny(tmp_path_factory.mktemp("synth"), workers=2)


def _load(ds: Path) -> tuple[dict, dict, dict, dict]:
    vq2d = json.loads((ds / f"vq_{SPLIT}.json").read_text())
    vq3d = json.loads((ds / f"vq3d_{SPLIT}.json").read_text())
    mapping = json.loads((ds / f"mapping_vq2d_to_vq3d_queries_annotations_{SPLIT}.json").read_text())
    meta = json.loads((ds / "dataset.json").read_text())
    return vq2d, vq3d, mapping, meta


def _sidecar(ds: Path, clip_uid: str) -> dict[str, np.ndarray]:
    with np.load(ds / "geometry" / f"{clip_uid}.npz") as z:
        return {k: z[k] for k in z.files}


def _iter_qsets(vq2d: dict):
    for video in vq2d["videos"]:
        for clip in video["clips"]:
            for ai, ann in enumerate(clip["annotations"]):
                for qid, qs in ann["query_sets"].items():
                    yield video, clip, ai, qid, qs


def _object_of(meta: dict, clip_uid: str, ai: int, qid: str) -> dict:
    c = next(c for c in meta["clips"] if c["clip_uid"] == clip_uid)
    q = next(q for q in c["queries"] if q["annotation_index"] == ai and q["qset_id"] == qid)
    return next(o for o in c["objects"] if o["object_id"] == q["object_id"])


def test_layout_and_sidecar_format(ds: Path) -> None:
    vq2d, vq3d, mapping, meta = _load(ds)
    W, H = TINY["resolution"]
    clips = [c for v in vq2d["videos"] for c in v["clips"]]
    assert len(clips) == TINY["clips"]
    assert meta["num_queries"] == TINY["clips"] * TINY["queries_per_clip"]
    for clip in clips:
        uid = clip["clip_uid"]
        assert clip["clip_fps"] == 5.0
        sc = _sidecar(ds, uid)
        n = next(c["num_frames"] for c in meta["clips"] if c["clip_uid"] == uid)
        assert sc["K"].shape == (3, 3) and sc["K"].dtype == np.float64
        assert sc["c2w"].shape == (n, 4, 4) and sc["c2w"].dtype == np.float64
        assert sc["depth"].shape == (n, H, W) and sc["depth"].dtype == np.float16
        assert sc["valid"].shape == (n,) and sc["valid"].dtype == bool
        assert sc["image_size"].tolist() == [W, H] and sc["image_size"].dtype == np.int64
        R = sc["c2w"][:, :3, :3]
        np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-9)
        np.testing.assert_allclose(sc["c2w"][:, 3], np.broadcast_to([0, 0, 0, 1], (n, 4)))
        assert (sc["depth"] > 0).all()  # closed room: every pixel hits a surface
        with av.open(str(ds / "clips" / f"{uid}.mp4")) as c:
            st = c.streams.video[0]
            assert st.codec_context.name == "h264"
            assert float(st.average_rate) == 5.0
            frames = [f for f in c.decode(video=0)]
        assert len(frames) == n
        assert frames[0].format.name == "yuv420p" and (frames[0].width, frames[0].height) == (W, H)


def test_annotations_validate_against_schemas(ds: Path) -> None:
    vq2d, vq3d, mapping, _ = _load(ds)
    data_schemas.validate(vq2d, "vq2d_annotations", "vq_val.json")
    data_schemas.validate(vq3d, "vq3d_annotations", "vq3d_val.json")
    data_schemas.validate(mapping, "vq2d_vq3d_mapping", "mapping.json")


def test_deterministic_for_fixed_seed(ds: Path, tmp_path: Path) -> None:
    again = make_tiny(tmp_path, workers=1)  # also independent of the number of render processes
    for name in (
        f"vq_{SPLIT}.json",
        f"vq3d_{SPLIT}.json",
        "dataset.json",
        f"mapping_vq2d_to_vq3d_queries_annotations_{SPLIT}.json",
    ):
        assert (ds / name).read_bytes() == (again / name).read_bytes(), name
    for f in sorted((ds / "geometry").iterdir()):
        assert f.read_bytes() == (again / "geometry" / f.name).read_bytes(), f.name
    for f in sorted((ds / "clips").iterdir()):
        np.testing.assert_array_equal(read_clip_frames(f), read_clip_frames(again / "clips" / f.name))
        assert f.read_bytes() == (again / "clips" / f.name).read_bytes(), f.name
    other = make_tiny(tmp_path, name="other_seed", seed=8)
    assert (ds / f"vq_{SPLIT}.json").read_bytes() != (other / f"vq_{SPLIT}.json").read_bytes()


def test_response_tracks_contiguous_and_before_query_frame(ds: Path) -> None:
    vq2d, _, _, meta = _load(ds)
    W, H = TINY["resolution"]
    n_checked = 0
    for _video, clip, _ai, _qid, qs in _iter_qsets(vq2d):
        assert qs["is_valid"] is True
        fnos = [b["frame_number"] for b in qs["response_track"]]
        assert len(fnos) >= 1
        assert fnos == list(range(fnos[0], fnos[0] + len(fnos)))
        assert fnos[-1] < qs["query_frame"]
        assert qs["visual_crop"]["frame_number"] not in fnos
        n = next(c["num_frames"] for c in meta["clips"] if c["clip_uid"] == clip["clip_uid"])
        assert qs["query_frame"] < n
        for b in [*qs["response_track"], qs["visual_crop"]]:
            assert b["width"] > 0 and b["height"] > 0
            assert b["x"] >= 0 and b["x"] + b["width"] <= W and b["y"] >= 0 and b["y"] + b["height"] <= H
            assert (b["original_width"], b["original_height"]) == (W, H)
            assert b["video_frame_number"] == clip["video_start_frame"] + 6 * b["frame_number"]
        n_checked += 1
    assert n_checked == TINY["clips"] * TINY["queries_per_clip"]


def test_projected_3d_box_contains_annotated_box(ds: Path) -> None:
    """Every visible pixel centre lies inside the projection of the object's box, so the pixel bbox is
    within the projected corners' bbox grown by half a pixel."""
    vq2d, _, _, meta = _load(ds)
    checked = 0
    for _, clip, ai, qid, qs in _iter_qsets(vq2d):
        obj = _object_of(meta, clip["clip_uid"], ai, qid)
        sc = _sidecar(ds, clip["clip_uid"])
        corners = box_corners(np.array(obj["center_world"]), np.array(obj["size"]), obj["yaw"])
        for b in [*qs["response_track"], qs["visual_crop"]]:
            T = sc["c2w"][b["frame_number"]]
            pc = (corners - T[:3, 3]) @ T[:3, :3]  # world -> camera: R^T (p - t)
            if (pc[:, 2] <= 0.05).any():
                continue  # a corner behind the camera: the corner bbox is not a bound
            uv = (pc / pc[:, 2:]) @ sc["K"].T
            lo, hi = uv[:, :2].min(0) - 0.5 - 1e-6, uv[:, :2].max(0) + 0.5 + 1e-6
            assert lo[0] <= b["x"] and b["x"] + b["width"] <= hi[0]
            assert lo[1] <= b["y"] and b["y"] + b["height"] <= hi[1]
            checked += 1
    assert checked >= 20


def test_depth_matches_closed_form_ray_box_distance(ds: Path) -> None:
    """Inside an annotated box, pixels whose ray hits the object's 3D box either store exactly that
    z-distance (visible) or a smaller one (occluded); visible pixels exist in every annotated frame."""
    vq2d, _, _, meta = _load(ds)
    frames_checked = 0
    for _, clip, ai, qid, qs in _iter_qsets(vq2d):
        obj = _object_of(meta, clip["clip_uid"], ai, qid)
        sc = _sidecar(ds, clip["clip_uid"])
        for b in [*qs["response_track"], qs["visual_crop"]]:
            f = b["frame_number"]
            x0, y0 = int(b["x"]), int(b["y"])
            x1, y1 = int(b["x"] + b["width"]), int(b["y"] + b["height"])
            jj, ii = np.meshgrid(np.arange(x0, x1), np.arange(y0, y1))
            z_box = ray_box_depth(
                sc["K"],
                sc["c2w"][f],
                jj + 0.5,
                ii + 0.5,
                np.array(obj["center_world"]),
                np.array(obj["size"]),
                obj["yaw"],
            )
            stored = sc["depth"][f, y0:y1, x0:x1].astype(np.float64)
            hit = np.isfinite(z_box)
            assert hit.any()
            tol = 2e-3 * z_box[hit] + 2e-3  # float16 storage: 11-bit mantissa
            visible = np.abs(stored[hit] - z_box[hit]) <= tol
            assert (stored[hit] <= z_box[hit] + tol).all()  # nothing behind the object shows through
            assert visible.sum() >= 0.2 * hit.sum()  # the annotated frames show a good part of it
            frames_checked += 1
    assert frames_checked >= 20


def test_vq2d_gt_as_predictions_scores_perfectly(ds: Path, tmp_path: Path) -> None:
    gt_path = ds / f"vq_{SPLIT}.json"
    pred = annotations_to_predictions(json.loads(gt_path.read_text()))
    pred_path = tmp_path / "pred.json"
    pred_path.write_text(json.dumps(pred))
    out = tmp_path / "metrics.json"
    assert (
        run_cli(["evaluate", "vq2d", "--gt", str(gt_path), "--pred", str(pred_path), "--json", str(out)]) == 0
    )
    m = json.loads(out.read_text())
    m = m.get("metrics", m)
    for k in ("tAP", "tAP_25", "stAP", "stAP_25"):
        assert m[k] == pytest.approx(1.0), k
    assert m["success"] == pytest.approx(100.0)
    assert m["recovery"] == pytest.approx(100.0)


def test_vq3d_perfect_predictions_give_zero_l2_and_full_success(ds: Path, tmp_path: Path) -> None:
    vq2d, vq3d, mapping, meta = _load(ds)

    def poses(clip_uid: str) -> tuple[np.ndarray, np.ndarray]:
        sc = _sidecar(ds, clip_uid)
        return sc["c2w"], sc["valid"]

    merged = add_ground_truth_vectors(vq3d, mapping, vq2d, poses)
    n = 0
    for video in merged["videos"]:
        for clip in video["clips"]:
            sc = _sidecar(ds, clip["clip_uid"])
            for ai3, ann in enumerate(clip["annotations"]):
                for qid, qs in ann["query_sets"].items():
                    m = mapping[video["video_uid"]][clip["clip_uid"]][str(ai3)][qid]
                    obj = _object_of(meta, clip["clip_uid"], m["ai"], m["qset_id"])
                    assert qs["object_title"] == obj["title"]
                    # the GT world vector is the true object centre up to annotator noise (1.5 cm sigma)
                    assert np.linalg.norm(np.array(qs["gt_3d_vec_world_1"]) - obj["center_world"]) < 0.1
                    qf = next(
                        q["query_frame"]
                        for q in next(c for c in meta["clips"] if c["clip_uid"] == clip["clip_uid"])[
                            "queries"
                        ]
                        if q["annotation_index"] == m["ai"] and q["qset_id"] == m["qset_id"]
                    )
                    T = sc["c2w"][qf]
                    expect = T[:3, :3].T @ (np.array(qs["gt_3d_vec_world_1"]) - T[:3, 3])
                    np.testing.assert_allclose(qs["gt_3d_vec_1"], expect, atol=1e-9)
                    qs["pred_3d_vec_world"] = list(qs["gt_3d_vec_world_1"])
                    qs["pred_3d_vec"] = list(qs["gt_3d_vec_1"])
                    n += 1
    assert n == meta["num_queries"]
    res = tmp_path / "results.json"
    res.write_text(json.dumps(merged))
    out = tmp_path / "m3.json"
    assert run_cli(["evaluate", "vq3d", "--results", str(res), "--json", str(out)]) == 0
    m = json.loads(out.read_text())
    m = m.get("metrics", m)
    assert m["L2"] == 0.0
    assert m["success_star"] == pytest.approx(100.0)
    assert m["success"] == pytest.approx(100.0)
    assert m["qwp"] == pytest.approx(100.0)


def test_refuses_to_overwrite_and_reports_bad_options(
    ds: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert run_cli(["synth", "--out", str(ds), "--clips", "1"]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert run_cli(["synth", "--out", str(tmp_path / "x"), "--resolution", "961x540"]) == 2
    assert "even" in capsys.readouterr().err
    assert run_cli(["synth", "--out", str(tmp_path / "y"), "--difficulty", "nightmare"]) == 2
    assert "easy, medium or hard" in capsys.readouterr().err
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(Exception, match="not a synth dataset"):
        generate_dataset(foreign, clips=1, resolution=(64, 36), num_frames=20, overwrite=True)
    assert (foreign / "notes.txt").exists()
