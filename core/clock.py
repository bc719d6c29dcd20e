"""Time for the bench and its programs, always injected, never read from ``time`` directly.

Two clocks share one small interface:

* :class:`LoopClock` — the bench's real-time clock: asyncio's monotonic loop time, timers
  on the event loop, and the loop's file-descriptor I/O (:class:`RealTimeIO`) for the
  endpoints that need it (ptys, serial devices, TCP).
* :class:`MonotonicClock` — for blocking programs (``mcu/``, ``ground/``, CLI followers):
  ``time.monotonic`` and a blocking ``sleep``.
* :class:`VirtualClock` — simulated time: timers fire in order as the caller advances
  time, so a run is deterministic and as fast as the CPU allows. It has no file-descriptor
  I/O (``real_time`` is False): on it, only in-process ends and programs can run.

Everything on the bench that needs time or I/O asks its clock, never the event loop, so the
one engine (the patch panel) runs on either clock (docs/architecture.md).

``wall()`` is the only place wall-clock time is read (captures record it once, in their
header, so monotonic timestamps can be related to real time).
"""

from __future__ import annotations

import asyncio
import heapq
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


class RealTimeIO(Protocol):
    """File-descriptor readiness callbacks: what only a real-time clock can offer."""

    def add_reader(self, fd: int, callback: Callable[[], None]) -> None: ...

    def remove_reader(self, fd: int) -> None: ...

    def add_writer(self, fd: int, callback: Callable[[], None]) -> None: ...

    def remove_writer(self, fd: int) -> None: ...

    def call_soon_threadsafe(self, callback: Callable[..., Any], *args: Any) -> None: ...


class LoopClock:
    """Monotonic time, timers and file-descriptor I/O of an asyncio event loop."""

    real_time = True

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

    def add_reader(self, fd: int, callback: Callable[[], None]) -> None:
        self._loop.add_reader(fd, callback)

    def remove_reader(self, fd: int) -> None:
        self._loop.remove_reader(fd)

    def add_writer(self, fd: int, callback: Callable[[], None]) -> None:
        self._loop.add_writer(fd, callback)

    def remove_writer(self, fd: int) -> None:
        self._loop.remove_writer(fd)

    def call_soon_threadsafe(self, callback: Callable[..., Any], *args: Any) -> None:
        """Run ``callback`` on the loop's thread (a reader thread hands its bytes over)."""
        self._loop.call_soon_threadsafe(callback, *args)


class MonotonicClock:
    """Blocking clock for programs that run without an event loop."""

    def now(self) -> float:
        return time.monotonic()

    def wall(self) -> float:
        return time.time()

    def sleep(self, delay: float) -> None:
        if delay > 0:
            time.sleep(delay)


class _VirtualTimer:
    __slots__ = ("cancelled",)

    def __init__(self) -> None:
        self.cancelled = False

    def cancel(self) -> None:
        self.cancelled = True


class VirtualClock:
    """Deterministic simulated time: timers fire in order when :meth:`run_until` advances.

    It has :class:`LoopClock`'s timer interface (``call_at``/``call_later`` returning a
    cancellable handle), so emulators and the simulation loop run on it unchanged; nothing
    waits for real time. Timers due at the same instant fire in the order they were set.
    ``wall()`` is a fixed epoch plus the simulated time, so captures stay reproducible.
    """

    EPOCH = 1_800_000_000.0
    real_time = False

    def __init__(self, start: float = 0.0) -> None:
        self._now = start
        self._queue: list[tuple[float, int, _VirtualTimer, Callable[..., Any], tuple]] = []
        self._seq = 0

    def now(self) -> float:
        return self._now

    def wall(self) -> float:
        return self.EPOCH + self._now

    def call_at(self, when: float, callback: Callable[..., Any], *args: Any) -> Timer:
        handle = _VirtualTimer()
        self._seq += 1
        heapq.heappush(self._queue, (max(when, self._now), self._seq, handle, callback, args))
        return handle

    def call_later(self, delay: float, callback: Callable[..., Any], *args: Any) -> Timer:
        return self.call_at(self._now + delay, callback, *args)

    def next_time(self) -> float | None:
        """When the earliest live timer is due (None: no timer)."""
        while self._queue and self._queue[0][2].cancelled:
            heapq.heappop(self._queue)
        return self._queue[0][0] if self._queue else None

    def run_until(self, when: float) -> None:
        """Fire every timer due up to ``when`` (including those they set), then stand at it."""
        while (due := self.next_time()) is not None and due <= when:
            _, _, handle, callback, args = heapq.heappop(self._queue)
            self._now = due
            callback(*args)
        self._now = max(self._now, when)
