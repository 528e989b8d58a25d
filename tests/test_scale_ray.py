"""`--executor ray` on a real local Ray cluster (ray.init(num_cpus=2), no mocks): the same files as a
local run, also when a worker is killed mid-task (Ray retries the task; the caches and per-query
records make the retry redo only what is missing)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
import ray  # in the dev extra: these tests run in CI, they are never skipped

from eagle_cli.scale.executor import FAULT_ENV
from tests.scale_fixtures import (
    cache_files,
    predict,
    predict_all,
    predict_vq3d,
    preprocess,
    scale_set,  # noqa: F401 - the session fixture `ds`
)

# one local cluster per test process: `make test` runs pytest with --dist loadgroup, which keeps these
# tests on one xdist worker
pytestmark = pytest.mark.xdist_group("ray")


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    faults = tmp_path_factory.mktemp("faults")
    old = os.environ.get(FAULT_ENV)
    os.environ[FAULT_ENV] = str(faults)  # before ray.init: the workers inherit it
    ray.init(num_cpus=2, include_dashboard=False, logging_level="WARNING", object_store_memory=80 * 2**20)
    try:
        yield faults
    finally:
        ray.shutdown()
        if old is None:
            os.environ.pop(FAULT_ENV, None)
        else:
            os.environ[FAULT_ENV] = old


def _arm(faults: Path, point: str) -> Path:
    (faults / f"{point}.armed").touch()
    return faults / f"{point}.fired"


def test_ray_preprocess_and_predict_equal_the_local_run(cluster, ds, tmp_path):
    cache = tmp_path / "cache"
    assert preprocess(ds, cache, "--executor", "ray") == 0
    assert cache_files(cache) == cache_files(ds / "cache")
    summary = json.loads((cache / "preprocess_summary.json").read_text())
    assert summary["counts"] == {"done": 3, "empty": 1}
    out = tmp_path / "pred.json"
    assert predict(ds, ds / "cache", out, "--executor", "ray", "--cpus-per-task", "1") == 0
    assert out.read_bytes() == (ds / "full.json").read_bytes()


def test_a_killed_predict_worker_is_retried_and_the_output_is_identical(cluster, ds, tmp_path):
    fired = _arm(cluster, "predict_after_query")
    out = tmp_path / "pred.json"
    assert predict(ds, ds / "cache", out, "--executor", "ray") == 0
    assert fired.exists(), "no worker was killed: the test would prove nothing"
    assert out.read_bytes() == (ds / "full.json").read_bytes()
    def records(pred: Path) -> list[Path]:
        root = Path(f"{pred}.queries")
        return sorted(p.relative_to(root) for p in root.rglob("*.json"))

    assert records(out) == records(ds / "full.json")


def test_a_killed_preprocess_worker_is_retried_and_the_cache_is_identical(cluster, ds, tmp_path):
    fired = _arm(cluster, "preprocess_mid_clip")
    cache = tmp_path / "cache"
    assert preprocess(ds, cache, "--executor", "ray") == 0
    assert fired.exists(), "no worker was killed: the test would prove nothing"
    assert cache_files(cache) == cache_files(ds / "cache")  # no partial folder left either


def test_ray_shards_merge_into_the_unsharded_file(cluster, ds, tmp_path):
    from eagle_cli.cli.main import run_cli

    parts = []
    for i in range(2):
        part = tmp_path / f"part{i}.json"
        assert predict(ds, ds / "cache", part, "--executor", "ray", "--shard", f"{i}/2") == 0
        parts.append(str(part))
    out = tmp_path / "merged.json"
    assert run_cli(["merge", *parts, "--annotations", str(ds / "vq_val.json"), "--out", str(out)]) == 0
    assert out.read_bytes() == (ds / "full.json").read_bytes()


def test_ray_vq3d_equals_the_local_run(cluster, ds, tmp_path):
    local, remote = tmp_path / "local.json", tmp_path / "ray.json"
    assert predict_vq3d(ds, ds / "full.json", local) == 0
    assert predict_vq3d(ds, ds / "full.json", remote, "--executor", "ray") == 0
    assert remote.read_bytes() == local.read_bytes()
    strip = ("seconds", "geometry_seconds")

    def details(p: Path) -> dict:
        d = json.loads(Path(f"{p}.details.json").read_text())
        for q in d["queries"]:
            for k in strip:
                q.pop(k, None)
        for c in d["clips"].values():
            for k in strip:
                c.pop(k, None)
        return d

    assert details(remote) == details(local)  # same queries in the same order


def test_ray_predict_all_equals_the_local_run(cluster, ds, tmp_path):
    local2d, local3d = tmp_path / "local" / "p.json", tmp_path / "local" / "r.json"
    ray2d, ray3d = tmp_path / "ray" / "p.json", tmp_path / "ray" / "r.json"
    assert predict_all(ds, local2d, local3d) == 0
    assert predict_all(ds, ray2d, ray3d, "--executor", "ray", "--cpus-per-task", "1") == 0
    assert ray2d.read_bytes() == local2d.read_bytes()
    assert ray3d.read_bytes() == local3d.read_bytes()
    # and sharded on Ray, assembled by one more (local) run: the same files again
    sh2d, sh3d = tmp_path / "shards" / "p.json", tmp_path / "shards" / "r.json"
    for i in range(2):
        assert predict_all(ds, sh2d, sh3d, "--executor", "ray", "--shard", f"{i}/2") == 0
    assert predict_all(ds, sh2d, sh3d) == 0
    assert sh2d.read_bytes() == local2d.read_bytes() and sh3d.read_bytes() == local3d.read_bytes()
