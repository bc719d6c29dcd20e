"""``prabench sniff``: print a wire's capture as hex + ASCII, following it live.

Every burst shows its time since the capture began, its sender and its bytes. For a wire
whose ``protocol`` has a codec in :mod:`wires.registry`, each sender's bytes also go
through that codec and every decoded frame is printed under the burst that completed it.
"""

from __future__ import annotations

import json
import os
from typing import Callable, Iterator, TextIO

from bench.clock import MonotonicClock
from bench.errors import BenchError
from wires import registry
from wires.raw import hex_ascii

POLL_EVERY = 0.1


def capture_path(run_dir: str, wire: str) -> str:
    return os.path.join(run_dir, "capture", f"{wire}.jsonl")


def follow_lines(path: str, follow: bool, keep_going: Callable[[], bool],
                 clock: MonotonicClock) -> Iterator[str]:
    """Complete lines of ``path``; with ``follow``, wait for more while ``keep_going()``."""
    with open(path, encoding="ascii", errors="replace") as f:
        partial = ""
        while True:
            chunk = f.readline()
            if chunk:
                partial += chunk
                if partial.endswith("\n"):
                    yield partial
                    partial = ""
                continue
            if not follow or not keep_going():
                return
            clock.sleep(POLL_EVERY)


def render(lines: Iterator[str], out: TextIO, source: str) -> int:
    """Print a capture; returns the number of bursts shown."""
    header: dict | None = None
    decoders: dict[str, object] = {}
    info = None
    bursts = 0
    for lineno, line in enumerate(lines, 1):
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as e:
            out.write(f"{source}:{lineno}: unreadable capture line: {e.msg}\n")
            continue
        if header is None:
            if not isinstance(rec, dict) or "capture" not in rec:
                raise BenchError(f"{source}:{lineno}: not a bench capture (no header line)")
            header = rec
            out.write(f"# wire {rec.get('wire')}  {rec.get('line')}  protocol "
                      f"{rec.get('protocol')}  ends {', '.join(rec.get('ends', {}))}\n")
            proto = rec.get("protocol", "raw")
            if proto != "raw":
                try:
                    info = registry.get(proto)
                except KeyError as e:
                    out.write(f"# {e.args[0]}: showing bytes only\n")
            continue
        try:
            data = bytes.fromhex(rec["hex"])
            t = float(rec["t"]) - float(header["t0"])
            who = f"{rec['from']} >" if "from" in rec else f"> {rec['to']}"
        except (KeyError, TypeError, ValueError) as e:
            out.write(f"{source}:{lineno}: unreadable capture line: {e}\n")
            continue
        bursts += 1
        dump = hex_ascii(data) or [""]
        out.write(f"{t:12.6f}  {who:<12} {dump[0]}\n")
        for more in dump[1:]:
            out.write(f"{'':26} {more}\n")
        if info is not None and "from" in rec:
            decoder = decoders.setdefault(rec["from"], info.decoder())
            decoder.feed(data)  # type: ignore[attr-defined]
            for frame in decoder.frames():  # type: ignore[attr-defined]
                out.write(f"{'':26} = {info.annotate(frame)}\n")
        out.flush()
    return bursts
