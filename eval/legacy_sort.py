"""The tie order of the official scorer: numpy <= 1.23 `argsort()` (default kind) for float64.

The official Ego4D scorer ranks predictions with `scores.argsort()[::-1]` and only runs on numpy < 1.24,
whose default argsort is the introsort `aquicksort` (median-of-three quicksort, heapsort below a depth
budget, insertion sort for partitions of at most 16 elements). Newer numpy dispatches to SIMD kernels
that order equal scores differently, so the legacy permutation is computed here from the algorithm
(evaluation reference, appendix A.1), not by `np.argsort`.

Comparisons only depend on the order of the values, so the values are first replaced by dense integer
ranks (NaN = one rank above every number, NaNs equal to each other, as numpy's `less` treats them);
the sort then runs on Python ints, which keeps the pure-Python loop fast.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

SMALL_QUICKSORT = 15  # numpy: partitions with pr - pl > 15 (more than 16 elements) are partitioned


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


def _sift_down(v: list[int], a: list[int], off: int, i: int, n: int) -> None:
    """Sift the 1-based heap element i down within a heap of n elements (a[off + k] is element k)."""
    tmp = a[off + i]
    vt = v[tmp]
    j = i << 1
    while j <= n:
        if j < n and v[a[off + j]] < v[a[off + j + 1]]:
            j += 1
        if vt < v[a[off + j]]:
            a[off + i] = a[off + j]
            i = j
            j += j
        else:
            break
    a[off + i] = tmp


def _aheapsort(v: list[int], a: list[int], lo: int, n: int) -> None:
    """numpy's `aheapsort_` on tosort[lo:lo+n] in place (1-based sift-down on the index array)."""
    off = lo - 1  # a[lo - 1 + k] is the 1-based element k of the heap
    for l in range(n >> 1, 0, -1):
        _sift_down(v, a, off, l, n)
    while n > 1:
        a[off + 1], a[off + n] = a[off + n], a[off + 1]
        n -= 1
        _sift_down(v, a, off, 1, n)


def _aquicksort(v: list[int], n: int) -> list[int]:
    """numpy 1.23 `aquicksort_` on ranks `v` -> permutation (list of n ints), ascending."""
    a = list(range(n))
    if n < 2:
        return a
    pl = 0
    pr = n - 1
    stack: list[tuple[int, int, int]] = []
    cdepth = (n.bit_length() - 1) * 2  # npy_get_msb(n) * 2
    while True:
        if cdepth < 0:
            _aheapsort(v, a, pl, pr - pl + 1)
        else:
            while pr - pl > SMALL_QUICKSORT:
                pm = pl + ((pr - pl) >> 1)
                if v[a[pm]] < v[a[pl]]:
                    a[pm], a[pl] = a[pl], a[pm]
                if v[a[pr]] < v[a[pm]]:
                    a[pr], a[pm] = a[pm], a[pr]
                if v[a[pm]] < v[a[pl]]:
                    a[pm], a[pl] = a[pl], a[pm]
                vp = v[a[pm]]
                pi = pl
                pj = pr - 1
                a[pm], a[pj] = a[pj], a[pm]
                while True:
                    pi += 1
                    while v[a[pi]] < vp:
                        pi += 1
                    pj -= 1
                    while vp < v[a[pj]]:
                        pj -= 1
                    if pi >= pj:
                        break
                    a[pi], a[pj] = a[pj], a[pi]
                pk = pr - 1
                a[pi], a[pk] = a[pk], a[pi]
                cdepth -= 1
                # push the larger partition, continue with the smaller one
                if pi - pl < pr - pi:
                    stack.append((pi + 1, pr, cdepth))
                    pr = pi - 1
                else:
                    stack.append((pl, pi - 1, cdepth))
                    pl = pi + 1
            # insertion sort (stable) of [pl, pr]
            for pi in range(pl + 1, pr + 1):
                vi = a[pi]
                vp = v[vi]
                pj = pi
                while pj > pl and vp < v[a[pj - 1]]:
                    a[pj] = a[pj - 1]
                    pj -= 1
                a[pj] = vi
        if not stack:
            break
        pl, pr, cdepth = stack.pop()
    return a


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
        ranks = _dense_ranks(v)
    else:
        uniq, inv = np.unique(v, return_inverse=True)
        if uniq.shape[0] == n:
            return np.argsort(v, kind="stable").astype(np.int64)
        ranks = inv.reshape(-1).tolist()
    return np.asarray(_aquicksort(ranks, n), dtype=np.int64)


def legacy_heapsort(values: Sequence[float] | np.ndarray) -> np.ndarray:
    """numpy's `aheapsort_` permutation (= `np.argsort(values, kind="heapsort")`); exposed for tests."""
    ranks = _dense_ranks(np.asarray(values))
    a = list(range(len(ranks)))
    if len(a) > 1:
        _aheapsort(ranks, a, 0, len(a))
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
