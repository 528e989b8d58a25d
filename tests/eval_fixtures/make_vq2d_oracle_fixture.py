"""Generate tests/eval_fixtures/vq2d_oracle_numpy1235.json: VQ2D metrics computed under numpy 1.23.5.

Run with a THROWAWAY interpreter that has numpy 1.23.5 (never a project dependency):
    python3 -m venv /tmp/np123 && /tmp/np123/bin/pip install numpy==1.23.5
    /tmp/np123/bin/python tests/eval_fixtures/make_vq2d_oracle_fixture.py
Random VQ2D cases (tied scores like the official baselines, duplicate frames, inverted boxes, empty
predictions, int and float coordinates) are scored by the literal transcription in
tests/eval_fixtures/vq2d_reference.py with numpy 1.23.5's own `np.argsort` (the official tie order) and
`np.sum`. The test replays the cases through `eval.vq2d.evaluate_vq2d`, which must return the
same metrics to the last bit.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
assert np.__version__ == "1.23.5", np.__version__

from vq2d_reference import reference_from_case  # noqa: E402


def make_case(rng: np.random.Generator, n: int, scores: str) -> list:
    queries = []
    for _ in range(n):
        gs, gl = int(rng.integers(0, 60)), int(rng.integers(1, 14))
        gframes = list(range(gs, gs + gl))
        if gl > 3 and rng.random() < 0.1:
            gframes[2] = gframes[1]
        g = []
        for f in gframes:
            x, y = round(float(rng.uniform(0, 900)), 2), round(float(rng.uniform(0, 500)), 2)
            g.append([f, x, y, round(float(rng.uniform(5, 200)), 2), int(rng.integers(5, 200))])
        if rng.random() < 0.2:
            g = [g[i] for i in rng.permutation(len(g))]
        pl = int(rng.integers(0, 16)) if rng.random() > 0.05 else 0
        ps = max(0, gs + int(rng.integers(-6, 6)))
        x0, y0 = int(g[0][1]) + int(rng.integers(-30, 30)), int(g[0][2]) + int(rng.integers(-30, 30))
        p = []
        for f in range(ps, ps + pl):
            w = int(rng.integers(-20, 200)) if rng.random() < 0.05 else int(rng.integers(5, 200))
            p.append([f, x0, y0, x0 + w, y0 + int(rng.integers(5, 200))])
        if pl > 3 and rng.random() < 0.1:
            p[2][0] = p[1][0]
        if scores == "all_one":
            s = 1.0
        elif scores == "binary":
            s = float(rng.integers(0, 2))
        elif scores == "rounded":
            s = round(float(rng.random()), 1)
        else:
            s = float(rng.random())
        queries.append([g, p, s])
    return queries


def main() -> None:
    rng = np.random.default_rng(20261213)
    out = []
    for n, scores in [
        (12, "all_one"),
        (40, "all_one"),
        (150, "all_one"),
        (120, "binary"),
        (200, "rounded"),
        (80, "distinct"),
    ]:
        for _ in range(20):  # skip the rare case that the official code would abort on (0/0)
            case = make_case(rng, n, scores)
            try:
                metrics = {
                    k: (float(v) if k != "num_queries" else int(v))
                    for k, v in reference_from_case(case).items()
                }
            except ZeroDivisionError:
                continue
            out.append({"name": f"{scores}_{n}", "queries": case, "metrics": metrics})
            break
    meta = {
        "generator": "tests/eval_fixtures/make_vq2d_oracle_fixture.py",
        "numpy": np.__version__,
        "note": "queries: [GT boxes [f, x, y, w, h], predicted boxes [f, x1, y1, x2, y2], score]",
    }
    path = HERE / "vq2d_oracle_numpy1235.json"
    path.write_text(json.dumps({"meta": meta, "cases": out}, separators=(",", ":")) + "\n")
    print(f"wrote {path} ({len(out)} cases)")


if __name__ == "__main__":
    main()
