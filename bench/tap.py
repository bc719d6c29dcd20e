"""Captures: every burst crossing a wire, one JSON line each, in ``capture/<wire>.jsonl``.

Line 1 is a header (wire, protocol, line settings, ends, and ``t0``/``wall``: the monotonic
and the wall-clock time at which the capture began). Then one line per burst::

    {"t": 12345.678901, "from": "robot", "hex": "fafb0300..."}

``t`` is the bench's monotonic clock at the moment the bench read the burst from the
sending end. While drop or flip faults are active, deliveries are recorded as well, with
``"to"`` instead of ``"from"``, so a capture shows what each end really received.
Lines are gathered in memory and written out ``FLUSH_EVERY`` (100 ms) after the first of
them, in one write (at once past ``WRITE_AT`` characters), and on close, so ``prabench
sniff`` can follow them live; a bench that is killed loses at most the last 100 ms of its
capture. An idle capture costs nothing: no timer runs while nothing waits to be written.

A capture holds at most ``max_bytes`` (``bench.capture_max_bytes``; 0: no bound). A burst
that would take it past that is not recorded: the capture ends with one line saying so,
``{"truncated": true, "t": ..., "max_bytes": N}``, and records nothing more, while the wire
carries on. The file is created in the run directory by :class:`bench.safefiles.SafeDir`
(never through a planted symlink; mode ``bench.file_mode``).
"""

from __future__ import annotations

import json
import math
from typing import IO, Any, Callable

from core.clock import LoopClock, Timer
from bench.safefiles import SafeDir

FLUSH_EVERY = 0.1
#: Characters gathered that are written out at once, without waiting for the timer (a fast
#: unpaced wire), so a capture never holds much more than this in memory.
WRITE_AT = 1 << 16
#: Room kept for the closing ``truncated`` line, so a bounded capture never grows past
#: its bound (the line is about 70 bytes).
TRAILER_ROOM = 160


class Capture:
    """``name`` in ``directory``, started with its header line (``header`` plus ``t0`` and
    ``wall``); ``on_truncated(message)`` is told once when ``max_bytes`` is reached."""

    def __init__(self, directory: SafeDir, name: str, header: dict[str, Any],
                 clock: LoopClock, max_bytes: int = 0,
                 on_truncated: Callable[[str], None] | None = None) -> None:
        self.path = directory.join(name)
        self._clock = clock
        self._max_bytes = max_bytes
        self._on_truncated = on_truncated
        self._file: IO[str] | None = directory.create(name, "w", encoding="ascii",
                                                      buffering=1 << 16)
        first = json.dumps({"capture": 1, **header,
                            "t0": clock.now(), "wall": clock.wall()}) + "\n"
        self._file.write(first)
        self._file.flush()  # the header at once: a reader learns the protocol and ``t0``
        # what the bursts may still take (ASCII: characters are bytes)
        self._room = max_bytes - len(first) - TRAILER_ROOM if max_bytes else math.inf
        self.truncated = False
        self._lines: list[str] = []  # recorded, not yet written
        self._gathered = 0  # their length
        self._timer: Timer | None = None  # set while lines wait to be written

    def record(self, t: float, data: bytes, *, sender: str | None = None,
               receiver: str | None = None) -> None:
        if self._file is None or self.truncated or not data:
            return
        # Names are validated to [A-Za-z0-9_-], so plain formatting is valid JSON.
        who = f'"from":"{sender}"' if sender is not None else f'"to":"{receiver}"'
        line = f'{{"t":{t:.6f},{who},"hex":"{data.hex()}"}}\n'
        self._room -= len(line)
        if self._room < 0:
            self._truncate(t)
            return
        self._lines.append(line)
        self._gathered += len(line)
        if self._gathered >= WRITE_AT:
            self._write_out()
        elif self._timer is None:
            self._timer = self._clock.call_later(FLUSH_EVERY, self._tick)

    def _write_out(self) -> None:
        """What was recorded, to the file (one write of all the lines, then a flush)."""
        assert self._file is not None
        if self._lines:
            self._file.write("".join(self._lines))
            self._lines.clear()
            self._gathered = 0
        self._file.flush()

    def _truncate(self, t: float) -> None:
        """The bound is reached: the closing line, and nothing recorded from now on."""
        assert self._file is not None
        self.truncated = True
        self._lines.append(json.dumps({"truncated": True, "t": round(t, 6),
                                       "max_bytes": self._max_bytes},
                                      separators=(",", ":")) + "\n")
        self._write_out()
        if self._on_truncated is not None:
            self._on_truncated(f"{self.path}: capture limit of {self._max_bytes} bytes "
                               "reached (bench.capture_max_bytes); later bursts are not "
                               "recorded, the wire carries on")

    def _tick(self) -> None:
        self._timer = None
        if self._file is not None:
            self._write_out()

    def close(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        if self._file is not None:
            try:
                self._write_out()
            finally:
                self._file.close()
                self._file = None
