"""Per-clip backbone features: aligned batches, the LRU store, reuse bit-identical to recomputation, and the
template baseline on backbone features."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from eagle_cli.cli.main import run_cli
from eagle_cli.config import EagleConfig
from eagle_cli.model.features import ClipFeatures, aligned_batches
from eagle_cli.model.query_match import cosine_maps
from eagle_cli.vq2d.queries import iter_query_specs
from eagle_cli.vq2d.records import record_path
from eagle_cli.vq2d.workers import group_by_clip
from tests.tiny_clip import make_tiny_dataset


class Frames:
    """A frame source of n random frames (S = 32) that counts the frames read."""

    def __init__(self, n: int, seed: int = 0) -> None:
        rng = np.random.default_rng(seed)
        self.data = rng.integers(0, 256, (n, 32, 32, 3), dtype=np.uint8)
        self.num_frames = n
        self.read = 0

    def frames(self, idx):
        self.read += len(idx)
        return self.data[list(idx)]


class MeanPool:
    """A real (parameter-free) backbone: 8x8 average pooling of the RGB frame; stride 8, 3 channels."""

    name, stride, channels = "pool", 8, 3

    def __call__(self, images: torch.Tensor) -> torch.Tensor:
        return torch.nn.functional.avg_pool2d(images, 8)


def test_aligned_batches_hand_worked():
    assert aligned_batches([9, 8, 7, 6, 5, 4, 3], 4) == [[9, 8], [7, 6, 5, 4], [3]]
    assert aligned_batches([0, 1, 2, 3, 4], 2) == [[0, 1], [2, 3], [4]]
    assert aligned_batches([], 8) == []


def test_store_computes_each_block_once_and_returns_the_right_frames():
    src = Frames(21)
    store = ClipFeatures(MeanPool(), block=8, max_bytes=1 << 20)
    got = store.get(src, [20, 3, 9])
    ref = MeanPool()(torch.from_numpy(src.data[[20, 3, 9]]).permute(0, 3, 1, 2).float() / 255)
    assert torch.equal(got, ref)
    assert store.computed_frames == 5 + 8 + 8  # blocks [16, 21), [0, 8), [8, 16)
    store.get(src, list(range(21)))
    assert store.computed_frames == 21  # nothing recomputed
    other = Frames(21, seed=1)  # another clip: the store starts over, never serves the old frames
    expect = MeanPool()(torch.from_numpy(other.data[[3]]).permute(0, 3, 1, 2).float() / 255)[0]
    assert torch.equal(store.get(other, [3])[0], expect)
    with pytest.raises(IndexError):
        store.get(src, [21])


def test_store_evicts_least_recently_used_within_its_budget():
    src = Frames(24)
    block_bytes = 8 * 3 * 4 * 4 * 4  # 8 frames x 3 channels x 4 x 4 cells x float32
    store = ClipFeatures(MeanPool(), block=8, max_bytes=2 * block_bytes)
    store.get(src, [0])
    store.get(src, [8])
    store.get(src, [0])  # block 0 is now the most recent
    store.get(src, [16])  # evicts block 1
    n = store.computed_frames
    store.get(src, [0])
    assert store.computed_frames == n
    store.get(src, [8])
    assert store.computed_frames == n + 8
    zero = ClipFeatures(MeanPool(), block=8, max_bytes=0)
    zero.get(src, [0])
    zero.get(src, [1])
    assert zero.computed_frames == 16  # keeps nothing: recomputes


def test_cosine_maps_against_brute_force():
    rng = np.random.default_rng(3)
    f = torch.from_numpy(rng.normal(size=(4, 9, 11)).astype(np.float32))
    t = torch.from_numpy(rng.normal(size=(4, 3, 2)).astype(np.float32))
    got = cosine_maps(f[None], [t])[0][0].numpy()
    assert got.shape == (7, 10)
    fn, tn = f.numpy().astype(np.float64), t.numpy().astype(np.float64)
    for y in range(7):
        for x in range(10):
            w = fn[:, y : y + 3, x : x + 2]
            ref = (w * tn).sum() / (np.linalg.norm(w) * np.linalg.norm(tn))
            assert abs(got[y, x] - ref) < 1e-5
    assert cosine_maps(torch.zeros(1, 4, 9, 11), [t])[0].abs().max() == 0  # no energy: 0, not NaN


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    ds = tmp_path_factory.mktemp("reuse") / "ds"
    make_tiny_dataset(ds, clips=2, queries=3, frames=36, seed=5)
    return ds


def _records(ds: Path, out: Path, *extra: str) -> dict[str, dict]:
    rc = run_cli(["predict", "vq2d", "--annotations", str(ds / "vq_val.json"), "--cache", str(ds / "cache"),
                  "--out", str(out), "--quiet", "--workers", "1", "--set", "backbone.image_size=224", *extra])
    assert rc == 0
    specs = list(iter_query_specs(json.loads((ds / "vq_val.json").read_text())))
    recs = {}
    for s in specs:
        rec = json.loads(record_path(out, s).read_text())
        rec.pop("timings")
        recs[s.key] = rec
    return recs


@pytest.mark.parametrize("method", [[], ["--method", "template", "--backbone", "mobilenetv2"]])
def test_reused_features_give_bit_identical_predictions(tiny, tmp_path, method):
    shared = _records(tiny, tmp_path / "shared.json", *method)
    fresh = _records(tiny, tmp_path / "fresh.json", *method, "--set", "runner.feature_cache_mb=0")
    assert len(shared) == 6
    assert shared == fresh  # every frame, score and box identical
    assert any(r["response_track"]["bboxes"] for r in shared.values())


def test_queries_are_grouped_by_clip_largest_first(tiny):
    specs = list(iter_query_specs(json.loads((tiny / "vq_val.json").read_text())))
    groups = group_by_clip(specs)
    assert sorted(len(g) for g in groups) == [3, 3]
    assert all(len({s.clip_uid for s in g}) == 1 for g in groups)
    totals = [sum(s.query_frame for s in g) for g in groups]
    assert totals == sorted(totals, reverse=True)


def test_feature_template_finds_a_pasted_crop():
    """A textured patch pasted at a known place in an otherwise different frame: the box lands on it."""
    from eagle_cli.baselines.feature_template import FeatureTemplateLocalizer
    from eagle_cli.geometry.letterbox import make_letterbox
    from eagle_cli.model.interfaces import QueryInput

    rng = np.random.default_rng(0)
    s = 224
    patch = rng.integers(0, 256, (48, 48, 3), dtype=np.uint8)
    crop_frame = np.full((s, s, 3), 90, np.uint8)
    crop_frame[40:88, 24:72] = patch
    frames = np.full((3, s, s, 3), 90, np.uint8)
    frames[1, 120:168, 150:198] = patch  # frame 1 shows the object elsewhere; frames 0, 2 do not

    class Src(Frames):
        def __init__(self) -> None:
            self.data, self.num_frames, self.read = frames, 3, 0
            self.letterbox = make_letterbox(s, s, s)
            self.blur_flags = np.zeros(3, bool)

    q = QueryInput("c", "v", 0, "1", 3, Src(), 0, crop_frame, np.array([24.0, 40.0, 72.0, 88.0]),
                   patch, np.array([24.0, 40.0, 72.0, 88.0]))
    cfg = EagleConfig().with_overrides(["method=template", "template.features=backbone"])
    res = FeatureTemplateLocalizer(cfg).localize(q)
    assert int(np.argmax(res.scores)) == 1
    cx, cy = (res.boxes[1, 0] + res.boxes[1, 2]) / 2, (res.boxes[1, 1] + res.boxes[1, 3]) / 2
    assert abs(cx - 174) <= 8 and abs(cy - 144) <= 8  # one stride-8 cell
