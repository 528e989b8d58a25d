"""A small `eagle synth` set for the scale-out tests: 4 clips (3 with queries, 1 without), preprocessed."""

from __future__ import annotations

from pathlib import Path

import pytest

from eagle_cli.cli.main import run_cli

SYNTH = ["--clips", "4", "--queries-per-clip", "2", "--frames", "50", "--resolution", "256x144",
         "--workers", "1", "--difficulty", "easy", "--seed", "5", "--clips-per-video", "1"]


def make_scale_set(root: Path) -> Path:
    ds = root / "ds"
    assert run_cli(["synth", "--out", str(ds), *SYNTH]) == 0
    return ds


@pytest.fixture(scope="session", name="ds")
def scale_set(tmp_path_factory) -> Path:
    """The set, its cache (ds/cache) and its local template prediction (ds/full.json), built once per
    test process for tests/test_scale_*.py."""
    ds = make_scale_set(tmp_path_factory.mktemp("scale"))
    assert preprocess(ds, ds / "cache") == 0
    assert predict(ds, ds / "cache", ds / "full.json") == 0
    return ds


def preprocess(ds: Path, cache: Path, *extra: str) -> int:
    return run_cli(["preprocess", "--annotations", str(ds / "vq_val.json"), "--clips", str(ds / "clips"),
                    "--out", str(cache), "--workers", "1", "--quiet", *extra])


def predict(ds: Path, cache: Path, out: Path, *extra: str) -> int:
    return run_cli(["predict", "vq2d", "--annotations", str(ds / "vq_val.json"), "--cache", str(cache),
                    "--out", str(out), "--method", "template", "--quiet", *extra])


def cache_files(cache: Path) -> dict[str, bytes]:
    """Every file under the cache (relative path -> bytes) but the run summaries; meta.json without its
    creation time. Partial or old folders left behind show up as extra names."""
    import json

    out: dict[str, bytes] = {}
    for f in sorted(cache.rglob("*")):
        if not f.is_file() or f.name.startswith("preprocess_summary"):
            continue
        rel = str(f.relative_to(cache))
        data = f.read_bytes()
        if f.name == "meta.json":
            meta = json.loads(data)
            meta.pop("created_unix", None)
            data = json.dumps(meta, sort_keys=True).encode()
        out[rel] = data
    return out


def predict_vq3d(ds: Path, pred2d: Path, out: Path, *extra: str) -> int:
    return run_cli(["predict", "vq3d", "--annotations", str(ds / "vq3d_val.json"),
                    "--mapping", str(ds / "mapping_vq2d_to_vq3d_queries_annotations_val.json"),
                    "--vq2d-pred", str(pred2d), "--vq2d-annotations", str(ds / "vq_val.json"),
                    "--geometry", "given", "--geometry-dir", str(ds / "geometry"), "--out", str(out),
                    "--quiet", *extra])


def predict_all(ds: Path, pred2d: Path, out: Path, *extra: str) -> int:
    """`eagle predict all` with the template method (as `predict` above) and the given geometry."""
    return run_cli(["predict", "all", "--annotations", str(ds / "vq_val.json"),
                    "--vq3d-annotations", str(ds / "vq3d_val.json"),
                    "--mapping", str(ds / "mapping_vq2d_to_vq3d_queries_annotations_val.json"),
                    "--cache", str(ds / "cache"), "--pred2d", str(pred2d), "--out", str(out),
                    "--geometry", "given", "--geometry-dir", str(ds / "geometry"),
                    "--set", "method=template", "--quiet", *extra])
