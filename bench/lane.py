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

Silences (:meth:`Lane.take_runs`): the due bytes can also be handed over as *runs*, each a
stretch of bytes that were back to back on the line, with the line time its first byte
began (``start``) and its last byte was complete (``end``, its due time). The silence
between two runs is ``next.start - previous.end``, whenever the relay woke up; a receiver
that frames on silences (MODBUS RTU's t1.5 and t3.5) times them from these, not from when
it was served. A dropped byte keeps its line time (the line was busy). With pacing off
(``char_time = 0``) a byte has no duration: each burst is a run with ``start == end`` at
its due time (its arrival, plus latency), so the silences are those between the sender's
bursts as the bench read them, and a burst is never split.

A fault change applies to every byte not yet delivered (:meth:`Lane.set_faults`): each
queued burst is re-timed as if it had been sent under the new settings, its due time
``start + latency + u * jitter`` recomputed with its own jitter draw ``u`` (0 for a burst
sent without jitter), order kept. So clearing a latency or a jitter never leaves bytes
waiting for the old one, however large it was. An unplug (:meth:`Lane.unplug`) loses what
is in flight at once and ends at its time.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Callable, NamedTuple

import numpy as np

from bench.config import FaultSettings

# Observer of each delivery: (now, due time of the first and of the last byte, count).
DeliveryObserver = Callable[[float, float, float, int], None]


class Run(NamedTuple):
    """Bytes that were back to back on the line: the first began at ``start``, the last was
    complete at ``end`` (line times, in the lane's ``now`` units)."""

    data: bytes
    start: float
    end: float


#: Seconds within which two runs' line times count as back to back (float rounding of
#: latency-shifted due times; far below any character time).
_BACK_TO_BACK = 1e-9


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
    line from ``start + i * char_time`` (``t0`` is ``start`` plus any latency). ``u`` is
    its jitter draw in [0, 1), kept so that a fault change can re-time it."""

    t0: float
    data: bytes
    start: float
    u: float = 0.0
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

    def set_faults(self, faults: FaultSettings) -> None:
        """New fault settings, for the bytes queued too: every undelivered burst is re-timed
        from its line start with the new latency and jitter (its own draw), order kept."""
        self.faults = faults
        last_due = float("-inf")
        for span in self._spans:
            span.t0 = self._due_start(span.start, span.u, last_due)
            last_due = span.t0 + len(span.data) * self.char_time
        if self._spans:
            self._last_due = last_due

    def unplug(self, now: float, seconds: float) -> int:
        """Cut the lane for ``seconds`` from ``now``: the bytes in flight are lost now, those
        sent until then when they arrive. Returns how many were in flight."""
        self.cut_until = now + seconds
        lost = self._pending
        self.stats.lost_unplugged += lost
        self._spans.clear()
        self._pending = 0
        self._last_due = float("-inf")  # nothing left that a new burst must follow
        return lost

    def _due_start(self, start: float, u: float, last_due: float) -> float:
        """``t0`` of a burst on the line from ``start`` with jitter draw ``u``: its delay
        added, and its first byte no earlier than the previous burst's last (``last_due``),
        so that no byte overtakes another."""
        delay = self.faults.latency + u * self.faults.jitter
        return max(start + delay, last_due - self.char_time)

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
        u = float(self._rng.jitter.random()) if self.faults.jitter > 0 else 0.0
        t0 = self._due_start(start, u, self._last_due)
        self._last_due = t0 + len(data) * c
        self._spans.append(_Span(t0, data, start, u))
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

    def next_due(self, batch: int = 1) -> float | None:
        """When the next byte becomes deliverable, or None when nothing is pending.

        ``batch`` > 1: when the next ``batch`` bytes are, or the burst's last byte if that
        comes first (a receive FIFO's trigger level that never holds a burst's end)."""
        if not self._spans:
            return None
        span = self._spans[0]
        return span.t0 + min(span.sent + batch, len(span.data)) * self.char_time

    def take_due(self, now: float) -> bytes:
        """Every byte due by ``now``, after faults (may be empty if all were lost)."""
        out: list[bytes] = []
        c = self.char_time
        spans, observer, f = self._spans, self.observer, self.faults
        # runs once per delivery: without a fault to apply, the bytes go as they are
        clean = f.flip <= 0 and f.drop <= 0 and now >= self.cut_until
        while spans:
            span = spans[0]
            data, sent = span.data, span.sent
            n_total = len(data)
            if now < span.t0:  # not started (a stale wake-up for a burst re-timed later)
                break
            # Small epsilon: a timer firing at exactly the due time must deliver.
            n_due = min(n_total, int((now - span.t0) / c + 1e-9)) if c > 0 else n_total
            if n_due <= sent:
                break
            chunk = data if sent == 0 and n_due == n_total else data[sent:n_due]
            if observer is not None:
                observer(now, span.t0 + (sent + 1) * c, span.t0 + n_due * c, n_due - sent)
            span.sent = n_due
            self._pending -= n_due - sent
            if clean:
                self.stats.bytes_out += n_due - sent
                out.append(chunk)
            else:
                out.append(self._apply_faults(now, chunk))
            if n_due < n_total:
                break
            spans.popleft()
        return b"".join(out)  # one chunk is returned as it is, not copied

    def take_runs(self, now: float) -> list[Run]:
        """The bytes :meth:`take_due` would hand over, cut where the line was silent, each
        run with its line times (module docstring, Silences). Bytes lost to faults leave
        their run shorter but its times unchanged; a run of which nothing is left is not
        handed over."""
        runs: list[Run] = []
        c = self.char_time
        while self._spans:
            span = self._spans[0]
            n_total = len(span.data)
            if now < span.t0:
                n_due = 0
            elif c > 0:
                n_due = min(n_total, int((now - span.t0) / c + 1e-9))  # as in take_due
            else:
                n_due = n_total
            if n_due <= span.sent:
                break
            chunk = span.data[span.sent:n_due]
            start, end = span.t0 + span.sent * c, span.t0 + n_due * c
            if self.observer is not None:
                self.observer(now, start + c, end, len(chunk))
            span.sent = n_due
            self._pending -= len(chunk)
            data = self._apply_faults(now, chunk)
            if runs and start <= runs[-1].end + _BACK_TO_BACK:
                last = runs[-1]
                runs[-1] = Run(last.data + data, last.start, end)
            else:
                runs.append(Run(data, start, end))
            if n_due < n_total:
                break
            self._spans.popleft()
        return [run for run in runs if run.data]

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
