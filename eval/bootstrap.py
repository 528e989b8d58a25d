"""Bootstrap 95% confidence intervals, resampling queries with replacement (the official scorer has none).

VQ2D: each replicate draws n queries with replacement; a query drawn k times counts k times (its GT
too, so npos = n). Ranking inside a replicate keeps the full-data global rank order (ties as the
main evaluation broke them), duplicates adjacent. Percentile intervals (2.5 %, 97.5 %).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from eval.ap import AP_THRESHOLDS, average_precision

CI_LEVEL = 0.95


def percentile_interval(samples: np.ndarray) -> list[float]:
    """(n,) bootstrap samples -> [lo, hi], the central CI_LEVEL percentile interval."""
    lo, hi = np.percentile(samples, [100 * (1 - CI_LEVEL) / 2, 100 * (1 + CI_LEVEL) / 2])
    return [float(lo), float(hi)]


VQ2D_BOOT_KEYS = ("tAP", "tAP_25", "stAP", "stAP_25", "recovery", "success")


class VQ2DResampler:
    """The per-query arrays one VQ2D bootstrap replicate needs, prepared once from a VQ2DPerQuery."""

    def __init__(self, pq: Any) -> None:
        self.n = len(pq.queries)
        self.rank = pq.rank
        order = np.argsort(pq.rank)  # queries in global rank order
        self.tiou_r, self.stiou_r = pq.iou.tiou[order], pq.iou.stiou[order]
        self.succ = (pq.iou.stiou >= 0.05).astype(np.float64)
        self.rec = pq.iou.recovered.astype(np.float64)
        self.tot = pq.iou.gt_frames.astype(np.float64)

    def metrics(self, draw: np.ndarray) -> dict[str, float]:
        """draw: (n,) query indices drawn with replacement -> the six metrics of that replicate."""
        n = self.n
        ranks = np.sort(self.rank[draw])  # positions in the global ranking, duplicates adjacent
        t_ap = average_precision(self.tiou_r[ranks], n, AP_THRESHOLDS, summer=np.sum)
        st_ap = average_precision(self.stiou_r[ranks], n, AP_THRESHOLDS, summer=np.sum)
        total = self.tot[draw].sum()
        return {
            "tAP": float(t_ap.mean()),
            "tAP_25": float(t_ap[0]),
            "stAP": float(st_ap.mean()),
            "stAP_25": float(st_ap[0]),
            "recovery": float(100.0 * self.rec[draw].sum() / total) if total else 0.0,
            "success": float(self.succ[draw].mean() * 100),
        }


def bootstrap_vq2d(report: Any, n_boot: int, seed: int = 0) -> dict[str, Any]:
    """report: VQ2DReport with per_query -> {"n": n_boot, "seed": seed, "ci95": {metric: [lo, hi]}}."""
    res = VQ2DResampler(report.per_query)
    rng = np.random.default_rng(seed)
    out = {k: np.empty(n_boot) for k in VQ2D_BOOT_KEYS}
    for b in range(n_boot):
        m = res.metrics(rng.integers(0, res.n, res.n))
        for k in VQ2D_BOOT_KEYS:
            out[k][b] = m[k]
    return {"n": n_boot, "seed": seed, "ci95": {k: percentile_interval(v) for k, v in out.items()}}


def bootstrap_vq3d(report: Any, n_boot: int, seed: int = 0) -> dict[str, Any]:
    """report: VQ3DReport -> {"n", "seed", "ci95": {L2, angle, success, success_star, qwp: [lo, hi]}}.
    NaN replicates (no predictions drawn, or a NaN angle) are dropped from the percentile."""
    rows = report.per_query
    n = len(rows)
    rng = np.random.default_rng(seed)
    world = np.array([r["has_pred_world"] for r in rows], dtype=bool)
    qf = np.array([r["has_pred_query_frame"] and r["has_pred_world"] for r in rows], dtype=bool)
    l2 = np.array([r["L2"] if r["L2"] != "" else np.nan for r in rows], dtype=np.float64)
    ang = np.array([r["angle"] if r["angle"] != "" else np.nan for r in rows], dtype=np.float64)
    ok = np.array([r["success"] == 1 for r in rows], dtype=bool)
    keys = ("L2", "angle", "success", "success_star", "qwp")
    out = {k: np.full(n_boot, np.nan) for k in keys}
    with np.errstate(invalid="ignore", divide="ignore"):
        for b in range(n_boot):
            d = rng.integers(0, n, n)
            w, f = world[d], qf[d]
            if w.any():
                out["L2"][b] = l2[d][w].mean()
                out["success_star"][b] = ok[d][w].sum() / w.sum() * 100
            if f.any():
                out["angle"][b] = ang[d][f].mean()
            out["success"][b] = (ok[d] & f).sum() / n * 100
            out["qwp"][b] = f.sum() / n * 100
    ci = {}
    for k, v in out.items():
        v = v[~np.isnan(v)]
        ci[k] = percentile_interval(v) if v.size else [float("nan"), float("nan")]
    return {"n": n_boot, "seed": seed, "ci95": ci}
