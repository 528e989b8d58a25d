"""model/query_match.py: the crop's backbone features matched over whole frames. The matcher on hand-built
features, the feature-template baseline as a thin user of it, and EAGLE's presence curve
(`fusion.presence=query_match`) against the baseline's scores on the same query."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from eagle_cli.config import EagleConfig, TemplateConfig
from eagle_cli.geometry.letterbox import make_letterbox
from eagle_cli.model.features import ClipFeatures
from eagle_cli.model.interfaces import LocalizationResult
from eagle_cli.model.query_match import (
    QueryMatcher,
    box_sums,
    cosine_maps,
    ncc_to_score,
    pick_confident_frames,
    self_template_presence,
)
from eagle_cli.preprocess.cache import ClipCache
from eagle_cli.vq2d.queries import QuerySpec, build_query, iter_query_specs
from eagle_cli.vq2d.records import make_record
from tests.tiny_clip import make_tiny_dataset


def test_ncc_to_score_is_the_one_definition():
    from eagle_cli.baselines import template

    assert template.ncc_to_score is ncc_to_score
    assert ncc_to_score(0.75, 0.5) == 0.5 and ncc_to_score(-0.3, 0.0) == 0.0


def test_box_sums_against_brute_force():
    rng = np.random.default_rng(11)
    v = torch.from_numpy(rng.normal(size=(2, 7, 9)).astype(np.float32))
    got = box_sums(v, 3, 4).numpy()
    assert got.shape == (2, 5, 6)
    vn = v.numpy().astype(np.float64)
    ref = np.array(
        [[[vn[b, y : y + 3, x : x + 4].sum() for x in range(6)] for y in range(5)] for b in range(2)]
    )
    np.testing.assert_allclose(got, ref, atol=1e-9)


def test_cosine_maps_match_a_float64_brute_force_for_every_template_and_frame():
    """Three frames, four templates of different shapes, one as large as the frame (a single window) and
    one one cell short of it (where a circular correlation would wrap if the windows left the frame)."""
    rng = np.random.default_rng(4)
    c, hh, ww = 5, 9, 12
    f = torch.from_numpy(rng.normal(size=(3, c, hh, ww)).astype(np.float32))
    f[2, :, :4, :5] = 0.0  # windows without energy there
    shapes = [(2, 3), (4, 4), (hh, ww), (hh - 1, ww - 1)]
    temps = [torch.from_numpy(rng.normal(size=(c, h, w)).astype(np.float32)) for h, w in shapes]
    maps = cosine_maps(f, temps)
    fn = f.numpy().astype(np.float64)
    for (h, w), t, got in zip(shapes, temps, maps, strict=True):
        assert got.shape == (3, hh - h + 1, ww - w + 1) and got.dtype == torch.float32
        tn = t.numpy().astype(np.float64)
        for b in range(3):
            for y in range(hh - h + 1):
                for x in range(ww - w + 1):
                    win = fn[b, :, y : y + h, x : x + w]
                    e = np.linalg.norm(win)
                    ref = (win * tn).sum() / (e * np.linalg.norm(tn)) if e > 0 else 0.0
                    assert abs(float(got[b, y, x]) - ref) < 1e-5
    # the zeroed corner: a 2 x 3 window inside it has no energy and scores exactly 0
    assert float(maps[0][2, 0, 0]) == 0.0


@pytest.mark.parametrize("scale_index", [0, 1, 2])
def test_a_planted_template_gives_cosine_one_and_its_box(scale_index):
    """Random (C, 16, 16) features, stride 8: the template cut from the crop box, resampled to scale
    `scale_index` and planted (plus mu) at a known window of another random frame, is found there."""
    rng = np.random.default_rng(7)
    c, g, stride = 6, 16, 8
    crop = torch.from_numpy(rng.normal(size=(c, g, g)).astype(np.float32))
    crop_box = np.array([16.0, 24.0, 48.0, 56.0])  # cells [2, 6) x [3, 7): a 4 x 4 template
    tcfg = TemplateConfig(features="backbone", feature_cells=8, scales=(0.5, 1.0, 2.0), score_floor=0.0)
    m = QueryMatcher.from_features(crop, make_letterbox(g * stride, g * stride, g * stride), crop_box, stride,
                                   tcfg)
    assert m.r == 1.0 and [t.shape[1:] for t, _ in m.templates] == [(2, 2), (4, 4), (8, 8)]
    assert torch.equal(m.templates[1][0], crop[:, 3:7, 2:6] - m.mu[:, None, None])
    t, factor = m.templates[scale_index]
    frames = torch.from_numpy(rng.normal(size=(3, c, g, g)).astype(np.float32))
    iy, ix = 5, 7
    h, w = t.shape[1:]
    frames[1, :, iy : iy + h, ix : ix + w] = t + m.mu[:, None, None]
    scores, boxes = m.match(frames)
    assert scores.shape == (3,) and boxes.shape == (3, 4)
    assert abs(scores[1] - 1.0) < 1e-5 and scores[1] > max(scores[0], scores[2])
    cx, cy = (ix + w / 2) * stride, (iy + h / 2) * stride
    bw, bh = 32.0 * factor, 32.0 * factor
    np.testing.assert_allclose(boxes[1], [cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2], atol=1e-9)


def test_no_template_fits_scores_zero_with_no_box():
    crop = torch.ones(2, 8, 8)
    tcfg = TemplateConfig(features="backbone", feature_cells=8, scales=(1.0,))
    box = np.array([0.0, 0.0, 64.0, 64.0])
    m = QueryMatcher.from_features(crop, make_letterbox(64, 64, 64), box, 8, tcfg)
    scores, boxes = m.match(torch.ones(2, 2, 4, 4))  # frames smaller than the 8 x 8 template
    assert scores.tolist() == [0.0, 0.0] and np.isnan(boxes).all()


def test_feature_cells_resample_frames_and_templates():
    """A crop box wider than feature_cells: r < 1, the frame grid shrinks by r and boxes stay in pixels."""
    rng = np.random.default_rng(1)
    crop = torch.from_numpy(rng.normal(size=(4, 32, 32)).astype(np.float32))
    tcfg = TemplateConfig(features="backbone", feature_cells=4, scales=(1.0,))
    m = QueryMatcher.from_features(crop, make_letterbox(256, 256, 256), np.array([0.0, 0.0, 128.0, 64.0]), 8,
                                   tcfg)
    assert m.r == pytest.approx(0.25) and m.templates[0][0].shape[1:] == (2, 4)
    feats, st = m.resample(crop[None])
    assert feats.shape[2:] == (8, 8) and st == 32.0
    scores, boxes = m.match(crop[None])
    assert scores[0] > 0.9  # the crop frame itself: the template is found where it was cut
    np.testing.assert_allclose(boxes[0], [0.0, 0.0, 128.0, 64.0], atol=1e-9)


# -- on a real (synthetic) clip ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def clip(tmp_path_factory) -> Path:
    ds = tmp_path_factory.mktemp("qmatch") / "ds"
    make_tiny_dataset(ds, clips=1, queries=2, frames=36, seed=5)
    return ds


@pytest.fixture(scope="module")
def setup(clip):
    import json

    from eagle_cli.model.backbones import build_backbone

    spec = next(iter_query_specs(json.loads((clip / "vq_val.json").read_text())))
    cache = ClipCache.open(clip / "cache", spec.clip_uid)
    query = build_query(spec, cache, "vq_val.json")
    cfg = EagleConfig().with_overrides(["backbone.image_size=224"])
    backbone = build_backbone(cfg.backbone)
    return query, cfg, backbone


def test_baseline_is_the_matcher_over_the_clip(setup):
    from eagle_cli.baselines.feature_template import FeatureTemplateLocalizer

    query, cfg, backbone = setup
    tcfg = cfg.with_overrides(["method=template", "template.features=backbone"])
    res = FeatureTemplateLocalizer(tcfg, backbone).localize(query)
    n = query.query_frame
    assert n > 4 and res.scores.shape == (n,)
    # one batch, recomputed, kept in the config's dtype as the baseline keeps it
    raw = ClipFeatures(backbone, 8, 0, tcfg.backbone.feature_dtype).get(query.frames, list(range(n)))
    scores, boxes = QueryMatcher.from_query(backbone, query, tcfg.template).match(raw)
    assert np.array_equal(res.scores, scores)  # bit-identical
    assert np.array_equal(res.boxes, boxes, equal_nan=True)
    assert res.presence is not None and np.array_equal(res.presence, res.scores)


def test_eagle_presence_curve_is_the_baselines_score(setup):
    """fusion.presence=query_match without self-templates: one presence value per processed frame
    (ascending, like the other curves), equal to the feature template's scores bit for bit (same raw
    features, same crop-frame pass); EAGLE's own outputs do not move. presence=none: None."""
    from eagle_cli.baselines.feature_template import FeatureTemplateLocalizer
    from eagle_cli.model.localizer import EagleLocalizer

    query, cfg, backbone = setup
    base = EagleLocalizer(cfg, backbone).localize(query)
    assert base.presence is None and "presence" not in base.timings
    for cells in (8, 3):  # 3: the crop box spans more cells, so frames and templates are resampled (r < 1)
        qm_cfg = cfg.with_overrides(["fusion.presence=query_match", f"template.feature_cells={cells}",
                                     "fusion.presence_self_templates=0", "fusion.presence_taps=backbone"])
        qm = EagleLocalizer(qm_cfg, backbone).localize(query)
        tcfg = qm_cfg.with_overrides(["method=template", "template.features=backbone"])
        ref = FeatureTemplateLocalizer(tcfg, backbone).localize(query)
        assert (QueryMatcher.from_query(backbone, query, tcfg.template).r < 1.0) == (cells == 3)
        assert qm.presence is not None and qm.presence.shape == qm.frames.shape
        assert np.array_equal(qm.frames, ref.frames)
        assert np.array_equal(qm.presence, ref.scores)  # exact, not merely close
        assert qm.timings["presence"] > 0.0
        for k in ("frames", "scores", "boxes", "centers", "p_av", "p_lambda", "p_max", "s_conf", "verify"):
            assert np.array_equal(getattr(qm, k), getattr(base, k), equal_nan=True), k


def test_pick_confident_frames_hand_worked():
    scores = np.array([0.2, 0.9, 0.85, 0.1, 0.8, 0.95, 0.3])
    boxes = np.tile([1.0, 1.0, 5.0, 5.0], (7, 1))
    boxes[5] = np.nan  # the best score has no box: never picked
    # best first: 1 (0.9); 2 (0.85) is within gap 1 of 1; 4 (0.8) is 3 away; 6 (0.3) is 2 away from 4
    assert pick_confident_frames(scores, boxes, 3, 1) == [1, 4, 6]
    assert pick_confident_frames(scores, boxes, 3, 0) == [1, 2, 4]
    assert pick_confident_frames(scores, boxes, 2, 10) == [1]  # everything else lies within the gap
    assert pick_confident_frames(scores, boxes, 0, 1) == []
    # ties: the lower index first
    assert pick_confident_frames(np.array([0.5, 0.5, 0.5]), np.ones((3, 4)), 2, 0) == [0, 1]


def test_self_template_presence_is_the_mean_of_the_curves():
    base = np.array([0.0, 0.6, 1.0])
    extra = [np.array([0.3, 0.0, 1.0]), np.array([0.3, 0.3, 0.4])]
    np.testing.assert_allclose(self_template_presence(base, extra), [0.2, 0.3, 0.8])
    assert self_template_presence(base, []) is base


def test_eagle_presence_with_self_templates_against_a_recomputation(setup):
    """The default presence adds templates cut from the query's best-matching frames: recomputed here from
    the crop's curve and boxes, the frames' raw features and QueryMatcher.from_features, averaged."""
    from eagle_cli.model.localizer import EagleLocalizer

    query, cfg, backbone = setup
    qm_cfg = cfg.with_overrides(["fusion.presence=query_match", "fusion.presence_self_gap=2",
                                 "fusion.presence_taps=backbone"])
    assert qm_cfg.fusion.presence_self_templates == 3
    res = EagleLocalizer(qm_cfg, backbone).localize(query)
    n = query.query_frame
    order = list(range(n))[::-1]  # the backward scan
    raw = ClipFeatures(backbone, 8, 0, qm_cfg.backbone.feature_dtype).get(query.frames, order)
    crop = QueryMatcher.from_query(backbone, query, qm_cfg.template)
    p0, b0 = crop.match(raw)
    picks = pick_confident_frames(p0, b0, 3, 2)
    assert len(picks) == 3 and all(abs(a - b) > 2 for a in picks for b in picks if a != b)
    extra = [QueryMatcher.from_features(raw[i], query.frames.letterbox, b0[i], backbone.stride,
                                        qm_cfg.template).match(raw)[0] for i in picks]
    want = (p0 + sum(extra)) / 4
    np.testing.assert_allclose(res.presence, want[::-1], rtol=0, atol=1e-12)  # ascending frames
    assert not np.allclose(want, p0)  # the self-templates changed the curve


def _result(presence: np.ndarray | None) -> LocalizationResult:
    n = 4
    return LocalizationResult(
        frames=np.array([3, 2, 1, 0]),
        scores=np.array([0.1, 0.9, 0.8, 0.0]),
        boxes=np.tile([10.0, 10.0, 50.0, 50.0], (n, 1)),
        centers=np.zeros((n, 2)),
        p_av=np.zeros(n),
        p_lambda=np.zeros(n),
        p_max=np.zeros(n),
        presence=presence,
    )


def test_record_writes_presence_sorted_with_nulls_and_only_when_present():
    spec = QuerySpec("v", "c", 0, "1", 4, {}, "x")
    cfg = EagleConfig(postprocess={"median_window": 1})
    lb = make_letterbox(448, 448, 448)
    without = make_record(spec, _result(None), lb, cfg, "h", {})
    assert "presence" not in without
    rec = make_record(spec, _result(np.array([0.3, np.nan, 0.2, 0.1])), lb, cfg, "h", {})
    assert rec["presence"] == [0.1, 0.2, None, 0.3]  # frames 0..3
    rec.pop("presence")
    rec["timings"].pop("postprocess")
    without["timings"].pop("postprocess")
    assert rec == without


def test_the_presence_rule_reads_the_presence_curve_and_the_relative_rule_the_scores():
    """scores peak on frames 1-2 and presence on frame 3 (frames 0..3 sorted): each rule's window
    follows its own curve."""
    spec = QuerySpec("v", "c", 0, "1", 4, {}, "x")
    lb = make_letterbox(448, 448, 448)
    res = _result(np.array([0.9, 0.1, 0.1, 0.1]))  # frame 3 (listed first) looks present
    rel = make_record(spec, res, lb, EagleConfig(postprocess={"median_window": 1}), "h", {})
    pres = make_record(spec, res, lb, EagleConfig(fusion={"presence": "query_match"}, postprocess={
        "median_window": 1, "rule": "presence", "crop_exclusion": -1}), "h", {})
    assert [b["fno"] for b in rel["response_track"]["bboxes"]] == [1, 2]
    assert [b["fno"] for b in pres["response_track"]["bboxes"]] == [3]
