"""One direction of a wire: pacing and faults, as a pure function of the times it is given.

A :class:`Lane` carries the bytes one endpoint sends to one other endpoint. It never reads
a clock: the relay passes ``now`` in, asks :meth:`Lane.next_due` when to come back, and
takes what :meth:`Lane.take_due` hands over. That keeps pacing and faults testable to the
microsecond without real time, and ready for a virtual clock.

Pacing (a UART line): a burst that arrives at ``t`` starts on the line when the line is
free, ``start = max(t, line_free)``; byte ``i`` of it is complete, and so deliverable, at
``start + (i + 1) * char_time``. Latency faults shift delivery, never the line itself, and
deliveries never overtake each other (a serial line does not reorder bytes).

Faults (seeded, reproducible): the drop and flip decisions are drawn from two private
PCG64 streams, one number per byte (flip: one per bit), in byte order. So the same seed and
the same byte stream give the same faults whatever the bursts' timing. Jitter is drawn once
per burst. A dropped byte still occupies its line time: it was sent, the receiver missed it.
While the lane is cut (``unplug``), bytes in and out are lost and counted.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from bench.config import FaultSettings

# Observer of each delivery: (now, due time of the first and of the last byte, count).
DeliveryObserver = Callable[[float, float, float, int], None]


@dataclass(slots=True)
class LaneStats:
    bytes_in: int = 0
    bytes_out: int = 0
    dropped: int = 0
    flipped_bits: int = 0
    lost_unplugged: int = 0
    collided: int = 0


@dataclass(slots=True)
class _Span:
    """A burst on the line: byte i is due at ``t0 + (i + 1) * char_time``; it occupies the
    line from ``start + i * char_time`` (``t0`` is ``start`` plus any latency)."""

    t0: float
    data: bytes
    start: float
    sent: int = 0


@dataclass(slots=True)
class _FaultStreams:
    drop: np.random.Generator
    flip: np.random.Generator
    jitter: np.random.Generator

    @classmethod
    def seeded(cls, seed: int) -> "_FaultStreams":
        ss = np.random.SeedSequence(seed)
        drop, flip, jitter = (np.random.Generator(np.random.PCG64(s)) for s in ss.spawn(3))
        return cls(drop, flip, jitter)


@dataclass
class Lane:
    """Bytes from ``src`` to ``dst`` over a line whose character lasts ``char_time`` s.

    ``char_time = 0`` turns pacing off: bytes are due as soon as they arrive (plus latency).
    ``data_bits`` bounds which bits a flip fault may invert.
    """

    src: str
    dst: str
    char_time: float
    seed: int = 0
    faults: FaultSettings = field(default_factory=FaultSettings)
    data_bits: int = 8
    observer: DeliveryObserver | None = None
    stats: LaneStats = field(default_factory=LaneStats)
    cut_until: float = float("-inf")

    def __post_init__(self) -> None:
        self._spans: deque[_Span] = deque()
        self._line_free = float("-inf")
        self._last_due = float("-inf")
        self._pending = 0
        self._rng = _FaultStreams.seeded(self.seed)

    @property
    def pending(self) -> int:
        """Bytes accepted but not yet delivered."""
        return self._pending

    def is_cut(self, now: float) -> bool:
        return now < self.cut_until

    def accept(self, now: float, data: bytes) -> None:
        """A burst left ``src`` at ``now``."""
        if not data:
            return
        self.stats.bytes_in += len(data)
        if self.is_cut(now):
            self.stats.lost_unplugged += len(data)
            return
        c = self.char_time
        start = max(now, self._line_free)
        self._line_free = start + len(data) * c
        delay = self.faults.latency
        if self.faults.jitter > 0:
            delay += float(self._rng.jitter.random()) * self.faults.jitter
        # Earliest t0 keeping this burst's first byte no earlier than the previous last.
        t0 = max(start + delay, self._last_due - c)
        self._last_due = t0 + len(data) * c
        self._spans.append(_Span(t0, data, start))
        self._pending += len(data)

    def corrupt(self, t_from: float, t_to: float, garble: Callable[[bytes], bytes]) -> int:
        """Replace the undelivered bytes on the line during [t_from, t_to) (a collision on a
        shared medium) with ``garble(bytes)``; returns how many bytes were hit."""
        c, hit = self.char_time, 0
        if c <= 0:
            return 0
        for span in self._spans:
            first = max(span.sent, int((t_from - span.start) // c))
            last = min(len(span.data), int(-(-(t_to - span.start) // c)))
            if first < last:
                span.data = span.data[:first] + garble(span.data[first:last]) + span.data[last:]
                hit += last - first
        self.stats.collided += hit
        return hit

    def next_due(self) -> float | None:
        """When the next byte becomes deliverable, or None when nothing is pending."""
        if not self._spans:
            return None
        span = self._spans[0]
        return span.t0 + (span.sent + 1) * self.char_time

    def take_due(self, now: float) -> bytes:
        """Every byte due by ``now``, after faults (may be empty if all were lost)."""
        out = bytearray()
        c = self.char_time
        while self._spans:
            span = self._spans[0]
            n_total = len(span.data)
            if c > 0:
                # Small epsilon: a timer firing at exactly the due time must deliver.
                n_due = min(n_total, int((now - span.t0) / c + 1e-9))
            else:
                n_due = n_total if now >= span.t0 else 0
            if n_due <= span.sent:
                break
            chunk = span.data[span.sent:n_due]
            if self.observer is not None:
                self.observer(now, span.t0 + (span.sent + 1) * c, span.t0 + n_due * c, len(chunk))
            span.sent = n_due
            self._pending -= len(chunk)
            out += self._apply_faults(now, chunk)
            if n_due < n_total:
                break
            self._spans.popleft()
        return bytes(out)

    def _apply_faults(self, now: float, chunk: bytes) -> bytes:
        if self.is_cut(now):
            self.stats.lost_unplugged += len(chunk)
            return b""
        f = self.faults
        if f.flip > 0:
            flips = self._rng.flip.random((len(chunk), self.data_bits)) < f.flip
            if flips.any():
                weights = 1 << np.arange(self.data_bits, dtype=np.uint16)
                masks = (flips * weights).sum(axis=1).astype(np.uint8)
                chunk = (np.frombuffer(chunk, np.uint8) ^ masks).tobytes()
                self.stats.flipped_bits += int(flips.sum())
        if f.drop > 0:
            keep = self._rng.drop.random(len(chunk)) >= f.drop
            if not keep.all():
                self.stats.dropped += int(len(chunk) - keep.sum())
                chunk = np.frombuffer(chunk, np.uint8)[keep].tobytes()
        self.stats.bytes_out += len(chunk)
        return chunk
