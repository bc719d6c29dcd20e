"""What keeps the relay cheap, checked on real ptys: coalesced wake-ups (real time), and the
line settings read back with one ioctl.

The real-time test judges only what a busy host cannot break: a host that runs late
delivers later and in fewer, larger writes, never earlier nor more often, so its bounds
hold with every core busy (checked with two busy loops beside it).
"""

from __future__ import annotations

import os
import termios

import pytest
import serial

from bench.endpoints.pty import configure_raw, read_termios
from core.line import LineSettings
from tests.conftest import read_exactly

pytestmark = pytest.mark.timeout(60)

INTERVAL = 0.001  # the scheduler's min_interval in the real-time test (default: 0)

WIRE = """
wires:
  link:
    baud: {baud}
    ends:
      a: {{kind: pty}}
      b: {{kind: pty}}
"""


@pytest.mark.parametrize("baud, size", [(9600, 300), (115200, 3000)])
def test_real_time_deliveries_are_never_early_and_never_closer_than_the_interval(
        bench_panel, baud, size):
    """With a min_interval set, a real bench coalesces as bench.scheduler says."""
    tp = bench_panel(WIRE.format(baud=baud))
    lane = next(ln for ln in tp.panel.wires["link"].lanes if ln.src == "a")
    deliveries: list[tuple[float, float, int]] = []  # (now, due of its last byte, count)
    tp.call(setattr, lane, "observer",
            lambda now, first, last, count: deliveries.append((now, last, count)))
    tp.call(tp.panel.scheduler.coalesce, INTERVAL)
    payload = os.urandom(size)
    with serial.Serial(tp.port("link.a")) as a, serial.Serial(tp.port("link.b")) as b:
        a.write(payload)
        assert read_exactly(b, size, timeout=20) == payload
    char = LineSettings(baud).char_time
    assert sum(count for _, _, count in deliveries) == size
    assert all(now >= last - 1e-6 for now, last, _ in deliveries)  # the pacing holds
    wakes = sorted({now for now, _, _ in deliveries})  # one wake-up may serve two bursts
    assert all(b - a >= INTERVAL - 1e-6 for a, b in zip(wakes, wakes[1:]))
    # so a fast line is served in writes of several bytes: at most one per interval
    # (plus the first), however many bytes it carries
    assert len(wakes) <= size * char / INTERVAL + 2
    if char < INTERVAL / 4:
        assert len(wakes) <= size / 4


def test_line_settings_come_back_from_one_ioctl_and_equal_ones_are_the_wires_own():
    wire = LineSettings(9600)
    master, slave = os.openpty()
    try:
        configure_raw(slave, wire)
        seen, inpck = read_termios(master, wire)
        assert seen is wire and inpck is False  # identity: the relay's check is cheap
        attrs = termios.tcgetattr(slave)
        attrs[4] = attrs[5] = termios.B19200
        attrs[2] |= termios.CSTOPB
        attrs[0] |= termios.INPCK
        termios.tcsetattr(slave, termios.TCSANOW, attrs)
        seen, inpck = read_termios(master, wire)
        assert seen == LineSettings(19200, stopbits=2) and inpck is True
    finally:
        os.close(slave)
        os.close(master)
