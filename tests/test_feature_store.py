"""The disk feature store: bit-identical round trip, reuse across processes' localizers, keys, damage,
removal; the precompute chunks; and several workers on one clip matching one worker in memory."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from eagle_cli.cli.main import run_cli
from eagle_cli.config import EagleConfig
from eagle_cli.model.feature_store import DiskFeatureStore
from eagle_cli.model.features import ClipFeatures, frames_to_tensor
from eagle_cli.preprocess.cache import ClipCache
from eagle_cli.vq2d.queries import QuerySpec, iter_query_specs
from eagle_cli.vq2d.records import config_hash, record_path
from eagle_cli.vq2d.workers import QueryWorker, feature_store_root, feature_tasks, longest_first
from tests.tiny_clip import make_tiny_dataset


class Clip:
    """A frame source with a clip identity (as ClipCache has): n random 32 x 32 frames."""

    def __init__(self, n: int, uid: str = "clip_a", fingerprint: str = "f0", seed: int = 0) -> None:
        self.data = np.random.default_rng(seed).integers(0, 256, (n, 32, 32, 3), dtype=np.uint8)
        self.num_frames, self.clip_uid, self.fingerprint = n, uid, fingerprint

    def frames(self, idx):
        return self.data[list(idx)]


class MeanPool:
    name, stride, channels = "pool", 8, 3

    def __call__(self, images: torch.Tensor) -> torch.Tensor:
        return torch.nn.functional.avg_pool2d(images, 8)


def _features(store: DiskFeatureStore) -> ClipFeatures:
    cf = ClipFeatures(MeanPool(), block=8, max_bytes=0)  # nothing in memory: every block from disk
    cf.store = store
    return cf


def test_blocks_round_trip_bit_identical_and_are_computed_once(tmp_path):
    clip = Clip(21)
    store = DiskFeatureStore(tmp_path / "feat", {"name": "pool"})
    first = _features(store)
    got = first.get(clip, [20, 3, 9])
    assert first.computed_frames == 5 + 8 + 8 and store.writes == 3
    ref = MeanPool()(frames_to_tensor(clip.data[[20, 3, 9]]))
    assert torch.equal(got, ref)
    second = _features(DiskFeatureStore(tmp_path / "feat", {"name": "pool"}))  # another worker's view
    again = second.get(clip, list(range(21)))
    assert second.computed_frames == 0  # all three blocks read back
    assert torch.equal(again, MeanPool()(frames_to_tensor(clip.data)))
    # the same clip under another fingerprint or backbone is another key: computed afresh
    other = _features(DiskFeatureStore(tmp_path / "feat", {"name": "pool", "taps": "s8"}))
    other.get(clip, [0])
    refreshed = Clip(21, fingerprint="f1", seed=1)
    cf = _features(store)
    assert torch.equal(cf.get(refreshed, [0]), MeanPool()(frames_to_tensor(refreshed.data[[0]])))
    assert other.computed_frames == 8 and cf.computed_frames == 8


def test_a_damaged_block_is_recomputed_and_rewritten(tmp_path):
    clip = Clip(16)
    store = DiskFeatureStore(tmp_path / "feat", {"name": "pool"})
    _features(store).get(clip, [0])
    path = store.block_path(clip, 8, 0)
    path.write_bytes(path.read_bytes()[:40])  # truncated, as by a crash without the atomic rename
    cf = _features(store)
    assert torch.equal(cf.get(clip, [2])[0], MeanPool()(frames_to_tensor(clip.data[[2]]))[0])
    assert cf.computed_frames == 8
    assert _features(store).get(clip, [2]).shape == (1, 3, 4, 4) and np.load(path).shape == (8, 3, 4, 4)
    assert not list(path.parent.glob(".*tmp"))  # no temp file left behind


def test_float16_blocks_are_rounded_once_and_read_back_bit_identical(tmp_path):
    clip = Clip(16)
    store = DiskFeatureStore(tmp_path / "feat", {"name": "pool", "feature_dtype": "float16"})
    first = ClipFeatures(MeanPool(), block=8, max_bytes=0, dtype="float16")
    first.store = store
    got = first.get(clip, [3, 12])
    ref = MeanPool()(frames_to_tensor(clip.data[[3, 12]]))
    # served as float32, equal to the float32 features rounded to half precision (10-bit mantissa)
    assert got.dtype == torch.float32 and torch.equal(got, ref.half().float())
    assert (got - ref).abs().max() <= 2**-11 * ref.abs().max() and not torch.equal(got, ref)
    assert np.load(store.block_path(clip, 8, 0)).dtype == np.float16  # half the bytes on disk
    second = ClipFeatures(MeanPool(), block=8, max_bytes=0, dtype="float16")
    second.store = DiskFeatureStore(tmp_path / "feat", {"name": "pool", "feature_dtype": "float16"})
    assert torch.equal(second.get(clip, [3, 12]), got) and second.computed_frames == 0
    # a float32 reader finds no block of its dtype in a float16 file: it recomputes rather than upcasts
    assert store.load(clip, 8, 0, torch.float32) is None


def test_remove_clip_deletes_its_features_and_then_the_root(tmp_path):
    root = tmp_path / "feat"
    store = DiskFeatureStore(root, {"name": "pool"})
    a, b = Clip(8, "a"), Clip(8, "b")
    cf = _features(store)
    cf.get(a, [0])
    cf.get(b, [0])
    store.remove_clip("a")
    assert not (root / "a").exists() and (root / "b").is_dir()
    store.remove_clip("b")
    assert not root.exists()


def test_ensure_computes_only_missing_blocks(tmp_path):
    clip = Clip(30)
    store = DiskFeatureStore(tmp_path / "feat", {"name": "pool"})
    cf = _features(store)
    cf.get(clip, [9])  # block 1
    assert cf.ensure(clip, [3, 2, 1, 0]) == 6 + 8 + 8  # blocks 3 (frames 24-29), 2, 0; block 1 stored
    assert ClipFeatures(MeanPool(), 8, 0).ensure(clip, [0]) == 0  # no store: nothing to precompute


def _spec(clip: str, qf: int, ai: int = 0, qid: str = "1") -> QuerySpec:
    return QuerySpec("v", clip, ai, qid, qf, {}, "$")


def test_feature_tasks_cover_every_scanned_frame_newest_first():
    specs = [_spec("a", 20), _spec("a", 9, 1), _spec("b", 8), _spec("c", 0)]
    tasks = feature_tasks(specs, block=8, chunk=2)
    # clip a scans [0, 20): blocks 2, 1, 0 in two chunks; b scans [0, 8): block 0; c scans nothing
    assert tasks == [("a", [2, 1]), ("a", [0]), ("b", [0])]
    assert [s.query_frame for s in longest_first(specs[:2][::-1])] == [20, 9]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    ds = tmp_path_factory.mktemp("store") / "ds"
    make_tiny_dataset(ds, clips=1, queries=3, frames=40, seed=8)
    return ds


def _predict(ds: Path, out: Path, *extra: str) -> dict:
    rc = run_cli(["predict", "vq2d", "--annotations", str(ds / "vq_val.json"), "--cache", str(ds / "cache"),
                  "--out", str(out), "--quiet", "--set", "backbone.image_size=224", *extra])
    assert rc == 0
    return json.loads(out.read_text())


def test_one_clip_on_two_workers_matches_one_worker_in_memory(tiny, tmp_path):
    one = _predict(tiny, tmp_path / "one.json", "--workers", "1", "--set", "runner.feature_store=memory")
    two = _predict(tiny, tmp_path / "two.json", "--workers", "2")
    assert one == two
    assert any(qs["bboxes"] for v in two["results"]["videos"] for c in v["clips"]
               for p in c["predictions"] for qs in p["query_sets"].values())
    assert not feature_store_root(tmp_path / "two.json").exists()  # removed with the clip's last query


def test_queries_after_the_precompute_run_no_backbone(tiny, tmp_path):
    cfg = EagleConfig().with_overrides(["backbone.image_size=224"])
    out = tmp_path / "p.json"
    specs = list(iter_query_specs(json.loads((tiny / "vq_val.json").read_text())))
    chash = config_hash(cfg)
    pre = QueryWorker(cfg, tiny / "cache", out, chash, "vq_val.json")
    uid = specs[0].clip_uid
    for clip, blocks in feature_tasks(specs, cfg.schedule.batch_frames, 2):
        pre.features(clip, blocks)
    top = max(s.query_frame for s in specs)
    n = ClipCache.open(tiny / "cache", uid).num_frames
    # whole 8-frame blocks covering [0, top), the last one cut at the clip's end
    assert pre.localizer.clip_features.computed_frames == min(-(-top // 8) * 8, n)
    worker = QueryWorker(cfg, tiny / "cache", out, chash, "vq_val.json")  # a second process's worker
    for s in specs:
        worker.run(s)
        assert record_path(out, s).is_file()
    assert worker.localizer.clip_features.computed_frames == 0
    assert (feature_store_root(out) / uid).is_dir()  # the caller removes it (run.py), not the worker
