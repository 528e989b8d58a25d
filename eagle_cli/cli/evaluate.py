"""`eagle evaluate` commands (thin: parse arguments, call the library)."""

from __future__ import annotations

import typer


def register(app: typer.Typer) -> None:
    """Add this module's commands to the top-level app."""
    return None
