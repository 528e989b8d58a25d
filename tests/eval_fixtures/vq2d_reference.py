"""A literal, loop-by-loop transcription of the official VQ2D metric code as the evaluation reference
describes it (sections 2.2-2.7): BBox / ResponseTrack objects, ActivityNet matching with lock arrays,
the VOC interpolation loop and np.sum, take-max-score success and recovery.

Test oracle only (numpy is its sole dependency, so it also runs in the throwaway numpy 1.23.5 venv
that tests/eval_fixtures/make_vq2d_oracle_fixture.py uses). `argsort` is the ranking sort: np.argsort under
numpy 1.23 is the official order; under newer numpy pass eval.legacy_sort.legacy_argsort.
"""

from __future__ import annotations

import numpy as np


class BBox:
    def __init__(self, fno, x1, y1, x2, y2):
        self.fno, self.x1, self.y1, self.x2, self.y2 = fno, x1, y1, x2, y2

    def area(self):
        return (self.x2 - self.x1) * (self.y2 - self.y1)


class ResponseTrack:
    def __init__(self, bboxes, score=None):
        self.bboxes = sorted(bboxes, key=lambda b: b.fno)
        self.score = score
        if self.bboxes:
            self.t_start, self.t_end, self.length = self.bboxes[0].fno, self.bboxes[-1].fno, len(self.bboxes)
        else:
            self.t_start, self.t_end, self.length = 0, -1, 0
        if self.length != self.t_end - self.t_start + 1:
            raise ValueError("non-contiguous")

    def volume(self):
        v = 0.0
        for b in self.bboxes:
            v += b.area()
        return v


def ref_segment_iou(p, g):
    inter = max(min(p[1], g[1]) - max(p[0], g[0]) + 1, 0)
    union = (g[1] - g[0] + 1) + (p[1] - p[0] + 1) - inter
    return inter / union


def ref_spatial_intersection(b1, b2):
    w = max(min(b1.x2, b2.x2) - max(b1.x1, b2.x1), 0.0)
    h = max(min(b1.y2, b2.y2) - max(b1.y1, b2.y1), 0.0)
    return w * h


def ref_spatial_iou(b1, b2):
    inter = ref_spatial_intersection(b1, b2)
    return inter / (b1.area() + b2.area() - inter)


def ref_stiou(pred, gt):
    d = {b.fno: b for b in pred.bboxes}
    inter = 0.0
    for g in gt.bboxes:
        if g.fno in d:
            inter += ref_spatial_intersection(d[g.fno], g)
    return inter / (pred.volume() + gt.volume() - inter)


def ref_interpolated_prec_rec(prec, rec):
    mprec = np.hstack([[0], prec, [0]])
    mrec = np.hstack([[0], rec, [1]])
    for i in range(len(mprec) - 1)[::-1]:
        mprec[i] = max(mprec[i], mprec[i + 1])
    idx = np.where(mrec[1::] != mrec[0:-1])[0] + 1
    return np.sum((mrec[idx] - mrec[idx - 1]) * mprec[idx])


def ref_ap(preds, gts, iou_fn, argsort=np.argsort):
    """preds: list of (query, track); gts: list of tracks (one per query); ActivityNet loop."""
    thresholds = np.array([0.25, 0.5, 0.75, 0.95])
    npos = float(len(gts))
    scores = np.array([p[1].score for p in preds])
    order = argsort(scores)[::-1]
    lock = np.ones((len(thresholds), len(gts))) * -1
    tp = np.zeros((len(thresholds), len(preds)))
    fp = np.zeros((len(thresholds), len(preds)))
    for rank, pi in enumerate(order):
        qi, track = preds[pi]
        iou = np.array([iou_fn(track, gts[qi])])
        for t, thr in enumerate(thresholds):
            for j in iou.argsort()[::-1]:
                if iou[j] < thr:
                    fp[t, rank] = 1
                    break
                if lock[t, qi] >= 0:
                    continue
                tp[t, rank] = 1
                lock[t, qi] = rank
                break
            if not tp[t, rank] and not fp[t, rank]:
                fp[t, rank] = 1
    tp_c = np.cumsum(tp, axis=1)
    fp_c = np.cumsum(fp, axis=1)
    rec = tp_c / npos
    prec = tp_c / (tp_c + fp_c)
    ap = np.zeros(len(thresholds))
    for t in range(len(thresholds)):
        ap[t] = ref_interpolated_prec_rec(prec[t, :], rec[t, :])
    return ap


def reference_metrics(gt_tracks, pred_tracks, argsort=np.argsort):
    preds = list(enumerate(pred_tracks))
    t_ap = ref_ap(
        preds, gt_tracks, lambda p, g: ref_segment_iou([p.t_start, p.t_end], [g.t_start, g.t_end]), argsort
    )
    st_ap = ref_ap(preds, gt_tracks, ref_stiou, argsort)
    succ = [1 if ref_stiou(p, g) >= 0.05 else 0 for p, g in zip(pred_tracks, gt_tracks, strict=True)]
    acc = tot = 0
    for p, g in zip(pred_tracks, gt_tracks, strict=True):
        gt_dict = {b.fno: b for b in g.bboxes}
        ious = {b.fno: 0.0 for b in g.bboxes}
        for b in p.bboxes:
            if b.fno in gt_dict:
                ious[b.fno] = ref_spatial_iou(gt_dict[b.fno], b)
        acc += sum(1 for v in ious.values() if v >= 0.5)
        tot += g.length
    return {
        "tAP": t_ap.mean(),
        "tAP_25": t_ap[0],
        "stAP": st_ap.mean(),
        "stAP_25": st_ap[0],
        "recovery": 100.0 * acc / tot,
        "success": np.mean(succ) * 100,
        "num_queries": len(gt_tracks),
    }


def files_from_case(queries):
    """[(GT boxes (f, x, y, w, h), predicted boxes (f, x1, y1, x2, y2), score)] -> (GT, prediction) dicts,
    one video / clip / annotation / query set "1" per query."""
    videos, pvideos = [], []
    for i, (gboxes, pboxes, score) in enumerate(queries):
        rt = [{"frame_number": f, "x": x, "y": y, "width": w, "height": h} for f, x, y, w, h in gboxes]
        vc = {"frame_number": 99, "x": 1, "y": 1, "width": 5, "height": 5}
        qs = {"is_valid": True, "query_frame": 100, "visual_crop": vc, "response_track": rt}
        videos.append(
            {
                "video_uid": f"v{i}",
                "clips": [
                    {
                        "clip_uid": f"c{i}",
                        "annotations": [{"annotation_uid": f"a{i}", "query_sets": {"1": qs}}],
                    }
                ],
            }
        )
        bb = [{"fno": f, "x1": a, "y1": b, "x2": c, "y2": d} for f, a, b, c, d in pboxes]
        pvideos.append(
            {
                "video_uid": f"v{i}",
                "clips": [
                    {
                        "clip_uid": f"c{i}",
                        "predictions": [
                            {"annotation_uid": f"a{i}", "query_sets": {"1": {"bboxes": bb, "score": score}}}
                        ],
                    }
                ],
            }
        )
    gt = {"version": "1.0.5", "videos": videos}
    pred = {"version": "1.0.5", "challenge": "ego4d_vq2d_challenge", "results": {"videos": pvideos}}
    return gt, pred


def reference_from_case(queries, argsort=np.argsort):
    gts = [ResponseTrack([BBox(f, x, y, x + w, y + h) for f, x, y, w, h in g]) for g, _, _ in queries]
    preds = [ResponseTrack([BBox(*b) for b in p], score=s) for _, p, s in queries]
    return reference_metrics(gts, preds, argsort)
