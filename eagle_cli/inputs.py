"""Checks that run before any work: command-line options, output paths, and the Ctrl-C policy.

Each check returns `Problem`s (never raises on the first one), so a command can report every bad
option in one `error:` message; `raise_problems` turns them into the InputError the CLI prints
with exit code 2.
"""

from __future__ import annotations

import math
import os
import signal
import sys
import tempfile
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import TypeVar

from eagle_cli.errors import EagleError, InputError, Problem

OPTIONS = "command line"
T = TypeVar("T")


class Interrupted(EagleError):  # noqa: N818 - not an error: the user asked to stop
    """Ctrl-C: the message says what was saved and how to resume."""

    exit_code = 130


def raise_problems(problems: list[Problem], what: str = "invalid options") -> None:
    if problems:
        raise InputError(what, problems)


def config_problems(build: Callable[[], T]) -> tuple[T | None, list[Problem]]:
    """Run a config builder, turning its InputError into problems (to report with the option errors)."""
    try:
        return build(), []
    except InputError as exc:
        return None, exc.problems or [Problem(OPTIONS, "--set/--config", "a valid config", exc.message)]


def check_int(option: str, value: int | None, minimum: int) -> list[Problem]:
    if value is None or value >= minimum:
        return []
    return [Problem(OPTIONS, option, f"an integer >= {minimum}", str(value))]


def check_finite(option: str, value: float | None) -> list[Problem]:
    if value is None or math.isfinite(value):
        return []
    return [Problem(OPTIONS, option, "a finite number of seconds", str(value))]


def check_device(option: str, device: str | None) -> list[Problem]:
    """'cpu', 'cuda' or 'cuda:N'; CUDA must be available (torch is imported only for cuda)."""
    if device is None or device == "cpu":
        return []
    name, _, index = device.partition(":")
    if name != "cuda" or (index and not index.isdigit()):
        return [Problem(OPTIONS, option, "cpu, cuda or cuda:N", repr(device))]
    import torch

    if not torch.cuda.is_available():
        return [Problem(OPTIONS, option, "a device this machine has (no CUDA GPU is available)",
                        repr(device))]
    if index and int(index) >= torch.cuda.device_count():
        return [Problem(OPTIONS, option, f"cuda:0..cuda:{torch.cuda.device_count() - 1}", repr(device))]
    return []


def _first_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_output(option: str, path: Path, kind: str = "file") -> list[Problem]:
    """`path` can be written as a `kind` ('file' or 'folder'): an existing file is not a folder and
    vice versa, the nearest existing parent is a writable folder. Nothing is created."""
    path = Path(os.path.abspath(path))
    if kind == "file" and path.is_dir():
        return [Problem(OPTIONS, option, "a file path", f"{path} is an existing folder")]
    if kind == "folder" and path.exists() and not path.is_dir():
        return [Problem(OPTIONS, option, "a folder path", f"{path} is an existing file")]
    base = path if kind == "folder" and path.is_dir() else _first_existing(path.parent)
    if not base.is_dir():
        return [Problem(OPTIONS, option, "a path inside a folder", f"{base} is not a folder")]
    # os.access says yes to root even on read-only or virtual file systems: try a real file
    try:
        fd, tmp = tempfile.mkstemp(prefix=".eagle-write-test-", dir=base)
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        return [Problem(OPTIONS, option, "a writable location",
                        f"no file can be created in {base} ({exc.strerror or exc})")]
    return []


def check_input_folder(option: str, path: Path) -> list[Problem]:
    if Path(path).is_dir():
        return []
    found = "a file" if Path(path).exists() else "nothing"
    return [Problem(OPTIONS, option, "an existing folder", f"{found} at {path}")]


def check_input_file(option: str, path: Path | None) -> list[Problem]:
    if path is None or Path(path).is_file():
        return []
    found = "a folder" if Path(path).is_dir() else "nothing"
    return [Problem(OPTIONS, option, "an existing file", f"{found} at {path}")]


PathArg = str | os.PathLike[str] | None
Named = Iterable[tuple[str, PathArg]]


def same_path(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """`a` and `b` name the same file or folder: equal once made absolute with symlinks and '..' resolved,
    or (both existing) the same inode, e.g. a hard link or another spelling on a case-insensitive disk."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except (OSError, ValueError):  # one of them does not exist (yet), or an embedded NUL
        return False


def _named(pairs: Named | Mapping[str, PathArg]) -> list[tuple[str, Path]]:
    items = pairs.items() if isinstance(pairs, Mapping) else pairs
    return [(name, Path(p)) for name, p in items if p is not None]


def check_outputs_vs_inputs(
    outputs: Named | Mapping[str, PathArg],
    inputs: Named | Mapping[str, PathArg] = (),
    *,
    overwrite: bool | None = False,
    kind: str = "file",
) -> list[Problem]:
    """The output half of a command's one checking pass, run before any work; nothing is created.

    `outputs`: (option, path) pairs the command will write; `inputs`: (option, path) pairs it reads (files
    or folders). Either may be a dict; a None path (an output not asked for, an optional input) is
    skipped, and an option may appear more than once (e.g. the files a command writes into one folder,
    each named after the folder's option). Every output is checked for:

    - `check_output(option, path, kind)`: 'file' is not an existing folder, 'folder' not an existing file,
      and the nearest existing parent is a folder in which a file can really be created;
    - an existing output is refused unless `overwrite` is true ("an existing file is never replaced
      without --overwrite"); `overwrite=None` skips this, for outputs the command reuses on its own terms
      (a resumable run folder, a cache);
    - an output that is the same file as an input (`same_path`: symlinks, '..', hard links) is always
      refused, even with `overwrite`: `eagle compare a.json b.json --gt gt.json --json gt.json` must not
      destroy gt.json; with kind='folder', an input that is the folder itself is refused;
    - two outputs that are the same file (`--json x --per-query x`) are refused.

    Returns the problems (Problem("command line", option, expected, found)), to add to the command's
    other option problems and raise together with `raise_problems`. Write the outputs atomically
    (eagle_cli.utils.io.atomic_write_*), which turns a full disk into one `error:` line as well.
    """
    problems: list[Problem] = []
    ins = _named(inputs)
    seen: list[tuple[str, Path]] = []
    for option, path in _named(outputs):
        bad = check_output(option, path, kind)
        if not bad:
            for in_option, in_path in ins:
                if same_path(path, in_path):
                    bad.append(Problem(OPTIONS, option, f"a path other than the input {in_option} (an "
                                       "input is never replaced, even with --overwrite)",
                                       f"{path}, which {in_option} reads"))
                    break
        if not bad:
            for out_option, out_path in seen:
                if same_path(path, out_path):
                    bad.append(Problem(OPTIONS, option, f"a path other than {out_option}'s",
                                       f"{path}, which {out_option} writes too"))
                    break
        if not bad and overwrite is False and path.exists():
            what = "folder" if path.is_dir() else "file"
            bad.append(Problem(OPTIONS, option, f"a {kind} path that does not exist yet (or --overwrite "
                               "to replace it)", f"an existing {what} {path}"))
        problems += bad
        seen.append((option, path))
    return problems


@contextmanager
def second_interrupt_exits() -> Iterator[None]:
    """The first Ctrl-C raises KeyboardInterrupt as usual (the caller saves and reports); a second one,
    e.g. while worker processes shut down, exits at once with code 130."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.getsignal(signal.SIGINT)

    def again(signum: int, frame: object) -> None:
        sys.stderr.write("interrupted again: exiting now\n")
        sys.stderr.flush()
        os._exit(130)

    def first(signum: int, frame: object) -> None:
        signal.signal(signal.SIGINT, again)
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, first)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
