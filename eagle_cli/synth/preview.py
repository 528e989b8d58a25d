"""Preview PNGs: sample frames of each clip with the GT boxes drawn (response track, visual crop)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from eagle_cli.synth.video import read_clip_frames
from eagle_cli.utils.io import atomic_path, read_json

_TRACK = (40, 220, 40)
_CROP = (255, 170, 0)


def draw_box(img: np.ndarray, box: dict, color: tuple[int, int, int], label: str) -> None:
    x1, y1 = int(round(box["x"])), int(round(box["y"]))
    x2, y2 = int(round(box["x"] + box["width"])) - 1, int(round(box["y"] + box["height"])) - 1
    th = max(1, img.shape[0] // 270)
    cv2.rectangle(img, (x1, y1), (x2, y2), color, th)
    cv2.putText(
        img, label, (x1, max(10, y1 - 3)), cv2.FONT_HERSHEY_SIMPLEX, 0.35 * th + 0.1, color, th, cv2.LINE_AA
    )


def preview_frames(clip_path: Path, clip: dict, per_clip: int) -> list[tuple[int, np.ndarray]]:
    """Annotated RGB frames: visual crops and response-track frames of the clip's query sets."""
    frames = read_clip_frames(clip_path)
    picks: dict[int, list[tuple[dict, tuple[int, int, int], str]]] = {}
    for ai, ann in enumerate(clip["annotations"]):
        for qid, qs in ann["query_sets"].items():
            tag = f"a{ai}q{qid} {qs['object_title']}"
            vc = qs["visual_crop"]
            picks.setdefault(vc["frame_number"], []).append((vc, _CROP, f"crop {tag}"))
            rt = qs["response_track"]
            mid = rt[len(rt) // 2]
            picks.setdefault(mid["frame_number"], []).append(
                (mid, _TRACK, f"track {tag} (qf {qs['query_frame']})")
            )
    out = []
    for fno in sorted(picks)[:per_clip]:
        img = frames[fno].copy()
        for box, color, label in picks[fno]:
            draw_box(img, box, color, label)
        cv2.putText(
            img,
            f"frame {fno}",
            (6, img.shape[0] - 8),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.5,
            (255, 255, 255),
            1,
            cv2.LINE_AA,
        )
        out.append((fno, img))
    return out


def write_previews(
    dataset_dir: str | Path, split: str, out_dir: str | Path, per_clip: int = 4, max_clips: int = 4
) -> list[Path]:
    """Write `<out_dir>/<clip_uid>_<frame>.png` for the first `max_clips` clips; returns the paths."""
    dataset_dir, out_dir = Path(dataset_dir), Path(out_dir)
    vq = read_json(dataset_dir / f"vq_{split}.json")
    written = []
    clips = [c for v in vq["videos"] for c in v["clips"]][:max_clips]
    for clip in clips:
        for fno, img in preview_frames(dataset_dir / "clips" / f"{clip['clip_uid']}.mp4", clip, per_clip):
            p = out_dir / f"{clip['clip_uid']}_{fno:04d}.png"
            with atomic_path(p, suffix=".png") as tmp:
                ok, buf = cv2.imencode(".png", img[..., ::-1])
                tmp.write_bytes(buf.tobytes())
            written.append(p)
    return written
