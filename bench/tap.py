"""Captures: every burst crossing a wire, one JSON line each, in ``capture/<wire>.jsonl``.

Line 1 is a header (wire, protocol, line settings, ends, and ``t0``/``wall``: the monotonic
and the wall-clock time at which the capture began). Then one line per burst::

    {"t": 12345.678901, "from": "robot", "hex": "fafb0300..."}

``t`` is the bench's monotonic clock at the moment the bench read the burst from the
sending end. While drop or flip faults are active, deliveries are recorded as well, with
``"to"`` instead of ``"from"``, so a capture shows what each end really received.
Lines are buffered and flushed every 100 ms, so ``prabench sniff`` can follow them live.
"""

from __future__ import annotations

import json
import os
from typing import Any, TextIO

from bench.clock import LoopClock, Timer

FLUSH_EVERY = 0.1


class Capture:
    def __init__(self, path: str, header: dict[str, Any], clock: LoopClock) -> None:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        self.path = path
        self._clock = clock
        self._file: TextIO | None = open(path, "w", encoding="ascii", buffering=1 << 16)
        self._file.write(json.dumps({"capture": 1, **header,
                                     "t0": clock.now(), "wall": clock.wall()}) + "\n")
        self._dirty = True
        self._timer: Timer | None = clock.call_later(FLUSH_EVERY, self._tick)

    def record(self, t: float, data: bytes, *, sender: str | None = None,
               receiver: str | None = None) -> None:
        if self._file is None or not data:
            return
        # Names are validated to [A-Za-z0-9_-], so plain formatting is valid JSON.
        who = f'"from":"{sender}"' if sender is not None else f'"to":"{receiver}"'
        self._file.write(f'{{"t":{t:.6f},{who},"hex":"{data.hex()}"}}\n')
        self._dirty = True

    def _tick(self) -> None:
        if self._file is None:
            return
        if self._dirty:
            self._file.flush()
            self._dirty = False
        self._timer = self._clock.call_later(FLUSH_EVERY, self._tick)

    def close(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        if self._file is not None:
            self._file.close()
            self._file = None
