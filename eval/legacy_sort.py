"""The tie order of the official scorer: numpy <= 1.23 `argsort()` (default kind) for float64.

The official Ego4D scorer ranks predictions with `scores.argsort()[::-1]` and only runs on numpy < 1.24,
whose default argsort is the introsort `aquicksort` (median-of-three quicksort, heapsort below a depth
budget, insertion sort for partitions of at most 16 elements). Newer numpy dispatches to SIMD kernels
that order equal scores differently, so the legacy permutation is computed here from the algorithm
(evaluation reference, appendix A.1), not by `np.argsort`.

Comparisons only depend on the order of the values, so the values are first replaced by dense integer
ranks (NaN = one rank above every number, NaNs equal to each other, as numpy's `less` treats them);
the sort then runs on Python ints, which keeps the pure-Python loop fast. The loops live in eval.introsort
(no numpy), which the numpy-free scorer eval.vq2d_pure calls directly.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from eval.introsort import argheapsort_range, argquicksort_ranks, legacy_ascending


def _dense_ranks(values: np.ndarray) -> list[int]:
    """(n,) float/int -> list of n ints with the same `less` outcomes (NaN sorts last, NaNs tie)."""
    v = np.asarray(values)
    if v.dtype.kind == "f":
        nan = np.isnan(v)
        if nan.any():
            finite = v[~nan]
            uniq, inv = np.unique(finite, return_inverse=True)
            ranks = np.full(v.shape[0], uniq.shape[0], dtype=np.int64)
            ranks[~nan] = inv
            return ranks.tolist()
    _, inv = np.unique(v, return_inverse=True)
    return inv.reshape(-1).tolist()


def legacy_argsort(values: Sequence[float] | np.ndarray) -> np.ndarray:
    """(n,) numbers -> (n,) int64 permutation equal to numpy<=1.23 `np.argsort(values)` (kind quicksort).

    Distinct values have a unique ascending order, so they take numpy's fast path; ties run the
    legacy introsort.
    """
    v = np.asarray(values)
    if v.ndim != 1:
        raise ValueError("legacy_argsort expects a 1-D array")
    n = v.shape[0]
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    if v.dtype.kind == "f" and np.isnan(v).any():
        return np.asarray(argquicksort_ranks(_dense_ranks(v), n), dtype=np.int64)
    return np.asarray(legacy_ascending(v.tolist()), dtype=np.int64)  # the numpy-free scorer's code


def legacy_heapsort(values: Sequence[float] | np.ndarray) -> np.ndarray:
    """numpy's `aheapsort_` permutation (= `np.argsort(values, kind="heapsort")`); exposed for tests."""
    ranks = _dense_ranks(np.asarray(values))
    a = list(range(len(ranks)))
    if len(a) > 1:
        argheapsort_range(ranks, a, 0, len(a))
    return np.asarray(a, dtype=np.int64)


def descending_order(scores: np.ndarray, ties: str = "legacy") -> np.ndarray:
    """Rank order of the official scorer: `argsort(scores)[::-1]` (legacy) or, with `ties="stable"`,
    descending score with equal scores in input order (independent of any numpy build)."""
    s = np.asarray(scores)
    if ties == "legacy":
        return legacy_argsort(s)[::-1].copy()
    if ties == "stable":
        key = -s.astype(np.float64)
        return np.argsort(key, kind="stable").astype(np.int64)
    raise ValueError(f"unknown ties mode {ties!r}")
