"""Typed models (pydantic v2) of the Ego4D VQ2D / VQ3D files, and their validation.

validate(obj, kind, source) -> model, raising InputError with one Problem per issue (file, JSON path
like `videos[3].clips[0].annotations[1].query_sets["2"].response_track[5].width`, expected, found).
load(path, kind) = read_json + validate. Kinds: vq2d_annotations, vq2d_predictions, vq3d_annotations,
vq3d_results, vq2d_vq3d_mapping. frame_truth.py: the per-frame truth file of the real-imagery sets
(read_frame_truth, write_frame_truth).

May import: eagle_cli.errors and eagle_cli.utils only.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ValidationError

from data_schemas.errors import problems_from_validation
from data_schemas.frame_truth import read_frame_truth, write_frame_truth
from data_schemas.vq2d import VQ2DAnnotations, VQ2DPredictions
from data_schemas.vq3d import VQ2DToVQ3DMapping, VQ3DAnnotations, VQ3DResults
from eagle_cli.errors import InputError

KINDS: dict[str, type[BaseModel]] = {
    "vq2d_annotations": VQ2DAnnotations,
    "vq2d_predictions": VQ2DPredictions,
    "vq3d_annotations": VQ3DAnnotations,
    "vq3d_results": VQ3DResults,
    "vq2d_vq3d_mapping": VQ2DToVQ3DMapping,
}
_DICT_FIELDS = frozenset({"query_sets"})
_LEADING_KEYS = {"vq2d_vq3d_mapping": 4}
_DESCRIPTION = {
    "vq2d_annotations": "VQ2D annotations",
    "vq2d_predictions": "VQ2D challenge predictions",
    "vq3d_annotations": "VQ3D annotations",
    "vq3d_results": "merged VQ3D results",
    "vq2d_vq3d_mapping": "VQ2D-to-VQ3D mapping",
}


def _model(kind: str) -> type[BaseModel]:
    try:
        return KINDS[kind]
    except KeyError:
        raise InputError(f"unknown schema kind {kind!r}; expected one of {', '.join(KINDS)}") from None


def validate(obj: Any, kind: str, source: str = "<memory>") -> BaseModel:
    """Check `obj` (parsed JSON) against the schema `kind`; InputError lists every problem."""
    model = _model(kind)
    try:
        return model.model_validate(obj)
    except ValidationError as exc:
        probs = problems_from_validation(exc, source, _DICT_FIELDS, _LEADING_KEYS.get(kind, 0))
        raise InputError(
            f"{source}: not a valid {_DESCRIPTION[kind]} file ({len(probs)} problem(s))", probs
        ) from None


def check(obj: Any, kind: str, source: str = "<memory>") -> None:
    """Like `validate` but returns nothing; uses the fast TypedDict mirrors for the big VQ2D files."""
    from data_schemas.fast import fast_adapter

    adapter = fast_adapter(kind)
    if adapter is None:
        validate(obj, kind, source)
        return
    try:
        adapter.validate_python(obj)
    except ValidationError as exc:
        probs = problems_from_validation(exc, source, _DICT_FIELDS, _LEADING_KEYS.get(kind, 0))
        raise InputError(
            f"{source}: not a valid {_DESCRIPTION[kind]} file ({len(probs)} problem(s))", probs
        ) from None


def load(path: str | os.PathLike[str], kind: str) -> BaseModel:
    from eagle_cli.utils.io import read_json

    return validate(read_json(path), kind, str(path))


def json_schemas() -> dict[str, dict[str, Any]]:
    """{kind: JSON Schema (draft 2020-12) of that file}."""
    out = {}
    for kind, model in KINDS.items():
        schema = model.model_json_schema(by_alias=True)
        schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
        schema.setdefault("title", model.__name__)
        schema.setdefault("description", _DESCRIPTION[kind])
        out[kind] = schema
    return out


def export_schemas(directory: str | os.PathLike[str]) -> list[Path]:
    """Write `<kind>.schema.json` for every kind into `directory` (atomically) -> written paths."""
    from eagle_cli.utils.io import atomic_write_json

    d = Path(directory)
    paths = []
    for kind, schema in json_schemas().items():
        p = d / f"{kind}.schema.json"
        atomic_write_json(p, schema, indent=2)
        paths.append(p)
    return paths


__all__ = [
    "KINDS",
    "VQ2DAnnotations",
    "VQ2DPredictions",
    "VQ2DToVQ3DMapping",
    "VQ3DAnnotations",
    "VQ3DResults",
    "check",
    "export_schemas",
    "json_schemas",
    "load",
    "read_frame_truth",
    "validate",
    "write_frame_truth",
]
