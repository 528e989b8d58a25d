"""numpy 1.23's argsort introsort (`aquicksort_`, `aheapsort_`) on Python lists, without numpy.

eval.legacy_sort explains the algorithm and why the scorer needs it; this module holds the loops, so that
the numpy-free scorer (eval.vq2d_pure) ranks predictions exactly as eval.legacy_sort does.
"""

from __future__ import annotations

SMALL_QUICKSORT = 15  # numpy: partitions with pr - pl > 15 (more than 16 elements) are partitioned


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


def argheapsort_range(v: list[int], a: list[int], lo: int, n: int) -> None:
    """numpy's `aheapsort_` on tosort[lo:lo+n] in place (1-based sift-down on the index array)."""
    off = lo - 1  # a[lo - 1 + k] is the 1-based element k of the heap
    for l in range(n >> 1, 0, -1):
        _sift_down(v, a, off, l, n)
    while n > 1:
        a[off + 1], a[off + n] = a[off + n], a[off + 1]
        n -= 1
        _sift_down(v, a, off, 1, n)


def argquicksort_ranks(v: list[int], n: int) -> list[int]:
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
            argheapsort_range(v, a, pl, pr - pl + 1)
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


def legacy_ascending(values: list) -> list[int]:
    """Finite numbers (Python ints / floats, no NaN) -> numpy<=1.23 `np.argsort(values)` as a list.

    Comparisons only depend on the order of the values, so they are first replaced by dense integer
    ranks; distinct values have a unique ascending order (Python's sort gives it)."""
    n = len(values)
    uniq = set(values)  # 1 == 1.0 and 0.0 == -0.0, as numpy's `less` sees them
    if len(uniq) == n:
        return sorted(range(n), key=values.__getitem__)
    rank = {v: i for i, v in enumerate(sorted(uniq))}
    return argquicksort_ranks([rank[v] for v in values], n)
