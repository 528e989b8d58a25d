"""Writing and showing evaluation results: metrics JSON, per-query CSV, the terminal table."""

from __future__ import annotations

import csv
import gc
import io
import os
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any


@contextmanager
def no_gc() -> Iterator[None]:
    """Pause the cyclic GC while building/reading large JSON trees (it rescans them over and over)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def read_json_fast(path: str | os.PathLike[str]) -> Any:
    """Parse JSON with pydantic-core's parser (about 2x faster than `json` on large files; same floats,
    NaN/Infinity accepted like Python's json); any failure falls back to `read_json` for its message."""
    import pydantic_core

    from eagle_cli.utils.io import read_json

    try:
        data = Path(path).read_bytes()
    except OSError:
        return read_json(path)
    with no_gc():
        try:
            return pydantic_core.from_json(data, allow_inf_nan=True)
        except ValueError:
            return read_json(path)


def metrics_json(metrics: dict[str, Any], keys: tuple[str, ...], bootstrap: dict[str, Any] | None) -> dict:
    out: dict[str, Any] = {k: metrics[k] for k in keys}
    if bootstrap is not None:
        out["bootstrap"] = bootstrap
    return out


def write_metrics_json(
    path: str | os.PathLike[str],
    metrics: dict[str, Any],
    keys: tuple[str, ...],
    bootstrap: dict[str, Any] | None = None,
) -> None:
    """Full float precision (repr round-trip); NaN written as NaN, as Python's json does."""
    from eagle_cli.utils.io import atomic_write_json

    atomic_write_json(path, metrics_json(metrics, keys, bootstrap), indent=2)


def write_per_query_csv(path: str | os.PathLike[str], rows: list[dict[str, Any]]) -> None:
    from eagle_cli.utils.io import atomic_write_text

    if not rows:
        from eagle_cli.errors import InputError

        raise InputError(f"{path}: no per-query rows to write")
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    atomic_write_text(path, buf.getvalue())


LABELS = {
    "tAP": "temporal AP, IoU 0.25:0.95",
    "tAP_25": "temporal AP, IoU 0.25",
    "stAP": "spatio-temporal AP, IoU 0.25:0.95",
    "stAP_25": "spatio-temporal AP, IoU 0.25",
    "recovery": "recovery % (frames, IoU>=0.5)",
    "success": "success % (stIoU>=0.05)",
    "num_queries": "scored query sets",
}
LABELS_3D = {
    "L2": "L2 distance (m, world)",
    "angle": "angular error (rad)",
    "success": "Succ % (all queries)",
    "success_star": "Succ* % (queries with 3D pred)",
    "qwp": "QwP % (pred with both poses)",
    "num_queries": "query sets",
}


def print_table(
    title: str,
    metrics: dict[str, Any],
    keys: tuple[str, ...],
    labels: dict[str, str],
    bootstrap: dict[str, Any] | None = None,
) -> None:
    """Readable terminal table: key, meaning, value at full precision, optional bootstrap interval.
    Plain text, written at once (rich costs the scorer a sixth of its whole-process time)."""
    head = ["key", "metric", "value"]
    if bootstrap is not None:
        head.append(f"95% CI ({bootstrap['n']} resamples)")
    rows = [head]
    for k in keys:
        v = metrics[k]
        row = [k, labels.get(k, k), repr(v) if isinstance(v, float) else str(v)]
        if bootstrap is not None:
            ci = bootstrap["ci95"].get(k)
            row.append(f"[{ci[0]:.4f}, {ci[1]:.4f}]" if ci else "")
        rows.append(row)
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]

    def line(r: list[str]) -> str:
        cells = [r[0].ljust(widths[0]), r[1].ljust(widths[1])]
        cells += [c.rjust(w) for c, w in zip(r[2:], widths[2:], strict=True)]
        return "  ".join(cells).rstrip()

    rule = "  ".join("-" * w for w in widths)
    sys.stdout.write("\n".join([title, line(rows[0]), rule, *map(line, rows[1:])]) + "\n")
