"""Programs hosted in the bench (bench/hosting.py): in-process ends, the line check on the
speed a program chose, and a hosted program on a real-time bench answering a real pty."""

from __future__ import annotations

import asyncio

import pytest
import serial

from bench.endpoints.base import WRITE_LIMIT
from bench.panel import Panel
from bench.wiring import parse_wiring
from core.clock import VirtualClock
from ground.pheromap import save_map
from tests.conftest import read_exactly
from tests.test_pheromone_server import one_cell_map
from wires import radio

# the thesis server's reply to a query at (0, 0, 0) on a one-cell map: test_pheromone_server
REPLY = bytes.fromhex("10 02 10 10  83 10 10 62 2a 00 00  10 03")


def server_wiring(map_path: str, *extra: str, in_process: bool = False) -> str:
    args = ", ".join(f'"{a}"' for a in extra)
    return f"""\
wires:
  radio:
    baud: 9600
    ends:
      server: {{kind: pty}}
      robot: {{kind: pty}}
programs:
  server:
    cmd: [python, -m, ground.pheromone_server, --port, "{{ports.radio.server}}",
          --map, "{map_path}", --fit, thesis{", " + args if args else ""}]
    in_process: {"true" if in_process else "false"}
"""


@pytest.fixture
def map_path(tmp_path):
    path = tmp_path / "map.txt"
    save_map(one_cell_map(0, 1), str(path))
    return str(path)


def virtual_panel(tmp_path, text: str) -> tuple[Panel, VirtualClock]:
    clock = VirtualClock()
    panel = Panel(parse_wiring(text, str(tmp_path / "w.yaml")), str(tmp_path / "run"), clock,
                  report=lambda m: None)
    asyncio.run(panel.start())
    return panel, clock


def test_a_hosted_server_answers_on_the_wire_after_the_wire_time(tmp_path, map_path):
    panel, clock = virtual_panel(tmp_path, server_wiring(map_path))
    got = []
    robot = panel.wires["radio"].endpoints["robot"]
    robot.write = lambda data: got.append((clock.now(), bytes(data)))
    query = radio.frame(radio.PheromoneQuery(0x10, 0, 0, 0))
    try:
        clock.call_at(1.0, robot.inject, query)
        clock.run_until(2.0)
    finally:
        panel.stop()
    assert b"".join(d for _, d in got) == REPLY
    # the query's characters, then the reply's, back to back at 9600 8N1 (10 bits each)
    assert got[-1][0] == pytest.approx(1.0 + (len(query) + len(REPLY)) * 10 / 9600)
    status = panel.status()["radio"]["ends"]["server"]
    assert status["kind"] == "program" and status["published"] == \
        "(in-process program server)"


def test_a_hosted_program_at_the_wrong_speed_is_a_line_mismatch(tmp_path, map_path):
    panel, clock = virtual_panel(tmp_path, server_wiring(map_path, "--baud", "19200"))
    robot = panel.wires["radio"].endpoints["robot"]
    robot.write = lambda data: None
    try:
        clock.call_at(1.0, robot.inject, radio.frame(radio.PheromoneQuery(0x10, 0, 0, 0)))
        clock.run_until(2.0)
    finally:
        panel.stop()
    ends = panel.wires["radio"].status()["ends"]
    assert ends["server"]["line_mismatch_bursts"] >= 1  # its replies, at 19200 on 9600


def test_a_program_that_does_not_read_overruns_its_buffer(tmp_path, map_path):
    panel, clock = virtual_panel(tmp_path, server_wiring(map_path))
    try:
        server = panel.wires["radio"].endpoints["server"]
        server.port.on_data = None  # a program that stopped reading
        server.write(b"\x00" * (WRITE_LIMIT + 100))
        assert server.port.in_waiting == WRITE_LIMIT
        assert server.stats.overruns == 100
    finally:
        panel.stop()


@pytest.mark.timeout(60)
def test_in_process_on_a_real_time_bench_answers_a_real_pty(bench_process, map_path):
    bench = bench_process(server_wiring(map_path, in_process=True))
    bench.wait_for("bench up")
    port = bench.run_dir / "ports" / "radio.robot"
    with serial.Serial(str(port), 9600, timeout=0.2) as robot:
        robot.write(radio.frame(radio.PheromoneQuery(0x10, 0, 0, 0)))
        assert read_exactly(robot, len(REPLY)) == REPLY
    bench.proc.terminate()
    assert bench.finish() == 0
    assert "program server: started in-process" in "".join(bench.output)
    log = (bench.run_dir / "logs" / "server.log").read_text()
    assert "1 queries from 1 robots" in log  # the summary its stop() logs
