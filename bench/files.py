"""Reading the bench's text files (wiring, world, scenarios, settings) with errors that name
the line."""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import TypeVar

from bench.errors import BenchError, Problem, ProblemsError


class UnreadableFile(BenchError):
    """A file that cannot be read, or is not UTF-8 (``line`` of the bad byte, or None)."""

    def __init__(self, line: int | None, message: str) -> None:
        super().__init__(message)
        self.line = line
        self.message = message


def read_text(path: str | os.PathLike) -> str:
    """The UTF-8 text of ``path``; :class:`UnreadableFile` otherwise."""
    try:
        with open(path, "rb") as f:
            data = f.read()
    except (OSError, ValueError) as e:  # ValueError: a NUL in the path
        raise UnreadableFile(None, f"cannot read file: {getattr(e, 'strerror', None) or e}") \
            from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise UnreadableFile(data.count(b"\n", 0, e.start) + 1,
                             f"not valid UTF-8 (byte 0x{data[e.start]:02x} at offset "
                             f"{e.start})") from None


T = TypeVar("T")


def load_file(path: str | os.PathLike, parse: Callable[[str, str], T],
              error: type[ProblemsError]) -> T:
    """``parse(text, source)`` of the UTF-8 file at ``path``; an unreadable file raises
    ``error`` with one ``source[:line]: (document): message`` problem."""
    source = os.fsdecode(path)
    try:
        text = read_text(path)
    except UnreadableFile as e:
        raise error([Problem(source, e.line, "(document)", e.message)]) from None
    return parse(text, source)
