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


class DependencyError(EagleError):
    """An optional dependency or weight file is missing."""
