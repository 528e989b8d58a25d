"""The spliced real-imagery VQ2D benchmark (DAVIS-2016 + VOT): annotations against the raw ground truth,
and `eagle preprocess` frame numbering on real H.264 video against the source JPEGs."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from data_schemas import validate
from eagle_cli.datasets import build_spliced_dataset
from eagle_cli.errors import InputError
from eagle_cli.geometry.letterbox import letterbox_image
from eagle_cli.preprocess.cache import ClipCache
from tests.real_fixtures import preprocess_spliced

DAVIS_SIZE = (854, 480)
VOT_SIZE = (480, 360)


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = float(np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2))
    return 10.0 * np.log10(255.0**2 / max(mse, 1e-12))


def read_rgb(path: Path) -> np.ndarray:
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert bgr is not None, path
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def mask_box(path: Path) -> list[float]:
    """Independent bbox of a 0/255 PNG mask: [x, y, w, h] in pixel-corner coordinates."""
    m = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    ys, xs = np.nonzero(m == 255)
    assert set(np.unique(m).tolist()) <= {0, 255}
    return [float(xs.min()), float(ys.min()), float(xs.max() + 1 - xs.min()), float(ys.max() + 1 - ys.min())]


def vot_box(real: Path, position: int) -> list[float]:
    line = (real / "vot_bag" / "groundtruth.txt").read_text().splitlines()[position]
    v = [float(t) for t in line.split(",")]
    xs, ys = v[0::2], v[1::2]
    x1, x2 = max(0.0, min(xs)), min(480.0, max(xs))
    y1, y2 = max(0.0, min(ys)), min(360.0, max(ys))
    return [x1, y1, x2 - x1, y2 - y1]


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory, shared: Path) -> Path:
    out = tmp_path_factory.mktemp("real_splice")
    build_spliced_dataset(shared / "data" / "real", out, seed=0)
    rc = preprocess_spliced(out)
    assert rc == 0
    return out


def clips_of(out: Path) -> list[tuple[dict, dict, dict]]:
    """(clip record, its query set "1", provenance) per clip."""
    ann = json.loads((out / "vq_val.json").read_text())
    prov = json.loads((out / "dataset.json").read_text())["clips"]
    rows = []
    for v in ann["videos"]:
        for c in v["clips"]:
            rows.append((c, c["annotations"][0]["query_sets"]["1"], prov[c["clip_uid"]]))
    return rows


def test_annotations_validate_in_official_schema(built: Path) -> None:
    ann = json.loads((built / "vq_val.json").read_text())
    validate(ann, "vq2d_annotations", "vq_val.json")
    assert ann["version"] == "1.0.5"
    rows = clips_of(built)
    assert len(rows) == 7
    assert len({c["clip_uid"] for c, _, _ in rows}) == 7
    for c, qs, p in rows:
        assert (built / "clips" / f"{c['clip_uid']}.mp4").is_file()
        assert c["clip_fps"] == 5.0 and c["annotations"][0]["annotation_uid"]
        size = VOT_SIZE if p["target"] == "vot_bag" else DAVIS_SIZE
        for b in [qs["visual_crop"], *qs["response_track"]]:
            assert (b["original_width"], b["original_height"]) == size
            assert b["rotation"] == 0
            assert b["video_frame_number"] == 6 * b["frame_number"]
        assert qs["query_video_frame"] == 6 * qs["query_frame"]
        assert qs["query_frame"] < p["num_frames"] <= 100


def test_response_track_is_the_last_occurrence(built: Path) -> None:
    for _, qs, p in clips_of(built):
        fr = p["frames"]
        fnos = [b["frame_number"] for b in qs["response_track"]]
        s, e = fnos[0], fnos[-1]
        assert fnos == list(range(s, e + 1)) and e < qs["query_frame"]
        # target in every track frame, absent from the track's end to the query, absent just before it
        assert all(fr[f]["target"] for f in fnos)
        assert not any(fr[f]["target"] for f in range(e + 1, qs["query_frame"] + 1))
        assert not fr[s - 1]["target"]
        # the visual crop comes from an earlier occurrence, separated from the track by absent frames
        vc = qs["visual_crop"]["frame_number"]
        assert fr[vc]["target"] and vc < s
        assert any(not fr[f]["target"] for f in range(vc, s))
        # target frames continue the source sequence in order; distractors are another sequence
        tpos = [f["position"] for f in fr if f["target"]]
        assert tpos == list(range(tpos[0], tpos[0] + len(tpos)))
        assert {f["sequence"] for f in fr if not f["target"]}.isdisjoint({p["target"]})


def test_blackswan_clip_layout_by_hand(built: Path) -> None:
    ((_, qs, p),) = [r for r in clips_of(built) if r[2]["name"] == "blackswan__car-shadow"]
    want = (
        [f"davis2016/blackswan/frames/{i:05d}.jpg" for i in range(0, 20)]
        + [f"davis2016/car-shadow/frames/{i:05d}.jpg" for i in range(0, 20)]
        + [f"davis2016/blackswan/frames/{i:05d}.jpg" for i in range(20, 45)]
        + [f"davis2016/car-shadow/frames/{i:05d}.jpg" for i in range(20, 35)]
    )
    assert [f["image"] for f in p["frames"]] == want
    assert [b["frame_number"] for b in qs["response_track"]] == list(range(40, 65))
    assert 0 <= qs["visual_crop"]["frame_number"] < 20 and 68 <= qs["query_frame"] <= 79


def test_boxes_equal_ground_truth_bboxes(built: Path, shared: Path) -> None:
    real = shared / "data" / "real"
    n = 0
    for _, qs, p in clips_of(built):
        for b in [qs["visual_crop"], *qs["response_track"]]:
            src = p["frames"][b["frame_number"]]
            if src["sequence"] == "vot_bag":
                assert src["image"] == f"vot_bag/{src['position'] + 1:08d}.jpg"
                want = vot_box(real, src["position"])
            else:
                want = mask_box(real / f"davis2016/{src['sequence']}/masks/{src['position']:05d}.png")
            assert [b["x"], b["y"], b["width"], b["height"]] == pytest.approx(want, abs=1e-9)
            n += 1
    assert n > 150


def test_preprocessed_frames_are_the_source_frames(built: Path, shared: Path) -> None:
    """Cache frame i (decoded real H.264, letterboxed) is the letterboxed source JPEG of clip frame i, and
    clearly not the frame of the other sequence across every cut (numbering off by one would show)."""
    real = shared / "data" / "real"
    worst, cut_margin = np.inf, np.inf
    for c, qs, p in clips_of(built):
        cache = ClipCache.open(built / "cache", c["clip_uid"])
        assert cache.num_frames == qs["query_frame"] + 1
        assert cache.original_size == tuple(p["original_size"])
        lb = cache.letterbox
        src = {}
        for i in range(cache.num_frames):
            f = p["frames"][i]
            if p["target"] == "vot_bag" and not f["target"]:
                continue  # the resized DAVIS distractor has no source JPEG at this size
            src[i] = letterbox_image(read_rgb(real / f["image"]), lb)
            v = psnr(cache.frame(i), src[i])
            worst = min(worst, v)
        for i in range(1, cache.num_frames):
            if i in src and i - 1 in src and p["frames"][i]["sequence"] != p["frames"][i - 1]["sequence"]:
                for k, other in ((i, i - 1), (i - 1, i)):
                    cut_margin = min(
                        cut_margin, psnr(cache.frame(k), src[k]) - psnr(cache.frame(k), src[other])
                    )
    assert worst > 28.0, worst
    assert cut_margin > 10.0, cut_margin


def test_visual_crop_is_cut_from_the_annotated_source_frame(built: Path, shared: Path) -> None:
    real = shared / "data" / "real"
    for c, qs, p in clips_of(built):
        cache = ClipCache.open(built / "cache", c["clip_uid"])
        crop, box = cache.visual_crop(0, "1")
        vc = qs["visual_crop"]
        assert box.tolist() == pytest.approx(
            [vc["x"], vc["y"], vc["x"] + vc["width"], vc["y"] + vc["height"]]
        )
        img = read_rgb(real / p["frames"][vc["frame_number"]]["image"])
        x1, y1 = int(np.floor(box[0])), int(np.floor(box[1]))
        x2, y2 = int(np.ceil(box[2])), int(np.ceil(box[3]))
        assert crop.shape == (y2 - y1, x2 - x1, 3)
        assert psnr(crop, img[y1:y2, x1:x2]) > 28.0


def test_resized_30fps_variant_is_timestamp_mapped(tmp_path: Path, shared: Path) -> None:
    """fps=30 writes every clip frame 6 times (preprocess must map by timestamp); size halves the frames and
    the boxes are the native mask boxes scaled by the resize factors."""
    out = tmp_path / "r30"
    build_spliced_dataset(
        shared / "data" / "real", out, seed=3, fps=30.0, size=(428, 240), clips=["car-shadow__blackswan"]
    )
    ((c, qs, p),) = clips_of(out)
    rc = preprocess_spliced(out, 224)
    assert rc == 0
    cache = ClipCache.open(out / "cache", c["clip_uid"])
    assert cache.meta["frame_mapping"]["method"] == "timestamp"
    assert cache.meta["frame_mapping"]["source_indices"] == [6 * i for i in range(qs["query_frame"] + 1)]
    real = shared / "data" / "real"
    for i in range(0, cache.num_frames, 3):
        img = cv2.resize(read_rgb(real / p["frames"][i]["image"]), (428, 240), interpolation=cv2.INTER_AREA)
        assert psnr(cache.frame(i), letterbox_image(img, cache.letterbox)) > 28.0
    sx, sy = 428 / 854, 240 / 480
    for b in qs["response_track"]:
        x, y, w, h = mask_box(real / p["frames"][b["frame_number"]]["mask"])
        assert (b["original_width"], b["original_height"]) == (428, 240)
        assert [b["x"], b["y"], b["x"] + b["width"], b["y"] + b["height"]] == pytest.approx(
            [x * sx, y * sy, (x + w) * sx, (y + h) * sy], abs=1e-9
        )


def test_bad_input_is_a_clear_error(tmp_path: Path, shared: Path) -> None:
    real = shared / "data" / "real"
    with pytest.raises(InputError, match="davis2016"):
        build_spliced_dataset(tmp_path / "nowhere", tmp_path / "o1")
    with pytest.raises(InputError, match="multiple of 5"):
        build_spliced_dataset(real, tmp_path / "o2", fps=7.0)
    with pytest.raises(InputError, match="unknown splice plan"):
        build_spliced_dataset(real, tmp_path / "o3", clips=["nope"])
    (tmp_path / "o4").mkdir()
    (tmp_path / "o4" / "vq_val.json").write_text("{}")
    with pytest.raises(InputError, match="already exists"):
        build_spliced_dataset(real, tmp_path / "o4", clips=["car-shadow__blackswan"])


def test_heldout_plans_never_touch_the_tuning_sequences(shared: Path) -> None:
    """The held-out real set: 22 valid plans, 11 targets with two distractors each, none of them a
    sequence the model was tuned on, and no distractor that is its own target."""
    from eagle_cli.datasets.real_splice import DEV_SEQUENCES, HELDOUT_PLANS, RealSources, check_plan

    sources = RealSources(shared / "data" / "real")
    assert len(HELDOUT_PLANS) == 22 and len({p.name for p in HELDOUT_PLANS}) == 22
    used = set()
    for plan in HELDOUT_PLANS:
        check_plan(plan, sources)
        a, b = plan.segments[0].sequence, plan.segments[1].sequence
        assert a != b
        used |= {a, b}
    assert not used & set(DEV_SEQUENCES)
    assert len({p.target for p in HELDOUT_PLANS}) == 11
    davis = {d.name for d in (shared / "data" / "real" / "davis2016").iterdir() if d.is_dir()}
    assert used | (set(DEV_SEQUENCES) - {"vot_bag"}) <= davis and len(davis) == 20


def test_val_plans_are_training_sequences_outside_the_dev_and_heldout_plans(shared: Path) -> None:
    """The validation plans: 6 valid plans on 3 DAVIS sequences that `eagle train --real` uses by default
    (so a validation run must exclude them), none of them a dev-plan or held-out sequence; each target's
    distractors are the other two, and the recorded lengths are the sequences' frame counts."""
    from eagle_cli.config import TrainConfig
    from eagle_cli.datasets.real_splice import (
        DEFAULT_PLANS,
        HELDOUT_PLANS,
        VAL_LENGTHS,
        VAL_PLANS,
        VAL_SEQUENCES,
        RealSources,
        check_plan,
    )

    davis = shared / "data" / "real" / "davis2016"
    sources = RealSources(shared / "data" / "real")
    assert len(VAL_PLANS) == 6 and len({p.name for p in VAL_PLANS}) == 6
    used = set()
    for plan in VAL_PLANS:
        check_plan(plan, sources)
        seqs = {s.sequence for s in plan.segments}
        assert len(seqs) == 2 and plan.target in seqs
        used |= seqs
    assert used == set(VAL_SEQUENCES) and {p.target for p in VAL_PLANS} == set(VAL_SEQUENCES)
    others = {s.sequence for p in (*DEFAULT_PLANS, *HELDOUT_PLANS) for s in p.segments}
    assert not used & others
    assert not used & set(TrainConfig().heldout_sequences)  # trained on by default
    for name, n in VAL_LENGTHS.items():
        assert len(list((davis / name / "frames").glob("*.jpg"))) == n
