"""Names taken from data that become file or folder names (clip uids): plain names only; and `describe`,
the short `found` text of a JSON value in a Problem.

A plain name is made of ASCII letters, digits, '.', '_' and '-', is not '.' or '..' and so holds no path
separator: `OUT / name` then always stays inside OUT. Ego4D's clip uids (UUIDs) are plain names.
"""

from __future__ import annotations

import re

from eagle_cli.errors import Problem

_PLAIN = re.compile(r"[A-Za-z0-9._-]+")
PLAIN_NAME = "a plain name (letters, digits, '.', '_', '-'; not '.' or '..')"


def is_plain_name(name: object) -> bool:
    return isinstance(name, str) and bool(_PLAIN.fullmatch(name)) and name not in (".", "..")


def plain_name_problems(file: str, path: str, name: object, what: str = "clip uid") -> list[Problem]:
    """[] when `name` is a plain name, else the one Problem saying so (`what`: what the name is of)."""
    if is_plain_name(name):
        return []
    found = repr(name) if isinstance(name, str) else f"{type(name).__name__} {name!r}"
    return [Problem(file, path, f"a {what} that is {PLAIN_NAME}", found[:120])]


def describe(value: object) -> str:
    """A short description of a JSON value, for the `found` part of a Problem."""
    if isinstance(value, bool):
        return f"a boolean ({str(value).lower()})"
    if value is None:
        return "null"
    if isinstance(value, int | float):
        return f"a number ({value!r})"
    if isinstance(value, str):
        return f"a string ({value[:40]!r})"
    if isinstance(value, list):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        keys = ", ".join(map(str, list(value)[:4]))
        return f"an object with keys {keys}" if value else "an empty object"
    return type(value).__name__
