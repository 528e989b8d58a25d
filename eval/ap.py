"""ActivityNet/VOC average precision as the official VQ2D scorer computes it (reference 2.5).

Each query has exactly one GT instance and (challenge format) one prediction, so with global ranking
the greedy matching reduces to: the prediction at rank r is a TP at threshold t iff its IoU >= t
(the GT of its query cannot have been taken by an earlier prediction).
"""

from __future__ import annotations

import numpy as np

from eval import constants
from eval.pairwise_sum import mean_of_four, pairwise_sum

AP_THRESHOLDS = np.array(constants.AP_THRESHOLDS)


def interpolated_prec_rec(prec: np.ndarray, rec: np.ndarray, summer=pairwise_sum) -> float:
    """VOC 2011 interpolated AP of (N,) precision / recall curves; the area sum in numpy pairwise order."""
    mprec = np.concatenate(([0.0], prec, [0.0]))
    mrec = np.concatenate(([0.0], rec, [1.0]))
    mprec = np.maximum.accumulate(mprec[::-1])[::-1]  # mprec[i] = max(mprec[i], mprec[i + 1]), backwards
    idx = np.nonzero(mrec[1:] != mrec[:-1])[0] + 1
    return float(summer((mrec[idx] - mrec[idx - 1]) * mprec[idx]))


def average_precision(
    iou_ranked: np.ndarray, npos: int, thresholds: np.ndarray = AP_THRESHOLDS, summer=pairwise_sum
) -> np.ndarray:
    """(N,) IoU of the predictions in rank order (best first), npos GT instances -> (T,) AP per threshold."""
    iou_ranked = np.asarray(iou_ranked, dtype=np.float64)
    out = np.zeros(thresholds.shape[0], dtype=np.float64)
    if iou_ranked.shape[0] == 0:
        return out
    tp = (iou_ranked[None, :] >= thresholds[:, None]).astype(np.float64)
    fp = 1.0 - tp
    tp_c = np.cumsum(tp, axis=1)
    fp_c = np.cumsum(fp, axis=1)
    rec = tp_c / float(npos)
    prec = tp_c / (tp_c + fp_c)
    for t in range(thresholds.shape[0]):
        out[t] = interpolated_prec_rec(prec[t], rec[t], summer)
    return out


def ap_summary(ap: np.ndarray) -> tuple[float, float]:
    """(T,) APs -> (mean over thresholds as `ap.mean()`, AP at the first threshold 0.25)."""
    return mean_of_four(ap), float(ap[0])
