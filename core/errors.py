"""The bench's exception family: every error the bench raises derives from BenchError."""

from __future__ import annotations

from dataclasses import dataclass


class BenchError(Exception):
    """Base of every error raised by the bench (config, endpoints, control)."""


class EndpointError(BenchError):
    """An endpoint could not be opened or used (missing device, refused URL, port in use)."""


class ControlError(BenchError):
    """A control-socket request failed (no bench running, unknown wire, bad value)."""


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a file the bench reads, located at a line when known."""

    source: str
    line: int | None
    path: str
    message: str

    def __str__(self) -> str:
        where = self.source if self.line is None else f"{self.source}:{self.line}"
        return f"{where}: {self.path}: {self.message}"


class ProblemsError(BenchError):
    """A file is unreadable or invalid; ``str()`` lists every problem, one per line."""

    def __init__(self, problems: list[Problem]) -> None:
        self.problems = list(problems)
        super().__init__("\n".join(map(str, self.problems)))

    def __reduce__(self):  # keep .problems when pickled (e.g. sent to another process)
        return (type(self), (self.problems,))
