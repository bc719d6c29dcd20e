"""``modbus_io`` frames on the line's silences (MODBUS over Serial Line V1.02, §2.5.1.1).

The timing logic runs on a virtual clock: a master's bytes go through a real paced
:class:`bench.lane.Lane` and are handed to the device as the wire hands them
(:meth:`Lane.take_runs` into ``receive_run``), so every time below is exact. Expected times
are worked out here from the line's definition (a character is start + data + parity +
stop bits at the baud rate; t1.5 / t3.5 are 1.5 / 3.5 characters, fixed at 0.75 / 1.75 ms
above 19200 baud), never with the code under test. The last tests run on a bench's ptys.
"""

from __future__ import annotations

import time

import pytest
import serial

from bench.lane import Lane
from core.clock import VirtualClock
from core.line import LineSettings
from emulators.base import CollectingPort, Device
from emulators.modbus_io import ModbusIoDevice
from wires import modbus_rtu as mb

pytestmark = pytest.mark.timeout(60)

VALID = bytes.fromhex("01 02 00 00 00 08 79 cc")   # read 8 DI of id 1
REPLY_LEN = 6                                      # 01 02 01 xx crc crc


class Rig:
    """A master's lane to a ``modbus_io`` device, served on a virtual clock as the wire
    serves it; ``replies`` holds (virtual time, bytes) of each write of the device."""

    def __init__(self, line: LineSettings, paced: bool = True, **options) -> None:
        self.clock = VirtualClock()
        self.lane = Lane("master", "io", line.char_time if paced else 0.0)
        self.dev = ModbusIoDevice(options)
        self.port = CollectingPort("io", line)
        self.replies: list[tuple[float, bytes]] = []
        write = self.port.write
        self.port.write = lambda data: (self.replies.append((self.clock.now(), bytes(data))),
                                        write(data))
        self.port.next_due = self.lane.next_due  # as DevicePort: the next byte on its way
        self.dev.attach(self.port, self.clock)
        self._timer = None
        self.late = 0.0  # serve the lane this much after each due time (a busy host)

    def send(self, at: float, data: bytes) -> None:
        assert at >= self.clock.now(), "the script went back in time"
        self.clock.run_until(at)
        self.lane.accept(at, data)
        self._arm()

    def _arm(self) -> None:
        due = self.lane.next_due()
        if self._timer is not None:
            self._timer.cancel()
        self._timer = None if due is None else self.clock.call_at(due + self.late, self._serve)

    def _serve(self) -> None:
        self._timer = None
        for data, start, end in self.lane.take_runs(self.clock.now()):
            self.dev.receive_run(data, start, end)
        self._arm()

    def run(self, until: float = 10.0) -> list[tuple[float, bytes]]:
        self.clock.run_until(until)
        return self.replies


def char(baud: int, bits: int = 10) -> float:
    return bits / baud


# --- the line's t3.5 ----------------------------------------------------------------------

@pytest.mark.parametrize("line, t35, t15", [
    (LineSettings(9600), 3.5 * 10 / 9600, 1.5 * 10 / 9600),                  # 3.646 ms
    (LineSettings(9600, parity="E"), 3.5 * 11 / 9600, 1.5 * 11 / 9600),      # 4.010 ms
    (LineSettings(9600, stopbits=2), 3.5 * 11 / 9600, 1.5 * 11 / 9600),      # 8N2: 11 bits
    (LineSettings(19200), 3.5 * 10 / 19200, 1.5 * 10 / 19200),               # 1.823 ms
    (LineSettings(19200, parity="E"), 3.5 * 11 / 19200, 1.5 * 11 / 19200),   # 2.005 ms
    (LineSettings(38400), 0.00175, 0.00075),                                 # fixed
    (LineSettings(115200, parity="E"), 0.00175, 0.00075),
])
def test_rtu_timing_follows_the_line(line, t35, t15):
    timing = mb.rtu_timing(line)
    assert timing.t35 == pytest.approx(t35, abs=1e-12)
    assert timing.t15 == pytest.approx(t15, abs=1e-12)
    dev = ModbusIoDevice()
    dev.attach(CollectingPort("io", line), VirtualClock())
    assert dev.line == line and dev.silence == pytest.approx(t35, abs=1e-12)


@pytest.mark.parametrize("baud", [9600, 19200])
def test_a_request_is_answered_t35_after_its_last_byte(baud):
    rig = Rig(LineSettings(baud))
    rig.send(0.0, VALID)
    replies = rig.run()
    c = char(baud)
    assert [data for _, data in replies] == [bytes.fromhex("01 02 01 00 a1 88")]
    # 8 characters on the line, then 3.5 characters of silence
    assert replies[0][0] == pytest.approx(8 * c + 3.5 * c, abs=1e-12)
    if baud == 19200:
        assert replies[0][0] == pytest.approx(8 / 1920 + 0.00182292, abs=1e-8)
    assert rig.dev.stats["replies"] == 1


def test_above_19200_the_silence_is_fixed():
    rig = Rig(LineSettings(57600))
    rig.send(0.0, VALID)
    assert rig.run()[0][0] == pytest.approx(8 * 10 / 57600 + 0.00175, abs=1e-12)


def test_turnaround_and_reply_delay_come_after_the_t35():
    rig = Rig(LineSettings(9600), turnaround=0.005, reply_delay=0.010)
    rig.send(1.0, VALID)
    assert rig.run()[0][0] == pytest.approx(1.0 + 11.5 / 960 + 0.015, abs=1e-12)


def test_a_request_sent_in_pieces_after_a_late_start_is_timed_from_the_line():
    """The master writes the frame in three pieces; each piece's line time counts."""
    rig = Rig(LineSettings(9600))
    c = char(9600)
    rig.send(0.0, VALID[:3])
    rig.send(2 * c, VALID[3:6])      # the line is still busy: back to back
    rig.send(6 * c + 1.0 * c, VALID[6:])  # a silence of one character (< t1.5)
    replies = rig.run()
    assert len(replies) == 1
    assert replies[0][0] == pytest.approx(6 * c + 1.0 * c + 2 * c + 3.5 * c, abs=1e-12)


# --- silences inside a frame --------------------------------------------------------------

def test_a_request_split_by_more_than_t35_is_not_answered():
    rig = Rig(LineSettings(9600))
    rig.send(0.0, VALID[:6])
    rig.send(0.050, VALID[6:])
    assert rig.run(0.9) == []
    assert rig.dev.stats["bad_frames"] == 2  # two segments, neither a frame
    rig.send(1.0, VALID)                     # the next request is answered
    assert [t for t, _ in rig.run()] == pytest.approx([1.0 + 11.5 / 960], abs=1e-12)


@pytest.mark.parametrize("silence_chars, answered, broken, bad", [
    (0.0, True, 0, 0), (1.0, True, 0, 0), (1.4, True, 0, 0),  # up to t1.5: one frame
    (1.6, False, 1, 1), (2.0, False, 1, 1), (2.4, False, 1, 1),  # over t1.5: dropped
                                                                  # (one bad frame)
    # the t3.5 timer runs from the body's last completion (6 characters in): a byte that
    # completes 3.5 characters later or more opens a new segment; two bad ones then
    (2.6, False, 0, 2), (3.4, False, 0, 2),
])
def test_a_silence_over_t15_inside_a_frame_breaks_it(silence_chars, answered, broken, bad):
    rig = Rig(LineSettings(9600))
    c = char(9600)
    rig.send(0.0, VALID[:6])
    rig.send(6 * c + silence_chars * c, VALID[6:])
    replies = rig.run(1.0)
    assert len(replies) == int(answered)
    assert rig.dev.stats["broken_frames"] == broken
    assert rig.dev.stats["bad_frames"] == bad
    if answered:
        assert replies[0][0] == pytest.approx((8 + silence_chars + 3.5) * c, abs=1e-12)
    rig.send(1.0, VALID)                      # a broken frame costs only itself
    assert len(rig.run(2.0)) == int(answered) + 1


def test_a_late_wake_up_still_sees_the_silence_on_the_line():
    """Served 100 ms after each due time, the lane hands both parts of a request over in
    one go, as two runs: their line times still show the 50 ms silence between them, so
    the request is not answered; split by one character instead, it is (at once, being
    late)."""
    rig = Rig(LineSettings(9600))
    rig.late = 0.100
    rig.send(0.0, VALID[:6])
    rig.send(0.050, VALID[6:])
    assert rig.run(1.0) == []
    assert rig.dev.stats["bad_frames"] == 2
    c = char(9600)
    rig.send(1.0, VALID[:6])
    rig.send(1.0 + 7 * c, VALID[6:])
    replies = rig.run(2.0)
    assert [t for t, _ in replies] == pytest.approx([1.0 + c + 0.100], abs=1e-12)


@pytest.mark.parametrize("late", [0.0, 0.0005, 0.003, 0.012, 0.060])
def test_the_same_bytes_frame_the_same_however_late_the_relay(late):
    """A relay that serves the lane late (a busy host, or one that coalesces wake-ups)
    changes when bytes arrive, never how they are framed: the device times silences from
    the line times and asks its port about bytes on their way before closing a frame."""
    c = char(9600)
    script = [(0.0, VALID[:6]), (6 * c + 2.0 * c, VALID[6:]),          # broken (> t1.5)
              (0.1, VALID[:6]), (0.1 + 6 * c + 1.2 * c, VALID[6:]),    # one frame
              (0.2, VALID), (0.2 + 8 * c + 3.0 * c, VALID),            # two frames
              (0.3, VALID[:3]), (0.3 + 3 * c + 0.5 * c, VALID[3:]),    # one frame
              (0.4, VALID[:6]), (0.45, VALID[6:])]                     # two bad segments
    rig = Rig(LineSettings(9600))
    rig.late = late
    for at, data in script:
        rig.send(at, data)
    replies = rig.run(1.0)
    stats = rig.dev.stats
    assert (stats["replies"], stats["broken_frames"], stats["bad_frames"]) == (4, 1, 3)
    if late == 0.0:   # on time: each reply t3.5 after its request's last byte
        assert [t for t, _ in replies] == pytest.approx(
            [0.1 + 9.2 * c + 3.5 * c, 0.2 + 11.5 * c, 0.2 + 22.5 * c, 0.3 + 8.5 * c + 3.5 * c],
            abs=1e-12)


def test_a_second_frame_before_t35_spoils_the_segment():
    rig = Rig(LineSettings(9600))
    c = char(9600)
    rig.send(0.0, VALID)
    rig.send(8 * c + 1.0 * c, VALID)      # 1 character of silence: one 16-byte segment
    assert rig.run(1.0) == []
    assert rig.dev.stats["bad_frames"] == 1
    rig.send(1.0, VALID)
    rig.send(1.0 + 8 * c + 4.0 * c, VALID)  # 4 characters: two frames, two replies
    replies = rig.run(2.0)
    assert [t for t, _ in replies] == pytest.approx([1.0 + 11.5 * c, 1.0 + 23.5 * c],
                                                     abs=1e-12)


def test_an_explicit_silence_replaces_t35_and_t15():
    rig = Rig(LineSettings(9600), silence=0.020)
    rig.send(0.0, VALID[:6])
    rig.send(0.010, VALID[6:])    # a 10 ms hole: over t3.5, under the 20 ms silence
    replies = rig.run()
    assert len(replies) == 1
    assert replies[0][0] == pytest.approx(0.010 + 2 / 960 + 0.020, abs=1e-12)


def test_unpaced_the_silences_are_between_arrivals():
    """Pacing off: a burst takes no line time; its arrival starts the t3.5."""
    rig = Rig(LineSettings(9600), paced=False)
    rig.send(0.5, VALID)
    assert rig.run(0.9)[0][0] == pytest.approx(0.5 + 3.5 / 960, abs=1e-12)
    rig.send(1.0, VALID[:6])
    rig.send(1.001, VALID[6:])   # 1 ms apart: under t1.5 (1.56 ms)
    rig.send(2.0, VALID[:6])
    rig.send(2.002, VALID[6:])   # 2 ms: over t1.5, broken
    assert [t for t, _ in rig.run()[1:]] == pytest.approx([1.001 + 3.5 / 960], abs=1e-12)


# --- framing: length (the earlier behaviour) ----------------------------------------------

def test_framing_length_answers_when_the_length_table_says_complete():
    rig = Rig(LineSettings(9600), framing="length")
    c = char(9600)
    rig.send(0.0, VALID + bytes.fromhex("02 04 00 00 00 01 31 f9"))  # two frames, no gap
    replies = rig.run(1.0)
    assert [t for t, _ in replies] == pytest.approx([8 * c, 16 * c], abs=1e-12)
    rig.send(1.0, VALID[:6])
    rig.send(1.0 + 6 * c + 2.0 * c, VALID[6:])  # over t1.5: length framing does not mind
    assert [t for t, _ in rig.run(2.0)[2:]] == pytest.approx([1.0 + 10.0 * c], abs=1e-12)


def test_framing_length_with_reply_delay():
    rig = Rig(LineSettings(9600), framing="length", reply_delay=0.2)
    rig.send(0.0, VALID)
    assert rig.run()[0][0] == pytest.approx(8 / 960 + 0.2, abs=1e-12)


def test_without_a_clock_a_frame_is_served_at_the_decoders_gap():
    """The conformance suite's device role drives the device by hand (no clock)."""
    dev = ModbusIoDevice()
    dev.port = port = CollectingPort()
    dev.receive(VALID)
    assert port.out == b""
    dev.decoder.gap()
    dev.receive(b"")
    assert bytes(port.out) == bytes.fromhex("01 02 01 00 a1 88")


# --- the line reaches the device ----------------------------------------------------------

class _Plain(Device):
    def receive(self, data: bytes) -> None:
        pass


def test_a_bare_port_leaves_the_default_line():
    class Bare:
        name = "bare"

        def write(self, data: bytes) -> None:
            pass

    dev = _Plain()
    assert dev.line == LineSettings()
    dev.attach(Bare(), VirtualClock())
    assert dev.line == LineSettings()
    dev.attach(CollectingPort("c", LineSettings(19200, parity="E")), VirtualClock())
    assert dev.line == LineSettings(19200, parity="E")


WIRING = """
wires:
  bus:
    baud: {baud}
    protocol: modbus
    ends:
      io: {{kind: internal}}
      master: {{kind: pty}}
emulators:
  io: {{kind: modbus_io, port: bus.io}}
"""


def test_a_bench_wire_at_19200_gives_the_device_its_line(bench_panel):
    tp = bench_panel(WIRING.format(baud=19200))
    dev = tp.panel.devices["bus.io"]
    assert dev.line == LineSettings(19200)
    assert dev.silence == pytest.approx(3.5 * 10 / 19200, abs=1e-12)
    assert tp.call(lambda: dev.port.next_due()) is None   # nothing on its way


@pytest.mark.parametrize("baud", [9600, 19200])
def test_on_a_pty_the_reply_never_beats_the_line(bench_panel, baud):
    """Through the bench's real path (pty, paced lane, runs): from the request's write to
    the reply's last byte read takes at least 8 + 6 characters and the t3.5."""
    tp = bench_panel(WIRING.format(baud=baud))
    c = 10 / baud
    floor = (8 + REPLY_LEN) * c + 3.5 * c
    with serial.Serial(tp.port("bus.master"), timeout=2) as port:
        for _ in range(5):
            time.sleep(0.01)
            t0 = time.monotonic()
            port.write(VALID)
            assert port.read(REPLY_LEN) == bytes.fromhex("01 02 01 00 a1 88")
            assert time.monotonic() - t0 >= floor


def test_pymodbus_at_19200_on_a_paced_line(bench_panel):
    from pymodbus.client import ModbusSerialClient

    tp = bench_panel(WIRING.format(baud=19200))
    tp.panel.world.signals["io1.di2"] = 1
    client = ModbusSerialClient(tp.port("bus.master"), baudrate=19200, timeout=1, retries=0)
    assert client.connect()
    try:
        for _ in range(3):
            di = client.read_discrete_inputs(0, count=8, device_id=1)
            assert di.bits[:8] == [False, False, True] + [False] * 5
    finally:
        client.close()


def test_a_decoder_without_a_length_table_takes_whole_segments():
    dec = mb.RtuDecoder("none")
    dec.feed(VALID)
    assert list(dec.frames()) == []              # complete by length, but no gap yet
    dec.gap()
    assert [f.encode() for f in dec.frames()] == [VALID]
    dec.feed(VALID + VALID)                      # two frames, no silence between
    dec.gap()
    assert list(dec.frames()) == [] and dec.stats.errors == 1
    dec.feed(VALID[:5])
    assert dec.discard() == 5 and dec.stats.errors == 2 and dec.buffered == 0
    dec.feed(VALID)
    dec.gap()
    assert [f.encode() for f in dec.frames()] == [VALID]
