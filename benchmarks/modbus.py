"""MODBUS benchmark: one poll cycle against the wire-time minimum, and transactions/s.

A bench (on its own event-loop thread) runs one ``modbus_io`` emulator (module 1 = dio16,
module 2 = ai8) on the internal end of a wire; this process is the master on the wire's
pty, a raw-bytes master built on :mod:`wires.modbus_rtu` that reads each reply with a
timeout loop until its length is complete.

Poll cycle: read 16 DI from id 1 (FC 02), read 8 input registers from id 2 (FC 04),
write 16 coils to id 1 (FC 0F); the master keeps t3.5 of silence after each reply before
its next request, as the serial-line spec asks. With pacing on, at 9600 and 19200 baud on
an 8E1 line (11 bits a character), the cycle time (first request byte written to the last
reply byte read; median and p99) is compared with the wire-time minimum: every frame's
characters at 11 bits each, plus t3.5 after each request and between transactions
(5 × t3.5 per cycle), and with this line's floor, the characters plus the master's 2 gaps
(the emulator replies as soon as a request is complete by its length, without a t3.5 of
its own). With pacing off, transactions/s of back-to-back FC 02 requests.

    python benchmarks/modbus.py [--cycles 50] [--seconds 3] [--bauds 9600,19200]
"""

from __future__ import annotations

import argparse
import asyncio
import os
import select
import tempfile
import threading
import time

import common  # noqa: F401  (puts the project on sys.path)
import numpy as np

from core.clock import LoopClock
from bench.config import BenchSettings, EmulatorSpec, EndSpec, WireSpec, Wiring
from core.line import LineSettings
from bench.panel import Panel
from emulators.modbus_io import char_time, t35
from wires import modbus_rtu as mb

CYCLE = (
    (1, mb.ReadRequest(mb.READ_DISCRETE_INPUTS, 0, 16)),
    (2, mb.ReadRequest(mb.READ_INPUT, 0, 8)),
    (1, mb.WriteCoils(0, tuple(i % 3 == 0 for i in range(16)))),
)


def wiring(baud: int, pacing: bool) -> Wiring:
    ends = (EndSpec("bus", "io", "internal"), EndSpec("bus", "master", "pty"))
    line = LineSettings(baud=baud, parity="E")  # 8E1: 11 bits a character, as RTU asks
    wire = WireSpec("bus", ends, line_settings=line, pacing=pacing, protocol="modbus")
    emu = EmulatorSpec("io", "modbus_io", "bus", "io", {"baud": baud})
    return Wiring("<benchmark>", BenchSettings(), {"bus": wire}, {"io": emu}, {}, {})


class ThreadedBench:
    """The panel on its own event loop, so the master can block on the pty here."""

    def __init__(self, wiring_: Wiring) -> None:
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()

        async def start() -> Panel:
            panel = Panel(wiring_, tempfile.mkdtemp(prefix="prabench-modbus-"), LoopClock(),
                          report=lambda _m: None)
            await panel.start()
            return panel

        self.panel = asyncio.run_coroutine_threadsafe(start(), self.loop).result(10)

    def close(self) -> None:
        self.loop.call_soon_threadsafe(self.panel.stop)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(5)


class Master:
    """Raw RTU master on a pty: write a request, read its reply with a timeout loop."""

    def __init__(self, path: str, timeout: float = 1.0) -> None:
        self.fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        self.poller = select.poll()
        self.poller.register(self.fd, select.POLLIN)
        self.timeout = timeout

    def transact(self, unit: int, req: mb.Request) -> tuple[mb.Frame, float]:
        """The reply frame and the time its last byte was read."""
        os.write(self.fd, mb.encode_frame(unit, mb.encode_request(req)))
        buf = bytearray()
        deadline = time.monotonic() + self.timeout
        while True:
            sizes = mb.frame_lengths(buf, "response")
            if sizes and len(buf) >= sizes[0]:
                done = time.monotonic()
                frame = mb.Frame(buf[0], bytes(buf[1:sizes[0] - 2]))
                if mb.crc16(bytes(buf[:sizes[0]])) != 0:
                    raise RuntimeError(f"bad CRC in reply {buf.hex(' ')}")
                return frame, done
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(f"no complete reply to {req} (got {buf.hex(' ')})")
            if self.poller.poll(left * 1000):
                buf += os.read(self.fd, 256)

    def close(self) -> None:
        os.close(self.fd)


def cycle_chars() -> int:
    chars = 0
    for unit, req in CYCLE:
        chars += len(mb.encode_frame(unit, mb.encode_request(req)))
        chars += len(mb.encode_frame(unit, mb.encode_response(_reply_for(req))))
    return chars


def wire_minimum(baud: int) -> float:
    """Characters plus t3.5 after each request and between transactions."""
    return cycle_chars() * char_time(baud) + (2 * len(CYCLE) - 1) * t35(baud)


def line_floor(baud: int) -> float:
    """Characters plus the master's own gaps: the emulator answers a request as soon as
    the length table says it is complete, without waiting out its t3.5."""
    return cycle_chars() * char_time(baud) + (len(CYCLE) - 1) * t35(baud)


def _reply_for(req: mb.Request) -> mb.Response:
    if isinstance(req, mb.WriteCoils):
        return mb.WriteReply(req.function, req.address, len(req.values))
    if req.function == mb.READ_DISCRETE_INPUTS:
        return mb.BitsReply(req.function, (False,) * req.count)
    return mb.RegistersReply(req.function, (0,) * req.count)


def poll_cycles(baud: int, cycles: int) -> np.ndarray:
    bench = ThreadedBench(wiring(baud, pacing=True))
    master = Master(bench.panel.ports["bus.master"])
    gap = t35(baud)
    times = []
    try:
        for i in range(cycles + 2):  # the first two warm up
            start = time.monotonic()
            for k, (unit, req) in enumerate(CYCLE):
                if k:
                    time.sleep(gap)
                frame, done = master.transact(unit, req)
                if frame.function & 0x80:
                    raise RuntimeError(f"exception reply {frame}")
            if i >= 2:
                times.append(done - start)
            time.sleep(gap)
    finally:
        master.close()
        bench.close()
    return np.array(times)


def transactions_per_second(seconds: float) -> tuple[float, int]:
    bench = ThreadedBench(wiring(115200, pacing=False))
    master = Master(bench.panel.ports["bus.master"])
    unit, req = CYCLE[0]
    count = 0
    try:
        master.transact(unit, req)
        start = time.monotonic()
        while (now := time.monotonic()) < start + seconds:
            master.transact(unit, req)
            count += 1
    finally:
        master.close()
        bench.close()
    return count / (now - start), count


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--cycles", type=int, default=50)
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--bauds", default="9600,19200")
    args = p.parse_args()
    print(f"poll cycle: {cycle_chars()} characters on the wire")
    print(f"{'baud':>6} {'cycles':>6} {'min ms':>7} {'floor ms':>8} {'p50 ms':>7} "
          f"{'p99 ms':>7} {'p50/min':>7} {'p50/floor':>9} {'p99/floor':>9}")
    for baud in (int(b) for b in args.bauds.split(",")):
        t = poll_cycles(baud, args.cycles) * 1e3
        lo, floor = wire_minimum(baud) * 1e3, line_floor(baud) * 1e3
        p50, p99 = float(np.median(t)), float(np.percentile(t, 99))
        print(f"{baud:>6} {len(t):>6} {lo:>7.2f} {floor:>8.2f} {p50:>7.2f} {p99:>7.2f} "
              f"{p50 / lo:>7.3f} {p50 / floor:>9.3f} {p99 / floor:>9.3f}")
    rate, n = transactions_per_second(args.seconds)
    print(f"pacing off: {rate:.0f} transactions/s (FC 02, 16 DI; {n} in {args.seconds:g} s)")


if __name__ == "__main__":
    main()
