"""A backbone with a second output (the presence curve's own MobileNetV2 taps, `fusion.presence_taps`): one
trunk pass serves both maps, each equal to a backbone built for it alone; the per-clip features keep, store
and serve each output by name; and EAGLE's presence curve on those taps is the template baseline's score on
the same taps."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from eagle_cli.config import EagleConfig
from eagle_cli.errors import InputError
from eagle_cli.model.backbones import build_backbone, presence_extra_taps
from eagle_cli.model.feature_store import DiskFeatureStore
from eagle_cli.model.features import ClipFeatures, frames_to_tensor
from tests.tiny_clip import make_tiny_dataset


class Clip:
    """A frame source with a clip identity: n random 32 x 32 frames; counts the frames read."""

    def __init__(self, n: int, seed: int = 0) -> None:
        self.data = np.random.default_rng(seed).integers(0, 256, (n, 32, 32, 3), dtype=np.uint8)
        self.num_frames, self.clip_uid, self.fingerprint = n, "clip_a", "f0"
        self.read = 0

    def frames(self, idx):
        self.read += len(idx)
        return self.data[list(idx)]


class TwoPools:
    """A parameter-free two-output backbone: "main" = 8 x 8 mean pooling, "extra" = 16 x 16 max pooling;
    counts its passes."""

    name, stride, channels, extra_stride = "pools", 8, 3, 16
    output_names = ("main", "extra")

    def __init__(self) -> None:
        self.passes = 0

    def outputs(self, images: torch.Tensor) -> dict[str, torch.Tensor]:
        self.passes += 1
        pool = torch.nn.functional
        return {"main": pool.avg_pool2d(images, 8), "extra": pool.max_pool2d(images, 16)}

    def __call__(self, images: torch.Tensor) -> torch.Tensor:
        return self.outputs(images)["main"]


def test_mobilenet_extra_taps_equal_their_own_backbone_and_leave_the_main_map_bit_identical():
    cfg = EagleConfig().with_overrides(["backbone.image_size=224"])
    x = torch.rand(2, 3, 224, 224, generator=torch.Generator().manual_seed(0))
    alone = build_backbone(cfg.backbone)
    both = build_backbone(cfg.backbone, "s8+s16")
    assert alone.output_names == ("main",) and both.output_names == ("main", "extra")
    out = both.outputs(x)
    assert torch.equal(out["main"], alone(x))  # s4+s8, 56 ch at stride 4, as without the extra taps
    own = build_backbone(cfg.backbone.model_copy(update={"mobilenet_taps": "s8+s16"}))
    assert out["extra"].shape == (2, 128, 28, 28) and both.extra_stride == 8
    assert torch.equal(out["extra"], own(x))
    assert torch.equal(both(x), out["main"])
    with pytest.raises(InputError, match="fusion.presence_taps='s32'"):
        build_backbone(cfg.backbone, "s32")
    with pytest.raises(InputError, match="need backbone mobilenetv2"):
        build_backbone(cfg.backbone.model_copy(update={"name": "fhog"}), "s16")


def test_presence_extra_taps_only_when_the_presence_curve_reads_other_taps():
    on = ["fusion.presence=query_match"]
    assert presence_extra_taps(EagleConfig()) is None  # no presence curve
    assert presence_extra_taps(EagleConfig().with_overrides([*on, "fusion.presence_taps=backbone"])) is None
    assert presence_extra_taps(EagleConfig().with_overrides([*on, "fusion.presence_taps=s16"])) == "s16"
    # the memories' own set, however it is written, needs no second output
    assert presence_extra_taps(EagleConfig().with_overrides([*on, "fusion.presence_taps=s4+s8"])) is None
    assert presence_extra_taps(EagleConfig().with_overrides(["fusion.presence_taps=s16"])) is None
    fhog = EagleConfig().with_overrides([*on, "fusion.presence_taps=s16", "backbone.name=fhog"])
    assert presence_extra_taps(fhog) is None
    template = EagleConfig().with_overrides([*on, "fusion.presence_taps=s16", "method=template"])
    assert presence_extra_taps(template) is None


def test_clip_features_run_the_backbone_once_per_block_for_both_outputs():
    clip, bb = Clip(21), TwoPools()
    cf = ClipFeatures(bb, block=8, max_bytes=1 << 20)
    main = cf.get(clip, [20, 3])
    assert bb.passes == 2 and cf.computed_frames == 5 + 8
    extra = cf.get(clip, [3, 20], "extra")
    assert bb.passes == 2  # kept from the same passes
    ref = frames_to_tensor(clip.data[[20, 3]])
    assert torch.equal(main, torch.nn.functional.avg_pool2d(ref, 8))
    assert torch.equal(extra, torch.nn.functional.max_pool2d(ref, 16).flip(0))
    assert extra.shape == (2, 3, 2, 2)
    with pytest.raises(KeyError, match="'presence' not among"):
        cf.get(clip, [0], "presence")


def test_disk_store_keeps_each_output_apart_and_ensure_fills_a_missing_one(tmp_path):
    clip, bb = Clip(16), TwoPools()
    store = DiskFeatureStore(tmp_path / "feat", {"name": "pools"})
    cf = ClipFeatures(bb, block=8, max_bytes=0)
    cf.store = store
    assert cf.ensure(clip, [0, 1]) == 16 and store.writes == 4
    main_path, extra_path = store.block_path(clip, 8, 0), store.block_path(clip, 8, 0, "extra")
    assert main_path.name == "b000000.npy" and extra_path.name == "b000000.extra.npy"
    assert np.load(extra_path).shape == (8, 3, 2, 2) and np.load(main_path).shape == (8, 3, 4, 4)
    other = ClipFeatures(TwoPools(), block=8, max_bytes=0)  # another worker: everything read back
    other.store = DiskFeatureStore(tmp_path / "feat", {"name": "pools"})
    got = other.get(clip, list(range(16)), "extra")
    assert other.computed_frames == 0
    assert torch.equal(got, torch.nn.functional.max_pool2d(frames_to_tensor(clip.data), 16))
    extra_path.unlink()  # a crash between the two writes: the precompute fills it
    assert cf.ensure(clip, [0, 1]) == 8 and extra_path.is_file()


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    import json

    from eagle_cli.preprocess.cache import ClipCache
    from eagle_cli.vq2d.queries import build_query, iter_query_specs

    ds = tmp_path_factory.mktemp("outputs") / "ds"
    make_tiny_dataset(ds, clips=1, queries=1, frames=30, seed=5)
    spec = next(iter_query_specs(json.loads((ds / "vq_val.json").read_text())))
    query = build_query(spec, ClipCache.open(ds / "cache", spec.clip_uid), "vq_val.json")
    return query, EagleConfig().with_overrides(["backbone.image_size=224"])


def test_eagle_presence_on_its_own_taps_is_the_template_baseline_on_those_taps(setup):
    """presence_taps=s16 without self-templates: EAGLE's presence curve equals the feature template's score
    with the backbone on s16 alone, bit for bit; EAGLE's own outputs are those of the run without it."""
    from eagle_cli.baselines.feature_template import FeatureTemplateLocalizer
    from eagle_cli.model.localizer import EagleLocalizer

    query, cfg = setup
    pcfg = cfg.with_overrides(["fusion.presence=query_match", "fusion.presence_self_templates=0",
                               "fusion.presence_taps=s16"])
    res = EagleLocalizer(pcfg).localize(query)
    same = EagleLocalizer(cfg.with_overrides(["fusion.presence=query_match",
                                              "fusion.presence_self_templates=0"])).localize(query)
    tcfg = cfg.with_overrides(["method=template", "template.features=backbone",
                               "backbone.mobilenet_taps=s16"])
    ref = FeatureTemplateLocalizer(tcfg).localize(query)
    assert res.presence is not None and np.array_equal(res.frames, ref.frames)
    assert np.array_equal(res.presence, ref.scores)
    assert not np.array_equal(res.presence, same.presence)  # other features, another curve
    for k in ("scores", "boxes", "s_conf", "verify", "p_max"):
        assert np.array_equal(getattr(res, k), getattr(same, k), equal_nan=True), k
    with pytest.raises(InputError, match="no second output"):
        EagleLocalizer(pcfg, build_backbone(pcfg.backbone))


def test_self_templates_are_cut_from_the_presence_taps(setup):
    """With self-templates the curve is the mean of the crop's and the picked frames' curves, all on the
    presence taps' features (recomputed here from the s16 backbone alone)."""
    from eagle_cli.model.localizer import EagleLocalizer
    from eagle_cli.model.query_match import QueryMatcher, pick_confident_frames

    query, cfg = setup
    pcfg = cfg.with_overrides(["fusion.presence=query_match", "fusion.presence_taps=s16",
                               "fusion.presence_self_gap=2"])
    res = EagleLocalizer(pcfg).localize(query)
    own = build_backbone(cfg.backbone.model_copy(update={"mobilenet_taps": "s16"}))
    order = list(range(query.query_frame))[::-1]
    raw = ClipFeatures(own, 8, 0, pcfg.backbone.feature_dtype).get(query.frames, order)
    p0, b0 = QueryMatcher.from_query(own, query, pcfg.template).match(raw)
    picks = pick_confident_frames(p0, b0, 3, 2)
    assert len(picks) == 3
    lb = query.frames.letterbox
    extra = [QueryMatcher.from_features(raw[i], lb, b0[i], 16, pcfg.template).match(raw)[0] for i in picks]
    np.testing.assert_allclose(res.presence, ((p0 + sum(extra)) / 4)[::-1], rtol=0, atol=1e-12)


def test_the_disk_store_key_names_the_extra_taps_only_when_they_are_served(tmp_path):
    from eagle_cli.vq2d.workers import feature_store_for

    cfg = EagleConfig().with_overrides(["runner.feature_store=disk"])
    plain = feature_store_for(cfg, tmp_path / "p.json")
    assert plain is not None and plain.backbone == cfg.backbone.model_dump(mode="json")  # keys as before
    on = cfg.with_overrides(["fusion.presence=query_match", "fusion.presence_taps=s8+s16"])
    keyed = feature_store_for(on, tmp_path / "p.json")
    assert keyed is not None and keyed.backbone == {**plain.backbone, "extra_taps": "s8+s16"}
    clip = Clip(8)
    assert keyed.block_path(clip, 8, 0).parent != plain.block_path(clip, 8, 0).parent
