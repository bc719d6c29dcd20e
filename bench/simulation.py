"""The simulation loop: steps the shared world and every device's physics on the bench clock.

Each step (default 10 ms) first advances the world (people walk, robots move by the wheel
speeds their devices set), then lets every device ``tick(dt)``: read what happened, update
its sensors and odometry, and set its wheels for the next step. Steps are scheduled on a
fixed grid (``t0 + k·step``), so late wake-ups do not accumulate drift; if the loop falls
more than MAX_CATCH_UP steps behind, the world jumps ahead (counted in ``skipped``) rather than
running faster than real time to catch up.
"""

from __future__ import annotations

from typing import Any, Protocol

from core.clock import LoopClock, Timer

MAX_CATCH_UP = 50  # steps (0.5 s at 10 ms) run back to back after a stall; beyond: skip


class Ticking(Protocol):
    def tick(self, dt: float) -> None: ...


class Simulation:
    def __init__(self, world: Any, clock: LoopClock, step: float = 0.01) -> None:
        if step <= 0:
            raise ValueError(f"simulation step must be positive, not {step}")
        self.world = world
        self.step = step
        self._clock = clock
        self._devices: list[Ticking] = []
        self._timer: Timer | None = None
        self._next = 0.0
        self.steps = 0
        self.skipped = 0

    def add(self, device: Ticking) -> None:
        self._devices.append(device)

    def start(self) -> None:
        self._next = self._clock.now() + self.step
        self._timer = self._clock.call_at(self._next, self._run)

    def _run(self) -> None:
        now = self._clock.now()
        behind = int((now - self._next) / self.step)
        if behind > MAX_CATCH_UP:
            self.skipped += behind
            self._next += behind * self.step
        while self._next <= now:
            self.advance(self.step)
            self._next += self.step
        self._timer = self._clock.call_at(self._next, self._run)

    def advance(self, dt: float) -> None:
        """One step of the world and every device (also usable without a clock, in tests)."""
        self.world.step(dt)
        for device in self._devices:
            device.tick(dt)
        self.steps += 1

    def stop(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
