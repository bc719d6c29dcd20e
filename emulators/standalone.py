"""Run one emulator on one real port, outside a bench: ``python -m emulators.<kind> --port``.

The emulator is attached exactly as inside the bench: a one-wire panel whose ends are the
emulator (``internal``) and the port (``device`` for a path, ``url`` for a pyserial URL),
so conformance tests against a real client exercise the bench's own code path, pacing and
capture included.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import signal
import tempfile
from typing import Any

import yaml

from bench.clock import LoopClock
from bench.config import BenchSettings, EmulatorSpec, EndSpec, WireSpec, Wiring
from bench.errors import BenchError
from bench.line import LineSettings
from bench.panel import Panel


def parse_args(kind: str, argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog=f"python -m emulators.{kind}",
                                description=f"Run the {kind} emulator on one serial port.")
    p.add_argument("--port", required=True, help="serial device path or pyserial URL")
    p.add_argument("--baud", type=int, default=9600)
    p.add_argument("--line", default="8N1", help="bytesize, parity, stop bits (e.g. 8N1)")
    p.add_argument("--no-pacing", action="store_true", help="deliver without UART pacing")
    p.add_argument("--option", "-o", action="append", default=[], metavar="KEY=VALUE",
                   help="emulator option (value parsed as YAML)")
    p.add_argument("--run-dir", help="where the capture goes (default: a temporary dir)")
    p.add_argument("--for", dest="duration", type=float, metavar="SECONDS")
    return p.parse_args(argv)


def one_wire(kind: str, args: argparse.Namespace) -> Wiring:
    options: dict[str, Any] = {}
    for item in args.option:
        key, sep, value = item.partition("=")
        if not sep:
            raise BenchError(f"--option {item!r}: expected KEY=VALUE")
        options[key] = yaml.safe_load(value)
    stop = args.line[2:]
    line = LineSettings(args.baud, int(args.line[0]), args.line[1].upper(),
                        float(stop) if stop == "1.5" else int(stop))
    port_kind = "url" if "://" in args.port else "device"
    port_end = EndSpec("line", "port", port_kind,
                       path=args.port if port_kind == "device" else None,
                       url=args.port if port_kind == "url" else None)
    wire = WireSpec("line", (EndSpec("line", "emulator", "internal"), port_end), line,
                    pacing=not args.no_pacing)
    emu = EmulatorSpec(kind, kind, "line", "emulator", options)
    return Wiring(f"<{kind} standalone>", BenchSettings(), {"line": wire}, {kind: emu}, {})


async def serve(wiring: Wiring, run_dir: str, duration: float | None) -> None:
    clock = LoopClock()
    panel = Panel(wiring, run_dir, clock)
    await panel.start()
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    print(f"{next(iter(wiring.emulators))} on {panel.ports['line.port']} "
          f"({wiring.wires['line'].line_settings}); capture in {run_dir}/capture", flush=True)
    try:
        await asyncio.wait_for(stop.wait(), duration)
    except asyncio.TimeoutError:
        pass
    finally:
        panel.stop()


def main(kind: str, argv: list[str] | None = None) -> None:
    args = parse_args(kind, argv)
    try:
        wiring = one_wire(kind, args)
        run_dir = args.run_dir or tempfile.mkdtemp(prefix=f"prabench-{kind}-")
        asyncio.run(serve(wiring, os.path.abspath(run_dir), args.duration))
    except (BenchError, ValueError) as e:
        raise SystemExit(f"{kind}: {e}") from None
