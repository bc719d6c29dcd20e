"""The one rule for every number the bench takes from outside: a file (wiring, world,
scenario, kin.yaml, maps, tables), the command line or the control socket.

A number is accepted when it is a real number (not a boolean, not text that merely looks
like one), finite, an integer where an integer is asked for, and inside its range; and its
text, when it comes as text, is short enough to convert (Python refuses integers of more
than 4300 digits with a traceback of its own: ``sys.int_info.default_max_str_digits``).
Every refusal is a :class:`NumberError` whose message says what was expected and what was
got, without a place: the caller adds ``file:line: path:`` or ``argument --x:``. Its
``reason`` says which part of the rule refused the value (``type``, ``finite``, ``integer``,
``size``, ``range``), so that a file loader can word it in its own style
(:meth:`NumberError.refusal`: ``must be between 0 and 1, got 1.5``).

    Range(0, 1).check(0.5)            -> 0.5
    Range(0, 1).check(float("nan"))   -> NumberError("expected a finite number, got nan")
    Range(1, 255, integer=True).parse("3")  -> 3
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

#: Longest numeric text taken: far beyond any real value, far below Python's 4300-digit
#: conversion limit (and its quadratic cost).
MAX_DIGITS = 100
#: Bits of the largest integer taken (about 10**100, as :data:`MAX_DIGITS`): a bigger one
#: would overflow a float, and could not even be shown (``repr`` refuses 4300 digits).
MAX_BITS = 333

#: The parts of the rule a value can fail, as :attr:`NumberError.reason` names them.
REASONS = ("type", "finite", "integer", "size", "range")


class NumberError(ValueError):
    """A value refused by a :class:`Range`; ``str()`` is the message, with no place.

    ``reason`` is the part of the rule that refused it (one of :data:`REASONS`), ``rule``
    the :class:`Range` (None when raised outside one)."""

    def __init__(self, message: str, reason: str = "range", rule: Range | None = None) -> None:
        super().__init__(message)
        self.reason, self.rule = reason, rule

    def refusal(self, got: str, kind: str | None = None) -> str:
        """The message in the style of the bench's file loaders: ``must be between 0 and
        1, got 1.5`` for a value out of range, ``expected a number, got 'x'`` otherwise.
        ``got`` is the value as the loader shows it; ``kind`` replaces the expected kind
        of a value of the wrong type (``a number`` where the rule asks an integer)."""
        rule = self.rule or Range()
        if self.reason == "range":
            return f"must be {rule.words()}, got {got}"
        if self.reason != "integer" and kind:
            return f"expected {kind}, got {got}"
        return f"expected {'an integer' if rule.integer else 'a number'}, got {got}"


def _too_big(value: Any) -> bool:
    return type(value) is int and value.bit_length() > MAX_BITS


def shown(value: Any) -> str:
    """A value as a message shows it: ``3600`` not ``3600.0``, text quoted, long text cut."""
    if _too_big(value):
        return f"an integer of {value.bit_length()} bits"
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e16:
        return str(int(value))
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


@dataclass(frozen=True)
class Range:
    """The numbers one setting takes: ``low..high`` (each end included unless ``*_open``;
    no bound where infinite), integers only with ``integer``."""

    low: float = -math.inf
    high: float = math.inf
    integer: bool = False
    low_open: bool = False
    high_open: bool = False

    def describe(self) -> str:
        """``0..1``, ``> 0``, ``>= 1``, ``<= 60``, or ``any`` — for messages."""
        lo, hi = not math.isinf(self.low), not math.isinf(self.high)
        if lo and hi and not (self.low_open or self.high_open):
            return f"{shown(self.low)}..{shown(self.high)}"
        parts = []
        if lo:
            parts.append(f"{'>' if self.low_open else '>='} {shown(self.low)}")
        if hi:
            parts.append(f"{'<' if self.high_open else '<='} {shown(self.high)}")
        return " and ".join(parts) or "any"

    def words(self) -> str:
        """As :meth:`describe`, with ``between 0 and 1`` for a closed range: the wording of
        the file loaders' ``must be ...`` messages."""
        if self.closed():
            return f"between {shown(self.low)} and {shown(self.high)}"
        return self.describe()

    def closed(self) -> bool:
        """Whether both ends are finite and included."""
        return not (self.low_open or self.high_open or math.isinf(self.low)
                    or math.isinf(self.high))

    def check(self, value: Any, as_written: str | None = None) -> int | float:
        """``value`` as an int (``integer``) or a float; :class:`NumberError` otherwise
        (showing ``as_written``, the text it came from, if any)."""
        kind = "an integer" if self.integer else "a number"
        if type(value) not in (int, float):  # type(), not isinstance(): True is no number
            raise NumberError(f"expected {kind}, got {shown(value)}", "type", self)
        if isinstance(value, float) and not math.isfinite(value):
            raise NumberError("expected a finite number, got "
                              + (repr(as_written) if as_written else shown(value)),
                              "finite", self)
        if _too_big(value):  # before float(): it would overflow
            raise NumberError(f"expected {kind} of at most {MAX_DIGITS} digits, got "
                              f"{shown(value)}", "size", self)
        if self.integer and not float(value).is_integer():
            raise NumberError(f"expected an integer, got {as_written or shown(value)}",
                              "integer", self)
        below = value <= self.low if self.low_open else value < self.low
        above = value >= self.high if self.high_open else value > self.high
        if below or above:
            raise NumberError(f"{as_written or shown(value)} is "
                              f"{'outside' if self.closed() else 'not'} {self.describe()}",
                              "range", self)
        return int(value) if self.integer else float(value)

    def takes(self, value: Any) -> bool:
        """Whether :meth:`check` takes ``value``: for a loader that words its own message."""
        try:
            self.check(value)
        except NumberError:
            return False
        return True

    def parse(self, text: str) -> int | float:
        """A number from text (the command line, a text file): as :meth:`check`, after the
        text is read as an integer (only that, for ``integer``) or a decimal number."""
        word = text.strip()
        kind = "an integer" if self.integer else "a number"
        if len(word) > MAX_DIGITS:
            raise NumberError(f"expected {kind}, got text of {len(word)} characters", "size",
                              self)
        try:
            value: int | float = int(word)
        except ValueError:
            try:
                if self.integer:
                    raise ValueError(word)
                value = float(word)
            except ValueError:
                raise NumberError(f"expected {kind}, got {shown(text)}", "type",
                                  self) from None
        return self.check(value, word)


def finite(value: Any, low: float = -math.inf, high: float = math.inf,
           integer: bool = False) -> int | float:
    """:meth:`Range.check` in one call, for a range used once."""
    return Range(low, high, integer).check(value)
