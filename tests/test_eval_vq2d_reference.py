"""The vectorised VQ2D scorer against a literal, loop-by-loop transcription of the evaluation reference
(tests/eval_fixtures/vq2d_reference.py: BBox / ResponseTrack objects, ActivityNet matching with lock
arrays, VOC interpolation, np.sum, take-max-score success and recovery) on random files with ties, duplicate
frames, shuffled and inverted boxes, empty predictions, int and float coordinates (here the tie order
is eval.legacy_sort, checked against numpy 1.23.5 in test_eval_legacy_sort.py), and against metrics
the transcription computed under numpy 1.23.5 itself (tests/eval_fixtures/vq2d_oracle_numpy1235.json).
All must agree to the last bit.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from eagle_cli.errors import InputError
from eval.legacy_sort import legacy_argsort
from eval.vq2d import evaluate_vq2d
from tests.eval_fixtures.vq2d_reference import files_from_case
from tests.eval_fixtures.vq2d_reference import reference_from_case as _reference_from_case

__all__ = ["files_from_case"]  # reused by the other VQ2D tests


def reference_from_case(queries):
    return _reference_from_case(queries, argsort=legacy_argsort)


# ---------------------------------------------------------------- random files

coord = st.one_of(st.integers(0, 60), st.floats(0, 60, allow_nan=False).map(lambda v: round(v, 3)))


@st.composite
def vq2d_case(draw):
    n = draw(st.integers(1, 30))
    score_pool = draw(st.sampled_from([[1.0], [0.0, 1.0], [0.2, 0.5, 0.9], None]))
    queries = []
    for _ in range(n):
        gs = draw(st.integers(0, 30))
        gl = draw(st.integers(1, 8))
        frames = list(range(gs, gs + gl))
        if gl > 2 and draw(st.booleans()):
            frames[1] = frames[0]  # duplicate frame: [f, f, f+2, ...] still passes the length test
        gboxes = []
        for f in frames:
            x, y = draw(coord), draw(coord)
            gboxes.append((f, x, y, draw(st.integers(1, 40)), draw(st.integers(1, 40))))
        if draw(st.booleans()):
            gboxes = draw(st.permutations(gboxes))
        pl = draw(st.integers(0, 9))
        ps = max(0, gs + draw(st.integers(-4, 4)))
        pframes = list(range(ps, ps + pl))
        pboxes = []
        for f in pframes:
            x1, y1 = draw(coord), draw(coord)
            x2 = x1 + draw(st.integers(-10, 40))  # sometimes inverted: signed areas
            y2 = y1 + draw(st.integers(-10, 40))
            pboxes.append((f, x1, y1, x2, y2))
        if pl > 2 and draw(st.booleans()):
            pboxes[1] = (pboxes[0][0], *pboxes[1][1:])
        score = draw(st.sampled_from(score_pool)) if score_pool else draw(st.floats(0, 1, allow_nan=False))
        queries.append((gboxes, pboxes, score))
    return queries


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(vq2d_case())
def test_vectorised_scorer_equals_literal_reference(queries):
    gt, pred = files_from_case(queries)
    try:
        expected = reference_from_case(queries)
    except ZeroDivisionError:
        with pytest.raises(InputError, match="0/0|IoU undefined"):
            evaluate_vq2d(gt, pred)
        return
    got = evaluate_vq2d(gt, pred).metrics
    for k, v in expected.items():
        assert got[k] == v or (math.isnan(v) and math.isnan(got[k])), (k, got[k], v)
        assert type(got[k]) is (int if k == "num_queries" else float)


def test_reference_agrees_on_a_large_tied_file():
    """200 queries, scores from {0, 1}: exercises the introsort partitions (n > 16) of the legacy order."""
    rng = np.random.default_rng(5)
    queries = []
    for _ in range(200):
        gs, gl = int(rng.integers(0, 40)), int(rng.integers(1, 10))
        g = [(f, float(rng.uniform(0, 50)), float(rng.uniform(0, 50)), 20, 20) for f in range(gs, gs + gl)]
        ps = max(0, gs + int(rng.integers(-5, 5)))
        p = [
            (f, g[0][1] + int(rng.integers(-8, 8)), g[0][2], g[0][1] + 20, g[0][2] + 20)
            for f in range(ps, ps + int(rng.integers(0, 10)))
        ]
        queries.append((g, p, float(rng.integers(0, 2))))
    gt, pred = files_from_case(queries)
    expected = reference_from_case(queries)
    assert evaluate_vq2d(gt, pred).metrics == expected


ORACLE = json.loads((Path(__file__).parent / "eval_fixtures" / "vq2d_oracle_numpy1235.json").read_text())


@pytest.mark.parametrize("case", ORACLE["cases"], ids=[c["name"] for c in ORACLE["cases"]])
def test_metrics_equal_those_computed_under_numpy_1_23_5(case):
    queries = [(tuple(map(tuple, g)), tuple(map(tuple, p)), s) for g, p, s in case["queries"]]
    gt, pred = files_from_case(queries)
    assert evaluate_vq2d(gt, pred).metrics == case["metrics"]
