"""Checking the plain data of a YAML file, reporting every problem at its line.

A loader walks the data with a :class:`Checker`, which knows the file, the line of each
path (``world.walls[2]`` -> 14, from :func:`core.files.read_yaml`) and collects
:class:`~core.errors.Problem` s. Each check takes ``(ck, value, path, ...)`` and returns
the checked value, or :data:`BAD` after reporting why (containers: None after reporting),
so that one pass finds every problem of a file::

    ck = Checker("world.yaml", lines, "world")
    got = mapping(ck, data, ck.path(), ("room", "walls"))
    x = number(ck, got.get("step", 0.01), ck.path("step"), 0, 1, lo_open=True)

Values are shown as :func:`describe` words them (``a mapping``, ``null``, ``'abc'``);
numbers follow the rule of :mod:`core.numbers`.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from core.errors import Problem
from core.numbers import NumberError, Range, shown

__all__ = ["BAD", "COORD_LIMIT", "Check", "Checker", "as_list", "coord", "describe",
           "identifier", "mapping", "number", "point", "tuple_of"]

COORD_LIMIT = 1e6  # mm: every coordinate of a bench file lies within ±1 km
BAD: Any = object()  # a check failed and has reported why

_NAME_RE = re.compile(r"[A-Za-z0-9_-]+")
_LAST_PART = re.compile(r"(\.[^.\[]*|\[\d+\])$")


class Checker:
    """Where problems go, and how a path finds its line.

    ``lines`` maps paths (without ``prefix``) to source lines; a path with no line of its
    own takes its nearest parent's (``walls[2][1]`` -> ``walls[2]`` -> ``walls``)."""

    def __init__(self, source: str, lines: Mapping[str, int], prefix: str = "") -> None:
        self.source, self.lines, self.prefix = source, lines, prefix
        self.problems: list[Problem] = []

    def path(self, *parts: str) -> str:
        """``prefix.part1.part2`` (a ``[i]`` part joins without a dot)."""
        return ".".join(p for p in (self.prefix, *parts) if p).replace(".[", "[")

    def err(self, path: str, message: str) -> None:
        """Report ``message`` about ``path``, at the line of the path or its parent."""
        line, probe = None, path
        while line is None:
            line = self.lines.get(probe)
            if not probe:
                break
            probe = _LAST_PART.sub("", probe) if _LAST_PART.search(probe) else ""
        self.problems.append(Problem(self.source, line, path or "(document)", message))


#: A check of one value: ``check(ck, value, path)`` -> the value, or :data:`BAD`.
Check = Callable[[Checker, Any, str], Any]


def describe(v: Any) -> str:
    """A value as a problem shows it: its kind for containers and null/true/false, its
    repr (cut at 40 characters) otherwise."""
    if isinstance(v, Mapping):
        return "a mapping"
    if isinstance(v, (list, tuple)):
        return "a list"
    if v is None or isinstance(v, bool):
        return {None: "null", True: "true", False: "false"}[v]
    if type(v) is int:  # repr() refuses an integer of thousands of digits
        return shown(v)
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def number(ck: Checker, v: Any, path: str, lo: float, hi: float,
           lo_open: bool = False) -> Any:
    """A finite int or float in ``lo..hi`` (``lo`` excluded with ``lo_open``), as a float
    (YAML's true is no number): the rule of :mod:`core.numbers`."""
    try:
        return Range(lo, hi, low_open=lo_open).check(v)
    except NumberError as e:
        ck.err(path, e.refusal(describe(v)))
        return BAD


def coord(ck: Checker, v: Any, path: str) -> Any:
    """A coordinate (mm) within ±:data:`COORD_LIMIT`."""
    return number(ck, v, path, -COORD_LIMIT, COORD_LIMIT)


def tuple_of(ck: Checker, v: Any, path: str, names: Sequence[str],
             checks: Sequence[Check]) -> Any:
    """A fixed-length list such as ``[x, y]`` (``names`` word its shape), each item
    passed through its check: a tuple of checked values, or :data:`BAD`."""
    shape = f"[{', '.join(names)}]"
    if not isinstance(v, (list, tuple)):
        ck.err(path, f"expected {shape}, got {describe(v)}")
        return BAD
    if len(v) != len(names):
        ck.err(path, f"expected {shape}, got a list of {len(v)}")
        return BAD
    out = tuple(check(ck, x, f"{path}[{i}]") for i, (x, check) in enumerate(zip(v, checks)))
    return BAD if BAD in out else out


def point(ck: Checker, v: Any, path: str) -> Any:
    """A point ``[x, y]`` of coordinates: an ``(x, y)`` tuple, or :data:`BAD`."""
    return tuple_of(ck, v, path, ("x", "y"), (coord, coord))


def as_list(ck: Checker, v: Any, path: str) -> list[Any] | None:
    """A list (null: empty), or None after reporting."""
    if v is None:
        return []
    if not isinstance(v, (list, tuple)):
        ck.err(path, f"expected a list, got {describe(v)}")
        return None
    return list(v)


def mapping(ck: Checker, v: Any, path: str, allowed: Sequence[str],
            required: Sequence[str] = ()) -> dict[Any, Any] | None:
    """A mapping (null: empty) with only ``allowed`` keys, or None after reporting.

    An unknown key or a missing required one is reported; the result keeps the allowed
    keys present."""
    if v is None:
        v = {}
    if not isinstance(v, Mapping):
        ck.err(path, f"expected a mapping, got {describe(v)}")
        return None
    for key in v:
        if key not in allowed:
            ck.err(f"{path}.{key}" if path else str(key),
                   f"unknown key (expected one of: {', '.join(allowed)})")
    for key in required:
        if key not in v:
            ck.err(path, f"missing required key {key!r}")
    return {k: x for k, x in v.items() if k in allowed}


def identifier(ck: Checker, v: Any, path: str, noun: str, pattern: re.Pattern[str] = _NAME_RE,
               allowed: str = "letters, digits, '_' and '-'") -> Any:
    """The name of a ``noun`` (a person, a robot...): by default letters, digits, ``_`` and
    ``-`` (``pattern``, described to the user as ``allowed``)."""
    if not isinstance(v, str) or not v:
        ck.err(path, f"expected a {noun} name, got {describe(v)}")
        return BAD
    if not pattern.fullmatch(v):
        ck.err(path, f"invalid {noun} name {v!r} ({allowed} only)")
        return BAD
    return v
