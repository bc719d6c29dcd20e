"""MODBUS I/O modules on a bench pty: malformed input byte by byte, and third-party masters."""

import subprocess
import time

import pytest
import serial

from tests.processes import require_tool

pytestmark = pytest.mark.timeout(60)

WIRING = """
wires:
  bus:
    pacing: off
    protocol: modbus
    ends:
      io: {kind: internal}
      master: {kind: pty}
emulators:
  io:
    kind: modbus_io
    port: bus.io
    options:
      modules:
        1: {model: dio16, di: {0: doorbell}, do: {0: latch}}
        2: {model: ai8}
"""
VALID = bytes.fromhex("01 02 00 00 00 08 79 cc")
VALID_REPLY = bytes.fromhex("01 02 01 09 61 8e")   # DI0 and DI3 on


LENGTH_WIRING = WIRING.replace("      modules:", "      framing: length\n      modules:")


@pytest.fixture
def bus(bench_panel):
    yield from _bus(bench_panel, WIRING)


@pytest.fixture
def length_bus(bench_panel):
    yield from _bus(bench_panel, LENGTH_WIRING)


def _bus(bench_panel, wiring):
    tp = bench_panel(wiring)
    dev = tp.panel.devices["bus.io"]
    signals = tp.panel.world.signals
    signals.update({"doorbell": 1, "io1.di3": 1})
    signals.update({f"io2.ai{ch}": 10 * (ch + 1) for ch in range(8)})
    port = serial.Serial(tp.port("bus.master"), timeout=0.3)
    yield tp, dev, signals, port
    port.close()


def settle(tp, dev, timeout=5.0):
    """Wait until the device has closed its current segment (t3.5 passed)."""
    deadline = time.monotonic() + timeout
    while tp.call(lambda: dev.decoder.buffered):
        assert time.monotonic() < deadline, "decoder never went idle"


# (writes separated by a t3.5 gap, expected reply after each write)
ROWS = {
    "bad crc then valid": [("01 02 00 00 00 08 00 00", ""), (VALID, VALID_REPLY)],
    "truncated, pause, valid x2": [("01 02 00 00", ""), (VALID, VALID_REPLY),
                                   (VALID, VALID_REPLY)],
    "00 + valid": [("00" + VALID.hex(), "")],
    "ff ff + valid": [("ff ff" + VALID.hex(), "")],
    "aa 55 + valid": [("aa 55" + VALID.hex(), "")],
    "ff ff, pause, valid x2": [("ff ff", ""), (VALID, VALID_REPLY), (VALID, VALID_REPLY)],
    "valid + trailer": [(VALID.hex() + "aa 55 13", VALID_REPLY), (VALID, VALID_REPLY)],
    "foreign traffic": [("05 03 00 00 00 01 85 8e", ""), ("05 03 02 00 14 49 8b", ""),
                        (VALID, VALID_REPLY), (VALID, VALID_REPLY)],
    "wrong id": [("05 02 00 00 00 08 78 48", "")],
    "DI 16": [("01 02 00 10 00 01 b8 0f", "01 82 02 c1 61")],
    "IR 8 on the AI module": [("02 04 00 08 00 01 b0 3b", "02 84 02 32 c1")],
    "IR on the DIO module (FC04 not served)": [("01 04 00 08 00 01 b0 08", "01 84 01 82 c0")],
    "undefined FC 41 then valid x2": [("01 41 00 00 00 01 fc 05", "01 c1 01 b0 50"),
                                      (VALID, VALID_REPLY), (VALID, VALID_REPLY)],
    "undefined FC 09": [("01 09 00 00 00 00 dd cb", "01 89 01 86 50")],
    "FC07": [("01 07 41 e2", "01 87 01 82 30")],
    "FC08": [("01 08 00 00 12 34 ed 7c", "01 88 01 87 c0")],
    "FC2B/0E": [("01 2b 0e 01 00 70 77", "01 ab 01 9e f0")],
    "coils count 0": [("01 01 00 00 00 00 3c 0a", "01 81 03 00 51")],
    "HR count 126": [("01 03 00 00 00 7e c5 ea", "01 83 03 01 31")],
    "count 0 to a foreign id": [("05 01 00 00 00 00 3d 8e", "")],
    "FC05 value 1234": [("01 05 00 02 12 34 61 7d", "01 85 03 02 91")],
    "FC05 0000": [("01 05 00 02 00 00 6c 0a", "01 05 00 02 00 00 6c 0a")],
    "FC15 count 3 byte count 2": [("01 0f 00 00 00 03 02 05 00 e5 f4", "01 8f 03 04 31")],
    "two valid frames in one write": [(VALID.hex() + "02 04 00 00 00 01 31 f9",
                                       VALID_REPLY.hex() + "02 04 02 00 0a 7d 37")],
}


#: Framing on silences (the default) takes a segment (the bytes between two t3.5 silences)
#: as one frame or none (SL §2.5.1.1): trailing bytes, or a second frame with no t3.5
#: before it, spoil the segment. The length table (framing: length) answers both.
SILENCE_ROWS = {
    **ROWS,
    "valid + trailer": [(VALID.hex() + "aa 55 13", ""), (VALID, VALID_REPLY)],
    "two valid frames in one write": [(VALID.hex() + "02 04 00 00 00 01 31 f9", "")],
}


def _hex(x):
    return x if isinstance(x, bytes) else bytes.fromhex(x)


@pytest.mark.parametrize("row", SILENCE_ROWS, ids=list(SILENCE_ROWS))
def test_malformed_input_row(bus, row):
    check_rows(bus, row, SILENCE_ROWS[row])


@pytest.mark.parametrize("row", ROWS, ids=list(ROWS))
def test_malformed_input_row_framing_length(length_bus, row):
    check_rows(length_bus, row, ROWS[row])


def check_rows(bus, row, rows):
    tp, dev, _, port = bus
    for data, expect in rows:
        data, expect = _hex(data), _hex(expect)
        port.write(data)
        got = bytearray()
        if expect:
            deadline = time.monotonic() + 5
            while len(got) < len(expect) and time.monotonic() < deadline:
                got += port.read(len(expect) - len(got))
        settle(tp, dev)
        port.timeout = 0.15
        got += port.read(64)  # nothing more may follow
        assert bytes(got) == expect, f"{row}: sent {data.hex(' ')}"


def test_fc05_bad_value_leaves_coil_unchanged(bus):
    _, _, signals, port = bus
    port.write(bytes.fromhex("01 05 00 02 12 34 61 7d"))
    assert port.read(5) == bytes.fromhex("01 85 03 02 91")
    assert "io1.do2" not in signals


def test_broadcast_write_applied_without_reply(bench_panel):
    tp = bench_panel(WIRING.replace("2: {model: ai8}", "3: {model: dio16}"))
    dev = tp.panel.devices["bus.io"]
    with serial.Serial(tp.port("bus.master"), timeout=0.3) as port:
        port.write(bytes.fromhex("00 05 00 07 ff 00 3c 2a"))
        assert port.read(16) == b""
        settle(tp, dev)
    signals = tp.panel.world.signals
    assert signals["io1.do7"] == 1 and signals["io3.do7"] == 1
    assert dev.stats["replies"] == 0


def test_reply_delay(bench_panel):
    tp = bench_panel(WIRING.replace("modules:", "reply_delay: 0.2\n      modules:"))
    with serial.Serial(tp.port("bus.master"), timeout=2) as port:
        t0 = time.monotonic()
        port.write(VALID)
        assert port.read(6) == bytes.fromhex("01 02 01 00 a1 88")
        assert time.monotonic() - t0 >= 0.2


@pytest.mark.parametrize("request_hex, reply_hex", [
    ("01 11 c0 2c", "01 11 10 01 ff 50 52 41 2d 37 30 31 36 44 20 31 2e 30 30 41 bb"),
    ("02 11 c0 dc", "02 11 0f 02 ff 50 52 41 2d 37 30 31 37 20 31 2e 30 30 22 7e"),
    ("01 03 01 e0 00 05 85 c3", "01 03 0a 01 00 00 00 70 16 00 00 00 01 f6 40"),
])
def test_identity(bus, request_hex, reply_hex):
    _, _, _, port = bus
    port.write(bytes.fromhex(request_hex))
    expect = bytes.fromhex(reply_hex)
    assert port.read(len(expect)) == expect


def test_pymodbus_master(bus):
    from pymodbus.client import ModbusSerialClient

    tp, _, signals, port = bus
    port.close()
    client = ModbusSerialClient(tp.port("bus.master"), baudrate=9600, timeout=1, retries=0)
    assert client.connect()
    try:
        di = client.read_discrete_inputs(0, count=16, device_id=1)
        assert di.bits[:16] == [bool(signals.get(f"io1.di{i}", i == 0)) for i in range(16)]
        ai = client.read_input_registers(0, count=8, device_id=2)
        assert ai.registers == [10, 20, 30, 40, 50, 60, 70, 80]
        assert not client.write_coil(0, True, device_id=1).isError()
        assert not client.write_coils(4, [True, False, True], device_id=1).isError()
        assert client.read_coils(0, count=8, device_id=1).bits[:8] == \
            [True, False, False, False, True, False, True, False]
        assert client.read_input_registers(8, count=1, device_id=2).exception_code == 2
    finally:
        client.close()
    assert signals["latch"] == 1 and signals["io1.do4"] == 1 and signals["io1.do5"] == 0


def test_minimalmodbus_master(bus):
    import minimalmodbus

    tp, _, signals, port = bus
    port.close()
    inst = minimalmodbus.Instrument(tp.port("bus.master"), 1)
    inst.serial.timeout = 0.5
    try:
        assert inst.read_bits(0, 8, functioncode=2) == [1, 0, 0, 1, 0, 0, 0, 0]
        inst.write_bit(15, 1, functioncode=5)
        inst.write_bits(8, [1, 1, 0, 1])
        with pytest.raises(minimalmodbus.IllegalRequestError):
            inst.read_bits(16, 1, functioncode=2)
        inst.address = 2
        assert inst.read_registers(0, 8, functioncode=4) == [10, 20, 30, 40, 50, 60, 70, 80]
        inst.address = 9
        with pytest.raises(minimalmodbus.NoResponseError):
            inst.read_registers(0, 1, functioncode=4)
    finally:
        inst.serial.close()
    assert [signals.get(f"io1.do{i}") for i in (8, 9, 10, 11, 15)] == [1, 1, 0, 1, 1]


def mbpoll(*args):
    return subprocess.run([require_tool("mbpoll"), "-m", "rtu", "-b", "9600", "-P", "none", "-1", "-o", "1",
                           *args], capture_output=True, text=True, timeout=20, check=False)


def test_mbpoll_master(bus):
    tp, _, signals, port = bus
    port.close()
    path = tp.port("bus.master")
    out = mbpoll("-a", "1", "-t", "1", "-r", "1", "-c", "8", path).stdout
    assert "[1]: \t1" in out and "[4]: \t1" in out and "[2]: \t0" in out, out
    out = mbpoll("-a", "2", "-t", "3", "-r", "1", "-c", "8", path).stdout
    assert all(f"[{ch + 1}]: \t{10 * (ch + 1)}" in out for ch in range(8)), out
    out = mbpoll("-a", "1", "-t", "0", "-r", "2", path, "1").stdout
    assert "Written 1 references" in out, out
    assert signals["io1.do1"] == 1
    res = mbpoll("-a", "2", "-t", "3", "-r", "20", path)
    assert "Illegal data address" in res.stdout + res.stderr


def test_t35_from_baud():
    from emulators.modbus_io import ModbusIoDevice, t35

    # the conformance suite's helper: 11-bit characters (8E1, the spec's line)
    assert t35(9600) == pytest.approx(0.004010, abs=1e-6)
    assert t35(19200) == pytest.approx(0.002005, abs=1e-6)
    assert t35(115200) == 0.00175
    assert ModbusIoDevice().silence == pytest.approx(3.5 * 10 / 9600)  # unattached: 9600 8N1
    assert ModbusIoDevice({"silence": 0.02}).silence == 0.02
    with pytest.raises(ValueError, match="option 'baud' is gone"):
        ModbusIoDevice({"baud": 115200})
    with pytest.raises(ValueError, match="framing"):
        ModbusIoDevice({"framing": "fast"})
    with pytest.raises(ValueError, match="turnaround"):
        ModbusIoDevice({"turnaround": -1})


@pytest.mark.parametrize("modules, message", [
    ({0: {"model": "dio16"}}, "outside 1..247"),
    ({1: {"model": "plc"}}, "model 'plc'"),
    ({1: {"model": "ai8", "ai": {8: "x"}}}, "channel 8"),
    ({1: {"model": "ai8", "colour": 1}}, "unknown key"),
])
def test_bad_module_options(modules, message):
    from emulators.modbus_io import ModbusIoDevice

    with pytest.raises(ValueError, match=message):
        ModbusIoDevice({"modules": modules})


def test_standalone_help():
    import sys
    out = subprocess.run([sys.executable, "-m", "emulators.modbus_io", "--help"],
                         capture_output=True, text=True, timeout=30, check=False)
    assert out.returncode == 0 and "--port" in out.stdout
