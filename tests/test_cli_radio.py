"""``prabench target`` and ``prabench robot``: the exact radio frames they put on a port.

Frames: 10 02 10 10 <payload, every 0x10 doubled> 10 03; multi-byte fields little-endian.
"""

from __future__ import annotations

import json
import os
import select
import time
import tty

import pytest

from bench.cli import main

pytestmark = pytest.mark.timeout(30)

# DefineTarget FE 01, x 5000 = 0x1388 -> 88 13, y 3500 = 0x0DAC -> AC 0D, heading 45 = 0x2D
# -> 2D 00
TARGET = bytes.fromhex("10 02 10 10 FE 01 88 13 AC 0D 2D 00 10 03")
# the same with rid 16 = 0x10, sent as 10 10
TARGET_RID_16 = bytes.fromhex("10 02 10 10 FE 10 10 88 13 AC 0D 2D 00 10 03")
# x -1 = 0xFFFF -> FF FF, y 16 = 0x0010 -> 10 00 stuffed as 10 10 00, heading 0 -> 00 00
TARGET_NEG = bytes.fromhex("10 02 10 10 FE 01 FF FF 10 10 00 00 00 10 03")
ROBOT = {
    "stop": bytes.fromhex("10 02 10 10 02 01 10 03"),      # Stop 02, rid 1
    "restart": bytes.fromhex("10 02 10 10 00 01 10 03"),   # Restart 00, rid 1
    "sonar": bytes.fromhex("10 02 10 10 01 01 10 03"),     # ReportSonar 01, rid 1
    "echo": bytes.fromhex("10 02 10 10 FF 01 70 69 6E 67 10 03"),  # Echo FF 01 "ping"
}


def _read(fd: int, n: int, timeout: float = 5.0) -> bytes:
    """Up to ``n`` bytes from ``fd``, waiting at most ``timeout`` s in all."""
    out = b""
    deadline = time.monotonic() + timeout
    while len(out) < n:
        left = deadline - time.monotonic()
        if left <= 0 or not select.select([fd], [], [], left)[0]:
            break
        out += os.read(fd, n - len(out))
    return out


def _nothing_more(fd: int) -> bool:
    return not select.select([fd], [], [], 0.05)[0]


@pytest.fixture
def pty_port():
    """(the slave's name for the CLI, the master fd to read what it wrote)."""
    master, slave = os.openpty()
    tty.setraw(slave)
    name = os.ttyname(slave)
    yield name, master
    os.close(slave)   # kept open until now, so the master never sees a hang-up
    os.close(master)


def test_target_writes_the_define_target_frame(socat_pair, capsys):
    dev, far = socat_pair
    fd = os.open(far, os.O_RDONLY | os.O_NOCTTY)
    try:
        assert main(["target", "5000", "3500", "45", "--port", dev]) == 0
        assert _read(fd, len(TARGET)) == TARGET
        assert _nothing_more(fd)
    finally:
        os.close(fd)
    assert capsys.readouterr().out == f"{dev}: target rid 1 x=5000 y=3500 heading=45\n"


def test_target_rid_16_is_stuffed(pty_port):
    name, master = pty_port
    assert main(["target", "5000", "3500", "45", "--rid", "16", "--port", name]) == 0
    assert _read(master, len(TARGET_RID_16)) == TARGET_RID_16
    assert _nothing_more(master)


def test_target_negative_x_and_default_heading(pty_port):
    name, master = pty_port
    assert main(["target", "-1", "16", "--port", name]) == 0
    assert _read(master, len(TARGET_NEG)) == TARGET_NEG
    assert _nothing_more(master)


@pytest.mark.parametrize("what", sorted(ROBOT))
def test_robot_command_frames(what, pty_port, capsys):
    name, master = pty_port
    assert main(["robot", what, "--port", name]) == 0
    assert _read(master, len(ROBOT[what])) == ROBOT[what]
    assert _nothing_more(master)
    assert capsys.readouterr().out.startswith(f"{name}: ")


def test_the_port_comes_from_the_running_bench(pty_port, tmp_path):
    name, master = pty_port
    (tmp_path / "bench.json").write_text(json.dumps({"ports": {"radio.ground": name}}))
    assert main(["robot", "stop", "--run-dir", str(tmp_path)]) == 0
    assert _read(master, 8) == ROBOT["stop"]


def test_no_bench_and_no_port_is_an_error(tmp_path, capsys):
    assert main(["target", "1", "2", "--run-dir", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert err == f"prabench: no bench is running in {tmp_path}; give --port\n"


def test_a_bench_without_the_end_is_an_error(tmp_path, capsys):
    (tmp_path / "bench.json").write_text(json.dumps({"ports": {"console.user": "/dev/x"}}))
    assert main(["robot", "echo", "--run-dir", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert err == "prabench: the bench has no end 'radio.ground' (ends: console.user)\n"


def test_a_port_that_does_not_open_is_an_error(tmp_path, capsys):
    missing = str(tmp_path / "no-such-tty")
    assert main(["robot", "stop", "--port", missing]) == 1
    assert capsys.readouterr().err.startswith(f"prabench: {missing}: ")


@pytest.mark.parametrize("argv,shown", [
    (["target", "40000", "0"], "40000 is outside -32768..32767"),
    (["target", "0", "-32769"], "-32769 is outside -32768..32767"),
    (["target", "0", "0", "1e3"], "expected an integer, got '1e3'"),
    (["target", "0", "0", "--rid", "256"], "256 is outside 0..255"),
    (["robot", "dance"], "invalid choice: 'dance'"),
])
def test_bad_arguments_are_argparse_errors(argv, shown, capsys):
    with pytest.raises(SystemExit) as info:
        main([*argv, "--port", "/dev/null"])
    assert info.value.code == 2
    assert shown in capsys.readouterr().err
