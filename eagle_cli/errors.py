"""User-facing errors: the CLI prints them without a traceback and exits non-zero."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Problem:
    """One problem in an input file: where it is, what was expected, what was found."""

    file: str
    path: str  # JSON path, e.g. videos[3].clips[0].annotations[1].query_sets["2"].response_track[5].width
    expected: str
    found: str

    def __str__(self) -> str:
        loc = f"{self.file}: {self.path}" if self.path else self.file
        return f"{loc}: expected {self.expected}, found {self.found}"


class EagleError(Exception):
    """An error the user can act on. `problems` lists every problem found, not just the first."""

    exit_code = 2

    def __init__(self, message: str, problems: list[Problem] | None = None) -> None:
        super().__init__(message)
        self.message = message
        self.problems = list(problems or [])

    def render(self, max_problems: int = 50) -> str:
        lines = [self.message]
        for p in self.problems[:max_problems]:
            lines.append(f"  - {p}")
        if len(self.problems) > max_problems:
            lines.append(f"  ... and {len(self.problems) - max_problems} more problem(s)")
        return "\n".join(lines)


class InputError(EagleError):
    """Bad input file or argument."""


class OutputError(InputError, OSError):
    """An output file could not be written (a full disk, a folder gone or made read-only during the run).

    The CLI prints it as one `error:` line (an EagleError); it is also an OSError with the original errno,
    strerror and filename, so code that already handles OSError from a write (a failed clip in preprocess,
    a shard merge) keeps doing so."""

    @classmethod
    def from_os_error(cls, target: object, exc: OSError, what: str = "cannot write") -> OutputError:
        reason = exc.strerror or str(exc) or type(exc).__name__
        err = cls(f"{target}: {what} ({reason})")
        err.errno, err.strerror, err.filename = exc.errno, exc.strerror, str(target)
        return err


class DependencyError(EagleError):
    """An optional dependency or weight file is missing."""
