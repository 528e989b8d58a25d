"""Generate tests/eval_fixtures/legacy_argsort_numpy1235.json: reference permutations of numpy 1.23.5.

Run with a THROWAWAY interpreter that has numpy 1.23.5 (never a project dependency):
    python3 -m venv /tmp/np123 && /tmp/np123/bin/pip install numpy==1.23.5
    /tmp/np123/bin/python tests/eval_fixtures/make_legacy_argsort_fixture.py
It records `np.argsort(v)` (default kind = legacy introsort) and `np.argsort(v, kind="heapsort")` for
arrays with many ties. One array is built by McIlroy's quicksort adversary ("A killer adversary for
quicksort", 1999) against eval/legacy_sort.py so that the introsort depth budget runs out and the
heapsort fallback is exercised; the recorded permutation still comes from numpy 1.23.5.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
assert np.__version__ == "1.23.5", np.__version__

from eval import legacy_sort  # noqa: E402  (pure Python; works on numpy 1.23)


def adversary(n: int) -> list[int]:
    gas = n
    val = [gas] * n
    state = {"nsolid": 0, "candidate": -1}

    def freeze(i: int) -> None:
        val[i] = state["nsolid"]
        state["nsolid"] += 1

    class Item:
        __slots__ = ("i",)

        def __init__(self, i: int) -> None:
            self.i = i

        def __lt__(self, other: Item) -> bool:
            x, y = self.i, other.i
            if val[x] == gas and val[y] == gas:
                freeze(x if x == state["candidate"] else y)
            if val[x] == gas:
                state["candidate"] = x
            elif val[y] == gas:
                state["candidate"] = y
            return val[x] < val[y]

    items = [Item(i) for i in range(n)]
    legacy_sort.argquicksort_ranks(items, n)
    return [v if v != gas else n for v in val]


def main() -> None:
    rng = np.random.default_rng(20261213)
    cases: list[dict] = []

    def add(name: str, v: np.ndarray) -> None:
        cases.append(
            {
                "name": name,
                "dtype": str(v.dtype),
                "values": [None if (isinstance(x, float) and x != x) else x for x in v.tolist()],
                "argsort": np.argsort(v).tolist(),
                "heapsort": np.argsort(v, kind="heapsort").tolist(),
            }
        )

    for n in [0, 1, 2, 3, 5, 15, 16, 17, 18, 31, 33, 64, 100, 257, 1000, 4700]:
        add(f"all_equal_{n}", np.ones(n))
    for n in [17, 20, 40, 100, 300, 1000]:
        for k in [2, 3, 10]:
            add(f"alphabet{k}_{n}", rng.integers(0, k, n).astype(np.float64))
    add("alphabet2_4700", rng.integers(0, 2, 4700).astype(np.float64))
    for n in [50, 500]:
        add(f"int_alphabet4_{n}", rng.integers(0, 4, n).astype(np.int64))
        add(f"sorted_ties_{n}", np.sort(rng.integers(0, 5, n)).astype(np.float64))
        add(f"reversed_ties_{n}", np.sort(rng.integers(0, 5, n))[::-1].astype(np.float64))
        v = rng.integers(0, 3, n).astype(np.float64)
        v[rng.random(n) < 0.1] = np.nan
        add(f"nan_ties_{n}", v)
        add(f"rounded_scores_{n}", np.round(rng.random(n), 1))
    for n in [200, 2000]:
        v = np.asarray(adversary(n), dtype=np.float64)
        add(f"mcilroy_adversary_{n}", v)
    out = Path(__file__).with_name("legacy_argsort_numpy1235.json")
    meta = {
        "generator": "tests/eval_fixtures/make_legacy_argsort_fixture.py",
        "numpy": np.__version__,
        "note": "argsort = np.argsort(values) on numpy 1.23.5 (legacy introsort); null = NaN",
    }
    out.write_text(json.dumps({"meta": meta, "cases": cases}, separators=(",", ":")) + "\n")
    print(f"wrote {out} ({len(cases)} cases)")


if __name__ == "__main__":
    main()
