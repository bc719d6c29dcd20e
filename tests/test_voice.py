"""The voice-command gateway: the voice PC, the converter, and the pair on a bench wire."""

import subprocess
import sys
import time

import pytest

from emulators.base import CollectingPort
from emulators.registry import device_class
from emulators.voice import VoiceConverter, VoicePc
from emulators.world import World
from tests.conftest import ROOT, poll

pytestmark = pytest.mark.timeout(60)


class FakeClock:
    def __init__(self):
        self.t, self.timers = 0.0, []

    def now(self):
        return self.t

    def call_later(self, delay, callback, *args):
        timer = Timer(self.t + delay, callback, args)
        self.timers.append(timer)
        return timer

    def advance(self, dt):
        self.t += dt
        for timer in [t for t in self.timers if t.when <= self.t and not t.cancelled]:
            self.timers.remove(timer)
            timer.callback(*timer.args)


class Timer:
    def __init__(self, when, callback, args):
        self.when, self.callback, self.args, self.cancelled = when, callback, args, False

    def cancel(self):
        self.cancelled = True


def converter(**options):
    world, clock = World(), FakeClock()
    conv = VoiceConverter(options, world)
    conv.attach(CollectingPort(), clock)
    return conv, world.signals, clock


def test_known_command_pulses_its_signal():
    conv, signals, clock = converter(pulse=0.5)
    assert signals["voice.STOP"] == 0 and signals["voice.GO"] == 0
    conv.receive(b"STOP\r\n")
    assert signals["voice.STOP"] == 1
    clock.advance(0.49)
    assert signals["voice.STOP"] == 1
    clock.advance(0.02)
    assert signals["voice.STOP"] == 0
    assert conv.stats == {"lines": 1, "commands": 1, "unknown": 0, "overlong": 0}


def test_partial_lines_wait_for_their_end_and_any_terminator_works():
    conv, signals, _ = converter()
    conv.receive(b"ST")
    conv.receive(b"OP")
    assert signals["voice.STOP"] == 0
    conv.receive(b"\n  GO \rLEFT\r\n\r\n")
    assert (signals["voice.STOP"], signals["voice.GO"], signals["voice.LEFT"]) == (1, 1, 1)
    assert conv.stats["lines"] == 3 and conv.stats["commands"] == 3


def test_repeated_command_restarts_the_pulse():
    conv, signals, clock = converter(pulse=0.5)
    conv.receive(b"GO\r\n")
    clock.advance(0.4)
    conv.receive(b"GO\r\n")
    clock.advance(0.4)
    assert signals["voice.GO"] == 1
    clock.advance(0.11)
    assert signals["voice.GO"] == 0


def test_unknown_and_overlong_lines_are_counted_and_ignored():
    conv, signals, _ = converter(max_line=8)
    conv.receive(b"HELLO\r\n\xff\xfe\r\n")
    conv.receive(b"A" * 20 + b"STOP\r\nGO\r\n")
    assert conv.stats == {"lines": 3, "commands": 1, "unknown": 2, "overlong": 1}
    assert signals["voice.GO"] == 1 and signals["voice.STOP"] == 0
    assert "voice.HELLO" not in signals and conv.last_unknown == "\ufffd\ufffd"


def test_voice_pc_writes_command_lines():
    pc = VoicePc({"commands": ["STOP"], "terminator": "\n"})
    port = CollectingPort()
    pc.say("STOP")  # not attached yet
    pc.attach(port, FakeClock())
    pc.say("STOP")
    assert port.out == b"STOP\n"
    assert pc.stats["said"] == 1 and pc.stats["not_attached"] == 1
    with pytest.raises(ValueError, match="not one of its commands"):
        pc.say("GO")


@pytest.mark.parametrize("kind, options, message", [
    ("voice", {"terminator": ";"}, "voice: option terminator: expected one of"),
    ("voice", {"commands": "STOP"}, "voice: option commands: expected a list of strings"),
    ("voice_converter", {"commands": []},
     "voice_converter: option commands: expected a non-empty list"),
    ("voice_converter", {"pulse": 0}, "voice_converter: option pulse: expected seconds"),
    ("voice_converter", {"max_line": 0}, "option max_line: expected an integer"),
    ("voice_converter", {"commands": ["ST OP "]}, "'ST OP ' is not a command"),
    ("voice_converter", {"colour": 1}, "unknown option"),
])
def test_bad_options(kind, options, message):
    with pytest.raises(ValueError, match=message):
        device_class(kind)(options, World())


WIRING = """
wires:
  voice:
    baud: 9600
    ends:
      pc: {kind: internal}
      converter: {kind: internal}
emulators:
  pc:
    kind: voice
    port: voice.pc
  gateway:
    kind: voice_converter
    port: voice.converter
    options: {commands: [STOP, GO], pulse: 0.3}
scenario:
  - {at: 0.2, say: STOP}
  - {at: 0.3, say: HELLO}
"""


def test_say_on_the_bench_pulses_the_converter_input(bench_panel):
    tp = bench_panel(WIRING)
    panel = tp.panel
    conv = panel.devices["voice.converter"]

    def stop():
        return tp.call(lambda: panel.world.signals.get("voice.STOP"))

    assert stop() == 0
    assert poll(stop, lambda v: v == 1) == 1
    t_on = tp.call(panel.clock.now)
    assert poll(stop, lambda v: v == 0) == 0
    assert tp.call(panel.clock.now) - t_on >= 0.2  # pulse of 0.3 s, polled from the start
    stats = poll(lambda: tp.call(lambda: dict(conv.stats)), lambda s: s["unknown"] == 1)
    assert stats == {"lines": 2, "commands": 1, "unknown": 1, "overlong": 0}
    assert tp.call(lambda: panel.world.signals["voice.GO"]) == 0
    assert tp.call(panel.device_status)["voice.pc"]["said"] == 2


def test_converter_runs_standalone():
    done = subprocess.run([sys.executable, "-m", "emulators.voice_converter", "--help"],
                          capture_output=True, text=True, timeout=30, cwd=ROOT, check=False)
    assert done.returncode == 0
    assert "python -m emulators.voice_converter" in done.stdout



STOP_TO_MODBUS = """
wires:
  voice:
    baud: 9600
    ends:
      pc: {kind: internal}
      converter: {kind: internal}
  bus:
    baud: 9600
    ends:
      io: {kind: internal}
      plc: {kind: pty}
emulators:
  pc: {kind: voice, port: voice.pc}
  gateway:
    kind: voice_converter
    port: voice.converter
    options: {commands: [STOP, GO], pulse: 0.5}
  io:
    kind: modbus_io
    port: bus.io
    options: {modules: {1: {model: dio16, di: {5: voice.STOP}}}}
scenario:
  - {at: 0.8, say: STOP}
"""


def test_a_spoken_stop_is_a_pulse_on_the_decision_mcus_modbus_input(bench_panel):
    from pymodbus.client import ModbusSerialClient

    tp = bench_panel(STOP_TO_MODBUS)
    client = ModbusSerialClient(tp.port("bus.plc"), baudrate=9600, timeout=0.5, retries=0)
    assert client.connect()
    try:
        seen = []
        deadline = time.monotonic() + 4.0
        while time.monotonic() < deadline:  # poll like the decision MCU does
            reply = client.read_discrete_inputs(0, count=16, device_id=1)
            seen.append(bool(reply.bits[5]))
        # low, then high for the pulse, then low again
        assert seen[0] is False and True in seen and seen[-1] is False
        first = seen.index(True)
        assert all(seen[first:first + 2]) and False in seen[first:]
    finally:
        client.close()
