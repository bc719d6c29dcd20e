"""argparse types for the numbers and values ``prabench`` takes on its command line.

Each raises :class:`argparse.ArgumentTypeError`, so argparse reports the bad value with
the argument's name (``argument --drop: 2 is outside 0..1``) and exits with status 2. The
numbers follow the one rule of :mod:`core.numbers`.
"""

from __future__ import annotations

import argparse
import math
from typing import Callable

from core.numbers import NumberError, Range

SIGNAL_WORDS = {"true": True, "false": False}


def argument(rule: Range) -> Callable[[str], int | float]:
    """An argparse type that takes the numbers ``rule`` takes."""
    def parse(text: str) -> int | float:
        try:
            return rule.parse(text)
        except NumberError as e:
            raise argparse.ArgumentTypeError(str(e)) from None
    return parse


def finite_float(low: float, high: float = math.inf) -> Callable[[str], float]:
    """An argparse type: a finite number in ``low..high`` (both included; no upper bound
    when ``high`` is infinite)."""
    return argument(Range(low, high))  # type: ignore[return-value]


def ranged_int(low: int, high: int | None) -> Callable[[str], int]:
    """An argparse type: an integer in ``low..high`` (no upper bound when ``high`` is None)."""
    return argument(Range(low, math.inf if high is None else high,  # type: ignore[return-value]
                          integer=True))


#: An argparse type: a finite number > 0.
positive_float = argument(Range(0, low_open=True))


def signal_value(text: str) -> int | float | bool:
    """An argparse type: a world signal's value, ``1``, ``0.5``, ``-3``, ``1e3``, ``true``
    or ``false`` (any case); integers stay integers. Text, NaN and infinities are refused."""
    word = text.strip().lower()
    if word in SIGNAL_WORDS:
        return SIGNAL_WORDS[word]
    try:
        return int(word)
    except ValueError:
        pass
    try:
        value = float(word)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected a number, true or false, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value
