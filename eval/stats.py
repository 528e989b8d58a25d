"""Paired comparison of two VQ2D prediction files on the same queries (`eagle compare`, `eagle report`).

Both reports must come from the same GT, so query i is the same query set in both. For every metric:
- the difference B - A of the exact metric, with a paired bootstrap 95% interval (one draw of queries
  with replacement scores both A and B, as in eval.bootstrap);
- a two-sided exact sign test and a Wilcoxon signed-rank test over queries, on the per-query quantity
  that drives the metric: tIoU (tAP), tIoU >= 0.25 (tAP_25), stIoU (stAP), stIoU >= 0.25 (stAP_25),
  stIoU >= 0.05 (success) and the number of recovered GT frames (recovery: the GT frame count is the
  same in A and B, so this is the query's whole contribution to the micro-averaged recovery).
AP itself has no per-query term (the ranking is global), hence the per-query proxies for the tests.
"""

from __future__ import annotations

from math import comb
from typing import Any

import numpy as np

from eagle_cli.errors import InputError
from eval.bootstrap import VQ2D_BOOT_KEYS, VQ2DResampler, percentile_interval

CHANGE_KEYS = ("stiou", "tiou")  # "changed most" ranks queries by the stIoU difference, then tIoU


def sign_test(diff: np.ndarray) -> dict[str, Any]:
    """(n,) paired differences -> {"better": #>0, "worse": #<0, "tied": #==0, "p": two-sided exact p}.

    Ties are dropped; p = min(1, 2 * P(X <= min(better, worse))) for X ~ Binomial(better + worse, 1/2),
    computed exactly with integers (p = 1 when every pair ties)."""
    d = np.asarray(diff, dtype=np.float64)
    pos, neg = int((d > 0).sum()), int((d < 0).sum())
    m, k = pos + neg, min(pos, neg)
    tail = sum(comb(m, i) for i in range(k + 1))
    p = 1.0 if m == 0 else min(1.0, 2 * tail / 2**m)
    return {"better": pos, "worse": neg, "tied": int(d.size - m), "p": p}


def wilcoxon_p(diff: np.ndarray) -> float:
    """Two-sided Wilcoxon signed-rank p of (n,) paired differences (zeros dropped; scipy's exact
    distribution for small samples without ties, the normal approximation otherwise); 1.0 when every
    difference is zero."""
    from scipy.stats import wilcoxon

    d = np.asarray(diff, dtype=np.float64)
    d = d[d != 0]
    if d.size == 0:
        return 1.0
    return float(wilcoxon(d, zero_method="wilcox", alternative="two-sided").pvalue)


def per_query_quantities(pq: Any) -> dict[str, np.ndarray]:
    """VQ2DPerQuery -> {metric: (n,) float64 per-query quantity the tests compare} (see module doc)."""
    t, st = pq.iou.tiou.astype(np.float64), pq.iou.stiou.astype(np.float64)
    return {
        "tAP": t,
        "tAP_25": (t >= 0.25).astype(np.float64),
        "stAP": st,
        "stAP_25": (st >= 0.25).astype(np.float64),
        "recovery": pq.iou.recovered.astype(np.float64),
        "success": (st >= 0.05).astype(np.float64),
    }


def query_keys(pq: Any) -> list[tuple[str | None, int, str]]:
    return [(q.clip_uid, q.annotation_index, q.qset_id) for q in pq.queries]


def check_same_queries(a: Any, b: Any, a_name: str, b_name: str) -> None:
    """InputError unless the two reports scored the same query sets in the same order."""
    ka, kb = query_keys(a.per_query), query_keys(b.per_query)
    if ka == kb:
        return
    first = next((i for i, (x, y) in enumerate(zip(ka, kb, strict=False)) if x != y), min(len(ka), len(kb)))
    raise InputError(
        f"{b_name}: expected the same {len(ka)} scored query sets as {a_name}, found {len(kb)}"
        f" (first difference at query {first}); score both against the same GT"
    )


def paired_bootstrap(a: Any, b: Any, n_boot: int, seed: int = 0) -> dict[str, list[float]]:
    """VQ2DReports a, b on the same queries -> {metric: [lo, hi]} 95% interval of metric(b) - metric(a),
    each replicate scoring both on one draw of queries."""
    ra, rb = VQ2DResampler(a.per_query), VQ2DResampler(b.per_query)
    rng = np.random.default_rng(seed)
    out = {k: np.empty(n_boot) for k in VQ2D_BOOT_KEYS}
    for i in range(n_boot):
        draw = rng.integers(0, ra.n, ra.n)
        ma, mb = ra.metrics(draw), rb.metrics(draw)
        for k in VQ2D_BOOT_KEYS:
            out[k][i] = mb[k] - ma[k]
    return {k: percentile_interval(v) for k, v in out.items()}


def compare_vq2d(
    a: Any,
    b: Any,
    *,
    n_boot: int = 1000,
    seed: int = 0,
    top: int = 5,
    a_name: str = "A",
    b_name: str = "B",
) -> dict[str, Any]:
    """Paired comparison of VQ2DReports a and b (same GT) -> JSON-ready dict:
    {"a", "b", "num_queries", "bootstrap": {"n", "seed"}, "metrics": {metric: {"a", "b", "diff",
    "ci95", "sign_test": {...}, "wilcoxon_p"}}, "improved": [...], "worsened": [...]} where improved /
    worsened list the `top` queries whose stIoU (then tIoU) rose / fell most from a to b."""
    check_same_queries(a, b, a_name, b_name)
    qa, qb = per_query_quantities(a.per_query), per_query_quantities(b.per_query)
    ci = paired_bootstrap(a, b, n_boot, seed) if n_boot > 0 else {}
    metrics: dict[str, Any] = {}
    for k in VQ2D_BOOT_KEYS:
        d = qb[k] - qa[k]
        metrics[k] = {
            "a": a.metrics[k],
            "b": b.metrics[k],
            "diff": b.metrics[k] - a.metrics[k],
            "ci95": ci.get(k),
            "sign_test": sign_test(d),
            "wilcoxon_p": wilcoxon_p(d),
        }
    improved, worsened = changed_queries(a, b, top)
    return {
        "a": a_name,
        "b": b_name,
        "num_queries": len(a.per_query.queries),
        "bootstrap": {"n": n_boot, "seed": seed},
        "metrics": metrics,
        "improved": improved,
        "worsened": worsened,
    }


def changed_queries(a: Any, b: Any, top: int) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The `top` queries with the largest rise and the largest fall of (stIoU, then tIoU) from a to b;
    queries with no change are in neither list."""
    pa, pb = a.per_query, b.per_query
    d_st = pb.iou.stiou - pa.iou.stiou
    d_t = pb.iou.tiou - pa.iou.tiou
    order = np.lexsort((d_t, d_st))  # ascending by stIoU change, tIoU change breaks ties
    changed = (d_st != 0) | (d_t != 0)

    def row(i: int) -> dict[str, Any]:
        q = pa.queries[i]
        return {
            "query_index": int(i),
            "clip_uid": q.clip_uid,
            "annotation_index": q.annotation_index,
            "qset_id": q.qset_id,
            "stiou_a": float(pa.iou.stiou[i]),
            "stiou_b": float(pb.iou.stiou[i]),
            "tiou_a": float(pa.iou.tiou[i]),
            "tiou_b": float(pb.iou.tiou[i]),
            "rank_a": int(pa.rank[i]),
            "rank_b": int(pb.rank[i]),
        }

    up = [row(int(i)) for i in order[::-1] if changed[i] and (d_st[i] > 0 or (d_st[i] == 0 and d_t[i] > 0))]
    down = [row(int(i)) for i in order if changed[i] and (d_st[i] < 0 or (d_st[i] == 0 and d_t[i] < 0))]
    return up[:top], down[:top]
