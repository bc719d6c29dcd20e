"""Shared pieces of the benchmarks: CPU time, and the bare-timer baseline."""

from __future__ import annotations

import asyncio
import os
import resource
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def cpu_seconds() -> float:
    """User + system CPU of this process so far."""
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


async def timer_lateness(period: float, seconds: float) -> tuple[np.ndarray, float]:
    """Lateness (s) of bare event-loop timers on a ``period`` grid, and CPU per second.

    No bench at all: the floor that this machine and asyncio allow any timer-driven
    emitter, the baseline the bench's own figures are compared with.
    """
    loop = asyncio.get_running_loop()
    start = loop.time() + 0.01
    count = max(1, int(seconds / period))
    late = np.empty(count)
    done = asyncio.Event()

    def fire(i: int) -> None:
        late[i] = loop.time() - (start + i * period)
        if i + 1 < count:
            loop.call_at(start + (i + 1) * period, fire, i + 1)
        else:
            done.set()

    cpu0 = cpu_seconds()
    loop.call_at(start, fire, 0)
    await done.wait()
    return late, (cpu_seconds() - cpu0) / seconds
