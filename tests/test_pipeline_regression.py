"""CI metric regression: the whole pipeline on a small fixed synthetic dataset.

synth (fixed seed, deterministic) -> preprocess -> predict vq2d (EAGLE and template) -> evaluate vq2d
-> predict vq3d (given geometry) -> evaluate vq3d. The metrics must not fall below the floors in
tests/regression/metric_floors.json. The floors were set from a measured run minus a small margin
(see the file's "measured" block); raise them when the model improves, never lower them silently.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from eagle_cli.cli.main import run_cli
from eagle_cli.synth.generate import generate_dataset

FLOORS = Path(__file__).parent / "regression" / "metric_floors.json"
DATASET = {
    "clips": 3,
    "queries_per_clip": 2,
    "resolution": (640, 360),
    "num_frames": (70, 90),
    "seed": 11,
    "difficulty": "medium",
}


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("regression")
    data, cache, out = root / "synth", root / "cache", root / "out"
    generate_dataset(data, **DATASET)
    ann = str(data / "vq_val.json")
    assert run_cli(["preprocess", "--annotations", ann, "--clips", str(data / "clips"), "--out", str(cache),
                    "--workers", "1"]) == 0
    metrics: dict = {}
    for method in ("eagle", "template"):
        pred = out / f"pred_{method}.json"
        assert run_cli(["predict", "vq2d", "--annotations", ann, "--cache", str(cache), "--out", str(pred),
                        "--method", method, "--workers", "1", "--quiet"]) == 0
        mj = out / f"metrics_{method}.json"
        assert run_cli(["evaluate", "vq2d", "--gt", ann, "--pred", str(pred), "--json", str(mj)]) == 0
        metrics[f"vq2d_{method}"] = json.loads(mj.read_text())
    res = out / "results_vq3d.json"
    assert run_cli(["predict", "vq3d", "--annotations", str(data / "vq3d_val.json"),
                    "--mapping", str(data / "mapping_vq2d_to_vq3d_queries_annotations_val.json"),
                    "--vq2d-pred", str(out / "pred_eagle.json"), "--vq2d-annotations", ann,
                    "--cache", str(cache), "--geometry", "given", "--geometry-dir", str(data / "geometry"),
                    "--out", str(res), "--quiet"]) == 0
    m3 = out / "metrics_vq3d.json"
    assert run_cli(["evaluate", "vq3d", "--results", str(res), "--json", str(m3)]) == 0
    metrics["vq3d_eagle"] = json.loads(m3.read_text())
    (out / "all_metrics.json").write_text(json.dumps(metrics, indent=2))
    print(json.dumps(metrics, indent=2))
    return {"metrics": metrics, "ann": data / "vq_val.json", "cache": cache, "out": out}


def test_metrics_do_not_regress(pipeline):
    metrics = pipeline["metrics"]
    floors = json.loads(FLOORS.read_text())["floors"]
    failures = []
    for group, keys in floors.items():
        for key, bound in keys.items():
            value = metrics[group][key]
            if key == "L2":  # lower is better: the floor is a ceiling
                if not value <= bound:
                    failures.append(f"{group}.{key} = {value:.4f} > ceiling {bound}")
            elif not value >= bound:
                failures.append(f"{group}.{key} = {value:.4f} < floor {bound}")
    assert not failures, "metric regression:\n" + "\n".join(failures)


def test_every_query_is_scored(pipeline):
    metrics = pipeline["metrics"]
    n = metrics["vq2d_eagle"]["num_queries"]
    assert n == DATASET["clips"] * DATASET["queries_per_clip"]
    assert metrics["vq2d_template"]["num_queries"] == n
    assert metrics["vq3d_eagle"]["num_queries"] == n


def test_plot_writes_score_curves_and_overlays(pipeline, tmp_path):
    import cv2

    pics = tmp_path / "plots"
    assert run_cli(["plot", "vq2d", "--annotations", str(pipeline["ann"]), "--pred",
                    str(pipeline["out"] / "pred_eagle.json"), "--cache", str(pipeline["cache"]),
                    "--out", str(pics)]) == 0
    n = pipeline["metrics"]["vq2d_eagle"]["num_queries"]
    scores = sorted(pics.glob("*_scores.png"))
    assert len(scores) == n
    for png in scores:
        img = cv2.imread(str(png))
        assert img is not None and img.shape[0] > 100 and img.std() > 5  # a real picture, not blank
    for png in pics.glob("*_track.png"):
        img = cv2.imread(str(png))
        assert img.shape[0] == 224 and img.shape[1] % 224 == 0


def test_plot_without_records_is_a_clear_error(tmp_path, capsys):
    rc = run_cli(["plot", "vq2d", "--annotations", "x.json", "--pred", str(tmp_path / "none.json"),
                  "--out", str(tmp_path)])
    assert rc == 2 and "no per-query records" in capsys.readouterr().err
