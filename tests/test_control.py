"""Run-time faults through the control socket and the panel's API, on a virtual clock.

A two-end wire between two in-process recorders, timed by :class:`VirtualClock`: every
fault is set, checked against the one range table (the CLI's), and cleared, and the wire
always comes back, to the microsecond and without real time. The socket's own framing (an
over-long line, requests that are not requests) runs on a real event loop, with no wait.
"""

from __future__ import annotations

import asyncio
import json
import math
import re
from pathlib import Path
from typing import Any

import pytest

from bench.cli import build_parser
from core.clock import VirtualClock
from bench.config import (
    FAULT_RANGES,
    MAX_DELAY,
    MAX_UNPLUG,
    UNPLUG_RANGE,
    BenchSettings,
    EndSpec,
    FaultSettings,
    WireSpec,
    Wiring,
)
from bench.control import MAX_REQUEST, ControlServer, SignalRule, handle
from core.errors import ControlError
from core.line import LineSettings
from bench.panel import Panel

pytestmark = pytest.mark.timeout(60)

C9600 = 10 / 9600


class Recorder:
    """A device on an internal end that keeps what it receives."""

    def __init__(self) -> None:
        self.got = bytearray()
        self.port: Any = None

    def attach(self, port: Any, clock: Any) -> None:
        self.port = port

    def receive(self, data: bytes) -> None:
        self.got += data

    def detach(self) -> None:
        self.port = None


class VirtualBench:
    """A panel with one paced 9600-baud wire ``link`` from recorder ``a`` to recorder
    ``b``, on a virtual clock."""

    def __init__(self, run_dir: Path) -> None:
        self.clock = VirtualClock()
        spec = WireSpec("link", (EndSpec("link", "a", "internal"),
                                 EndSpec("link", "b", "internal")), LineSettings(9600))
        wiring = Wiring("<test>", BenchSettings(), {"link": spec}, {}, {})
        self.reports: list[str] = []
        self.panel = Panel(wiring, str(run_dir), self.clock, self.reports.append)  # type: ignore[arg-type]
        self.a, self.b = Recorder(), Recorder()
        self.panel.devices.update({"link.a": self.a, "link.b": self.b})
        asyncio.run(self.panel.start())

    def send(self, data: bytes) -> None:
        self.a.port.write(data)

    def run(self, seconds: float) -> None:
        self.clock.run_until(self.clock.now() + seconds)

    def request(self, **message: Any) -> dict[str, Any]:
        return handle(self.panel, message)

    def received(self) -> bytes:
        got = bytes(self.b.got)
        self.b.got.clear()
        return got

    def faults(self) -> FaultSettings:
        return self.panel.wire("link").faults


@pytest.fixture
def vb(tmp_path: Path):
    bench = VirtualBench(tmp_path / "run")
    yield bench
    bench.panel.stop()


# --- values ---------------------------------------------------------------------------------

@pytest.mark.parametrize("message, error", [
    ({"op": "fault", "latency": math.nan}, "latency: expected a finite number, got nan"),
    ({"op": "fault", "jitter": math.inf}, "jitter: expected a finite number, got inf"),
    ({"op": "fault", "latency": 1e308}, "latency: 1e+308 is outside 0..60"),
    ({"op": "fault", "jitter": 61}, "jitter: 61 is outside 0..60"),
    ({"op": "fault", "drop": -0.1}, "drop: -0.1 is outside 0..1"),
    ({"op": "fault", "flip": 1.5}, "flip: 1.5 is outside 0..1"),
    ({"op": "fault", "drop": True}, "drop: expected a number, got True"),
    ({"op": "fault", "drop": "0.1"}, "drop: expected a number, got '0.1'"),
    ({"op": "fault", "unplug": math.nan}, "unplug: expected a finite number, got nan"),
    ({"op": "fault", "unplug": 3601}, "unplug: 3601 is outside 0..3600"),
    ({"op": "fault", "drop": 0.5, "unplug": -1}, "unplug: -1 is outside 0..3600"),
    ({"op": "fault", "latency": 10 ** 400}, "latency: "),  # JSON reads such integers
    ({"op": "unplug", "seconds": math.inf}, "seconds: expected a finite number, got inf"),
    ({"op": "unplug"}, "seconds: expected a number, got None"),
    ({"op": "fault", "wire": 5, "drop": 0.5}, "wire: expected a wire's name, got 5"),
    ({"op": "fault", "wire": "nosuch", "drop": 0.5}, "unknown wire 'nosuch' (wires: link)"),
])
def test_a_refused_value_changes_nothing_and_the_wire_carries_on(vb, message, error):
    with pytest.raises(ControlError, match="^" + re.escape(error)):
        handle(vb.panel, {"wire": "link", **message})
    assert vb.faults() == FaultSettings()  # the good drop of a bad request is not applied
    vb.send(b"ok")
    vb.run(3 * C9600)
    assert vb.received() == b"ok"


def test_the_panels_own_api_takes_no_bad_number(vb):
    for changes in ({"latency": math.nan}, {"jitter": math.inf}, {"drop": 2.0},
                    {"latency": MAX_DELAY * 2}):
        with pytest.raises(ControlError):
            vb.panel.set_faults("link", **changes)
    with pytest.raises(ControlError, match=r"unknown fault\(s\) 'loss' \(expected: drop, "
                                           r"flip, latency, jitter\)"):
        vb.panel.set_faults("link", loss=0.5)
    for seconds in (math.nan, -1.0, MAX_UNPLUG + 1, None):
        with pytest.raises(ControlError, match="^unplug: "):
            vb.panel.unplug("link", seconds)
    assert vb.faults() == FaultSettings()
    assert not any(lane.is_cut(vb.clock.now()) for lane in vb.panel.wire("link").lanes)


def _cli_takes(option: str, value: float, capsys) -> bool:
    try:
        build_parser().parse_args(["fault", "link", f"--{option}", repr(value)])
    except SystemExit:
        capsys.readouterr()
        return False
    return True


def _socket_takes(vb: VirtualBench, option: str, value: float) -> bool:
    try:
        handle(vb.panel, {"op": "fault", "wire": "link", option: value})
    except ControlError:
        return False
    handle(vb.panel, {"op": "fault", "wire": "link", "drop": 0, "flip": 0, "latency": 0,
                      "jitter": 0, "unplug": 0})
    return True


@pytest.mark.parametrize("option", [*FAULT_RANGES, "unplug"])
def test_the_socket_and_the_cli_take_the_same_ranges(vb, option, capsys):
    rule = UNPLUG_RANGE if option == "unplug" else FAULT_RANGES[option]
    for value, taken in [(rule.low, True), (rule.high, True),
                         (math.nextafter(rule.high, math.inf), False),
                         (math.nextafter(rule.low, -math.inf), False)]:
        assert _cli_takes(option, value, capsys) is taken, (option, value)
        assert _socket_takes(vb, option, value) is taken, (option, value)


def test_an_integer_beyond_any_float_is_refused_as_a_signal_value():
    with pytest.raises(ControlError, match=r"^lamp \(world signal\): "):
        SignalRule(("world signal",)).check("lamp", 10 ** 400)


# --- every fault at its extreme, then cleared: the wire comes back ---------------------------

EXTREMES = {
    "drop": ({"drop": 1.0}, {"drop": 0}),
    "flip": ({"flip": 1.0}, {"flip": 0}),
    "latency": ({"latency": MAX_DELAY}, {"latency": 0}),
    "jitter": ({"jitter": MAX_DELAY}, {"jitter": 0}),
    "unplug": ({"unplug": MAX_UNPLUG}, {"unplug": 0}),
}


@pytest.mark.parametrize("kind", EXTREMES)
def test_a_wire_comes_back_at_once_when_a_fault_at_its_extreme_is_cleared(vb, kind):
    fault, clear = EXTREMES[kind]
    vb.request(op="fault", wire="link", **fault)
    vb.send(b"ping")
    vb.run(1.0)
    assert vb.received() in (b"", bytes(b ^ 0xFF for b in b"ping"))  # lost, late or flipped
    vb.request(op="fault", wire="link", **clear)
    assert vb.faults() == FaultSettings()
    if kind == "unplug":
        assert vb.reports[-1] == "link: plugged back in"
    vb.run(C9600 / 2)  # a queued byte is not held for the old latency or jitter
    late = vb.received()
    assert late == (b"ping" if kind in ("latency", "jitter") else b"")
    vb.send(b"pong")
    vb.run(4 * C9600 + 1e-6)
    assert vb.received() == b"pong"


def test_an_unplug_ends_on_time(vb):
    vb.request(op="unplug", wire="link", seconds=2.0)
    assert vb.reports[-1] == "link: unplugged for 2 s"
    vb.run(1.99)
    vb.send(b"lost")
    vb.run(0.01)
    vb.send(b"back")
    vb.run(5 * C9600)
    assert vb.received() == b"back"
    lanes = vb.panel.status()["link"]["lanes"]
    assert lanes["a>b"]["lost_unplugged"] == 4


# --- the socket's framing --------------------------------------------------------------------

def test_an_overlong_line_or_a_strange_request_is_one_error_reply(vb):
    """Each bad line gets its error and the connection goes on; nothing reaches the
    event loop's exception handler (which prints a traceback)."""
    lines = [b"x" * (MAX_REQUEST + 10) + b"\n",             # beyond the reader's limit
             b"[" * (MAX_REQUEST - 1) + b"\n",              # nesting beyond recursion
             b"[1, 2]\n", b"{\"op\": \"fault\", \"wire\": \"link\", \"latency\": NaN}\n",
             b"\xff\n", json.dumps({"op": "ports"}).encode() + b"\n"]

    async def talk() -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
        loop = asyncio.get_running_loop()
        errors: list[dict[str, Any]] = []
        loop.set_exception_handler(lambda _, context: errors.append(context))
        server = ControlServer(vb.panel)
        await server.start()
        try:
            reader, writer = await asyncio.open_unix_connection(server.path,
                                                                limit=MAX_REQUEST)
            replies = []
            for line in lines:
                writer.write(line)
                await writer.drain()
                replies.append(json.loads(await asyncio.wait_for(reader.readline(), 10)))
            writer.close()
            await writer.wait_closed()
        finally:
            await server.stop()
        return replies, errors

    replies, errors = asyncio.run(talk())
    assert errors == []
    assert [r["ok"] for r in replies] == [False] * 5 + [True]
    assert replies[0]["error"] == f"request longer than {MAX_REQUEST} bytes: ignored"
    assert replies[2]["error"] == "a request is a JSON object, got list"
    assert replies[3]["error"] == "latency: expected a finite number, got nan"
    assert replies[5]["ports"] == {"link.a": "(in-process Recorder)",
                                   "link.b": "(in-process Recorder)"}
    assert vb.faults() == FaultSettings()
