"""The tracking-sequence VQ2D benchmark (LTMU leave-and-return, OTB splices) and frame_truth.json, checked
against the shipped groundtruth.txt files read here directly, and the written clips decoded by PyAV."""

from __future__ import annotations

import functools
import json
import math
import re
from pathlib import Path

import av
import cv2
import numpy as np
import pytest

from data_schemas import validate
from data_schemas.frame_truth import read_frame_truth
from eagle_cli.datasets import build_spliced_dataset, build_tracking_dataset
from eagle_cli.datasets.real_tracking import (
    DEV_PLANS,
    HELDOUT_PLANS,
    HELDOUT_SEQUENCES,
    LTMU,
    LTMU_DEV_WINDOWS,
    LTMU_HELDOUT_WINDOWS,
    LTMU_IN_VIEW,
    STEPS,
    TrackingSources,
    TrackPlan,
    check_plan,
)
from eagle_cli.errors import InputError
from eagle_cli.preprocess.cache import ClipCache
from tests.real_fixtures import preprocess_spliced

BUILT = ["ltmu_yamaha_0798-1047", "otb_human3__otb_deer_10", "otb_deer__ltmu_yamaha_8"]
PEOPLE = {"otb_human3", "otb_crossing", "otb_mountainbike", LTMU, "otb_coke"}  # scenes showing a person


@functools.cache
def gt_lines(real: Path, seq: str) -> list[list[float]]:
    return [[float(v) for v in ln.split(",")] for ln in (real / seq / "groundtruth.txt").read_text().split()]


@functools.cache
def frame_size(real: Path, seq: str) -> tuple[int, int]:
    h, w = cv2.imread(str(real / seq / "frames" / "00000.jpg")).shape[:2]
    return w, h


def clip_sources(plan: TrackPlan) -> list[tuple[str, int, bool]]:
    """(sequence, shipped position, target?) per clip frame, spelled out from the plan's segments."""
    out = []
    for s in plan.segments:
        out += [(s.sequence, p, s.target) for p in range(s.start, s.stop, s.step)]
    return out


def expected_tracks(plan: TrackPlan, real: Path) -> list[tuple[int, int]]:
    """Brute force over the visibility string ("1" = box not nan): every run of >= 3 visible frames with
    >= 3 absent frames before and after it, and an earlier visible frame whose box keeps 2 % of the frame
    from every border."""
    src = clip_sources(plan)
    vis, clear = [], []
    for seq, p, t in src:
        x, y, w, h = gt_lines(real, seq)[p]
        W, H = frame_size(real, seq)
        v = t and not math.isnan(x)
        vis.append("1" if v else "0")
        clear.append(v and x >= 0.02 * W and y >= 0.02 * H and x + w <= 0.98 * W and y + h <= 0.98 * H)
    s = "".join(vis)
    return [
        (m.start(), m.end() - 1)
        for m in re.finditer("1+", s)
        if m.end() - m.start() >= 3 and s[max(0, m.start() - 3) : m.start()] == "000"
        and s[m.end() : m.end() + 3] == "000" and any(clear[: m.start()])
    ]


@pytest.fixture(scope="module")
def real(shared: Path) -> Path:
    return shared / "data" / "real"


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory, real: Path) -> Path:
    out = tmp_path_factory.mktemp("real_tracking")
    build_tracking_dataset(real, out, plan_set="heldout", seed=1, clips=BUILT)
    return out


def clips_of(out: Path) -> list[tuple[dict, dict, TrackPlan]]:
    """(clip record, provenance, plan) per written clip."""
    ann = json.loads((out / "vq_val.json").read_text())
    prov = json.loads((out / "dataset.json").read_text())["clips"]
    plans = {p.name: p for p in (*DEV_PLANS, *HELDOUT_PLANS)}
    clips = [c for v in ann["videos"] for c in v["clips"]]
    return [(c, prov[c["clip_uid"]], plans[prov[c["clip_uid"]]["name"]]) for c in clips]


def xyxy(b: dict) -> list[float]:
    return [b["x"], b["y"], b["x"] + b["width"], b["y"] + b["height"]]


def test_steps_follow_the_sampling_rule(real: Path) -> None:
    """5 fps (every 6th frame of a 30 fps copy, every 2nd of a 10 fps one), or the largest divisor of that
    step that leaves at least 24 clip frames."""
    for seq, step in STEPS.items():
        info = json.loads((real / seq / "info.json").read_text())
        five = 30 // info["step"] // 5
        want = max(d for d in range(1, five + 1) if five % d == 0 and -(-info["frames"] // d) >= 24)
        assert step == want, seq
    assert STEPS["otb_coke"] == 6 and STEPS[LTMU] == 2 and STEPS["otb_deer"] == 3


def test_plans_valid_sizes_and_query_counts(real: Path) -> None:
    sources = TrackingSources(real)
    for plans, lo, hi in ((DEV_PLANS, 20, 30), (HELDOUT_PLANS, 30, 40)):
        assert len({p.name for p in plans}) == len(plans)
        n = 0
        for plan in plans:
            check_plan(plan, sources)
            tracks = expected_tracks(plan, real)
            assert tracks, plan.name
            if plan.target != LTMU:
                assert len(tracks) == 1  # a splice: the second A segment, nothing else
                a1 = len(range(plan.segments[0].start, plan.segments[0].stop, plan.segments[0].step))
                b1 = len(range(plan.segments[1].start, plan.segments[1].stop, plan.segments[1].step))
                assert tracks[0][0] == a1 + b1
            n += len(tracks)
        assert lo <= n <= hi


def test_splices_never_pair_a_category_with_itself() -> None:
    for plan in (*DEV_PLANS, *HELDOUT_PLANS):
        a = plan.target
        bs = {s.sequence for s in plan.segments if not s.target}
        assert a not in bs
        if a in {"otb_human3", "otb_crossing", "otb_mountainbike"}:  # people: no scene with a person
            assert not bs & PEOPLE, plan.name
        if a == "otb_coke":
            assert "otb_lemming" not in bs  # the lemming desk holds a tin can
        assert {a, *bs} & {"otb_human3", "otb_crossing"} != {"otb_human3", "otb_crossing"}  # never paired


def test_dev_and_heldout_share_no_sequence_and_no_frame() -> None:
    def used(plans: tuple[TrackPlan, ...]) -> set[tuple[str, int]]:
        return {(seq, p) for plan in plans for seq, p, _ in clip_sources(plan)}

    dev, held = used(DEV_PLANS), used(HELDOUT_PLANS)
    assert not dev & held
    assert {s for s, _ in dev} & {s for s, _ in held} == {LTMU}
    assert {s for s, _ in held} <= {*HELDOUT_SEQUENCES, LTMU}
    assert max(p for s, p in dev if s == LTMU) < min(p for s, p in held if s == LTMU)
    # the ltmu windows: contiguous, 80-150 clip frames each, cut where the target comes back into view
    wins = [*LTMU_DEV_WINDOWS, *LTMU_HELDOUT_WINDOWS]
    assert wins[0][0] == 0 and wins[-1][1] == 1048
    assert all(a[1] == b[0] for a, b in zip(wins, wins[1:], strict=False))
    assert all(80 <= len(range(a, b, 2)) <= 150 for a, b in wins)


def test_response_tracks_are_the_last_visible_run(built: Path, real: Path) -> None:
    ann = json.loads((built / "vq_val.json").read_text())
    validate(ann, "vq2d_annotations", "vq_val.json")
    rows = clips_of(built)
    assert sorted(p["name"] for _, p, _ in rows) == sorted(BUILT)
    n_ltmu = 0
    for clip, prov, plan in rows:
        src = clip_sources(plan)
        assert [(f["sequence"], f["position"], f["target"]) for f in prov["frames"]] == src
        W, H = frame_size(real, plan.target)
        gts = {seq: gt_lines(real, seq) for seq in {s for s, _, _ in src}}

        vis = [t and not math.isnan(gts[seq][p][0]) for seq, p, t in src]

        def visible(f: int, vis: list[bool] = vis) -> bool:
            return vis[f]

        qsets = clip["annotations"][0]["query_sets"]
        tracks = []
        for qs in qsets.values():
            fnos = [b["frame_number"] for b in qs["response_track"]]
            s, e, qf = fnos[0], fnos[-1], qs["query_frame"]
            tracks.append((s, e))
            assert fnos == list(range(s, e + 1)) and qf - e >= 3
            assert all(visible(f) for f in fnos) and not visible(s - 1)
            assert not any(visible(f) for f in range(e + 1, qf + 1))  # gone from the track's end to the query
            for b in qs["response_track"]:
                seq, p, _ = src[b["frame_number"]]
                x, y, w, h = gts[seq][p]
                clipped = [max(x, 0), max(y, 0), min(x + w, W), min(y + h, H)]
                assert xyxy(b) == pytest.approx(clipped, abs=1e-9)
                assert (b["original_width"], b["original_height"]) == (W, H)
            vc = qs["visual_crop"]
            c = vc["frame_number"]
            assert visible(c) and c < s and any(not visible(f) for f in range(c, s))  # an earlier run
            x, y, w, h = gts[src[c][0]][src[c][1]]
            assert xyxy(vc) == pytest.approx([x, y, x + w, y + h])
            assert x > 0 and x + w < W and y > 0 and y + h < H  # the crop's object is not cut off
        assert tracks == expected_tracks(plan, real)
        assert [int(k) for k in qsets] == list(range(1, len(qsets) + 1))
        if plan.target == LTMU:
            n_ltmu += len(qsets)
            assert len({qs["query_frame"] for qs in qsets.values()}) == len(qsets) >= 5
    assert n_ltmu >= 5


def test_frame_truth_agrees_with_the_annotations(built: Path, real: Path) -> None:
    truth = read_frame_truth(built / "frame_truth.json")
    assert truth["version"] == 1
    keys = set()
    for clip, _, plan in clips_of(built):
        src = clip_sources(plan)
        n = len(src)
        assert clip["clip_end_sec"] * 5 == pytest.approx(n)
        for qid, qs in clip["annotations"][0]["query_sets"].items():
            key = f"{clip['clip_uid']}/0_{qid}"
            keys.add(key)
            t = truth["queries"][key]
            assert len(t["present"]) == len(t["boxes"]) == n
            for b in [*qs["response_track"], qs["visual_crop"]]:
                assert t["present"][b["frame_number"]] == 1
                assert t["boxes"][b["frame_number"]] == pytest.approx(xyxy(b), abs=1e-9)
            assert len(t["in_view"]) == n
            for f, (seq, p, is_target) in enumerate(src):
                absent = not is_target or math.isnan(gt_lines(real, seq)[p][0])
                assert t["present"][f] == (0 if absent else 1)
                assert (t["boxes"][f] is None) == absent
                assert t["in_view"][f] == int(is_target and seq == LTMU and p in LTMU_IN_VIEW)
            # earlier occurrences are in the truth, not in the response track
            assert sum(t["present"][: qs["response_track"][0]["frame_number"]]) > 0
    assert keys == set(truth["queries"])


def test_written_clips_decode_to_the_source_frames(built: Path, real: Path) -> None:
    def psnr(a: np.ndarray, b: np.ndarray) -> float:
        return 10 * np.log10(255**2 / max(float(np.mean((a.astype(float) - b.astype(float)) ** 2)), 1e-12))

    def rgb(seq: str, p: int) -> np.ndarray:
        return cv2.cvtColor(cv2.imread(str(real / seq / "frames" / f"{p:05d}.jpg")), cv2.COLOR_BGR2RGB)

    for clip, prov, plan in clips_of(built):
        src = clip_sources(plan)
        with av.open(str(built / "clips" / f"{clip['clip_uid']}.mp4")) as c:
            frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
        assert len(frames) == len(src) == prov["num_frames"]
        W, H = frame_size(real, plan.target)
        assert frames[0].shape == (H, W, 3)
        for f in range(0, len(src), 7):
            seq, p, is_target = src[f]
            img = rgb(seq, p)
            if not is_target and plan.name == "otb_human3__otb_deer_10":
                # deer 704x400 into a 480x640 portrait: the centre 300 columns (x 202..501), scaled by 1.6
                img = cv2.resize(img[:, 202:502], (480, 640), interpolation=cv2.INTER_AREA)
            if img.shape == frames[f].shape:
                assert psnr(frames[f], img) > 28.0, (plan.name, f)


def test_multi_query_clip_preprocesses(built: Path) -> None:
    """`eagle preprocess` takes the LTMU clip with its several query sets: every crop is cut and the cache
    reaches the last query frame."""
    assert preprocess_spliced(built, 224) == 0
    for clip, _, _ in clips_of(built):
        cache = ClipCache.open(built / "cache", clip["clip_uid"])
        qsets = clip["annotations"][0]["query_sets"]
        assert cache.num_frames == max(q["query_frame"] for q in qsets.values()) + 1
        for qid, qs in qsets.items():
            crop, box = cache.visual_crop(0, qid)
            assert box.tolist() == pytest.approx(xyxy(qs["visual_crop"]))
            assert crop.shape[0] > 0 and crop.shape[1] > 0


def test_davis_build_writes_frame_truth(tmp_path: Path, real: Path) -> None:
    """The DAVIS builder's frame_truth.json: A frames present with their mask boxes, B frames absent."""
    out = tmp_path / "davis"
    build_spliced_dataset(real, out, seed=0, clips=["car-shadow__blackswan"])
    ann = json.loads((out / "vq_val.json").read_text())
    (clip,) = ann["videos"][0]["clips"]
    qs = clip["annotations"][0]["query_sets"]["1"]
    t = read_frame_truth(out / "frame_truth.json")["queries"][f"{clip['clip_uid']}/0_1"]
    # A[0-14] B[0-19] A[15-34] B[20-34] (real_splice.DEFAULT_PLANS): 15 + 20 + 20 + 15 clip frames
    assert t["present"] == [1] * 15 + [0] * 20 + [1] * 20 + [0] * 15
    for b in qs["response_track"]:
        assert t["boxes"][b["frame_number"]] == pytest.approx(xyxy(b), abs=1e-9)
    m = cv2.imread(str(real / "davis2016" / "car-shadow" / "masks" / "00003.png"), cv2.IMREAD_GRAYSCALE)
    ys, xs = np.nonzero(m > 127)
    assert t["boxes"][3] == pytest.approx([xs.min(), ys.min(), xs.max() + 1, ys.max() + 1])
    assert all(t["boxes"][f] is None for f in range(15, 35))


def test_in_view_frames_are_absent_frames_the_clips_use(real: Path) -> None:
    """Each hand-checked in-view position is a nan box of ltmu_yamaha at a position the dev or held-out
    windows sample, and the built held-out set marks some of them."""
    lines = gt_lines(real, LTMU)
    used = {p for a, b in (*LTMU_DEV_WINDOWS, *LTMU_HELDOUT_WINDOWS) for p in range(a, b, STEPS[LTMU])}
    assert LTMU_IN_VIEW.issubset(used)
    assert all(math.isnan(lines[p][0]) for p in LTMU_IN_VIEW)
    nan_used = sum(math.isnan(lines[p][0]) for p in used)
    assert 0 < len(LTMU_IN_VIEW) < nan_used  # 60 of the 149 sampled absent frames


def test_bad_frame_truth_is_a_clear_error(tmp_path: Path) -> None:
    p = tmp_path / "ft.json"
    def one(present: list, boxes: list, key: str = "c/0_1") -> dict:
        return {"version": 1, "queries": {key: {"present": present, "boxes": boxes}}}

    cases = [
        ([1], "not a frame-truth file"),
        ({"version": 2, "queries": {}}, "version: expected 1, found 2"),
        (one([1, 0], [[0, 0, 1, 1]]), r'queries\["c/0_1"\]\.boxes: expected 2 entries'),
        (one([1], [None]), r"boxes\[0\]: expected a box"),
        (one([0], [[0, 0, 1, 1]]), r"boxes\[0\]: expected null"),
        (one([2], [None]), r"present\[0\]: expected 0 or 1"),
        (one([1], [[3, 0, 1, 1]]), "x1 < x2"),
        (one([1], [[0, 0, 1]]), "4 finite numbers"),
        (one([], [], key="c-0-1"), "a key <clip_uid>"),
        ({"version": 1, "queries": {"c/0_1": {"present": [0], "boxes": [None], "in_view": 1}}},
         r"in_view: expected a list"),
        ({"version": 1, "queries": {"c/0_1": {"present": [0], "boxes": [None], "in_view": [0, 1]}}},
         r"in_view: expected 1 entries"),
        ({"version": 1, "queries": {"c/0_1": {"present": [0], "boxes": [None], "in_view": [2]}}},
         r"in_view\[0\]: expected 0 or 1"),
        ({"version": 1, "queries": {"c/0_1": {"present": [1], "boxes": [[0, 0, 1, 1]], "in_view": [1]}}},
         r"in_view\[0\]: expected 0 where present is 1"),
        ({"version": 1, "queries": {"c/0_1": {"present": [0], "boxes": [None], "seen": [0]}}},
         r"only the keys present, boxes, in_view"),
    ]
    for obj, match in cases:
        p.write_text(json.dumps(obj))
        with pytest.raises(InputError) as exc:
            read_frame_truth(p)
        assert re.search(match, exc.value.render()), (obj, exc.value.render())
        assert str(p) in exc.value.render()
    with pytest.raises(InputError, match="file not found"):
        read_frame_truth(tmp_path / "none.json")


def test_bad_input_is_a_clear_error(tmp_path: Path, real: Path) -> None:
    with pytest.raises(InputError, match="not the shared real-data folder"):
        build_tracking_dataset(tmp_path / "nowhere", tmp_path / "o1")
    with pytest.raises(InputError, match="plan_set"):
        build_tracking_dataset(real, tmp_path / "o2", plan_set="test")
    with pytest.raises(InputError, match="unknown tracking plan"):
        build_tracking_dataset(real, tmp_path / "o3", clips=["nope"])
    with pytest.raises(InputError, match="multiple of 5"):
        build_tracking_dataset(real, tmp_path / "o4", fps=12.0)
    # a broken groundtruth.txt line and a short file, named by file and line
    seq = tmp_path / "shared" / "otb_deer"
    seq.mkdir(parents=True)
    (seq / "info.json").write_text((real / "otb_deer" / "info.json").read_text())
    lines = (real / "otb_deer" / "groundtruth.txt").read_text().splitlines()
    lines[4] = "306,5,-95,65"
    (seq / "groundtruth.txt").write_text("\n".join(lines[:-1]))
    with pytest.raises(InputError) as exc:
        TrackingSources(tmp_path / "shared").groundtruth("otb_deer")
    msg = exc.value.render()
    assert "groundtruth.txt: line 5: expected x,y,w,h" in msg and "'306,5,-95,65'" in msg
    assert "expected 71 lines (info.json frames), found 70 lines" in msg
    with pytest.raises(InputError, match="info.json: file not found"):
        TrackingSources(tmp_path / "shared").num_frames("otb_coke")
    with pytest.raises(InputError, match="groundtruth.txt: cannot read the ground truth"):
        TrackingSources(tmp_path / "shared").groundtruth("otb_coke")
