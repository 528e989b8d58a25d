"""CI metric gate: the whole pipeline on the fixed regression set against tests/regression/baseline.json.

The baseline holds the exact metrics, the config hashes and the dataset (seed and annotation hash);
a metric that moves beyond the tolerance derived in tests/regression_gate.py fails the gate, an
improvement is reported (a warning) and should be locked in with `make regression-update`, the only
way the baseline changes. A deliberately degraded model (no O_AMM) must trip the gate.
"""

from __future__ import annotations

import json
import warnings

import pytest

from eagle_cli.cli.main import run_cli
from tests.regression_gate import (
    BASELINE,
    DATASET,
    TOL_REL,
    TOL_REL_CONTINUOUS,
    compare_with_baseline,
    dataset_hash,
    run_pipeline,
    tolerance_for,
    within,
)

UPDATE = "if the change is intended, run `make regression-update` and commit the baseline"


@pytest.fixture(scope="module")
def baseline() -> dict:
    return json.loads(BASELINE.read_text())


@pytest.fixture(scope="module")
def pipeline(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("regression")
    r = run_pipeline(root)
    r["root"] = root
    print(json.dumps(r["metrics"], indent=2))
    return r


def test_dataset_and_config_are_the_baselines(pipeline, baseline):
    assert baseline["dataset"] == DATASET, f"regression_gate.DATASET differs from the baseline; {UPDATE}"
    assert dataset_hash(pipeline["paths"]["ann"]) == baseline["dataset_sha256"], (
        f"the synthetic generator now makes another dataset from seed {DATASET['seed']}; {UPDATE}")
    assert pipeline["config_hash"] == baseline["config_hash"], (
        f"default config changed: {pipeline['config_hash']} vs baseline {baseline['config_hash']}; {UPDATE}")


def test_metrics_hold_the_baseline(pipeline, baseline):
    worse, better = compare_with_baseline(pipeline["metrics"], baseline)
    if better:
        warnings.warn("metric improvement(s) over the baseline:\n" + "\n".join(better) + f"\n({UPDATE})",
                      stacklevel=1)
    assert not worse, "metric regression beyond the tolerance:\n" + "\n".join(worse) + f"\n({UPDATE})"


def test_a_degraded_model_trips_the_gate(pipeline, baseline):
    # same dataset and cache, EAGLE without its appearance memory (the paper's 'w/o O_AMM' ablation)
    bad = run_pipeline(pipeline["root"], overrides=("amm.enabled=false",), methods=("eagle",),
                       with_vq3d=False, out_name="out_no_amm")
    only_eagle = {**baseline, "metrics": {"vq2d_eagle": baseline["metrics"]["vq2d_eagle"]}}
    worse, _ = compare_with_baseline(bad["metrics"], only_eagle)
    assert worse, f"the gate let a model without O_AMM through: {bad['metrics']['vq2d_eagle']}"
    assert all(line.startswith("vq2d_eagle.") for line in worse)


def test_gate_tolerance_and_directions():
    base = {"metrics": {"vq2d_eagle": {"tAP_25": 0.5, "recovery": 26.0, "num_queries": 6},
                        "vq3d_eagle": {"L2": 1.0, "angle": float("nan")}}}
    same = {"vq2d_eagle": {"tAP_25": 0.5 * (1 + 5e-7), "recovery": 26.0, "num_queries": 6},
            "vq3d_eagle": {"L2": 1.0 + 6.4e-9, "angle": float("nan")}}
    assert compare_with_baseline(same, base) == ([], [])
    moved = {"vq2d_eagle": {"tAP_25": 0.5 - 1 / 36, "recovery": 27.0, "num_queries": 5},
             "vq3d_eagle": {"L2": 0.9, "angle": 0.1}}
    worse, better = compare_with_baseline(moved, base)
    assert [w.split(" ")[0] for w in worse] == [
        "vq2d_eagle.tAP_25", "vq2d_eagle.num_queries", "vq3d_eagle.angle"]
    # L2: lower is better
    assert [b.split(" ")[0] for b in better] == ["vq2d_eagle.recovery", "vq3d_eagle.L2"]
    assert not within(0.5 * (1 + 2e-6), 0.5) and within(0.0, 1e-13)
    # VQ3D L2 and angle carry the float kernels' last bits through the 3D fit: 5e-4 relative
    near = {**base["metrics"], "vq3d_eagle": {"L2": 1.0 + 4e-4, "angle": float("nan")}}
    assert compare_with_baseline(near, base) == ([], [])
    far = {**base["metrics"], "vq3d_eagle": {"L2": 1.0 + 6e-4, "angle": float("nan")}}
    assert [w.split(" ")[0] for w in compare_with_baseline(far, base)[0]] == ["vq3d_eagle.L2"]
    assert tolerance_for("tAP_25") == TOL_REL and tolerance_for("angle") == TOL_REL_CONTINUOUS
    assert compare_with_baseline({}, base)[0][0].startswith("vq2d_eagle.tAP_25: missing")


def test_the_tolerances_cover_the_measured_cpu_variation(baseline):
    # the baseline's own measurement on another CPU's kernels (make regression-update --variants): each
    # tolerance at least five times the largest change it has to let through
    v = baseline["cpu_variation"]
    assert 5 * v["max_rel_diff"] <= TOL_REL_CONTINUOUS, v
    assert 5 * v["max_rel_diff_tol_rel"] <= TOL_REL, v


def test_every_query_is_scored(pipeline):
    metrics = pipeline["metrics"]
    n = metrics["vq2d_eagle"]["num_queries"]
    assert n == DATASET["clips"] * DATASET["queries_per_clip"]
    assert metrics["vq2d_template"]["num_queries"] == n
    assert metrics["vq3d_eagle"]["num_queries"] == n


def test_plot_writes_score_curves_and_overlays(pipeline, tmp_path):
    import cv2

    pics = tmp_path / "plots"
    assert run_cli(["plot", "vq2d", "--annotations", str(pipeline["paths"]["ann"]), "--pred",
                    str(pipeline["paths"]["out"] / "pred_eagle.json"),
                    "--cache", str(pipeline["paths"]["cache"]),
                    "--out", str(pics)]) == 0
    n = pipeline["metrics"]["vq2d_eagle"]["num_queries"]
    scores = sorted(pics.glob("*_scores.png"))
    assert len(scores) == n
    for png in scores:
        img = cv2.imread(str(png))
        assert img is not None and img.shape[0] > 100 and img.std() > 5  # a real picture, not blank
    from eagle_cli.vq2d.plots import TILE

    for png in pics.glob("*_track.png"):  # a legend bar over tiles: the visual crop, then the frames
        img = cv2.imread(str(png))
        assert TILE < img.shape[0] <= TILE + 40 and img.shape[1] % TILE == 0 and img.shape[1] >= 2 * TILE


def test_plot_without_records_is_a_clear_error(tmp_path, capsys):
    rc = run_cli(["plot", "vq2d", "--annotations", "x.json", "--pred", str(tmp_path / "none.json"),
                  "--out", str(tmp_path)])
    assert rc == 2 and "no per-query records" in capsys.readouterr().err
