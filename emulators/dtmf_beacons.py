"""Ultrasonic DTMF beacons (thesis 3.5.1, Fig 3.11-3.16): base station, beacons, receiver.

Three emulators over the shared world (``beacons:`` in the world, :mod:`emulators.beacon_world`):

``dtmf_base`` — the base station MCU. Its radio modem only listens (an ``internal`` end on
    the radio medium that never transmits); its RS-485 side is a second line, ``lines:
    {strobe: wire.end}`` (an ``internal`` end of the strobe wire). Each time a frame
    addressed to the robot ends, it fires every beacon in ``order``: the FIRE frame of beacon k is
    written so that its last byte ends ``guard + k·spacing`` s after the radio frame's end.
    A frame that ends while a cycle is still running starts none (counted in ``skipped``).
    ``fault`` (testing only): ``any_frame`` starts a cycle on every radio frame, whoever
    it is for; ``overlap`` starts one even while a cycle is running; ``reanchor`` moves
    the FIREs still to come onto the schedule of a frame that ends during the cycle (a
    firmware that reloads its cycle timer on every frame).
``dtmf_beacons`` — the beacon MCUs on the strobe bus (one device answers for every beacon
    of the world, by address). FIRE: the beacon emits its burst ``latency`` s after the
    frame's last byte; PING and SET are answered after ``reply_delay``. Malformed frames
    are counted (``crc``/``invalid``) and dropped, never answered. ``fault`` (testing
    only, off by default) breaks the firmware on purpose: ``no_crc_check`` acts on frames
    whatever their CRC byte, ``fire_ack`` answers FIRE, which has no reply.
``dtmf_receiver`` — the robot's receiver board (Fig 3.15): two microphones ``mic_spacing``
    apart, an MT8870 on microphone A, the ITD timer, and a µs timer synchronised to the
    end of each radio frame addressed to the robot (its second line, ``lines: {radio:
    wire.end}``, listens to the radio like the base station). For each burst it hears it sends one
    :class:`~wires.dtmf.Detection` frame to the kinematic MCU when StD rises.

Sound: :mod:`emulators.acoustics` (time of flight at the true air temperature, spreading,
absorption, beam patterns, walls); detection and timing: :mod:`emulators.mt8870`; optional
waveform mode (``waveform: true``): each burst is also synthesized at its SNR and decoded
by the Goertzel model of :mod:`emulators.dtmf_waveform`, and only a burst it identifies is
reported. Reference: ``docs/beacons.md``.

Standalone: ``python -m emulators.dtmf_beacons --radio PORT --strobe PORT --receiver PORT
[--world FILE]`` runs all three on real ports (or URLs), the beacons on the strobe wire
between the base station and ``--strobe``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from core.clock import Timer
from emulators import acoustics, mt8870
from emulators.base import Device, Port, fault_switches
from wires import dtmf, radio
from wires.base import FrameError, NeedData
from wires.dle import DleDecoder


def _robot_bound(payload: bytes, rid: int) -> bool:
    """A radio frame the robot ``rid`` receives: a message to it (not one it sent)."""
    try:
        msg = radio.decode_message(payload)
    except FrameError:
        return False
    return radio.classify(msg) == "to_robot" and radio.addressed_to(msg, rid)


class RadioListener:
    """The DLE decoder of a radio modem that only listens: calls ``on_frame(now)`` at the
    end of every frame addressed to robot ``rid``."""

    def __init__(self, rid: int, any_frame: bool = False) -> None:
        self.rid = rid
        self.any_frame = any_frame   # the any_frame fault: every frame counts
        self.decoder = DleDecoder()

    def frames_for_robot(self, data: bytes) -> int:
        self.decoder.feed(data)
        return sum(1 for f in self.decoder.frames()
                   if self.any_frame or _robot_bound(f.payload, self.rid))


# --- the base station ---------------------------------------------------------------------

#: The base station's fault switches (option ``fault``: a name or a list of names).
BASE_FAULTS = ("any_frame", "overlap", "reanchor")


class BaseStation(Device):
    defaults = {"rid": 1, "guard": 0.005, "spacing": 0.150, "burst_ms": 100, "order": None,
                "fault": None}
    LINES = REQUIRED_LINES = ("strobe",)

    def __init__(self, options=None, world=None, seed: int = 0) -> None:
        super().__init__(options, world, seed)
        o = self.options
        self.faults = fault_switches(o["fault"], BASE_FAULTS, "dtmf_base")
        if not 0 <= int(o["rid"]) <= 255:
            raise ValueError(f"dtmf_base: rid {o['rid']!r} outside 0..255")
        fire_time = dtmf.FIRE_FRAME_SECONDS
        if not float(o["guard"]) >= fire_time:
            raise ValueError(f"dtmf_base: guard must be >= {fire_time:.4f} s (one FIRE "
                             f"frame at {dtmf.STROBE_BAUD} baud)")
        if not float(o["spacing"]) > 0 or not 1 <= int(o["burst_ms"]) <= 255:
            raise ValueError("dtmf_base: spacing must be > 0 and burst_ms 1..255")
        self.fire_time = fire_time
        self.listener = RadioListener(int(o["rid"]), "any_frame" in self.faults)
        self.strobe: Port | None = None
        self.stats = {"frames": 0, "cycles": 0, "skipped": 0, "fires": 0, "replies": 0}
        self._busy_until = -math.inf
        self._timers: list[tuple[float, int, Any, Timer]] = []  # (when, k, beacon, timer)
        self._seq = 0
        self._reply_decoder = dtmf.StrobeDecoder()

    def order(self) -> list[Any]:
        beacons = self.world.beacons
        names = self.options["order"] or list(beacons)
        unknown = [n for n in names if n not in beacons]
        if unknown:
            raise ValueError(f"dtmf_base: order names unknown beacons {unknown}")
        return [beacons[n] for n in names]

    def attach_side(self, role: str, port: Port, clock) -> None:
        self.strobe = port

    def receive_side(self, role: str, data: bytes) -> None:
        self._reply_decoder.feed(data)
        self.stats["replies"] += sum(1 for _ in self._reply_decoder.frames())

    def receive(self, data: bytes) -> None:
        """Radio bytes, as the modem delivers them: a frame for the robot starts a cycle."""
        for _ in range(self.listener.frames_for_robot(data)):
            self.stats["frames"] += 1
            self._cycle()

    def _cycle(self) -> None:
        if self.clock is None:
            return
        now = self.clock.now()
        self._timers = [entry for entry in self._timers if entry[0] > now]  # the fired go
        if now < self._busy_until and "overlap" not in self.faults:
            self.stats["skipped"] += 1
            if "reanchor" in self.faults:
                pending, self._timers = self._timers, []
                for _, k, beacon, timer in pending:
                    timer.cancel()
                    self._schedule(now, k, beacon)
                self._busy_until = now + self._length()
            return
        order = self.order()
        self.stats["cycles"] += 1
        self._busy_until = now + self._length()
        for k, beacon in enumerate(order):
            self._schedule(now, k, beacon)

    def _length(self) -> float:
        """A cycle's length: the guard and one spacing per beacon fired."""
        return float(self.options["guard"]) + len(self.order()) * float(self.options["spacing"])

    def _schedule(self, start: float, k: int, beacon: Any) -> None:
        """FIRE k of a cycle started at ``start``: its last byte ``guard + k·spacing``
        after it."""
        o = self.options
        at = start + float(o["guard"]) + k * float(o["spacing"]) - self.fire_time
        self._timers.append((at, k, beacon, self.clock.call_at(at, self._fire, beacon)))

    def _fire(self, beacon: Any) -> None:
        if self.strobe is None:
            return
        self._seq = (self._seq + 1) & 0xFF
        self.strobe.write(dtmf.encode(dtmf.fire(beacon.address,
                                                int(self.options["burst_ms"]), self._seq)))
        self.stats["fires"] += 1

    def detach(self) -> None:
        for *_, timer in self._timers:
            timer.cancel()
        self._timers = []
        super().detach()


# --- the beacons ----------------------------------------------------------------------------

class _NoCrcCheckDecoder(dtmf.StrobeDecoder):
    """The strobe decoder of a firmware that never looks at the CRC byte (the
    ``no_crc_check`` fault): each complete frame's CRC byte is taken as right."""

    @staticmethod
    def _frame(buf: bytearray) -> dtmf.StrobeFrame | NeedData:
        if len(buf) >= 4 and buf[3] <= dtmf.MAX_LEN:
            size = dtmf.STROBE_OVERHEAD + buf[3]
            if len(buf) >= size:
                buf[size - 1] = dtmf.crc8(bytes(buf[1:size - 1]))
        return dtmf.StrobeDecoder._frame(buf)


#: The beacon bus's fault switches (option ``fault``: a name or a list of names).
BEACON_FAULTS = ("no_crc_check", "fire_ack")


class BeaconBus(Device):
    defaults = {"latency": 50e-6, "reply_delay": 0.002, "firmware": 1, "fault": None}

    def __init__(self, options=None, world=None, seed: int = 0) -> None:
        super().__init__(options, world, seed)
        self.faults = fault_switches(self.options["fault"], BEACON_FAULTS, "dtmf_beacons")
        self.decoder = (_NoCrcCheckDecoder() if "no_crc_check" in self.faults
                        else dtmf.StrobeDecoder())
        self.stats = {"frames": 0, "fires": 0, "pings": 0, "sets": 0, "invalid": 0,
                      "not_mine": 0}

    def _by_address(self, address: int) -> Any:
        return next((b for b in self.world.beacons.values() if b.address == address), None)

    def receive(self, data: bytes) -> None:
        self.decoder.feed(data)
        for frame in self.decoder.frames():
            if not isinstance(frame, dtmf.StrobeRequest):
                continue  # another station's reply on the bus
            self.stats["frames"] += 1
            try:
                dtmf.validate(frame)
            except FrameError:
                self.stats["invalid"] += 1
                continue
            beacon = self._by_address(frame.addr)
            if beacon is None:
                self.stats["not_mine"] += 1
                continue
            self._handle(beacon, frame)

    def _handle(self, beacon: Any, frame: dtmf.StrobeRequest) -> None:
        o = self.options
        if frame.cmd == dtmf.FIRE:
            self.stats["fires"] += 1
            if self.clock is not None:
                self.clock.call_later(float(o["latency"]), self._emit, beacon,
                                      frame.payload[0] / 1000.0)
            if "fire_ack" in self.faults:
                self._reply(dtmf.StrobeReply(frame.addr, dtmf.FIRE | dtmf.REPLY_BIT))
            return
        if frame.cmd == dtmf.SET:
            self.stats["sets"] += 1
            key, level = chr(frame.payload[0]), frame.payload[1]
            beacon = acoustics.BeaconSpec(**{**beacon.__dict__, "key": key,
                                             "level_db": float(level)}) \
                if key in dtmf.TONES else beacon
            self.world.beacons[beacon.name] = beacon
            reply = dtmf.StrobeReply(frame.addr, dtmf.SET | dtmf.REPLY_BIT, b"")
        else:
            self.stats["pings"] += 1
            reply = dtmf.StrobeReply(frame.addr, dtmf.PING | dtmf.REPLY_BIT,
                                     bytes([ord(beacon.key), min(255, round(beacon.level_db)),
                                            int(o["firmware"])]))
        self._reply(reply)

    def _reply(self, reply: dtmf.StrobeReply) -> None:
        """Send ``reply`` after ``reply_delay`` (not strict: a fault may send a reply the
        protocol does not have)."""
        if self.clock is not None and self.port is not None:
            self.clock.call_later(float(self.options["reply_delay"]), self.port.write,
                                  dtmf.encode(reply, strict=False))

    def _emit(self, beacon: Any, duration: float) -> None:
        t = self.clock.now()  # type: ignore[union-attr]
        for receiver in list(self.world.ultrasound):
            receiver.hear(beacon, t, duration)


# --- the receiver board ---------------------------------------------------------------------

def measure(beacon: Any, pose: Any, t_emit: float, duration: float, segments: np.ndarray,
            settings: acoustics.AcousticSettings, timing: mt8870.Mt8870Timing,
            rng: np.random.Generator, itd_resolution: float = 1e-6
            ) -> tuple[Any, int | None] | None:
    """What the board makes of one burst: None when neither microphone hears it, else the
    MT8870's StD event on microphone A (B when A is deaf; None when StD never rises) and
    the ITD timer's count in µs (None unless both microphones hear it)."""
    a, b = acoustics.burst_arrivals(beacon, (pose.x, pose.y, pose.th), segments, settings,
                                    rng)
    if a is None and b is None:
        return None
    first = a if a is not None else b
    assert first is not None
    burst = mt8870.ToneBurst(beacon.key, t_emit + first.delay_s, duration, first.snr_db,
                             dropouts=mt8870.noise_dropouts(duration, first.snr_db, rng))
    event = mt8870.detect(burst, timing, settings.min_snr_db, rng)
    if event is not None:
        event = Heard(event.key, event.code, event.t_std, event.t_low, first.snr_db)
    itd = None
    if a is not None and b is not None:
        # each arrival already carries its SNR-dependent jitter (acoustics)
        itd = mt8870.itd_measurement(acoustics.itd(a, b), itd_resolution, rng=rng)
    return event, itd


@dataclass(frozen=True)
class Heard:
    """An StD event with the SNR it was heard at."""

    key: str
    code: int
    t_std: float
    t_low: float
    snr_db: float


class ReceiverBoard(Device):
    defaults = {"robot": "robot", "rid": 1, "timestamp": "board",
                "mic_spacing": 200.0, "temperature": 20.0, "noise_db": 40.0,
                "occlusion": "drop", "min_snr_db": 10.0, "itd_resolution": 1e-6,
                "waveform": False, "sync_timeout": 2.0}

    def __init__(self, options=None, world=None, seed: int = 0) -> None:
        super().__init__(options, world, seed)
        o = self.options
        if o["timestamp"] not in ("board", "mcu"):
            raise ValueError(f"dtmf_receiver: timestamp must be board or mcu, got "
                             f"{o['timestamp']!r}")
        if o["occlusion"] not in ("drop", "echo"):
            raise ValueError(f"dtmf_receiver: occlusion must be drop or echo, got "
                             f"{o['occlusion']!r}")
        self.settings = acoustics.AcousticSettings(
            temp_c=float(o["temperature"]), noise_db=float(o["noise_db"]),
            mic_spacing_mm=float(o["mic_spacing"]), occlusion=o["occlusion"],
            min_snr_db=float(o["min_snr_db"]))
        self.timing = mt8870.Mt8870Timing()
        self.rng = np.random.default_rng(seed)
        self.listener = RadioListener(int(o["rid"]))
        self.sync_at: float | None = None
        self.seq = 0
        self.stats = {"heard": 0, "detections": 0, "rejected": 0, "unheard": 0, "syncs": 0,
                      "from_mcu": 0}
        if world is not None:
            world.ultrasound.append(self)

    LINES = ("radio",)

    def check_lines(self, roles) -> None:
        super().check_lines(roles)
        if self.options["timestamp"] == "board" and "radio" not in roles:
            raise ValueError("dtmf_receiver: timestamp 'board' needs lines: {radio: wire.end} "
                             "(an internal end on the radio, where the board hears its sync)")

    def attach_side(self, role: str, port: Port, clock) -> None:
        pass  # the board only listens to the radio

    def receive_side(self, role: str, data: bytes) -> None:
        if self.clock is not None and self.listener.frames_for_robot(data):
            self.sync_at = self.clock.now()
            self.stats["syncs"] += 1

    def receive(self, data: bytes) -> None:
        self.stats["from_mcu"] += len(data)  # the board takes no commands

    def hear(self, beacon: Any, t_emit: float, duration: float) -> None:
        """A beacon's burst left the transducer at ``t_emit``: schedule what the board does."""
        if self.clock is None or self.port is None:
            return
        state = self.world.robots.get(self.options["robot"])
        if state is None:
            return
        self.stats["heard"] += 1
        m = measure(beacon, state.pose, t_emit, duration, self.world.room.segments(),
                    self.settings, self.timing, self.rng, float(self.options["itd_resolution"]))
        if m is None:
            self.stats["unheard"] += 1
            return
        event, itd_us = m
        if event is not None and self.options["waveform"]:
            event = self._waveform_check(beacon.key, duration, event)
        if event is None:
            self.stats["rejected"] += 1  # StD never rose: nothing is reported
            return
        self.clock.call_at(event.t_std, self._report, event, itd_us)

    def _waveform_check(self, key: str, duration: float, event: Any) -> Any:
        from emulators import dtmf_waveform
        signal = dtmf_waveform.synthesize(key, duration, snr_db=event.snr_db, rng=self.rng)
        found = dtmf_waveform.Mt8870Model().decode(signal)
        return event if [d.key for d in found] == [key] else None

    def _report(self, event: Any, itd_us: int | None) -> None:
        if self.port is None or self.clock is None:
            return
        flags = 0
        dt_us = 0
        # the timer latched at StD itself (event.t_std), not when this callback ran: a
        # host's timer may fire late, the board's capture register does not
        since = event.t_std - self.sync_at if self.sync_at is not None else math.inf
        if (self.options["timestamp"] == "board"
                and 0 <= since <= float(self.options["sync_timeout"])):
            flags |= dtmf.DT_VALID
            dt_us = min(0xFFFFFFFF, round(since * 1e6))
        if itd_us is not None:
            flags |= dtmf.ITD_VALID
        self.seq = (self.seq + 1) & 0xFF
        itd = max(-0x8000, min(0x7FFF, itd_us or 0))
        self.port.write(dtmf.encode(dtmf.Detection(flags, event.code, self.seq, itd, dt_us)))
        self.stats["detections"] += 1

    def detach(self) -> None:
        if self.world is not None and self in self.world.ultrasound:
            self.world.ultrasound.remove(self)
        super().detach()


if __name__ == "__main__":  # the entry point: the bench's runner for the three devices
    from bench.dtmf_standalone import main

    main()
