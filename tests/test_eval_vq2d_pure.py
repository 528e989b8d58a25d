"""The numpy-free scorer (eval.vq2d_pure, what `eagle evaluate vq2d` runs) gives the reference path's
metrics bit for bit (float.hex equality: -0.0 and the last bit count), on hand-worked files, on random
files with ties, tracks of 1-25 boxes, int and float coordinates, inverted and empty predictions, and on
files of thousands of queries (numpy's pairwise summation splits the AP sums into blocks there). Every
input outside its case gives None, and the file API then answers as the reference path does."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from eagle_cli.errors import InputError
from eval import vq2d_decode, vq2d_pure
from eval.ap import average_precision as numpy_average_precision
from eval.run import evaluate_vq2d_files
from eval.vq2d import evaluate_vq2d
from tests.test_eval_vq2d_reference import ORACLE, files_from_case, reference_from_case, vq2d_case

REPO = Path(__file__).resolve().parents[1]
EX = REPO / "examples"


def _write(tmp: Path, gt: object, pred: object) -> tuple[Path, Path]:
    g, p = tmp / "gt.json", tmp / "pred.json"
    g.write_text(json.dumps(gt))
    p.write_text(json.dumps(pred))
    return g, p


def _pure(g: Path, p: Path, ties: str = "legacy") -> dict | None:
    decoded = vq2d_decode.decode(g, p)
    if decoded is None:
        return None
    report = vq2d_pure.score_metrics(*decoded, ties)
    return None if report is None else report.metrics


def assert_same_metrics(got: dict, ref: dict, types: bool = True) -> None:
    """Same keys in the same order, the same doubles to the last bit; the same types unless not `types`
    (the literal transcription returns numpy scalars)."""
    assert list(got) == list(ref)
    for k, v in ref.items():
        if types:
            assert type(got[k]) is type(v), k
        if k == "num_queries":
            assert got[k] == v
        else:
            assert got[k].hex() == float(v).hex(), (k, got[k], v)


def assert_same_ious(g: Path, p: Path, ref_report) -> None:
    """Per query tIoU, stIoU (to the last bit) and recovered frames equal the reference's: the metrics
    only see IoUs through thresholds, these see every bit."""
    _, gqs, pqs = vq2d_decode.pair(*vq2d_decode.decode(g, p), with_keys=False)
    got = [vq2d_pure.track_ious(qs.response_track, pq.bboxes) for qs, pq in zip(gqs, pqs, strict=True)]
    iou = ref_report.per_query.iou
    assert [t.hex() for t, _, _ in got] == [float(v).hex() for v in iou.tiou]
    assert [s.hex() for _, s, _ in got] == [float(v).hex() for v in iou.stiou]
    assert [r for _, _, r in got] == iou.recovered.tolist()


def _check(tmp: Path, queries: list, ties: str) -> None:
    """Consecutive-frame tracks: the pure path takes the file and equals the reference path (and the
    literal transcription of the official code, for the official tie order); where the reference finds a
    0/0 IoU the pure path hands the file back."""
    gt, pred = files_from_case(queries)
    g, p = _write(tmp, gt, pred)
    got = _pure(g, p, ties)
    try:
        ref = evaluate_vq2d(gt, pred, ties=ties)
    except InputError:
        assert got is None
        return
    assert got is not None
    assert_same_metrics(got, ref.metrics)
    assert_same_ious(g, p, ref)
    if ties == "legacy":
        assert_same_metrics(got, reference_from_case(queries), types=False)


# ---------------------------------------------------------------- hand-worked

def test_hand_worked_three_queries(tmp_path):
    # A and C: predicted = GT on frames 0..3 (IoU 1), score 1.0; B: prediction on frames 20..23 (IoU 0),
    # score 0.5. Both tie orders rank A and C first: the ranked IoUs are [1, 1, 0] at every threshold,
    # precision [1, 1, 2/3], recall [1/3, 2/3, 2/3]; the areas: 1/3 * 1, (2/3 - 1/3) * 1, (1 - 2/3) * 0.
    box = [(f, 0, 0, 10, 10) for f in range(4)]
    tp = (box, [(f, 0, 0, 10, 10) for f in range(4)], 1.0)
    fp = (box, [(f, 0, 0, 10, 10) for f in range(20, 24)], 0.5)
    ap = ((-0.0 + 1 / 3) + (2 / 3 - 1 / 3)) + (1 - 2 / 3) * 0.0  # fewer than 8 areas: left to right
    mean = ((((-0.0 + ap) + ap) + ap) + ap) / 4
    expected = {"tAP": mean, "tAP_25": ap, "stAP": mean, "stAP_25": ap,
                "recovery": 100.0 * 8 / 12, "success": 2 / 3 * 100, "num_queries": 3}
    for ties in ("legacy", "stable"):
        got = _pure(*_write(tmp_path, *files_from_case([tp, fp, tp])), ties)
        assert got is not None
        assert_same_metrics(got, expected)


def test_hand_worked_partial_overlap(tmp_path):
    # one query: GT boxes [0, 10] x [0, 10] on frames 5..8, predicted [5, 15] x [0, 10] on frames 7..10.
    # tIoU = 2 common frames / (4 + 4 - 2) = 1/3; per common frame IoU = 50 / (100 + 100 - 50) = 1/3 < 0.5
    # (no frame recovered); stIoU = (50 + 50) / ((400 + 400) - 100) = 1/7 (success, >= 0.05).
    # A single query that is a TP at threshold t has AP 1; here tIoU 1/3 is a TP only at 0.25, stIoU 1/7
    # at none: AP at a threshold without TP = (1 - 0) * 0.
    q = ([(f, 0, 0, 10, 10) for f in range(5, 9)], [(f, 5, 0, 15, 10) for f in range(7, 11)], 0.7)
    got = _pure(*_write(tmp_path, *files_from_case([q])))
    t_ap = [-0.0 + (1 / 1 - 0.0) * 1.0] + [-0.0 + (1.0 - 0.0) * 0.0] * 3
    expected = {"tAP": ((((-0.0 + t_ap[0]) + t_ap[1]) + t_ap[2]) + t_ap[3]) / 4, "tAP_25": 1.0,
                "stAP": 0.0, "stAP_25": 0.0, "recovery": 0.0, "success": 100.0, "num_queries": 1}
    assert got is not None
    assert_same_metrics(got, expected)


@pytest.mark.parametrize("case", ORACLE["cases"], ids=[c["name"] for c in ORACLE["cases"]])
def test_metrics_equal_those_computed_under_numpy_1_23_5(tmp_path, case):
    queries = [(tuple(map(tuple, g)), tuple(map(tuple, p)), s) for g, p, s in case["queries"]]
    g, p = _write(tmp_path, *files_from_case(queries))
    got = _pure(g, p)
    if got is None:  # a case with repeated or shuffled frames: the file API still gives the numbers
        got = evaluate_vq2d_files(g, p, light=True, metrics_only=True, show=False).metrics
    assert got == case["metrics"]


def test_the_example_files(tmp_path):
    g, p = EX / "vq2d_val_example.json", EX / "vq2d_predictions_example.json"
    got = _pure(g, p)
    assert got is not None
    ref = evaluate_vq2d(json.loads(g.read_text()), json.loads(p.read_text()))
    assert_same_metrics(got, ref.metrics)
    assert_same_ious(g, p, ref)


# ---------------------------------------------------------------- random files

num = st.one_of(st.integers(0, 60), st.floats(0, 60, allow_nan=False).map(lambda v: round(v, 3)))
size = st.one_of(st.integers(1, 40), st.floats(0.5, 40, allow_nan=False).map(lambda v: round(v, 2)))


@st.composite
def consecutive_case(draw, max_n: int = 12):
    """Queries with tracks on consecutive frames in file order (the pure path's case): GT of 1-25 boxes,
    predictions of 0-25 boxes copying the GT (IoU 1), shifted from it by whole pixels (IoUs on the
    thresholds) or anywhere (inverted boxes too), scores from a small pool (ties, int scores) or free."""
    n = draw(st.integers(1, max_n))
    pool = draw(st.sampled_from([[1.0], [0, 1], [0.2, 0.5, 0.9], None]))
    queries = []
    for _ in range(n):
        gs, gl = draw(st.integers(0, 40)), draw(st.integers(1, 25))
        g = [(f, draw(num), draw(num), draw(size), draw(size)) for f in range(gs, gs + gl)]
        mode = draw(st.sampled_from(["copy", "shift", "free", "empty"]))
        ps = max(0, gs + draw(st.integers(-6, 6)))
        p = []
        for f in range(ps, ps + (0 if mode == "empty" else draw(st.integers(1, 25)))):
            _, x, y, w, h = g[min(max(f - gs, 0), gl - 1)]
            if mode == "copy":
                p.append((f, x, y, x + w, y + h))
            elif mode == "shift":
                dx, dy = draw(st.integers(-10, 10)), draw(st.integers(-10, 10))
                p.append((f, x + dx, y + dy, x + w + dx, y + h + dy))
            else:
                x1, y1 = draw(num), draw(num)
                p.append((f, x1, y1, x1 + draw(st.integers(-10, 40)), y1 + draw(st.integers(-10, 40))))
        score = draw(st.sampled_from(pool)) if pool else draw(st.floats(0, 1, allow_nan=False))
        queries.append((g, p, score))
    return queries


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                   HealthCheck.function_scoped_fixture])
@given(consecutive_case(), st.sampled_from(["legacy", "stable"]))
def test_pure_path_equals_reference_on_random_files(tmp_path, queries, ties):
    _check(tmp_path, queries, ties)


def _rng_case(rng: np.random.Generator, n: int, scores: list | None, inverted: bool = True) -> list:
    """n queries as consecutive_case draws them, from a seeded generator (many at once); inverted: some
    predicted boxes with x2 < x1 (signed areas; now and then a 0/0 union, which the reference refuses)."""
    queries = []
    for _ in range(n):
        gs, gl = int(rng.integers(0, 60)), int(rng.integers(1, 26))
        ints = rng.random() < 0.5
        g = []
        for f in range(gs, gs + gl):
            x, y = (int(rng.integers(0, 60)), int(rng.integers(0, 60))) if ints else \
                (round(float(rng.uniform(0, 60)), 3), round(float(rng.uniform(0, 60)), 3))
            g.append((f, x, y, int(rng.integers(1, 40)) if ints else round(float(rng.uniform(1, 40)), 2),
                      int(rng.integers(1, 40))))
        mode = int(rng.integers(0, 4))
        ps = max(0, gs + int(rng.integers(-8, 8)))
        p = []
        for f in range(ps, ps + (0 if mode == 3 else int(rng.integers(1, 26)))):
            _, x, y, w, h = g[min(max(f - gs, 0), gl - 1)]
            dx, dy = (0, 0) if mode == 0 else (int(rng.integers(-12, 12)), int(rng.integers(-12, 12)))
            if mode == 2:
                dx, dy = int(rng.integers(-60, 60)), int(rng.integers(-60, 60))
            flip = inverted and rng.random() < 0.1
            grow = int(rng.integers(-w - 3, 3)) if flip else int(rng.integers(0, 3))
            p.append((f, x + dx, y + dy, x + w + dx + grow, y + h + dy))
        s = scores[int(rng.integers(0, len(scores)))] if scores else float(rng.random())
        queries.append((g, p, s))
    return queries


@pytest.mark.parametrize("seed", range(30))
def test_pure_path_equals_reference_on_seeded_files(tmp_path, seed):
    rng = np.random.default_rng(1000 + seed)
    pool = [None, [1.0], [0, 1], [0.0, 0.5, 1.0]][seed % 4]
    queries = _rng_case(rng, int(rng.integers(1, 80)), pool)
    for ties in ("legacy", "stable"):
        _check(tmp_path, queries, ties)


@pytest.mark.parametrize(("n", "pool"), [(1500, [0.0, 1.0]), (3000, None), (4673, [1.0, 0.25, 0.5, 0.75])])
def test_pure_path_equals_reference_on_large_files(tmp_path, n, pool):
    """Thousands of queries: AP sums of more than 128 areas (pairwise blocks and halves), introsort
    partitions of thousands of tied scores."""
    queries = _rng_case(np.random.default_rng(n), n, pool, inverted=False)
    gt, pred = files_from_case(queries)
    g, p = _write(tmp_path, gt, pred)
    for ties in ("legacy", "stable"):
        got = _pure(g, p, ties)
        assert got is not None
        ref = evaluate_vq2d(gt, pred, ties=ties)
        assert_same_metrics(got, ref.metrics)
    assert_same_ious(g, p, ref)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.sampled_from([0.0, 0.1, 0.25, 0.3, 0.5, 0.6, 0.75, 0.9, 0.95, 1.0]), min_size=1,
                max_size=400) | st.lists(st.floats(0, 1), min_size=1, max_size=400))
def test_average_precision_equals_the_numpy_one(ious):
    got = vq2d_pure.average_precision(ious, len(ious))
    want = numpy_average_precision(np.array(ious), len(ious))
    assert [v.hex() for v in got] == [float(v).hex() for v in want]


@pytest.mark.parametrize("n", [1, 7, 8, 9, 127, 128, 129, 1000, 4673])
def test_average_precision_at_block_boundaries(n):
    rng = np.random.default_rng(n)
    for share in (0.2, 0.9, 1.0):
        ious = [float(v) for v in np.where(rng.random(n) < share, rng.random(n), 0.0)]
        got = vq2d_pure.average_precision(ious, n)
        assert [v.hex() for v in got] == [float(v).hex() for v in numpy_average_precision(np.array(ious), n)]


# ---------------------------------------------------------------- inputs the pure path hands back

def _good(n: int = 12) -> list:
    return _rng_case(np.random.default_rng(7), n, [0.0, 1.0], inverted=False)


def _set_box(q: tuple, which: int, k: int, box: tuple) -> tuple:
    boxes = list(q[which])
    boxes[k] = box
    return (boxes, q[1], q[2]) if which == 0 else (q[0], boxes, q[2])


def _first_with(queries: list, n_gt: int, n_pred: int) -> int:
    return next(i for i, (g, p, _) in enumerate(queries) if len(g) >= n_gt and len(p) >= n_pred)


def _swap_gt(queries):
    i = _first_with(queries, 2, 0)
    g = list(queries[i][0])
    g[0], g[1] = g[1], g[0]
    queries[i] = (g, queries[i][1], queries[i][2])


def _repeat_pred_frame(queries):
    i = _first_with(queries, 0, 3)
    p = list(queries[i][1])
    p[1] = (p[0][0], *p[1][1:])  # frames f, f, f + 2: the official length test still passes
    queries[i] = (queries[i][0], p, queries[i][2])


def _huge_frames(queries):
    i = _first_with(queries, 1, 0)
    g, p, s = queries[i]
    queries[i] = ([(2**53 + k, *b[1:]) for k, b in enumerate(g)], p, s)


def _huge_int_score(queries):
    queries[0] = (*queries[0][:2], 2**53 + 1)


def _overflowing_area(queries):
    i = _first_with(queries, 1, 2)
    queries[i] = _set_box(queries[i], 1, 0, (queries[i][1][0][0], -1e308, 0, 1e308, 10))


def _big_gt_area(queries):
    i = _first_with(queries, 1, 0)
    f, x, y, _, _ = queries[i][0][0]
    queries[i] = _set_box(queries[i], 0, 0, (f, x, y, 1e6, 1e6))


def _zero_area(queries):
    i = _first_with(queries, 1, 1)
    g, p, s = queries[i]
    queries[i] = ([(f, x, y, 0, h) for f, x, y, w, h in g], [(f, a, b, a, d) for f, a, b, c, d in p], s)


def _gap(queries):
    i = _first_with(queries, 0, 3)
    p = list(queries[i][1])
    p[-1] = (p[-1][0] + 5, *p[-1][1:])
    queries[i] = (queries[i][0], p, queries[i][2])


HANDED_BACK = {
    "shuffled GT frames": _swap_gt,
    "repeated predicted frame": _repeat_pred_frame,
    "frame numbers of 2**53": _huge_frames,
    "integer score of 2**53 + 1": _huge_int_score,
    "predicted area beyond the doubles": _overflowing_area,
    "GT area of 1e12 (not scored)": _big_gt_area,
    "zero-area boxes (0/0)": _zero_area,
    "non-contiguous prediction": _gap,
}


@pytest.mark.parametrize("name", list(HANDED_BACK))
def test_inputs_outside_the_case_get_the_reference_answer(tmp_path, name):
    queries = _good()
    HANDED_BACK[name](queries)
    g, p = _write(tmp_path, *files_from_case(queries))
    assert _pure(g, p) is None
    _same_answer(g, p)


@pytest.mark.parametrize(("gt_frames", "pred_frames"), [
    (range(0, 6), range(3, 9)), (range(3, 9), range(0, 5)),  # GT first / prediction first
    (range(0, 4), range(6, 9)), (range(5, 7), range(0, 9)),  # no common frame / GT inside the prediction
])
def test_every_box_out_of_frame_order_is_handed_back(gt_frames, pred_frames):
    """GT / predicted boxes before, on and after the common frames: a box on another frame than its
    position says (swapped with its neighbour, or a repeated frame) makes track_ious give None."""
    def tracks(gf, pf):
        return ([vq2d_decode.GBox(f, 1.0, 2.0, 10.0, 10.0) for f in gf],
                [vq2d_decode.PBox(f, 3.0, 2.0, 13.0, 12.0) for f in pf])
    gt, pred = tracks(gt_frames, pred_frames)
    assert vq2d_pure.track_ious(gt, pred) is not None
    for frames, which in ((list(gt_frames), 0), (list(pred_frames), 1)):
        for k in range(len(frames)):
            for changed in (frames[:k] + [frames[k] + 1] + frames[k + 1:],  # repeated or skipped frame
                            frames[:k] + frames[k + 1:k + 2] + [frames[k]] + frames[k + 2:]):  # swapped
                if changed == frames:
                    continue
                g, p = tracks(changed, pred_frames) if which == 0 else tracks(gt_frames, changed)
                assert vq2d_pure.track_ious(g, p) is None, (which, changed)


def test_large_integer_coordinates_convert_as_numpy_converts_them(tmp_path):
    """JSON integers beyond 2**53 (and 2**64) decode to the double numpy makes of the Python int."""
    big = 2**53 + 1  # doubles 2 apart here, 4096 apart at 2**64, 16384 at 1e20
    q = [
        ([(f, big + 3 * f, 7, 5, 9) for f in range(4)],
         [(f, big + 1, 7, big + 6 + 4 * f, 16) for f in range(1, 5)], 1),
        ([(f, 10**20 + 1, 2**64 + 7, 50001, 10**4) for f in range(3)],
         [(f, 10**20 + 9999 * f, 2**64 + 3, 10**20 + 60001, 2**64 + 9000) for f in range(3)], 1),
    ]
    gt, pred = files_from_case(q)
    g, p = _write(tmp_path, gt, pred)
    got = _pure(g, p)
    assert got is not None
    ref = evaluate_vq2d(gt, pred)
    assert_same_metrics(got, ref.metrics)
    assert_same_ious(g, p, ref)


def test_files_api_takes_the_pure_path_only_for_metrics(tmp_path):
    g, p = _write(tmp_path, *files_from_case(_good(30)))
    full = evaluate_vq2d_files(g, p, show=False)
    quick = evaluate_vq2d_files(g, p, show=False, light=True, metrics_only=True)
    assert isinstance(quick, vq2d_pure.MetricsReport) and quick.metrics == full.metrics
    csv_out = tmp_path / "pq.csv"
    rows = evaluate_vq2d_files(g, p, show=False, light=True, metrics_only=True, per_query=csv_out)
    assert rows.per_query is not None and csv_out.read_text().count("\n") == 31  # header + 30 queries
    boot = evaluate_vq2d_files(g, p, show=False, light=True, metrics_only=True, bootstrap=20)
    assert boot.bootstrap == evaluate_vq2d_files(g, p, show=False, bootstrap=20).bootstrap


def _same_answer(g: Path, p: Path) -> None:
    """The metrics-only file API gives the reference's metrics, or its error message."""
    try:
        ref = evaluate_vq2d_files(g, p, show=False)
    except InputError as exc:
        with pytest.raises(InputError) as got:
            evaluate_vq2d_files(g, p, show=False, light=True, metrics_only=True)
        assert got.value.render() == exc.render()
        return
    light = evaluate_vq2d_files(g, p, show=False, light=True, metrics_only=True)
    assert_same_metrics(light.metrics, ref.metrics)
    assert light.warnings == ref.warnings


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                  HealthCheck.function_scoped_fixture])
@given(vq2d_case())
def test_reference_generator_files_get_the_reference_answer(tmp_path, queries):
    """The reference tests' generator (repeated frames, shuffled boxes): whichever path takes a file."""
    _same_answer(*_write(tmp_path, *files_from_case(queries)))


def test_seeded_files_with_repeats_and_shuffles_get_the_reference_answer(tmp_path):
    taken = 0
    for seed in range(40):
        rng = np.random.default_rng(seed)
        queries = _rng_case(rng, int(rng.integers(1, 30)), [0.0, 1.0])
        for i, (g, p, s) in enumerate(queries):
            if len(g) > 2 and rng.random() < 0.15:
                g = [g[1], g[0], *g[2:]]
            if len(p) > 2 and rng.random() < 0.15:
                p = [p[0], (p[0][0], *p[1][1:]), *p[2:]]
            queries[i] = (g, p, s)
        g, p = _write(tmp_path, *files_from_case(queries))
        taken += _pure(g, p) is not None
        _same_answer(g, p)
    assert 0 < taken < 40  # both paths ran


def test_the_cli_scores_without_numpy(tmp_path):
    """The point of the path: `eagle evaluate vq2d` (with --json too) never imports numpy."""
    g, p = _write(tmp_path, *files_from_case(_good(20)))
    out = tmp_path / "m.json"
    code = (
        "import sys; from eagle_cli.cli.main import run_cli; "
        f"rc = run_cli(['evaluate', 'vq2d', '--gt', {str(g)!r}, '--pred', {str(p)!r}, "
        f"'--json', {str(out)!r}]); "
        "print('NUMPY', 'numpy' in sys.modules); sys.exit(rc)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO)
    assert done.returncode == 0, done.stderr
    assert "NUMPY False" in done.stdout
    ref = evaluate_vq2d(*(json.loads(f.read_text()) for f in (g, p))).metrics
    assert json.loads(out.read_text()) == ref
    assert all(math.isfinite(v) for v in ref.values())
