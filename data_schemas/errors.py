"""pydantic validation errors -> one `Problem` per issue, with JSON paths in the project's notation."""

from __future__ import annotations

import json
from typing import Any

from pydantic import ValidationError

from eagle_cli.errors import Problem

# loc parts that are pydantic union tags, not JSON keys
_TAGS = {"valid", "invalid"}
_EXPECTED = {
    "missing": "a value (required field)",
    "int_type": "an integer",
    "int_parsing": "an integer",
    "int_from_float": "an integer",
    "float_type": "a number",
    "float_parsing": "a number",
    "finite_number": "a finite number",
    "string_type": "a string",
    "bool_type": "true or false",
    "list_type": "a list",
    "dict_type": "an object",
    "model_type": "an object",
    "model_attributes_type": "an object",
    "too_short": "a list of 3 numbers",
    "too_long": "a list of 3 numbers",
}


def _found(err: dict[str, Any]) -> str:
    if err["type"] == "missing":
        return "nothing (field missing)"
    v = err.get("input")
    try:
        s = json.dumps(v, allow_nan=True)
    except (TypeError, ValueError):
        s = repr(v)
    return s if len(s) <= 80 else s[:77] + "..."


def loc_to_path(loc: tuple[Any, ...], dict_fields: frozenset[str], leading_keys: int = 0) -> str:
    """('videos', 3, 'clips', 0, ..., 'query_sets', '2', 'response_track', 5, 'width') ->
    'videos[3].clips[0]....query_sets["2"].response_track[5].width'."""
    out: list[str] = []
    prev: Any = None
    n_keys = 0
    for part in loc:
        if isinstance(part, int):
            out.append(f"[{part}]")
        elif n_keys < leading_keys or prev in dict_fields:
            out.append(f'["{part}"]')
            n_keys += 1
        elif (
            prev is not None
            and not isinstance(prev, int)
            and out
            and out[-1].startswith('["')
            and part in _TAGS
        ):
            continue  # discriminated-union tag after a query-set key
        else:
            out.append(f".{part}" if out else str(part))
        prev = part
    return "".join(out)


def problems_from_validation(
    exc: ValidationError, source: str, dict_fields: frozenset[str], leading_keys: int = 0
) -> list[Problem]:
    probs = []
    for err in exc.errors(include_url=False):
        path = loc_to_path(tuple(err["loc"]), dict_fields, leading_keys)
        typ = err["type"]
        if typ == "value_error":
            expected = str(err.get("ctx", {}).get("error", err["msg"]))
        elif typ == "literal_error":
            expected = f"one of {err.get('ctx', {}).get('expected', '')}"
        else:
            expected = _EXPECTED.get(typ, err["msg"])
        probs.append(Problem(source, path, expected, _found(err)))
    return probs
