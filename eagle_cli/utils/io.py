"""Atomic file writes and JSON reads with clear errors.

Every long job writes through these helpers: the data goes to a temporary file in the
destination folder, is flushed and fsync'ed, then renamed over the target, so a crash
never leaves a half-written result under the final name.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import TYPE_CHECKING, Any

from eagle_cli.errors import InputError, OutputError, Problem

if TYPE_CHECKING:  # numpy only for the .npz writer: `eagle evaluate --json` writes through here without it
    import numpy as np

_UMASK = os.umask(0)
os.umask(_UMASK)


@contextmanager
def atomic_path(target: str | os.PathLike[str], suffix: str = "") -> Iterator[Path]:
    """Yield a temporary path next to `target`; rename it onto `target` if the block succeeds.

    An OSError while writing (a full disk, a folder made read-only) becomes an OutputError naming `target`
    (one `error:` line in the CLI; still an OSError for callers that handle those); the temporary file is
    removed whatever happens, and `target` keeps its old contents."""
    target = Path(target)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=f"{suffix}.tmp", dir=target.parent)
    except OSError as exc:
        raise OutputError.from_os_error(target, exc) from None
    tmp_path = Path(tmp)
    try:
        os.close(fd)
        os.chmod(tmp_path, 0o666 & ~_UMASK)  # mkstemp makes 0600; results should be readable like any file
        yield tmp_path
        with open(tmp_path, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp_path, target)
    except OutputError:
        raise
    except OSError as exc:
        raise OutputError.from_os_error(target, exc) from None
    finally:
        with suppress(OSError):
            tmp_path.unlink(missing_ok=True)


def atomic_write_bytes(target: str | os.PathLike[str], data: bytes) -> None:
    with atomic_path(target) as tmp:
        tmp.write_bytes(data)


def atomic_write_text(target: str | os.PathLike[str], text: str) -> None:
    atomic_write_bytes(target, text.encode("utf-8"))


def atomic_write_json(target: str | os.PathLike[str], obj: Any, indent: int | None = None) -> None:
    """Write JSON atomically. Floats keep full precision (repr round-trip)."""
    atomic_write_text(target, json.dumps(obj, indent=indent, allow_nan=True) + "\n")


def atomic_save_npz(target: str | os.PathLike[str], compressed: bool = True, **arrays: np.ndarray) -> None:
    import numpy as np

    with atomic_path(target, suffix=".npz") as tmp, open(tmp, "wb") as fh:
        (np.savez_compressed if compressed else np.savez)(fh, **arrays)


def read_json(path: str | os.PathLike[str]) -> Any:
    """Load a JSON file, turning a missing file or a syntax error into an InputError."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: file not found")
    if path.is_dir():
        raise InputError(f"{path}: expected a JSON file, found a directory")
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except json.JSONDecodeError as exc:
        raise InputError(
            f"{path}: not valid JSON",
            [Problem(str(path), f"line {exc.lineno} column {exc.colno}", "valid JSON", exc.msg)],
        ) from None
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not UTF-8 text ({exc.reason})") from None


def refuse_overwrite(path: str | os.PathLike[str], overwrite: bool) -> None:
    """Finished results are never overwritten silently."""
    if Path(path).exists() and not overwrite:
        raise InputError(f"{path}: already exists; pass --overwrite to replace it")
