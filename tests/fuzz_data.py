"""A tiny synth set run through the real commands (in-process), for the input-checking tests and the
fuzz suite: 2 clips of 40 frames at 320x180, 2 queries each, preprocessed, predicted with the template
baseline (its records included) once per test module."""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from eagle_cli.cli.main import run_cli

QuerySpec = tuple[int, int, int, str]  # video index, clip index, annotation index, query-set id


def preprocess(ann: Path, clips: Path, out: Path, *extra: str) -> int:
    return run_cli(
        [
            "preprocess",
            "--annotations",
            str(ann),
            "--clips",
            str(clips),
            "--out",
            str(out),
            "--workers",
            "1",
            "--quiet",
            *extra,
        ]
    )


def predict_2d(ann: Path, cache: Path, out: Path, *extra: str) -> int:
    method = [] if "--method" in extra else ["--method", "template"]
    return run_cli(
        [
            "predict",
            "vq2d",
            "--annotations",
            str(ann),
            "--cache",
            str(cache),
            "--out",
            str(out),
            "--quiet",
            *method,
            *extra,
        ]
    )


def predict_3d(tiny: TinySet, pred2d: Path, out: Path, geometry: Path | None = None, *extra: str) -> int:
    return run_cli(
        [
            "predict",
            "vq3d",
            "--annotations",
            str(tiny.root / "vq3d_val.json"),
            "--mapping",
            str(tiny.root / "mapping_vq2d_to_vq3d_queries_annotations_val.json"),
            "--vq2d-pred",
            str(pred2d),
            "--vq2d-annotations",
            str(tiny.ann_path),
            "--out",
            str(out),
            "--geometry",
            "given",
            "--geometry-dir",
            str(geometry or tiny.geometry),
            "--quiet",
            *extra,
        ]
    )


def predictions_of(path: Path) -> dict[str, dict[str, Any]]:
    """{clip_uid/annotation_index_qset: {bboxes, score}} of a challenge prediction file."""
    out = {}
    for v in json.loads(Path(path).read_text())["results"]["videos"]:
        for c in v["clips"]:
            for ai, a in enumerate(c["predictions"]):
                for qid, t in a["query_sets"].items():
                    out[f"{c['clip_uid']}/{ai}_{qid}"] = t
    return out


@dataclass
class TinySet:
    root: Path
    queries: list[QuerySpec] = field(default_factory=list)
    clip_uids: list[str] = field(default_factory=list)

    @property
    def ann_path(self) -> Path:
        return self.root / "vq_val.json"

    @property
    def clips(self) -> Path:
        return self.root / "clips"

    @property
    def cache(self) -> Path:
        return self.root / "cache"

    @property
    def geometry(self) -> Path:
        return self.root / "geometry"

    @property
    def pred2d(self) -> Path:
        return self.root / "pred.json"

    def annotations(self) -> dict[str, Any]:
        return copy.deepcopy(json.loads(self.ann_path.read_text()))

    @staticmethod
    def query_set(ann: dict[str, Any], q: QuerySpec) -> dict[str, Any]:
        vi, ci, ai, qid = q
        return ann["videos"][vi]["clips"][ci]["annotations"][ai]["query_sets"][qid]

    def clip_uid(self, q: QuerySpec) -> str:
        return json.loads(self.ann_path.read_text())["videos"][q[0]]["clips"][q[1]]["clip_uid"]

    def key(self, q: QuerySpec) -> str:
        return f"{self.clip_uid(q)}/{q[2]}_{q[3]}"

    def num_frames(self, q: QuerySpec) -> int:
        return int(json.loads((self.cache / self.clip_uid(q) / "meta.json").read_text())["num_frames"])


def make_tiny_set(root: Path) -> TinySet:
    ds = root / "ds"
    argv = [
        "synth",
        "--out",
        str(ds),
        "--clips",
        "2",
        "--queries-per-clip",
        "2",
        "--frames",
        "40",
        "--resolution",
        "320x180",
        "--workers",
        "1",
        "--difficulty",
        "easy",
        "--seed",
        "3",
    ]
    assert run_cli(argv) == 0
    t = TinySet(ds)
    assert preprocess(t.ann_path, t.clips, t.cache) == 0
    assert predict_2d(t.ann_path, t.cache, t.pred2d) == 0
    ann = t.annotations()
    for vi, v in enumerate(ann["videos"]):
        for ci, c in enumerate(v["clips"]):
            t.clip_uids.append(c["clip_uid"])
            for ai, a in enumerate(c["annotations"]):
                t.queries += [(vi, ci, ai, qid) for qid, qs in a["query_sets"].items() if qs.get("is_valid")]
    return t
