"""The config reference (docs/config.md), written from eagle_cli/config.py itself: every key with its
default, the range the config accepts (Field ge / gt / le / lt, odd values, list lengths) and its meaning.
Used by scripts/build_docs.py (`{{ config_reference }}`)."""

from __future__ import annotations

import json
from typing import Any


def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|").replace("<", "&lt;").replace(">", "&gt;")


def _default(value: Any) -> str:
    return json.dumps(value, allow_nan=True)


BOUNDS = (("minimum", ">="), ("exclusiveMinimum", ">"), ("maximum", "<="), ("exclusiveMaximum", "<"))


def _range(prop: dict[str, Any]) -> str:
    """The JSON-Schema bounds of one key (a list: its length and the bound of every value)."""
    bounds = []
    for key, sym in BOUNDS:
        if key in prop:
            bounds.append(f"{sym} {prop[key]}")
    if "multipleOf" in prop:
        bounds.append(f"a multiple of {prop['multipleOf']}")
    if "enum" in prop:
        bounds.append(" | ".join(f"`{v}`" for v in prop["enum"]))
    if "const" in prop:
        bounds.append(f"`{prop['const']}`")
    if prop.get("type") == "array":
        items = prop.get("prefixItems") or [prop.get("items") or {}]
        inner = sorted({_range(i) for i in items} - {""})
        head = "non-empty list" if prop.get("minItems") == 1 else (
            f"{len(items)} values" if "prefixItems" in prop else "list")
        return head + (f", each {inner[0]}" if len(inner) == 1 else "")
    if "anyOf" in prop:  # an optional key: the range of its non-null form
        return " or ".join(r for r in (_range(p) for p in prop["anyOf"] if p.get("type") != "null") if r)
    return ", ".join(bounds)


def config_reference() -> str:
    from eagle_cli.config import EagleConfig

    schema = EagleConfig.model_json_schema()
    defs = schema["$defs"]
    defaults = EagleConfig().model_dump(mode="json")
    lines: list[str] = []

    def section(props: dict[str, Any], values: dict[str, Any], prefix: str) -> None:
        rows, subs = [], []
        for name, prop in props.items():
            ref = prop.get("$ref") or (prop.get("allOf") or [{}])[0].get("$ref")
            if ref:
                subs.append((f"{prefix}{name}.", defs[ref.rsplit("/", 1)[1]], values[name]))
                continue
            extra = " (odd)" if name in ("median_window", "kernel_size") else ""
            rows.append(f"| `{prefix}{name}` | `{_cell(_default(values[name]))}` | "
                        f"{_cell(_range(prop)) + extra} | {_cell(prop.get('description', ''))} |")
        if rows:
            title = prefix.rstrip(".") or "top level"
            lines.extend([f"### `{title}`", "", "| key | default | range | meaning |", "|---|---|---|---|",
                          *rows, ""])
        for sub_prefix, sub, sub_values in subs:
            section(sub["properties"], sub_values, sub_prefix)

    section(schema["properties"], defaults, "")
    return "\n".join(lines).rstrip()
