"""``prabench`` (also ``python -m bench``): bring up, check, inspect and fault a bench."""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import sys

import yaml

from bench.clock import MonotonicClock
from bench.conformance import runner as conformance
from bench.config import Wiring
from bench.conformance.table import TableError
from bench.control import FAULT_FIELDS, request
from bench.errors import BenchError
from bench.experiment.spec import SpecError
from bench.goal import GoalError, check_goal
from bench.panel import build_world
from bench.runner import read_state, run_bench
from bench.scenario import ScenarioError, check_bindings, parse_scenario
from bench.sniff import capture_path, follow_lines, render
from bench.wiring import WiringError, load_wiring
from emulators.registry import KINDS as EMULATOR_KINDS
from emulators.world import WorldError
from ground.map_editor import ranged_int
from mcu.kin.config import ConfigError
from wires.radio import BAUD as RADIO_BAUD
from wires.registry import PROTOCOLS

DEFAULT_WIRING = "wiring.yaml"
DEFAULT_RUN_DIR = "run"


def _load(path: str):
    return load_wiring(path, emulator_kinds=EMULATOR_KINDS, protocols=PROTOCOLS)


def choose_run_dir(given: str | None, wiring: Wiring) -> str:
    """--run-dir (relative to the working directory), else ``bench.run_dir`` (relative to
    the wiring file), else ``./run``."""
    if given:
        return given
    if wiring.bench.run_dir:
        return os.path.join(os.path.dirname(os.path.abspath(wiring.source)),
                            wiring.bench.run_dir)
    return DEFAULT_RUN_DIR


def cmd_up(args: argparse.Namespace) -> int:
    wiring = _load(args.wiring)
    return asyncio.run(run_bench(wiring, choose_run_dir(args.run_dir, wiring), args.duration,
                                 forever=args.forever))


def cmd_check(args: argparse.Namespace) -> int:
    wiring = _load(args.wiring)
    world = build_world(wiring)
    timeline = parse_scenario(list(wiring.scenario), wiring.source, wiring.scenario_lines)
    sayers = {e.name: None for e in wiring.emulators.values() if e.kind == "voice"}
    check_bindings(timeline, world, sayers, wiring.source, wiring.scenario_lines)
    check_goal(wiring, world)
    print(f"{args.wiring}: ok: {len(wiring.wires)} wire(s), {len(wiring.emulators)} "
          f"emulator(s), {len(wiring.programs)} program(s)")
    return 0


def cmd_ports(args: argparse.Namespace) -> int:
    try:
        ports = read_state(args.run_dir)["ports"]
    except FileNotFoundError:
        raise BenchError(f"no bench is running in {args.run_dir}") from None
    for ref, where in ports.items():
        device = os.path.realpath(where) if os.path.islink(where) else ""
        print(f"{ref}  {where}" + (f" -> {device}" if device else ""))
    return 0


def cmd_sniff(args: argparse.Namespace) -> int:
    path = capture_path(args.run_dir, args.wire)
    if not os.path.exists(path):
        raise BenchError(f"no capture for wire {args.wire!r} in {args.run_dir} ({path})")
    state = os.path.join(args.run_dir, "bench.json")
    lines = follow_lines(path, not args.no_follow, lambda: os.path.exists(state),
                         MonotonicClock())
    try:
        render(lines, sys.stdout, path)
    except KeyboardInterrupt:
        pass
    return 0


def cmd_fault(args: argparse.Namespace) -> int:
    message = {"op": "fault", "wire": args.wire, "unplug": args.unplug,
               **{k: getattr(args, k) for k in FAULT_FIELDS}}
    reply = request(args.run_dir, message)
    print(f"{args.wire}: " + ", ".join(f"{k}={v:g}" for k, v in reply["faults"].items())
          + (f"; unplugged for {args.unplug:g} s" if args.unplug else ""))
    return 0


def cmd_status(args: argparse.Namespace) -> int:
    print(json.dumps(request(args.run_dir, {"op": "status"}), indent=1))
    return 0


def _signal_value(text: str):
    """``1`` -> 1, ``0.5`` -> 0.5, ``true`` -> True, anything else the text itself."""
    try:
        value = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    return value if type(value) in (int, float, bool) else text


def cmd_io(args: argparse.Namespace) -> int:
    if args.io_command == "set":
        request(args.run_dir, {"op": "io_set", "name": args.name,
                               "value": _signal_value(args.value)})
        reply = request(args.run_dir, {"op": "io_get", "name": args.name})
    else:
        reply = request(args.run_dir, {"op": "io_get", "name": args.name})
    for name, value in reply["signals"].items():
        print(f"{name} = {json.dumps(value)}")
    return 0


def cmd_scenario(args: argparse.Namespace) -> int:
    from bench.experiment.run import main_scenario
    return main_scenario(args.name, args.out, args.list, args.check, args.short)


ROBOT_COMMANDS = ("stop", "restart", "sonar", "echo")


def radio_port(args: argparse.Namespace) -> str:
    """``--port``, else the running bench's published radio end ``--end``."""
    if args.port:
        return args.port
    try:
        ports = read_state(args.run_dir)["ports"]
    except FileNotFoundError:
        raise BenchError(f"no bench is running in {args.run_dir}; give --port") from None
    if args.end not in ports:
        raise BenchError(f"the bench has no end {args.end!r} (ends: {', '.join(ports)})")
    return ports[args.end]


def send_radio(args: argparse.Namespace, message: object) -> int:
    import serial

    from bench.ports import open_port
    from wires import radio
    where = radio_port(args)
    try:
        with open_port(where, args.baud, timeout=0) as port:
            port.write(radio.frame(message))  # type: ignore[arg-type]
            port.flush()
    except (OSError, serial.SerialException) as e:
        raise BenchError(f"{where}: {e}") from None
    print(f"{where}: {radio.describe(message)}")  # type: ignore[arg-type]
    return 0


def cmd_target(args: argparse.Namespace) -> int:
    from wires import radio
    return send_radio(args, radio.DefineTarget(args.rid, args.x, args.y, args.heading))


def cmd_robot(args: argparse.Namespace) -> int:
    from wires import radio
    message = {"stop": radio.Stop(args.rid), "restart": radio.Restart(args.rid),
               "sonar": radio.ReportSonar(args.rid),
               "echo": radio.Echo(args.rid, b"ping")}[args.what]
    return send_radio(args, message)


def _radio_options(sp: argparse.ArgumentParser) -> None:
    sp.add_argument("--rid", type=ranged_int(0, 255), default=1, help="robot id (default 1)")
    sp.add_argument("--port", help="radio port or URL (default: the running bench's --end)")
    sp.add_argument("--end", default="radio.ground", help="published end (default %(default)s)")
    sp.add_argument("--baud", type=int, default=RADIO_BAUD)
    sp.add_argument("--run-dir", default=DEFAULT_RUN_DIR)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="prabench", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    up = sub.add_parser("up", help="bring up a bench and run it until Ctrl-C or --for")
    up.add_argument("wiring", nargs="?", default=DEFAULT_WIRING)
    up.add_argument("--for", dest="duration", type=float, metavar="SECONDS")
    up.add_argument("--run-dir", help=f"default: bench.run_dir or ./{DEFAULT_RUN_DIR}")
    up.add_argument("--forever", action="store_true",
                    help="keep running after the wiring's goal (until Ctrl-C or --for)")
    up.set_defaults(func=cmd_up)

    check = sub.add_parser("check", help="validate a wiring file")
    check.add_argument("wiring", nargs="?", default=DEFAULT_WIRING)
    check.set_defaults(func=cmd_check)

    ports = sub.add_parser("ports", help="list the published ports of a running bench")
    ports.add_argument("run_dir", nargs="?", default=DEFAULT_RUN_DIR)
    ports.set_defaults(func=cmd_ports)

    sniff = sub.add_parser("sniff", help="show a wire's traffic (hex + ASCII), live")
    sniff.add_argument("wire")
    sniff.add_argument("run_dir", nargs="?", default=DEFAULT_RUN_DIR)
    sniff.add_argument("--no-follow", action="store_true", help="print what is there, exit")
    sniff.set_defaults(func=cmd_sniff)

    fault = sub.add_parser("fault", help="change a running wire's faults")
    fault.add_argument("wire")
    fault.add_argument("--drop", type=float, help="probability a byte is lost")
    fault.add_argument("--flip", type=float, help="probability a bit is inverted")
    fault.add_argument("--latency", type=float, help="fixed added delay, seconds")
    fault.add_argument("--jitter", type=float, help="random added delay per burst, seconds")
    fault.add_argument("--unplug", type=float, metavar="SECONDS", help="cut the wire")
    fault.add_argument("--run-dir", default=DEFAULT_RUN_DIR)
    fault.set_defaults(func=cmd_fault)

    status = sub.add_parser("status", help="counters of a running bench (JSON)")
    status.add_argument("run_dir", nargs="?", default=DEFAULT_RUN_DIR)
    status.set_defaults(func=cmd_status)

    io = sub.add_parser("io", help="set or read the world's named signals (I/O inputs)")
    io_sub = io.add_subparsers(dest="io_command", required=True)
    io_set = io_sub.add_parser("set", help="set signal NAME to VALUE (1, 0.5, true, text)")
    io_set.add_argument("name")
    io_set.add_argument("value")
    io_get = io_sub.add_parser("get", help="show one signal, or all of them")
    io_get.add_argument("name", nargs="?")
    for sp in (io_set, io_get):
        sp.add_argument("--run-dir", default=DEFAULT_RUN_DIR)
    io.set_defaults(func=cmd_io)

    sc = sub.add_parser("scenario", help="run a thesis experiment on the virtual rig")
    sc.add_argument("name", nargs="?", help="a scenarios/ name or a file (default: all)")
    sc.add_argument("--out", default="run/scenarios", help="PNG + JSON go here")
    sc.add_argument("--list", action="store_true", help="list the scenarios")
    sc.add_argument("--short", action="store_true", help="only the short ones")
    sc.add_argument("--check", action="store_true",
                    help="exit 1 when a run misses its expectations")
    sc.set_defaults(func=cmd_scenario)

    tg = sub.add_parser("target", help="send a robot a goal on the radio (DefineTarget)")
    i16 = ranged_int(-0x8000, 0x7FFF)
    tg.add_argument("x", type=i16, help="mm")
    tg.add_argument("y", type=i16, help="mm")
    tg.add_argument("heading", type=i16, nargs="?", default=0, help="degrees (default 0)")
    _radio_options(tg)
    tg.set_defaults(func=cmd_target)

    rb = sub.add_parser("robot", help="send a robot a radio command")
    rb.add_argument("what", choices=ROBOT_COMMANDS)
    _radio_options(rb)
    rb.set_defaults(func=cmd_robot)
    cf = sub.add_parser("conformance", help="run a wire's conformance cases against a port")
    conformance.add_arguments(cf)
    cf.set_defaults(func=conformance.main)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (WiringError, WorldError, ScenarioError, GoalError, SpecError, ConfigError,
            TableError) as e:
        print(e, file=sys.stderr)
        return 2
    except BenchError as e:
        print(f"prabench: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
