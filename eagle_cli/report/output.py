"""Where `eagle report` writes: OUT/index.html and OUT/img/*.png.

The paths are checked before any work (`output_problems`): OUT is a folder that can be written, new or
empty or holding an earlier eagle report (whose page and pictures a rerun replaces, as before); a page
that is not an eagle report is never replaced; no input is OUT, its page or inside its img/, and OUT is
not inside a data folder (the frame cache, the per-query records). The report is written into a staging
folder first (`staged_output`) and moved into place at the end, so a run that fails (a bad input found
late, a full disk) leaves OUT as it was and no temporary file behind.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from eagle_cli.errors import EagleError, Problem
from eagle_cli.inputs import OPTIONS, check_outputs_vs_inputs

INDEX, IMG = "index.html", "img"
GENERATOR = '<meta name="generator" content="eagle report">'
_UMASK = os.umask(0)
os.umask(_UMASK)


def is_report_page(path: Path) -> bool:
    """Whether `path` is a page `eagle report` wrote (its generator tag, or the title older pages have)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(2048)
    except OSError:
        return False
    return GENERATOR.encode() in head or b"<title>eagle report: " in head


def _real(p: Path) -> str:
    return os.path.realpath(p)


def _inside(child: Path, parent: Path) -> bool:
    c, p = _real(child), _real(parent)
    return c == p or c.startswith(p.rstrip(os.sep) + os.sep)


def output_problems(out: Path, inputs: list[tuple[str, Path]], data_folders: list[tuple[str, Path]]
                    ) -> list[Problem]:
    """Problems of `--out` OUT: see the module docstring. inputs: (option, path) of every input file or
    folder; data_folders: (option, folder) that OUT may not be inside."""
    # a folder that can be written and is none of the inputs; its page is checked below (overwrite=None)
    problems = check_outputs_vs_inputs({"--out": out}, inputs, overwrite=None, kind="folder")
    if problems:
        return problems
    index, img = out / INDEX, out / IMG
    ours = is_report_page(index)
    fresh = "a new or empty folder, or one with an earlier eagle report"
    if index.is_dir():
        problems.append(Problem(OPTIONS, "--out", f"a folder where {INDEX} can be written",
                                f"{index} is a folder"))
    elif index.exists() and not ours:
        problems.append(Problem(OPTIONS, "--out", fresh,
                                f"{index}, which is not an eagle report page (it is never replaced)"))
    if img.exists() and not img.is_dir():
        problems.append(Problem(OPTIONS, "--out", f"a folder where {IMG}/ can hold the pictures",
                                f"{img} is a file"))
    elif img.is_dir() and not ours and any(img.iterdir()):
        problems.append(Problem(OPTIONS, "--out", fresh,
                                f"{img}/ holds files and {INDEX} is not an eagle report page"))
    for option, p in inputs:
        if _real(p) == _real(index) or _inside(p, img):
            problems.append(Problem(OPTIONS, option, f"an input outside what the report writes ({index}, "
                                    f"{img}/)", str(p)))
    for option, folder in data_folders:
        if folder.is_dir() and _inside(out, folder) and _real(out) != _real(folder):
            problems.append(Problem(OPTIONS, "--out", f"a folder outside the {option} folder {folder}",
                                    str(out)))
    return problems


def _remove_empty(folders: list[Path]) -> None:
    """Remove the folders (deepest first) while they are empty: the parents a failed run made."""
    for d in folders:
        if not d.is_dir():
            continue
        try:
            d.rmdir()
        except OSError:
            return


def _commit(stage: Path, out: Path) -> None:
    """Move the staged page and pictures into OUT (a new OUT: the staging folder becomes OUT)."""
    if stage.parent != out:
        os.chmod(stage, 0o777 & ~_UMASK)  # mkdtemp makes 0700; a report folder is readable like any other
        os.rename(stage, out)
        return
    staged_img = stage / IMG
    if staged_img.is_dir():
        (out / IMG).mkdir(exist_ok=True)
        for f in sorted(staged_img.iterdir()):
            os.replace(f, out / IMG / f.name)
    os.replace(stage / INDEX, out / INDEX)  # last: the page appears once its pictures are there


@contextmanager
def staged_output(out: Path) -> Iterator[Path]:
    """Yield an empty staging folder for index.html and img/; when the block succeeds its files go into
    OUT. On any error the staging folder and the parents this made are removed; an OSError (a full disk)
    becomes one EagleError."""
    out = Path(os.path.abspath(out))
    created = [d for d in (out, *out.parents) if not d.exists()]
    done = False
    stage: Path | None = None
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.report-", dir=out if out.is_dir() else out.parent))
        yield stage
        _commit(stage, out)
        done = True
    except OSError as exc:
        raise EagleError(f"{out}: cannot write the report ({exc.strerror or exc}); nothing was written"
                         ) from None
    finally:
        if stage is not None and stage.exists():
            shutil.rmtree(stage, ignore_errors=True)
        if not done:
            _remove_empty(created)
