"""Time for the bench and its programs, always injected, never read from ``time`` directly.

Two clocks share one small interface:

* :class:`LoopClock` — the bench's clock: asyncio's monotonic loop time, with timers on the
  event loop. A virtual-time loop can later stand in for it without touching its users.
* :class:`MonotonicClock` — for blocking programs (``mcu/``, ``ground/``, CLI followers):
  ``time.monotonic`` and a blocking ``sleep``.

``wall()`` is the only place wall-clock time is read (captures record it once, in their
header, so monotonic timestamps can be related to real time).
"""

from __future__ import annotations

import asyncio
import time
from typing import Any, Callable, Protocol


class Timer(Protocol):
    def cancel(self) -> None: ...


class Clock(Protocol):
    """What every time-dependent part of the bench is given."""

    def now(self) -> float:
        """Monotonic seconds."""
        ...

    def wall(self) -> float:
        """Seconds since the Unix epoch (for headers and logs only)."""
        ...


class LoopClock:
    """Monotonic time and timers of an asyncio event loop."""

    def __init__(self, loop: asyncio.AbstractEventLoop | None = None) -> None:
        self._loop = loop or asyncio.get_running_loop()

    @property
    def loop(self) -> asyncio.AbstractEventLoop:
        return self._loop

    def now(self) -> float:
        return self._loop.time()

    def wall(self) -> float:
        return time.time()

    def call_at(self, when: float, callback: Callable[..., Any], *args: Any) -> Timer:
        return self._loop.call_at(when, callback, *args)

    def call_later(self, delay: float, callback: Callable[..., Any], *args: Any) -> Timer:
        return self._loop.call_later(delay, callback, *args)

    async def sleep(self, delay: float) -> None:
        await asyncio.sleep(delay)


class MonotonicClock:
    """Blocking clock for programs that run without an event loop."""

    def now(self) -> float:
        return time.monotonic()

    def wall(self) -> float:
        return time.time()

    def sleep(self, delay: float) -> None:
        if delay > 0:
            time.sleep(delay)
