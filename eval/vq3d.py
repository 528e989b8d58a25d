"""VQ3D scores as the official `VQ3D/VQ3D/scripts/eval.py` computes them (evaluation reference 4.2).

evaluate_vq3d(results) -> VQ3DReport with metrics {L2, angle, success, success_star, qwp,
num_queries}: L2 in scan units (metres) against `gt_3d_vec_world_1`, angle in radians (official
`arccos` without clipping, NaN included), success / success_star / qwp in percent. The success test
is the current (post-819da1f) one: the mean of the two annotated centres rotated by Rz_90, radius
6 * (d_gt + exp(-mean diagonal)), strict `<`. Succ counts over *all* queries; Succ* over queries with
a world prediction.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from eagle_cli.errors import InputError, Problem

_THETA = -np.pi / 2
# rotation by -pi/2 about z, built with np.cos / np.sin like the official metric (cos term = 6.123e-17)
RZ_90 = np.array(
    [
        [np.cos(_THETA), -np.sin(_THETA), 0, 0],
        [np.sin(_THETA), np.cos(_THETA), 0, 0],
        [0, 0, 1, 0],
        [0, 0, 0, 1],
    ],
    dtype=np.float64,
)
SUCCESS_RADIUS_FACTOR = 6.0
METRIC_KEYS = ("L2", "angle", "success", "success_star", "qwp", "num_queries")


@dataclass
class VQ3DReport:
    metrics: dict[str, float | int]
    warnings: list[str] = field(default_factory=list)
    per_query: list[dict[str, Any]] = field(default_factory=list)
    bootstrap: dict[str, Any] | None = None

    def per_query_rows(self) -> list[dict[str, Any]]:
        return self.per_query


def _xyz(d: dict[str, Any]) -> np.ndarray:
    return np.array([d["x"], d["y"], d["z"]], dtype=np.float64)


def success_3d(pred_world: np.ndarray, box1: dict[str, Any], box2: dict[str, Any]) -> bool:
    """Official `accuracy`: (3,) prediction in pose-world frame vs the two annotated 3-D boxes."""
    c1, c2 = _xyz(box1["position"]), _xyz(box2["position"])
    c = (c1 + c2) / 2
    ch = RZ_90 @ np.append(c, 1.0)
    c = ch[:3] / ch[3]
    d = np.linalg.norm(c - pred_world)
    d_gt = np.linalg.norm(c1 - c2)
    diag1 = np.linalg.norm(_xyz(box1["dimension"]))
    diag2 = np.linalg.norm(_xyz(box2["dimension"]))
    m = np.mean([diag1, diag2])
    delta = np.exp(-m)
    return bool(d < SUCCESS_RADIUS_FACTOR * (d_gt + delta))


def angle_official(pv: np.ndarray, gv: np.ndarray) -> tuple[float, float, float]:
    """-> (official arccos without clipping (may be NaN), cosine, arccos of the clipped cosine)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.dot(pv, gv) / (np.linalg.norm(pv) * np.linalg.norm(gv))
        ang = np.arccos(cos)
        clipped = np.arccos(np.clip(cos, -1.0, 1.0))
    return float(ang), float(cos), float(clipped)


def _mean_or_nan(values: list[float], what: str, warnings: list[str]) -> float:
    if not values:
        warnings.append(f"no {what}: the official mean of an empty list is NaN")
        return float("nan")
    return float(np.mean(values))


def evaluate_vq3d(results: dict[str, Any], *, source: str = "<results>", validate: bool = True) -> VQ3DReport:
    """Score a merged VQ3D results file (annotations + gt_3d_vec* + pred_3d_vec*)."""
    if validate:
        from data_schemas import validate as schema_validate

        schema_validate(results, "vq3d_results", source)
    total = n3d = nqp = 0
    l2s: list[float] = []
    angles: list[float] = []
    succ_star: list[bool] = []
    succ_overall: list[bool] = []
    warnings: list[str] = []
    rows: list[dict[str, Any]] = []
    probs: list[Problem] = []
    for v, video in enumerate(results.get("videos", [])):
        for c, clip in enumerate(video.get("clips", [])):
            for a, annot in enumerate(clip.get("annotations", [])):
                if annot == {}:
                    continue
                if annot.get("query_sets") is None:
                    probs.append(
                        Problem(
                            source,
                            f"videos[{v}].clips[{c}].annotations[{a}].query_sets",
                            "query sets (or an empty {} annotation; official: KeyError)",
                            "none",
                        )
                    )
                    continue
                for q, qs in annot["query_sets"].items():
                    total += 1
                    path = f'videos[{v}].clips[{c}].annotations[{a}].query_sets["{q}"]'
                    row: dict[str, Any] = {
                        "video_uid": video.get("video_uid"),
                        "clip_uid": clip.get("clip_uid"),
                        "annotation_index": a,
                        "qset_id": q,
                        "has_pred_world": "pred_3d_vec_world" in qs,
                        "has_pred_query_frame": "pred_3d_vec" in qs,
                        "L2": "",
                        "angle": "",
                        "angle_clipped": "",
                        "success": "",
                    }
                    rows.append(row)
                    if "pred_3d_vec_world" not in qs:
                        continue
                    t = np.asarray(qs["pred_3d_vec_world"], dtype=np.float64)
                    g = np.asarray(qs["gt_3d_vec_world_1"], dtype=np.float64)
                    l2 = np.linalg.norm(t - g)
                    l2s.append(l2)
                    ok = success_3d(t, qs["3d_annotation_1"], qs["3d_annotation_2"])
                    succ_star.append(ok)
                    n3d += 1
                    row.update(L2=float(l2), success=int(ok))
                    if "pred_3d_vec" in qs:
                        pv = np.asarray(qs["pred_3d_vec"], dtype=np.float64)
                        gv = np.asarray(qs["gt_3d_vec_1"], dtype=np.float64)
                        ang, cos, clipped = angle_official(pv, gv)
                        if ang != ang:
                            why = (
                                "a zero-length vector"
                                if not (np.any(pv) and np.any(gv))
                                else f"cosine {cos!r} outside [-1, 1] (rounding)"
                            )
                            warnings.append(
                                f"{source}: {path}: official angle is NaN ({why}, arccos without "
                                f"clipping); clipped value {clipped!r} rad"
                            )
                        angles.append(ang)
                        nqp += 1
                        succ_overall.append(ok)
                        row.update(angle=ang, angle_clipped=clipped)
    if probs:
        raise InputError(f"{source}: cannot score this results file", probs)
    if total == 0:
        raise InputError(f"{source}: no query sets to score")
    with np.errstate(invalid="ignore", divide="ignore"):
        l2 = _mean_or_nan(l2s, "world-frame predictions (pred_3d_vec_world)", warnings)
        angle = _mean_or_nan(angles, "query-frame predictions (pred_3d_vec)", warnings)
        succ_star_v = float(np.sum(succ_star) / n3d * 100) if n3d else float("nan")
    if not n3d:
        warnings.append("no world-frame predictions: Succ* is 0/0 = NaN, as in the official scorer")
    if any(a != a for a in angles):
        warnings.append(
            f"mean angle is NaN as in the official scorer; with clipping it would be "
            f"{float(np.mean([r['angle_clipped'] for r in rows if r['angle_clipped'] != '']))!r} rad"
        )
    metrics = {
        "L2": l2,
        "angle": angle,
        "success": float(np.sum(succ_overall) / total * 100),
        "success_star": succ_star_v,
        "qwp": nqp / total * 100,
        "num_queries": total,
    }
    return VQ3DReport(metrics, warnings, rows)
