"""The calibration of per-frame presence: a query's own score curve -> P(present) (`postprocess.rule =
presence`), fitted on development sets with per-frame truth (`make calibrate-presence`).

Per query, `postprocess.curve_units` puts each frame's median-filtered score on the query's
own scale, u = (s - t) / (m_hi - m_lo) from the two-class split of its curve, and maps it through
sigmoid(slope x u + offset). `fit_presence_calibration` fits slope and offset by maximum likelihood
(logistic regression on u, Newton's method) over the searched frames of the dev queries, labelled by
frame truth (present = any occurrence of the target, data_schemas/frame_truth.py).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from eagle_cli.config import PostprocessConfig
from eagle_cli.vq2d.postprocess import curve_units, median_smooth
from eagle_cli.vq2d.queries import QuerySpec, crop_frame_of


def presence_units(record: Mapping[str, Any], spec: QuerySpec, curve: str, cfg: PostprocessConfig) -> tuple[
    np.ndarray, np.ndarray
]:
    """One query's record -> (searched frame numbers (n,), u (n,)): its `curve` (a record key, e.g.
    "presence" or "scores") median-filtered over the frames before the query frame, on the query's scale."""
    frames = np.asarray(record["frames"], dtype=np.int64)
    n = int(np.searchsorted(frames, spec.query_frame, side="left"))
    values = np.asarray([0.0 if v is None else float(v) for v in record[curve]], dtype=np.float64)[:n]
    s = median_smooth(values, cfg.median_window, cfg.median_edge)
    if n == 0:
        return frames[:0], s
    u, _ = curve_units(s, frames[:n], cfg, crop_frame_of(spec))
    return frames[:n], u


def fit_presence_calibration(u: np.ndarray, y: np.ndarray, iterations: int = 50) -> tuple[float, float]:
    """(m,) units and (m,) 0/1 labels -> (slope, offset) of P(y=1) = sigmoid(slope u + offset), the
    maximum-likelihood fit (Newton's method, stopped when a step changes both by < 1e-10)."""
    u = np.asarray(u, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if u.shape != y.shape or u.size == 0:
        raise ValueError("u and y must be non-empty and of one shape")
    if y.min() == y.max():
        raise ValueError("the labels need both classes to fit a calibration")
    w = np.zeros(2)
    X = np.stack([u, np.ones_like(u)], axis=1)
    for _ in range(iterations):
        p = 1.0 / (1.0 + np.exp(-(X @ w)))
        grad = X.T @ (p - y)
        hess = X.T @ (X * (p * (1 - p))[:, None]) + 1e-9 * np.eye(2)
        step = np.linalg.solve(hess, grad)
        w -= step
        if np.all(np.abs(step) < 1e-10):
            break
    return float(w[0]), float(w[1])


def log_loss(u: np.ndarray, y: np.ndarray, slope: float, offset: float) -> float:
    """Mean negative log-likelihood of the labels under sigmoid(slope u + offset)."""
    z = slope * np.asarray(u, dtype=np.float64) + offset
    y = np.asarray(y, dtype=np.float64)
    return float(np.mean(np.logaddexp(0.0, z) - y * z))
