"""One timer for all lanes: wake when the earliest lane has a byte due, serve every due lane.

A timer per lane would cost one event-loop wakeup per byte per lane (~1,000/s at 9600 baud);
sharing one timer lets a single wakeup serve every lane that is due, so 64 busy wires cost
roughly what one does in wakeups. Entries in the heap are lazily invalidated: a lane keeps
the due time it was armed for, and stale heap entries are skipped.
"""

from __future__ import annotations

import heapq
import itertools
from typing import Protocol

from core.clock import LoopClock, Timer


class Schedulable(Protocol):
    def next_due(self) -> float | None: ...

    def serve(self, now: float) -> None: ...


class Scheduler:
    """Serves :class:`Schedulable` items at (or just after) their due times."""

    def __init__(self, clock: LoopClock, min_interval: float = 0.0) -> None:
        self._clock = clock
        self._heap: list[tuple[float, int, Schedulable]] = []
        self._armed: dict[int, float] = {}  # id(item) -> due time of its live entry
        self._seq = itertools.count()
        self._timer: Timer | None = None
        self._timer_at = float("inf")
        self._min_interval = min_interval
        self._last_fire = float("-inf")

    @property
    def clock(self) -> LoopClock:
        return self._clock

    def kick(self, item: Schedulable) -> None:
        """``item`` may have become due earlier than it was armed for (new data)."""
        due = item.next_due()
        if due is None:
            return
        key = id(item)
        if self._armed.get(key, float("inf")) <= due:
            return
        self._armed[key] = due
        heapq.heappush(self._heap, (due, next(self._seq), item))
        self._arm()

    def _arm(self) -> None:
        if not self._heap:
            return
        at = max(self._heap[0][0], self._last_fire + self._min_interval)
        if at >= self._timer_at:
            return
        if self._timer is not None:
            self._timer.cancel()
        self._timer_at = at
        self._timer = self._clock.call_at(at, self._fire)

    def _fire(self) -> None:
        self._timer = None
        self._timer_at = float("inf")
        now = self._clock.now()
        self._last_fire = now
        heap, due_now = self._heap, []
        while heap and heap[0][0] <= now:
            due, _, item = heapq.heappop(heap)
            if self._armed.get(id(item)) == due:  # else a stale entry
                del self._armed[id(item)]
                due_now.append(item)
        # Serve only what was due when the timer fired: an item made due by serving another
        # (an in-process echo on an unpaced wire) waits for the next loop turn, so two
        # such devices can never monopolise the loop.
        for item in due_now:
            item.serve(now)
            self.kick(item)
        self._arm()

    def cancel_all(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
        self._timer = None
        self._timer_at = float("inf")
        self._heap.clear()
        self._armed.clear()

