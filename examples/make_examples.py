"""Regenerate the small example files used by `make demo` (deterministic; run from the repo root).

examples/vq2d_val_example.json          VQ2D annotations, v1.0.5 layout (6 videos, 9 clips, 20 query sets)
examples/vq2d_predictions_example.json  challenge predictions for it (tied scores like the baselines)
examples/vq3d_results_example.json      merged VQ3D results (annotations + gt_3d_vec* + pred_3d_vec*)
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
TITLES = ["mug", "scissors", "screwdriver", "red bucket", "phone", "water bottle", "keys", "knife"]


def _box(f: int, x: float, y: float, w: float, h: float) -> dict:
    return {
        "frame_number": f,
        "x": round(x, 2),
        "y": round(y, 2),
        "width": round(w, 2),
        "height": round(h, 2),
        "rotation": 0,
        "original_width": 1920,
        "original_height": 1080,
        "video_frame_number": 6 * f + 3,
    }


def make_vq2d(rng: np.random.Generator) -> tuple[dict, dict]:
    videos, pvideos = [], []
    for vi in range(6):
        vuid = f"{rng.integers(16**8):08x}-{vi:04d}-4a1b-9c2d-{rng.integers(16**12):012x}"
        clips, pclips = [], []
        for ci in range(1 + vi % 2):
            cuid = f"{rng.integers(16**8):08x}-clip-{vi}{ci}"
            anns, panns = [], []
            qsets, pq = {}, {}
            for k in range(1, 4 if (vi + ci) % 3 else 3):
                qid = str(k)
                if vi == 2 and k == 2:
                    qsets[qid] = {
                        "is_valid": False,
                        "errors": ["Response track is not in search window"],
                        "warnings": [],
                        "query_frame": 40,
                        "query_video_frame": 243,
                        "object_title": "tape",
                        "visual_crop": _box(55, 10, 10, 40, 40),
                        "response_track": [],
                    }
                    continue
                L = int(rng.integers(3, 16))
                qf = int(rng.integers(120, 600))
                s = int(rng.integers(0, qf - L - 5))
                w, h = rng.uniform(40, 260, 2)
                x, y = rng.uniform(100, 1500), rng.uniform(50, 700)
                rt = []
                for f in range(s, s + L):
                    x += rng.normal(0, 4)
                    y += rng.normal(0, 4)
                    rt.append(_box(f, x, y, w, h))
                qsets[qid] = {
                    "is_valid": True,
                    "errors": [],
                    "warnings": [],
                    "query_frame": qf,
                    "query_video_frame": 6 * qf + 3,
                    "object_title": TITLES[int(rng.integers(8))],
                    "visual_crop": _box(qf + int(rng.integers(5, 40)), x + 30, y - 20, w * 1.1, h * 0.9),
                    "response_track": rt,
                }
                # a detector-like prediction: shifted in time and space, integer boxes, score 1.0 (ties)
                shift = int(rng.integers(-3, 4))
                pl = max(1, L + int(rng.integers(-4, 3)))
                dx, dy = rng.normal(0, 12, 2)
                bb = [
                    {
                        "fno": f,
                        "x1": int(rt[0]["x"] + dx),
                        "y1": int(rt[0]["y"] + dy),
                        "x2": int(rt[0]["x"] + dx + w),
                        "y2": int(rt[0]["y"] + dy + h),
                    }
                    for f in range(max(0, s + shift), max(0, s + shift) + pl)
                ]
                if vi == 4 and k == 1:
                    bb = []  # a query the model did not answer (as the official writer fills it in)
                pq[qid] = {
                    "bboxes": bb,
                    "score": 1.0 if vi % 2 == 0 else round(float(rng.uniform(0.3, 1)), 3),
                }
            auid = f"{rng.integers(16**8):08x}-ann-{vi}{ci}"
            anns.append({"annotation_uid": auid, "warnings": [], "query_sets": qsets})
            panns.append({"annotation_uid": auid, "query_sets": pq})
            clips.append(
                {
                    "clip_uid": cuid,
                    "source_clip_uid": cuid,
                    "video_start_sec": 120.0 * ci,
                    "video_end_sec": 120.0 * ci + 480.0,
                    "video_start_frame": 3600 * ci,
                    "video_end_frame": 3600 * ci + 14400,
                    "clip_start_sec": 0.0,
                    "clip_end_sec": 480.0,
                    "clip_start_frame": 0,
                    "clip_end_frame": 2400,
                    "clip_fps": 5.0,
                    "annotation_complete": True,
                    "annotations": anns,
                }
            )
            pclips.append({"clip_uid": cuid, "predictions": panns})
        videos.append({"video_uid": vuid, "split": "val", "clips": clips})
        pvideos.append({"video_uid": vuid, "clips": pclips})
    gt = {
        "version": "1.0.5",
        "date": "220927",
        "description": "VQ Annotations (val) - eagle-vq example subset",
        "manifest": "s3://ego4d-consortium-sharing/public/v1/full_scale/manifest.csv",
        "videos": videos,
    }
    pred = {"version": "1.0.5", "challenge": "ego4d_vq2d_challenge", "results": {"videos": pvideos}}
    return gt, pred


def make_vq3d(rng: np.random.Generator) -> dict:
    th = -np.pi / 2
    rz = np.array(
        [[np.cos(th), -np.sin(th), 0, 0], [np.sin(th), np.cos(th), 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
    )
    videos = []
    for vi in range(2):
        clips = []
        for ci in range(2):
            c2w = np.eye(4)
            c2w[:3, 3] = rng.uniform(-1, 1, 3)
            annotations: list[dict] = [{}] if ci == 1 else []
            qsets = {}
            for k in range(1, 4):
                pos = rng.uniform(-3, 3, 3)
                dim = rng.uniform(0.05, 0.4, 3)
                a1 = {
                    "position": dict(zip("xyz", pos.round(4).tolist(), strict=False)),
                    "rotation": {"x": 0.0, "y": 0.0, "z": round(float(rng.uniform(0, 3)), 4)},
                    "dimension": dict(zip("xyz", dim.round(4).tolist(), strict=False)),
                }
                pos2 = pos + rng.normal(0, 0.05, 3)
                a2 = {
                    "position": dict(zip("xyz", pos2.round(4).tolist(), strict=False)),
                    "rotation": a1["rotation"],
                    "dimension": dict(zip("xyz", (dim * 1.05).round(4).tolist(), strict=False)),
                }
                q = {
                    "object_title": TITLES[int(rng.integers(8))],
                    "3d_annotation_1": a1,
                    "3d_annotation_2": a2,
                }
                w2c = np.linalg.inv(c2w)
                for j, a in ((1, a1), (2, a2)):
                    p = np.array([a["position"][c] for c in "xyz"])
                    gw = (rz @ np.append(p, 1.0))[:3]
                    q[f"gt_3d_vec_world_{j}"] = gw.tolist()
                    if not (vi == 1 and ci == 0):  # this clip has no valid query-frame pose
                        q[f"gt_3d_vec_{j}"] = (w2c @ np.append(gw, 1.0))[:3].tolist()
                if k != 3 or vi == 0:
                    pw = np.array(q["gt_3d_vec_world_1"]) + rng.normal(0, 0.8 if k == 2 else 0.3, 3)
                    q["pred_3d_vec_world"] = pw.tolist()
                    if "gt_3d_vec_1" in q:
                        q["pred_3d_vec"] = (w2c @ np.append(pw, 1.0))[:3].tolist()
                qsets[str(k)] = q
            annotations.append({"query_sets": qsets})
            clips.append(
                {"clip_uid": f"{rng.integers(16**8):08x}-clip-3d{vi}{ci}", "annotations": annotations}
            )
        videos.append(
            {
                "video_uid": f"{rng.integers(16**8):08x}-video-3d{vi}",
                "split": "val",
                "scan_uid": f"unict_Scooter mechanic_{31 + vi}",
                "clips": clips,
            }
        )
    return {
        "version": "1",
        "date": "220202",
        "description": "VQ3D annotations (val) - eagle-vq example results",
        "manifest": "",
        "videos": videos,
    }


def main() -> None:
    rng = np.random.default_rng(2026)
    gt, pred = make_vq2d(rng)
    (HERE / "vq2d_val_example.json").write_text(json.dumps(gt, indent=1) + "\n")
    (HERE / "vq2d_predictions_example.json").write_text(json.dumps(pred, indent=1) + "\n")
    (HERE / "vq3d_results_example.json").write_text(json.dumps(make_vq3d(rng), indent=1) + "\n")


if __name__ == "__main__":
    main()
