"""numpy's pairwise summation of a contiguous float64 array (evaluation reference, appendix A.2).

The official AP is `np.sum(...)` of the precision-recall rectangle areas, which numpy adds pairwise
(8 accumulators over blocks of 8, leaves of at most 128 values, halves split at a multiple of 8), not
left to right. Written out here so the scorer does not depend on a numpy implementation detail;
tests check it against `np.sum` itself.
"""

from __future__ import annotations

import numpy as np

PW_BLOCKSIZE = 128


def _pairwise(a: np.ndarray, lo: int, n: int) -> float:
    if n < 8:
        res = -0.0
        for i in range(lo, lo + n):
            res += float(a[i])
        return res
    if n <= PW_BLOCKSIZE:
        r = a[lo : lo + 8].copy()
        i = 8
        stop = n - (n % 8)
        while i < stop:
            r += a[lo + i : lo + i + 8]
            i += 8
        r0, r1, r2, r3, r4, r5, r6, r7 = (float(x) for x in r)
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        for k in range(lo + i, lo + n):
            res += float(a[k])
        return res
    n2 = n // 2
    n2 -= n2 % 8
    return _pairwise(a, lo, n2) + _pairwise(a, lo + n2, n - n2)


def pairwise_sum(values: np.ndarray) -> float:
    """(n,) float64 -> their sum in numpy's pairwise order (bit-identical to `np.sum` on float64)."""
    a = np.ascontiguousarray(values, dtype=np.float64).reshape(-1)
    return _pairwise(a, 0, a.shape[0])


def mean_of_four(values: np.ndarray) -> float:
    """`ap.mean()` of the 4 per-threshold APs: a left-to-right sum (n < 8) divided by 4."""
    a = np.asarray(values, dtype=np.float64)
    return pairwise_sum(a) / a.shape[0]
