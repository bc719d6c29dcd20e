"""The patch panel over real ptys, sockets and socat devices (bench in a thread)."""

import json
import os
import socket
import threading
import time

import pytest
import serial

from bench.control import handle
from tests.conftest import free_port, read_exactly

pytestmark = pytest.mark.timeout(60)

TWO_PTYS = """
wires:
  link:
    baud: 9600
    pacing: {pacing}
    ends:
      a: {{kind: pty}}
      b: {{kind: pty}}
"""


def test_published_pty_is_a_0600_link_to_a_pts(bench_panel):
    tp = bench_panel(TWO_PTYS.format(pacing="off"))
    link = tp.port("link.a")
    assert link == os.path.join(tp.run_dir, "ports", "link.a")
    target = os.readlink(link)
    assert target.startswith("/dev/pts/")
    assert oct(os.stat(target).st_mode & 0o777) == "0o600"


def test_bytes_cross_both_ways_intact(bench_panel):
    tp = bench_panel(TWO_PTYS.format(pacing="off"))
    payload = bytes(range(256)) * 4
    with serial.Serial(tp.port("link.a")) as a, serial.Serial(tp.port("link.b")) as b:
        a.write(payload)
        assert read_exactly(b, len(payload)) == payload
        b.write(payload[::-1])
        assert read_exactly(a, len(payload)) == payload[::-1]


def test_pacing_4096_bytes_at_9600_take_4_27_s(bench_panel):
    tp = bench_panel(TWO_PTYS.format(pacing="on"))
    with serial.Serial(tp.port("link.a")) as a, serial.Serial(tp.port("link.b")) as b:
        t0 = time.monotonic()
        a.write(bytes(4096))
        assert read_exactly(b, 4096, timeout=8) == bytes(4096)
        elapsed = time.monotonic() - t0
    wire = 4096 * 10 / 9600
    # early by no more than the reads' granularity (the pacing holds each byte to its
    # slot); late by at most one stall of the host's timers (up to ~125 ms here)
    assert -0.01 * wire <= elapsed - wire <= 0.06 * wire, elapsed


def test_pacing_off_is_much_faster(bench_panel):
    tp = bench_panel(TWO_PTYS.format(pacing="off"))
    with serial.Serial(tp.port("link.a")) as a, serial.Serial(tp.port("link.b")) as b:
        t0 = time.monotonic()
        a.write(bytes(4096))
        assert read_exactly(b, 4096) == bytes(4096)
        assert time.monotonic() - t0 < 0.5


def test_unplug_replug_of_a_pty_slave_mid_stream(bench_panel):
    tp = bench_panel(TWO_PTYS.format(pacing="on"))
    with serial.Serial(tp.port("link.a")) as a:
        b = serial.Serial(tp.port("link.b"))
        a.write(b"first")
        assert read_exactly(b, 5) == b"first"
        a.write(bytes(200))  # still on the line while b is unplugged
        b.close()
        b = serial.Serial(tp.port("link.b"))  # replug (pyserial flushes stale input)
        a.write(b"after")
        b.write(b"back")
        assert read_exactly(a, 4) == b"back"
        assert read_exactly(b, 205).endswith(b"after")
        b.close()


def test_url_endpoint_socket(bench_panel):
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    port = server.getsockname()[1]

    def device():  # a "network serial device" that echoes with a prefix
        conn, _ = server.accept()
        with conn:
            while data := conn.recv(100):
                conn.sendall(b"<" + data)

    threading.Thread(target=device, daemon=True).start()
    tp = bench_panel(f"""
wires:
  net:
    pacing: off
    ends:
      prog: {{kind: pty}}
      dev: {{kind: url, url: "socket://127.0.0.1:{port}"}}
""")
    with serial.Serial(tp.port("net.prog")) as p:
        p.write(b"ping")
        got = read_exactly(p, 5)
    assert got == b"<ping"
    server.close()


def test_device_endpoint_on_a_socat_pty(bench_panel, socat_pair):
    dev, far = socat_pair
    tp = bench_panel(f"""
wires:
  hw:
    pacing: off
    ends:
      prog: {{kind: pty}}
      dev: {{kind: device, path: "{dev}"}}
""")
    with serial.Serial(tp.port("hw.prog")) as p, serial.Serial(far) as f:
        p.write(b"to device")
        assert read_exactly(f, 9) == b"to device"
        f.write(b"from device")
        assert read_exactly(p, 11) == b"from device"


def test_tcp_listen_one_client_at_a_time(bench_panel):
    free = free_port()
    tp = bench_panel(f"""
wires:
  sim:
    pacing: off
    ends:
      prog: {{kind: pty}}
      net: {{kind: tcp-listen, port: {free}}}
""")
    assert tp.port("sim.net") == f"tcp://127.0.0.1:{free}"
    with socket.create_connection(("127.0.0.1", free), 5) as c, \
            serial.Serial(tp.port("sim.prog")) as p:
        c.settimeout(5)
        with socket.create_connection(("127.0.0.1", free), 5) as second:
            second.settimeout(5)
            assert second.recv(10) == b""  # closed at once: the line is taken
        c.sendall(b"hello")
        assert read_exactly(p, 5) == b"hello"
        p.write(b"world")
        assert c.recv(10) == b"world"


def test_internal_echo_emulator(bench_panel):
    tp = bench_panel("""
wires:
  console:
    pacing: off
    ends:
      emu: {kind: internal}
      user: {kind: pty}
emulators:
  echo:
    kind: echo
    port: console.emu
    options: {upper: true}
""")
    with serial.Serial(tp.port("console.user")) as u:
        u.write(b"abc")
        assert read_exactly(u, 3) == b"ABC"


def test_shared_medium_reaches_every_other_member(bench_panel):
    tp = bench_panel("""
wires:
  radio:
    medium: true
    pacing: off
    ends:
      server: {kind: pty}
      r1: {kind: pty}
      r2: {kind: pty}
""")
    with serial.Serial(tp.port("radio.server")) as s, serial.Serial(tp.port("radio.r1")) as r1, \
            serial.Serial(tp.port("radio.r2")) as r2:
        r1.write(b"hi")
        assert read_exactly(s, 2) == b"hi"
        assert read_exactly(r2, 2) == b"hi"
        s.timeout = 0.3
        r1.timeout = 0.3
        assert r1.read(10) == b""  # no echo to the sender


def test_capture_records_every_burst(bench_panel):
    tp = bench_panel(TWO_PTYS.format(pacing="off"))
    with serial.Serial(tp.port("link.a")) as a, serial.Serial(tp.port("link.b")) as b:
        a.write(b"\x01\x02")
        assert read_exactly(b, 2) == b"\x01\x02"
        b.write(b"ok")
        assert read_exactly(a, 2) == b"ok"
    tp.call(tp.panel.stop)  # flush and close the capture
    with open(os.path.join(tp.run_dir, "capture", "link.jsonl")) as f:
        lines = [json.loads(line) for line in f]
    assert lines[0]["wire"] == "link" and lines[0]["line"] == "9600 8N1"
    assert [(r["from"], r["hex"]) for r in lines[1:]] == [("a", "0102"), ("b", "6f6b")]
    assert lines[1]["t"] <= lines[2]["t"]


def test_faults_are_reproducible_with_a_seed(bench_panel):
    wiring = """
bench: {seed: 42}
wires:
  link:
    pacing: off
    faults: {drop: 0.1, flip: 0.01}
    ends:
      a: {kind: pty}
      b: {kind: pty}
"""
    payload = bytes(range(256)) * 8
    results = []
    for _ in range(2):
        tp = bench_panel(wiring)
        with serial.Serial(tp.port("link.a")) as a, serial.Serial(tp.port("link.b")) as b:
            for i in range(0, len(payload), 512):  # bursts of whatever size: same faults
                a.write(payload[i:i + 512])
            def stats():
                return tp.call(handle, tp.panel, {"op": "status"})["wires"]["link"]

            deadline = time.monotonic() + 10
            while stats()["lanes"]["a>b"]["bytes_in"] < len(payload):
                assert time.monotonic() < deadline
                time.sleep(0.05)  # waiting on the bench's counter; nothing to block on
            lane = stats()["lanes"]["a>b"]
            got = read_exactly(b, lane["bytes_out"])
        results.append((got, lane["dropped"], lane["flipped_bits"]))
    assert results[0] == results[1]
    assert 0 < results[0][1] < len(payload)


def test_runtime_fault_change_and_unplug(bench_panel):
    tp = bench_panel(TWO_PTYS.format(pacing="off"))
    faults = tp.call(handle, tp.panel, {"op": "fault", "wire": "link", "drop": 1.0})
    assert faults["faults"]["drop"] == 1.0
    with serial.Serial(tp.port("link.a")) as a, serial.Serial(tp.port("link.b"), timeout=0.3) as b:
        a.write(b"lost")
        assert b.read(4) == b""
        tp.call(handle, tp.panel, {"op": "fault", "wire": "link", "drop": 0.0})
        tp.call(handle, tp.panel, {"op": "unplug", "wire": "link", "seconds": 0.5})
        a.write(b"cut")
        assert b.read(3) == b""
        time.sleep(0.5)  # the unplug lasts a fixed time by design
        a.write(b"back")
        assert read_exactly(b, 4) == b"back"
    status = tp.call(handle, tp.panel, {"op": "status"})["wires"]["link"]["lanes"]["a>b"]
    assert status["dropped"] == 4 and status["lost_unplugged"] == 3


def test_bytes_held_by_the_largest_latency_come_at_once_when_it_is_cleared(bench_panel):
    tp = bench_panel(TWO_PTYS.format(pacing="on"))
    with serial.Serial(tp.port("link.a")) as a, serial.Serial(tp.port("link.b"), timeout=0.3) as b:
        tp.call(handle, tp.panel, {"op": "fault", "wire": "link", "latency": 60,
                                   "jitter": 60})
        a.write(b"held")
        assert b.read(4) == b""
        cleared = time.monotonic()
        tp.call(handle, tp.panel, {"op": "fault", "wire": "link", "latency": 0, "jitter": 0})
        assert read_exactly(b, 4) == b"held"
        assert time.monotonic() - cleared < 2.0  # not 60 s (a busy host may lag a little)


def test_strict_line_garbles_a_mismatched_baud(bench_panel):
    tp = bench_panel("""
wires:
  link:
    baud: 9600
    strict_line: true
    ends:
      a: {kind: pty}
      b: {kind: pty}
""")
    with serial.Serial(tp.port("link.a"), 19200) as a, serial.Serial(tp.port("link.b")) as b:
        # 0x00 sent at 19200 and sampled at 9600 reads as 0xF8 (see tests/test_uart.py)
        a.write(b"\x00")
        assert read_exactly(b, 1) == b"\xf8"
    status = tp.call(handle, tp.panel, {"op": "status"})["wires"]["link"]["ends"]
    assert status["a"]["line_mismatch_bursts"] >= 1
    assert status["b"]["line_mismatch_bursts"] == 0
    assert any("link.a: line mismatch: baud 19200 != 9600" in r for r in tp.reports)


def test_mismatch_without_strict_line_is_counted_not_garbled(bench_panel):
    tp = bench_panel(TWO_PTYS.format(pacing="on"))
    with serial.Serial(tp.port("link.a"), 19200) as a, serial.Serial(tp.port("link.b")) as b:
        a.write(b"\x00")
        assert read_exactly(b, 1) == b"\x00"
    status = tp.call(handle, tp.panel, {"op": "status"})["wires"]["link"]["ends"]
    assert status["a"]["line_mismatch_bursts"] >= 1


def test_two_unpaced_echoes_cannot_starve_the_loop(bench_panel):
    tp = bench_panel("""
wires:
  bus:
    medium: true
    pacing: off
    ends:
      e1: {kind: internal}
      e2: {kind: internal}
      user: {kind: pty}
emulators:
  one: {kind: echo, port: bus.e1}
  two: {kind: echo, port: bus.e2}
""")
    with serial.Serial(tp.port("bus.user")) as u:
        u.write(b"x")  # the two echoes now bounce it between them forever
        assert read_exactly(u, 1) == b"x"
        for _ in range(3):  # the loop still answers the control socket
            lanes = tp.call(handle, tp.panel, {"op": "status"})["wires"]["bus"]["lanes"]
        assert lanes["e1>e2"]["bytes_out"] > 1


def test_bad_emulator_option_names_the_wiring_line(tmp_path):
    from core.errors import BenchError
    from tests.conftest import ThreadedPanel

    with pytest.raises(BenchError, match=r"test-wiring.yaml:8: emulators.echo: EchoDevice: "
                                         r"unknown option\(s\) loud \(expected: upper\)"):
        ThreadedPanel("""
wires:
  console:
    ends:
      emu: {kind: internal}
      user: {kind: pty}
emulators:
  echo: {kind: echo, port: console.emu, options: {loud: 1}}
""", tmp_path / "run")


RADIO = """
bench: {{seed: 5}}
wires:
  radio:
    medium: true
    baud: 9600
    collisions: {collisions}
    ends:
      server: {{kind: pty}}
      r1: {{kind: pty}}
      r2: {{kind: pty}}
"""


def test_overlapping_radio_transmissions_garble_each_other(bench_panel):
    tp = bench_panel(RADIO.format(collisions="true"))
    one, two = bytes(range(40)), bytes(range(100, 140))
    with serial.Serial(tp.port("radio.server")) as s, serial.Serial(tp.port("radio.r1")) as r1, \
            serial.Serial(tp.port("radio.r2")) as r2:
        r1.write(one)
        r2.write(two)  # keyed up while r1's 42 ms burst is still on the air
        heard = read_exactly(s, 80)
        assert len(heard) == 80 and heard not in (one + two, two + one)
        status = tp.call(handle, tp.panel, {"op": "status"})["wires"]["radio"]
        assert status["collisions"] >= 1
        assert status["lanes"]["r1>server"]["collided"] > 0
        assert status["lanes"]["r2>server"]["collided"] > 0
        r1.write(b"clear")  # alone on the air: intact
        assert read_exactly(s, 5) == b"clear"


def test_without_collisions_a_medium_delivers_both_intact(bench_panel):
    tp = bench_panel(RADIO.format(collisions="false"))
    with serial.Serial(tp.port("radio.server")) as s, serial.Serial(tp.port("radio.r1")) as r1, \
            serial.Serial(tp.port("radio.r2")) as r2:
        r1.write(b"A" * 20)
        r2.write(b"B" * 20)
        heard = read_exactly(s, 40)
    assert sorted(heard) == sorted(b"A" * 20 + b"B" * 20)
