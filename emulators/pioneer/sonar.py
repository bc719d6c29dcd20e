"""Sonar firing as ARCOS does it: one disc per array every sonar cycle (40 ms default).

Pioneer 3 manual p42: "one SONAR disc per array got polled every 40 milliseconds", so an
eight-disc array in its default sequence (1..8) reads any one disc every 320 ms, and the
arrays fire in parallel. POLLING #3 replaces the sequence (chars are sonar numbers 1–32;
1–8 array 1, 9–16 array 2, …); SONAR #28 turns arrays on and off. Each SIP carries "the
SONAR readings taken since the last" SIP (``report="new"``), or, as MobileSim does, the
latest reading of every disc (``report="all"``).
"""

from __future__ import annotations

from dataclasses import dataclass

DISCS_PER_ARRAY = 8


@dataclass
class SonarScheduler:
    """Which disc fires when; collects readings for the next SIP."""

    count: int  # 16 (P3-DX) or 32 (PeopleBot)
    cycle: float = 0.04
    report: str = "new"

    def __post_init__(self) -> None:
        if self.report not in ("new", "all"):
            raise ValueError(f"sonar report must be 'new' or 'all', not {self.report!r}")
        n_arrays = (self.count + DISCS_PER_ARRAY - 1) // DISCS_PER_ARRAY
        self.sequences: list[list[int]] = [
            list(range(a * DISCS_PER_ARRAY, min(self.count, (a + 1) * DISCS_PER_ARRAY)))
            for a in range(n_arrays)]
        self.enabled = [True] * n_arrays
        self._positions = [0] * n_arrays
        self._clock = 0.0
        self.latest: dict[int, int] = {}
        self._new: list[tuple[int, int]] = []

    @property
    def arrays(self) -> int:
        return len(self.sequences)

    def set_polling(self, numbers: bytes) -> None:
        """POLLING: 1-based disc numbers; an empty string disables all sonar."""
        seqs: list[list[int]] = [[] for _ in self.sequences]
        for n in numbers:
            if 1 <= n <= self.count:
                seqs[(n - 1) // DISCS_PER_ARRAY].append(n - 1)
        self.sequences = seqs
        self._positions = [0] * len(seqs)

    def set_enabled(self, mask: int) -> None:
        """SONAR: bit k enables array k (ARIA sends 1/0: all on / all off)."""
        if mask in (0, 1):
            self.enabled = [bool(mask)] * self.arrays
        else:
            self.enabled = [bool(mask >> k & 1) for k in range(self.arrays)]

    def due(self, dt: float) -> list[int]:
        """Discs that fire during the next ``dt`` seconds, in firing order."""
        self._clock += dt
        fired: list[int] = []
        while self._clock >= self.cycle:
            self._clock -= self.cycle
            for a, seq in enumerate(self.sequences):
                if self.enabled[a] and seq:
                    fired.append(seq[self._positions[a] % len(seq)])
                    self._positions[a] += 1
        return fired

    def record(self, number: int, range_mm: int) -> None:
        self.latest[number] = range_mm
        self._new.append((number, range_mm))

    def take_for_sip(self) -> tuple[tuple[int, int], ...]:
        """The readings the next SIP reports (and forget the "new" ones)."""
        if self.report == "all":
            out = tuple(sorted(self.latest.items()))
        else:
            # ARIA ignores the first of two readings of one disc in a SIP: keep the last.
            last: dict[int, int] = {}
            for number, rng in self._new:
                last.pop(number, None)
                last[number] = rng
            out = tuple(last.items())
        self._new.clear()
        return out

    @property
    def flags(self) -> int:
        """SIP FLAGS bits 1–4: arrays 1–4 enabled."""
        return sum(1 << (k + 1) for k, on in enumerate(self.enabled[:4]) if on)
