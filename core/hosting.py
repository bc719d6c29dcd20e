"""Hosting a program inside the bench: its core on the bench's clock, its ports in-process.

A program of the project (``mcu.kinematic``, ``mcu.decision``, ``ground.pheromone_server``)
runs either as its own process (``main(argv)``: real ports, the monotonic clock, a
blocking loop) or hosted by the bench (``hosted(argv, host)``): the very same argv parsed
by the very same parser, the same core built with the same configuration, but its ports
are the bench's wire ends (:class:`HostPort`) and its passes are timers on the bench's
clock (real or virtual, :mod:`core.clock`). So a wiring runs on virtual time with the
programs it names, and nothing about a program is configured twice (docs/architecture.md).

The contract, for a program module:

``hosted(argv: list[str], host: Host) -> HostedProgram``
    parse ``argv`` with :func:`parse_hosted` (a usage error is a :class:`HostError`, never
    an exit), open every port with ``host.open(url, baud)``, build the core and return
    the program, not yet started. Files named in ``argv`` are read relative to the
    current folder, which the host sets to the wiring's folder (as the supervisor does
    for a program's process).

:class:`HostedProgram`
    ``start()`` sets its first timer on ``host.clock``; ``stop()`` ends it as the program
    ends on SIGTERM (the kinematic MCU stops the robot) and logs its summary;
    ``status()`` is a small dict for ``prabench status``; ``core`` is its sans-I/O core
    (what experiments read: the navigator's counters, the pose).

Logging: a hosted program logs through its usual :mod:`logging` logger; the host sends
those records to ``<run-dir>/logs/<name>.log`` stamped with the bench clock's time.
"""

from __future__ import annotations

import argparse
import contextlib
import io
from collections.abc import Callable
from typing import Any, Protocol


class HostError(Exception):
    """A hosted program cannot start (bad arguments, a file it cannot read, a port that is
    not the bench's): one line, like the program's own error exit."""


class HostClock(Protocol):
    def now(self) -> float: ...

    def call_at(self, when: float, callback: Callable[..., Any], *args: Any) -> Any: ...

    def call_later(self, delay: float, callback: Callable[..., Any], *args: Any) -> Any: ...


class HostPort(Protocol):
    """A wire end as a hosted program sees it: pyserial's non-blocking calls.

    ``read(size)`` returns what has arrived (at most ``size`` bytes, possibly none);
    ``write(data)`` puts bytes on the wire at the clock's now; ``in_waiting`` counts what
    is buffered. ``on_data``, if set, is called (on the clock) when bytes arrive, for
    programs that answer as soon as a request is complete rather than at their next pass.
    ``baudrate`` is the speed the program opened the port at (the wire checks it against
    its own, as it does for a pty).
    """

    name: str
    baudrate: int
    on_data: Callable[[], None] | None

    @property
    def in_waiting(self) -> int: ...

    def read(self, size: int = 1) -> bytes: ...

    def write(self, data: bytes) -> int: ...

    def close(self) -> None: ...


class Host(Protocol):
    """What the bench lends a hosted program."""

    clock: HostClock

    def open(self, url: str, baud: int) -> HostPort:
        """The wire end that ``url`` (an expanded ``{ports.<wire>.<end>}``) names;
        :class:`HostError` for anything else."""
        ...


class HostedProgram(Protocol):
    core: Any

    def start(self) -> None: ...

    def stop(self) -> None: ...

    def status(self) -> dict[str, Any]: ...


def parse_hosted(parser: argparse.ArgumentParser, argv: list[str]) -> argparse.Namespace:
    """``parser.parse_args(argv)`` for a hosted program: a usage error (or ``--help``) is a
    :class:`HostError` carrying argparse's message instead of an exit of the bench."""
    err = io.StringIO()
    try:
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(err):
            return parser.parse_args(argv)
    except SystemExit:
        lines = [line for line in err.getvalue().splitlines() if line.strip()]
        raise HostError(lines[-1] if lines else "bad arguments") from None
