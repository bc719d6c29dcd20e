"""The one engine on the virtual clock: the default wiring, faults, refusals, repeatability.

Everything here runs the real panel (`bench.panel.Panel`) with the real emulators and the
project's programs hosted in-process (`bench.hosting`) on `core.clock.VirtualClock`:
deterministic, and far faster than real time.
"""

from __future__ import annotations

import asyncio
import io
import json
import os

import pytest

from bench.hosting import virtual_problems
from bench.panel import Panel
from bench.runner import run_bench
from bench.wiring import load_wiring, parse_wiring
from core.clock import VirtualClock
from core.errors import BenchError
from core.files import shipped_path

WIRING = shipped_path("wiring.yaml")
SYNC0 = "fafb03000000"
# DefineTarget rid 1 (5000, 3500, 45): the frame of tests/test_kin_core.py
TARGET_5000_3500_45 = "10021010fe018813ac0d2d001003"  # ARCOS SYNC0 (ARIA ArRobotPacket: FA FB, 3, 0, checksum 00 00)


def default_text(extra_scenario: str = "") -> str:
    """The shipped wiring's text, its relative file names made absolute, plus events."""
    with open(WIRING, encoding="utf-8") as f:
        text = f.read()
    root = os.path.dirname(WIRING)
    for name in ("maps/house.txt", "mcu/rdpl/examples/doorbell.src"):
        text = text.replace(name, os.path.join(root, name))
    if extra_scenario:
        text = text.replace("scenario:\n", "scenario:\n" + extra_scenario, 1)
    return text


def run_virtual(run_dir: str, wiring=None, duration: float | None = None) -> tuple[int, str]:
    out = io.StringIO()
    status = asyncio.run(run_bench(wiring or load_wiring(WIRING), run_dir, duration,
                                   out=out, virtual=True))
    return status, out.getvalue()


def records(path: str) -> list[dict]:
    with open(path, encoding="utf-8") as f:
        return [json.loads(line) for line in f]


@pytest.mark.timeout(180)
def test_the_default_wiring_reaches_the_door_in_virtual_time_and_repeats_byte_for_byte(
        tmp_path):
    runs = [str(tmp_path / "a"), str(tmp_path / "b")]
    outs = [run_virtual(run) for run in runs]
    for status, out in outs:
        assert status == 0, out
        assert "run: goal REACHED after" in out
    for name in ("summary.json", *(f"capture/{w}.jsonl" for w in
                                   ("base", "radio", "bus", "voice"))):
        a, b = (open(os.path.join(run, name), "rb").read() for run in runs)
        assert a == b, f"{name} differs between two runs of the same seed"
    summary = json.load(open(os.path.join(runs[0], "summary.json")))["summary"]
    assert summary["reached"] and summary["contacts"] == 0
    assert 40 < summary["time_to_goal_s"] < 150
    assert os.path.getsize(os.path.join(runs[0], "trajectory.png")) > 10_000
    # the programs ran hosted, at in-process ends, each with its log
    header = records(os.path.join(runs[0], "capture", "radio.jsonl"))[0]
    assert header["ends"] == {"server": "program", "robot": "program",
                              "decision": "program", "ground": "open"}
    assert header["wall"] == VirtualClock.EPOCH
    for name in ("kinematic", "decision", "pheromone-server"):
        assert os.path.getsize(os.path.join(runs[0], "logs", f"{name}.log")) > 0
    # the decision MCU's MOVE 5000,3500,45 on the radio: its only frame
    sent = [r["hex"] for r in records(os.path.join(runs[0], "capture", "radio.jsonl"))[1:]
            if r.get("from") == "decision"]
    assert sent == [TARGET_5000_3500_45]


@pytest.mark.timeout(120)
def test_unplugging_the_base_wire_for_3_virtual_seconds_trips_the_watchdog_and_resyncs(
        tmp_path):
    """The robot drives from about 17.5 s (the doorbell MOVE); the base wire is cut at
    25 s for 3 s: the Pioneer's watchdog (2 s) stops it, the MCU loses the link and syncs
    again once the wire is back."""
    wiring = parse_wiring(default_text("  - {at: 25.0, fault: base, unplug: 3}\n"),
                          str(tmp_path / "w.yaml"))
    clock = VirtualClock()
    panel = Panel(wiring, str(tmp_path / "run"), clock, report=lambda m: None)
    asyncio.run(panel.start())
    try:
        clock.run_until(40.0)
        robot = panel.devices["base.robot"]
        assert robot.robot.stats["watchdog_trips"] == 1
        lanes = panel.wires["base"].status()["lanes"]
        assert lanes["mcu>robot"]["lost_unplugged"] > 0
        assert lanes["robot>mcu"]["lost_unplugged"] > 0
        kin = panel.programs["kinematic"].core
        assert kin.link.stats.losses >= 1 and kin.link.stats.syncs >= 2
    finally:
        panel.stop()
    sent = [r for r in records(str(tmp_path / "run" / "capture" / "base.jsonl"))[1:]]
    syncs = [r["t"] for r in sent if r.get("from") == "mcu" and r["hex"] == SYNC0]
    assert syncs[0] < 1.0  # the first sync at start
    assert any(28.0 <= t < 35.0 for t in syncs), syncs  # and again after the cut
    during = [r for r in sent if 25.0 <= r["t"] < 28.0 and r.get("from") == "robot"]
    assert during, "the robot goes on sending while the wire is cut"


def test_a_wiring_that_needs_real_time_is_refused_at_each_line(tmp_path):
    text = """\
wires:
  gps:
    ends:
      rx: {kind: device, path: /dev/ttyUSB0}
      tx: {kind: pty}
  net:
    ends:
      a: {kind: tcp-listen, port: 18101}
      b: {kind: url, url: "socket://127.0.0.1:18102"}
programs:
  logger:
    cmd: [socat, "-", "{ports.gps.tx}"]
"""
    wiring = parse_wiring(text, str(tmp_path / "w.yaml"))
    problems = [str(p) for p in virtual_problems(wiring)]
    src = str(tmp_path / "w.yaml")
    assert problems == [
        f"{src}:4: wires.gps.ends.rx: a 'device' end needs real time (virtual time runs "
        "emulators, the project's programs and pty ends only)",
        f"{src}:8: wires.net.ends.a: a 'tcp-listen' end needs real time (virtual time runs "
        "emulators, the project's programs and pty ends only)",
        f"{src}:9: wires.net.ends.b: a 'url' end needs real time (virtual time runs "
        "emulators, the project's programs and pty ends only)",
        f"{src}:11: programs.logger: only the project's programs run in-process (python -m "
        "mcu.kinematic | mcu.decision | ground.pheromone_server); this one needs real time "
        "and its own process"]
    with pytest.raises(BenchError) as e:  # the bench refuses them all, at once
        run_virtual(str(tmp_path / "run"), wiring)
    assert str(e.value).splitlines() == problems
    assert not (tmp_path / "run").exists()  # refused before the run directory is touched


def test_a_hosted_program_with_bad_arguments_is_a_wiring_line_error(tmp_path):
    text = """\
wires:
  radio:
    ends:
      server: {kind: pty}
      ground: {kind: pty}
programs:
  server:
    cmd: [python, -m, ground.pheromone_server, --port, "{ports.radio.server}", --sigma, "5"]
"""
    wiring = parse_wiring(text, str(tmp_path / "w.yaml"))
    with pytest.raises(BenchError) as e:
        run_virtual(str(tmp_path / "run"), wiring)
    assert str(e.value).startswith(f"{tmp_path / 'w.yaml'}:7: programs.server: ")
    assert "--map" in str(e.value)  # argparse's own message: the required option


def test_a_timed_fault_changes_a_wire_for_a_while_and_restores_it(tmp_path):
    """A ``fault`` event with ``for``: the settings it names, then back to what they were."""
    text = default_text("  - {at: 5.0, fault: radio, latency: 0.5, drop: 0.1, for: 2}\n")
    wiring = parse_wiring(text, str(tmp_path / "w.yaml"))
    clock = VirtualClock()
    seen = []
    panel = Panel(wiring, str(tmp_path / "run"), clock, report=seen.append)
    asyncio.run(panel.start())
    try:
        clock.run_until(4.9)
        assert panel.faults_of("radio").latency == 0
        clock.run_until(5.0)
        assert (panel.faults_of("radio").latency, panel.faults_of("radio").drop) == (0.5, 0.1)
        clock.run_until(7.0)
        assert (panel.faults_of("radio").latency, panel.faults_of("radio").drop) == (0, 0)
    finally:
        panel.stop()
    assert any(line.startswith("radio: faults now") for line in seen)


@pytest.mark.parametrize("event, message", [
    ("{at: 1, fault: radio}", "scenario[0]: a 'fault' event sets either 'unplug' (seconds) "
                              "or some of: drop, flip, latency, jitter"),
    ("{at: 1, fault: radio, unplug: 2, drop: 0.5}", "scenario[0]: a 'fault' event sets "
                                                    "either 'unplug'"),
    ("{at: 1, fault: radio, drop: 2}", "scenario[0].drop: must be between 0 and 1, got 2"),
    ("{at: 1, fault: radio, unplug: 2, for: 1}", "scenario[0].for: an unplug has its own "
                                                 "length"),
    ("{at: 1, fault: bse, unplug: 2}", "scenario[0].fault: no wire named 'bse' (wires: "
                                       "base, radio, bus, voice)"),
])
def test_a_bad_fault_event_is_refused_at_its_line(tmp_path, event, message):
    path = tmp_path / "w.yaml"
    path.write_text(default_text(f"  - {event}\n"))
    with pytest.raises(BenchError) as e:
        run_virtual(str(tmp_path / "run"), load_wiring(str(path)))
    assert f"{path}:" in str(e.value) and message in str(e.value)


def test_two_members_keying_up_at_once_collide_in_virtual_time(tmp_path):
    """A shared medium with ``collisions: true``: bursts on the air at the same virtual time
    garble each other at every receiver (docs/bench.md, Shared media and collisions)."""
    text = """\
wires:
  air:
    baud: 9600
    medium: true
    collisions: true
    ends: {a: {kind: pty}, b: {kind: pty}, c: {kind: pty}}
"""
    clock = VirtualClock()
    panel = Panel(parse_wiring(text, str(tmp_path / "w.yaml")), str(tmp_path / "run"), clock,
                  report=lambda m: None)
    asyncio.run(panel.start())
    ends = panel.wires["air"].endpoints
    heard = []
    ends["c"].write = heard.append
    try:
        clock.call_at(1.0, ends["a"].inject, b"A" * 20)
        clock.call_at(1.0 + 10 / 960, ends["b"].inject, b"B" * 20)  # 10 chars into a's burst
        clock.call_at(3.0, ends["a"].inject, b"alone")
        clock.run_until(4.0)
    finally:
        panel.stop()
    wire = panel.wires["air"]
    assert wire.collisions == 1
    got = b"".join(heard)
    assert got.endswith(b"alone") and len(got) == 45
    assert got[:10] == b"A" * 10  # before the overlap, a's bytes are intact
    assert got[10:20] != b"A" * 10  # the overlap is garbled
