"""`eagle evaluate vq2d` without typer: the scorer's whole-process time is mostly imports, and typer
with click is a sixth of it. Only a plain, well-formed command line takes this path; anything else
(help, an unknown or malformed option, a missing required one) returns None and goes through typer,
which owns every message. The options mirror eagle_cli/cli/evaluate.py (tests run both paths)."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

RAN = False  # set once `evaluate vq2d` ran on this path (main() then ends the process at once)
_KEPT: list[Any] = []  # the last run's parsed files, left for the process end to drop

# option -> (keyword of evaluate_vq2d_files, converter or None for a flag)
OPTIONS: dict[str, tuple[str, Any]] = {
    "--gt": ("gt", Path),
    "--pred": ("pred", Path),
    "--json": ("json_out", Path),
    "--per-query": ("per_query", Path),
    "--allow-missing": ("allow_missing", None),
    "--overwrite": ("overwrite", None),
    "--match": ("match", str),
    "--ties": ("ties", str),
    "--bootstrap": ("bootstrap", int),
    "--seed": ("seed", int),
}


def parse(argv: list[str]) -> dict[str, Any] | None:
    """argv after `evaluate vq2d` -> keyword arguments, or None when typer should handle it."""
    kw: dict[str, Any] = {}
    i = 0
    while i < len(argv):
        name, eq, value = argv[i].partition("=")
        spec = OPTIONS.get(name)
        if spec is None:
            return None
        dest, conv = spec
        if conv is None:
            if eq:
                return None
            kw[dest] = True
            i += 1
            continue
        if not eq:
            if i + 1 >= len(argv) or argv[i + 1].startswith("--"):
                return None
            value = argv[i + 1]
            i += 1
        i += 1
        try:
            kw[dest] = conv(value)
        except ValueError:
            return None
        if dest == "bootstrap" and kw[dest] < 0:
            return None
    if "gt" not in kw or "pred" not in kw:
        return None
    return kw


def try_run(argv: list[str]) -> bool:
    """Run `evaluate vq2d` if argv is one the fast path takes; False (nothing done) otherwise.
    Errors propagate as in the typer command (EagleError for the caller to print)."""
    global RAN
    RAN = False
    if argv[:2] != ["evaluate", "vq2d"]:
        return False
    kw = parse(argv[2:])
    if kw is None:
        return False
    if "numpy" not in sys.modules:  # a process of its own: the scorer uses no BLAS, start no BLAS threads
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from eval.run import evaluate_vq2d_files

    gt, pred = kw.pop("gt"), kw.pop("pred")
    _KEPT.clear()
    evaluate_vq2d_files(gt, pred, light=True, metrics_only=True, keep=_KEPT, **kw)
    RAN = True
    return True
