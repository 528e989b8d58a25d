"""eval.stats and `eagle compare`: hand-worked p-values, scipy closed forms, brute-force bootstrap."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.stats import binomtest

from eagle_cli.cli.main import run_cli
from eval.stats import compare_vq2d, paired_bootstrap, sign_test, wilcoxon_p
from eval.vq2d import evaluate_vq2d
from tests.test_eval_vq2d_reference import files_from_case


def test_sign_test_hand_worked():
    # 5 of 5 better: P(X <= 0) = 1/32, two-sided 2/32
    assert sign_test(np.array([0.1, 2, 3, 0.5, 1]))["p"] == 2 / 32
    # the accuracy report's 13 vs 6: 2 * sum_{k<=6} C(19, k) / 2^19 = 2 * 43796 / 524288
    d = np.array([1.0] * 13 + [-1.0] * 6 + [0.0] * 23)
    r = sign_test(d)
    assert (r["better"], r["worse"], r["tied"]) == (13, 6, 23)
    assert r["p"] == 2 * (1 + 19 + 171 + 969 + 3876 + 11628 + 27132) / 2**19
    assert round(r["p"], 2) == 0.17
    assert sign_test(np.zeros(7))["p"] == 1.0
    assert sign_test(np.array([1.0, -1.0]))["p"] == 1.0  # 2 * 3/4 capped at 1


@pytest.mark.parametrize("seed", range(20))
def test_sign_test_matches_scipy_binomtest(seed):
    rng = np.random.default_rng(seed)
    d = rng.integers(-1, 2, int(rng.integers(1, 80))).astype(float)
    r = sign_test(d)
    m = r["better"] + r["worse"]
    if m == 0:
        assert r["p"] == 1.0
    else:
        assert r["p"] == pytest.approx(binomtest(r["better"], m, 0.5).pvalue, rel=1e-12)


def test_wilcoxon_hand_worked():
    # all 5 positive: only the empty subset of ranks has W- <= 0 -> 2 * 1/32
    assert wilcoxon_p(np.array([1.0, 2, 3, 4, 5])) == pytest.approx(2 / 32, rel=1e-12)
    # ranks 1..5, rank 2 negative: W- = 2; subsets of {1..5} summing to <= 2: {}, {1}, {2} -> 2 * 3/32
    assert wilcoxon_p(np.array([1.0, -2, 3, 4, 5])) == pytest.approx(6 / 32, rel=1e-12)
    # zeros are dropped before ranking
    assert wilcoxon_p(np.array([0.0, 1, -2, 3, 0, 4, 5])) == pytest.approx(6 / 32, rel=1e-12)
    assert wilcoxon_p(np.zeros(4)) == 1.0


def _reports(case_a, case_b):
    gt, pa = files_from_case(case_a)
    gt_b, pb = files_from_case(case_b)
    assert gt == gt_b
    return evaluate_vq2d(gt, pa), evaluate_vq2d(gt, pb)


GT4 = [(f, 0, 0, 10, 10) for f in range(10, 14)]  # 4 frames, box 10 x 10
HIT = [(f, 0, 0, 10, 10) for f in range(10, 14)]
HALF = [(f, 0, 0, 10, 5) for f in range(10, 14)]  # IoU 0.5 per frame
MISS = [(f, 0, 0, 10, 10) for f in range(40, 44)]


def test_compare_hand_worked():
    # query 0 improves miss -> hit, query 1 worsens hit -> half box, query 2 stays a hit
    a, b = _reports(
        [(GT4, MISS, 0.9), (GT4, HIT, 0.8), (GT4, HIT, 0.7)],
        [(GT4, HIT, 0.9), (GT4, HALF, 0.8), (GT4, HIT, 0.7)],
    )
    c = compare_vq2d(a, b, n_boot=0, top=5)
    st = c["metrics"]["stAP"]["sign_test"]
    assert (st["better"], st["worse"], st["tied"]) == (1, 1, 1)
    # success: query 0 gains (stIoU 0 -> 1), query 1 keeps stIoU 0.5 >= 0.05
    s = c["metrics"]["success"]
    assert s["sign_test"]["better"] == 1 and s["sign_test"]["worse"] == 0
    # official success = mean(per-query list) * 100
    assert s["a"] == (2 / 3) * 100 and s["b"] == 100.0 and s["diff"] == 100.0 - (2 / 3) * 100
    # recovery counts frames with IoU >= 0.5: A 8 of 12, B 12 of 12 (the half boxes have IoU exactly 0.5)
    assert c["metrics"]["recovery"]["diff"] == 100.0 - 100.0 * 8 / 12
    assert [r["query_index"] for r in c["improved"]] == [0]
    assert [r["query_index"] for r in c["worsened"]] == [1]
    assert c["worsened"][0]["stiou_b"] == 0.5


def test_paired_bootstrap_success_and_recovery_brute_force():
    rng = np.random.default_rng(3)
    cases_a, cases_b = [], []
    for _ in range(30):
        cases_a.append((GT4, [HIT, HALF, MISS][rng.integers(3)], float(rng.random())))
        cases_b.append((GT4, [HIT, HALF, MISS][rng.integers(3)], float(rng.random())))
    a, b = _reports(cases_a, cases_b)
    ci = paired_bootstrap(a, b, 200, seed=5)
    # brute force: the same draws, per-query success / recovered frames straight from the cases
    sa = np.array([p is not MISS for _, p, _ in cases_a], float)
    sb = np.array([p is not MISS for _, p, _ in cases_b], float)
    ra = np.array([4.0 if p is not MISS else 0.0 for _, p, _ in cases_a])
    rb = np.array([4.0 if p is not MISS else 0.0 for _, p, _ in cases_b])
    draws = np.random.default_rng(5)
    ds, dr = [], []
    for _ in range(200):
        d = draws.integers(0, 30, 30)
        ds.append(100 * sb[d].mean() - 100 * sa[d].mean())
        dr.append(100 * rb[d].sum() / (4 * 30) - 100 * ra[d].sum() / (4 * 30))
    assert ci["success"] == pytest.approx(list(np.percentile(ds, [2.5, 97.5])), abs=1e-9)
    assert ci["recovery"] == pytest.approx(list(np.percentile(dr, [2.5, 97.5])), abs=1e-9)


def test_paired_bootstrap_of_a_run_with_itself_is_zero():
    a, _ = _reports([(GT4, HIT, 0.9), (GT4, MISS, 0.3), (GT4, HALF, 0.5)], [(GT4, HIT, 0.9)] * 3)
    for k, (lo, hi) in paired_bootstrap(a, a, 50).items():
        assert lo == 0.0 and hi == 0.0, k


def test_compare_cli_json_and_errors(tmp_path, capsys):
    gt, pa = files_from_case([(GT4, MISS, 0.9), (GT4, HIT, 0.8), (GT4, HIT, 0.7)])
    _, pb = files_from_case([(GT4, HIT, 0.9), (GT4, HALF, 0.8), (GT4, HIT, 0.7)])
    paths = {}
    for name, obj in (("gt", gt), ("a", pa), ("b", pb)):
        paths[name] = tmp_path / f"{name}.json"
        paths[name].write_text(json.dumps(obj))
    out = tmp_path / "cmp.json"
    rc = run_cli(["compare", str(paths["a"]), str(paths["b"]), "--gt", str(paths["gt"]), "--json", str(out),
                  "--bootstrap", "20"])
    assert rc == 0
    c = json.loads(out.read_text())
    assert c["num_queries"] == 3 and c["bootstrap"]["n"] == 20
    assert c["metrics"]["success"]["sign_test"]["p"] == 1.0  # 1 better, 0 worse: 2 * 1/2
    assert "improved most" in capsys.readouterr().out
    # B scored on another GT (one query fewer) cannot be paired: clear error, exit 2
    gt2, pb2 = files_from_case([(GT4, HIT, 0.9), (GT4, HALF, 0.8)])
    (tmp_path / "b2.json").write_text(json.dumps(pb2))
    rc = run_cli(["compare", str(paths["a"]), str(tmp_path / "b2.json"), "--gt", str(paths["gt"])])
    err = capsys.readouterr().err
    assert rc == 2 and "b2.json" in err and "Traceback" not in err
