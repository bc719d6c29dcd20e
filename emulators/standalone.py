"""Run one emulator on one real port, outside a bench: ``python -m emulators.<kind> --port``.

The emulator is attached exactly as inside the bench: a one-wire panel whose ends are the
emulator (``internal``) and the port (``device`` for a path, ``url`` for a pyserial URL,
``tcp-listen`` for ``--tcp``, unpaced, as MobileSim serves TCP),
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
from emulators.world import World, load_world_file


def parse_args(kind: str, argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog=f"python -m emulators.{kind}",
                                description=f"Run the {kind} emulator on one serial port.")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--port", help="serial device path or pyserial URL")
    where.add_argument("--tcp", type=int, metavar="PORT", nargs="?", const=8101,
                       help="listen on 127.0.0.1:PORT instead (default 8101, MobileSim's; "
                            "one client; no pacing)")
    p.add_argument("--count", type=int, default=1,
                   help="with --tcp: this many emulators on PORT, PORT+1, … (one world)")
    p.add_argument("--world", help="world file (default: the documented default world)")
    p.add_argument("--baud", type=int, default=9600)
    p.add_argument("--line", default="8N1", help="bytesize, parity, stop bits (e.g. 8N1)")
    p.add_argument("--no-pacing", action="store_true", help="deliver without UART pacing")
    p.add_argument("--config", metavar="FILE",
                   help="YAML mapping of emulator options (-o overrides single keys)")
    p.add_argument("--option", "-o", action="append", default=[], metavar="KEY=VALUE",
                   help="emulator option (value parsed as YAML)")
    p.add_argument("--run-dir", help="where the capture goes (default: a temporary dir)")
    p.add_argument("--for", dest="duration", type=float, metavar="SECONDS")
    return p.parse_args(argv)


def one_wire(kind: str, args: argparse.Namespace) -> Wiring:
    """A wiring with one wire per emulator: ``internal`` end + the port (or TCP) end."""
    options: dict[str, Any] = {}
    if args.config:
        try:
            with open(args.config, encoding="utf-8") as f:
                loaded = yaml.safe_load(f) or {}
        except (OSError, yaml.YAMLError) as e:
            raise BenchError(f"--config {args.config}: {e}") from None
        if not isinstance(loaded, dict):
            raise BenchError(f"--config {args.config}: expected a mapping of options")
        options.update(loaded)
    for item in args.option:
        key, sep, value = item.partition("=")
        if not sep:
            raise BenchError(f"--option {item!r}: expected KEY=VALUE")
        options[key] = yaml.safe_load(value)
    stop = args.line[2:]
    line = LineSettings(args.baud, int(args.line[0]), args.line[1].upper(),
                        float(stop) if stop == "1.5" else int(stop))
    count = args.count if args.tcp is not None else 1
    wires, emulators = {}, {}
    for i in range(count):
        name = "line" if count == 1 else f"line{i + 1}"
        if args.tcp is not None:
            port_end = EndSpec(name, "port", "tcp-listen", port=args.tcp + i)
        elif "://" in args.port:
            port_end = EndSpec(name, "port", "url", url=args.port)
        else:
            port_end = EndSpec(name, "port", "device", path=args.port)
        wires[name] = WireSpec(name, (EndSpec(name, "emulator", "internal"), port_end), line,
                               pacing=not args.no_pacing and args.tcp is None)
        emu = f"{kind}{i + 1}" if count > 1 else kind
        emulators[emu] = EmulatorSpec(emu, kind, name, "emulator",
                                      {**options, **instance_options(kind, i, count)})
    return Wiring(f"<{kind} standalone>", BenchSettings(), wires, emulators, {})


def instance_options(kind: str, index: int, count: int) -> dict[str, Any]:
    """Several robots in one world need their own names and starting places."""
    if count == 1 or kind != "pioneer_sip":
        return {}
    return {"robot": f"robot{index + 1}", "start_pose": [0.0, 1000.0 * index, 0.0]}


async def serve(wiring: Wiring, run_dir: str, duration: float | None,
                world: World | None = None) -> None:
    clock = LoopClock()
    panel = Panel(wiring, run_dir, clock, world=world)
    await panel.start()
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, stop.set)
    for emu in wiring.emulators.values():
        spec = wiring.wires[emu.wire]
        print(f"{emu.name} on {panel.ports[f'{emu.wire}.port']} ({spec.line_settings}"
              f"{'' if spec.pacing else ', unpaced'}); capture in {run_dir}/capture",
              flush=True)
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
        world = load_world_file(args.world) if args.world else None
        run_dir = args.run_dir or tempfile.mkdtemp(prefix=f"prabench-{kind}-")
        asyncio.run(serve(wiring, os.path.abspath(run_dir), args.duration, world))
    except (BenchError, ValueError) as e:
        raise SystemExit(f"{kind}: {e}") from None
