"""numpy's pairwise summation of a contiguous float64 array (evaluation reference, appendix A.2).

The official AP is `np.sum(...)` of the precision-recall rectangle areas, which numpy adds pairwise
(8 accumulators over blocks of 8, leaves of at most 128 values, halves split at a multiple of 8), not
left to right. Written out here on Python floats, so the scorer does not depend on a numpy
implementation detail and the numpy-free scorer (eval.vq2d_pure) can use it; tests check it against
`np.sum` itself.
"""

from __future__ import annotations

from typing import Any

PW_BLOCKSIZE = 128


def _pairwise(a: list[float], lo: int, n: int) -> float:
    if n < 8:
        res = -0.0  # numpy starts a short sum from -0.0: a sum of no values or of -0.0s is -0.0
        for i in range(lo, lo + n):
            res += a[i]
        return res
    if n <= PW_BLOCKSIZE:
        r0, r1, r2, r3, r4, r5, r6, r7 = a[lo : lo + 8]
        stop = lo + n - (n % 8)
        for i in range(lo + 8, stop, 8):  # accumulator k adds the k-th value of every block of 8
            r0 += a[i]
            r1 += a[i + 1]
            r2 += a[i + 2]
            r3 += a[i + 3]
            r4 += a[i + 4]
            r5 += a[i + 5]
            r6 += a[i + 6]
            r7 += a[i + 7]
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        for k in range(stop, lo + n):
            res += a[k]
        return res
    n2 = n // 2
    n2 -= n2 % 8
    return _pairwise(a, lo, n2) + _pairwise(a, lo + n2, n - n2)


def pairwise_sum(values: Any) -> float:
    """Values (a list of Python floats, or anything numpy turns into float64) -> their sum in numpy's
    pairwise order (bit-identical to `np.sum` on the float64 array, but for the sign of a sum of zeros:
    -0.0 here, 0.0 from np.sum; the AP areas this adds are never -0.0, so their sums agree)."""
    if type(values) is not list:
        import numpy as np  # arrays only; the numpy-free scorer passes lists of floats

        values = np.ascontiguousarray(values, dtype=np.float64).reshape(-1).tolist()
    return _pairwise(values, 0, len(values))


def mean_of_four(values: Any) -> float:
    """`ap.mean()` of the 4 per-threshold APs: a left-to-right sum (n < 8) divided by 4."""
    if type(values) is not list:
        values = [float(v) for v in values]
    return pairwise_sum(values) / len(values)
