"""``python -m emulators.dtmf_beacons --radio PORT --strobe PORT --receiver PORT [--world F]``.

Base station, beacons and receiver board on real ports, as a three-wire panel: the radio
(the base station and the board listen on it), the strobe bus (base station, beacons, and
``--strobe`` as a third member, to watch the bus or add real beacons) and the receiver
line to ``--receiver`` (the kinematic MCU's port). The world (``--world``; default: a
6 × 6 m room, three beacons, the robot at the centre) gives the beacons and the robot.
"""

from __future__ import annotations

import argparse
import asyncio
import os
import tempfile

from core.errors import BenchError
from bench.wiring import parse_wiring
from emulators.registry import KINDS
from bench.standalone import serve
from emulators.world import World, load_world_file
from wires import dtmf

DEFAULT_WORLD = {
    "room": {"width": 6000, "height": 6000},
    "beacons": [{"name": "b1", "key": "1", "at": [-2900, -2900], "heading": 45},
                {"name": "b2", "key": "5", "at": [2900, -2900], "heading": 135},
                {"name": "b3", "key": "9", "at": [0, 2900], "heading": 270}],
    "robots": {"robot": {"body": "p3dx", "pose": [0, 0, 0]}},
}


def _end(where: str) -> str:
    return f"{{kind: url, url: {where!r}}}" if "://" in where else \
        f"{{kind: device, path: {where!r}}}"


def wiring_text(args: argparse.Namespace) -> str:
    return f"""
wires:
  radio:
    baud: {args.radio_baud}
    medium: true
    protocol: radio
    ends: {{port: {_end(args.radio)}, base: {{kind: internal}}, board: {{kind: internal}}}}
  strobe:
    baud: {dtmf.STROBE_BAUD}
    medium: true
    protocol: strobe
    ends: {{port: {_end(args.strobe)}, base: {{kind: internal}}, beacons: {{kind: internal}}}}
  receiver:
    baud: {dtmf.RX_BAUD}
    protocol: dtmf
    ends: {{port: {_end(args.receiver)}, board: {{kind: internal}}}}
emulators:
  base:
    kind: dtmf_base
    port: radio.base
    lines: {{strobe: strobe.base}}
    options: {{rid: {args.rid}}}
  beacons: {{kind: dtmf_beacons, port: strobe.beacons}}
  board:
    kind: dtmf_receiver
    port: receiver.board
    lines: {{radio: radio.board}}
    options: {{rid: {args.rid}, timestamp: {args.timestamp}}}
"""


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m emulators.dtmf_beacons",
                                description="Ultrasonic DTMF beacons, base station and "
                                            "receiver board on real ports.")
    p.add_argument("--radio", required=True, help="radio modem port or URL (listened to)")
    p.add_argument("--strobe", required=True, help="strobe bus port or URL (RS-485)")
    p.add_argument("--receiver", required=True, help="receiver board's port to the MCU")
    p.add_argument("--world", help="world file with beacons: and a robot (docs/beacons.md)")
    p.add_argument("--rid", type=int, default=1, help="the robot's radio id (default 1)")
    p.add_argument("--timestamp", choices=("board", "mcu"), default="board",
                   help="board: the receiver latches dt; mcu: it leaves DT_VALID clear "
                        "(docs/beacons.md; default %(default)s)")
    p.add_argument("--radio-baud", type=int, default=9600,
                   help="line speed of --radio, bit/s (default %(default)s)")
    p.add_argument("--run-dir", help="where the captures go (default: a temporary dir)")
    p.add_argument("--for", dest="duration", type=float, metavar="SECONDS",
                   help="stop after this many seconds (default: until Ctrl-C)")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    try:
        wiring = parse_wiring(wiring_text(args), "<dtmf_beacons standalone>",
                              emulator_kinds=KINDS)
        world = load_world_file(args.world) if args.world else World.from_config(DEFAULT_WORLD)
        run_dir = args.run_dir or tempfile.mkdtemp(prefix="prabench-dtmf-")
        asyncio.run(serve(wiring, os.path.abspath(run_dir), args.duration, world))
    except (BenchError, ValueError) as e:
        raise SystemExit(f"dtmf_beacons: {e}") from None
