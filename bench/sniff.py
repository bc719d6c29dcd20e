"""``prabench sniff``: print a wire's capture as hex + ASCII, following it live.

Every burst shows its time since the capture began, its sender and its bytes. For a wire
whose ``protocol`` has a codec in :mod:`wires.registry`, each sender's bytes also go
through that codec and every decoded frame is printed under the burst that completed it.

A sniff starts at the capture's first burst, at its end (``--follow``: only what comes
next) or ``--since S`` seconds before its newest burst (:func:`start_offset`); the
header line is always read, for the protocol's decoder.
"""

from __future__ import annotations

import json
import os
from typing import Callable, Iterator, TextIO

from core.clock import MonotonicClock
from core.errors import BenchError
from wires import registry
from wires.raw import hex_ascii

POLL_EVERY = 0.1


def capture_path(run_dir: str, wire: str) -> str:
    return os.path.join(run_dir, "capture", f"{wire}.jsonl")


def _burst_time(line: bytes) -> float | None:
    """The ``t`` of a capture's burst line (None for anything else)."""
    try:
        rec = json.loads(line)
        return float(rec["t"]) if isinstance(rec, dict) and "capture" not in rec else None
    except (ValueError, KeyError, TypeError):
        return None


def start_offset(path: str, since: float | None) -> tuple[int, int]:
    """Where a sniff of ``path`` starts after the header: ``(byte offset, lines skipped)``.

    ``since`` None: after the last complete line (only what comes next). Else the first
    burst line whose ``t`` is at most ``since`` seconds before the newest burst's (the
    capture's own monotonic clock, so a finished capture is cut the same way as a live
    one). A capture without a complete header line starts at 0."""
    with open(path, "rb") as f:
        header = f.readline()
        if not header.endswith(b"\n"):
            return 0, 0
        body = f.tell()
        cut = None
        if since is not None:
            times = (_burst_time(line) for line in f if line.endswith(b"\n"))
            newest = max((t for t in times if t is not None), default=None)
            cut = None if newest is None else newest - since
            f.seek(body)
        offset, skipped = body, 0
        for line in f:
            if not line.endswith(b"\n"):
                break
            if cut is not None and (t := _burst_time(line)) is not None and t >= cut:
                break
            offset += len(line)
            skipped += 1
    return offset, skipped


def follow_lines(path: str, follow: bool, keep_going: Callable[[], bool],
                 clock: MonotonicClock, offset: int = 0) -> Iterator[str]:
    """Complete lines of ``path``; with ``follow``, wait for more while ``keep_going()``.
    With ``offset`` (from :func:`start_offset`), the first line, then from that byte on."""
    with open(path, "rb") as f:
        if offset:
            yield f.readline().decode("ascii", errors="replace")
            f.seek(offset)
        partial = b""
        while True:
            chunk = f.readline()
            if chunk:
                partial += chunk
                if partial.endswith(b"\n"):
                    yield partial.decode("ascii", errors="replace")
                    partial = b""
                continue
            if not follow or not keep_going():
                return
            clock.sleep(POLL_EVERY)


def render(lines: Iterator[str], out: TextIO, source: str, skipped: int = 0) -> int:
    """Print a capture; returns the number of bursts shown. ``skipped``: how many lines
    after the header ``lines`` leaves out (for the line numbers in messages)."""
    header: dict | None = None
    decoders: dict[str, object] = {}
    info = None
    bursts = 0
    for index, line in enumerate(lines, 1):
        lineno = index if index == 1 else index + skipped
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
        if isinstance(rec, dict) and rec.get("truncated") is True:  # bench/tap.py's last line
            out.write(f"# capture truncated at {rec.get('max_bytes')} bytes: nothing more "
                      "was recorded\n")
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
