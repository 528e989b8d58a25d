"""`eagle predict` sub-commands from this module (thin: parse arguments, call the library)."""

from __future__ import annotations

import typer


def register(predict_app: typer.Typer) -> None:
    """Add this module's commands to the `predict` group."""
    return None
