"""The virtual rig: the whole robot side of the PRA in one process, on simulated time.

Pioneer emulator + world + simulation loop, pheromone server and kinematic MCU core, joined
by byte pipes that take the UART's time (10 bits per byte at the wire's baud), all timed by
one :class:`~core.clock.VirtualClock`. The parts are the very objects the bench and the
programs run (:class:`~emulators.pioneer_sip.PioneerDevice`,
:class:`~ground.pheromone_server.PheromoneService`,
:class:`~mcu.kin.core.KinematicCore`); only the ports and the clock differ. A minute of
robot time runs in a few seconds of CPU, and the same inputs give the same trajectory.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from core.clock import VirtualClock
from bench.simulation import Simulation
from emulators.pioneer_sip import PioneerDevice
from emulators.world import World
from ground.pheromone_server import PheromoneService
from mcu.kin.config import KinConfig
from mcu.kin.core import KinematicCore
from mcu.localization import BeaconMap
from wires import radio
from wires.base import BITS_PER_BYTE, FrameError
from wires.dle import DleDecoder
from wires.dtmf import RX_BAUD, STROBE_BAUD
from wires.pn532 import HSU_BAUD



class Pipe:
    """One direction of a serial line: bytes arrive after their wire time, in order."""

    name = "rig"

    def __init__(self, clock: VirtualClock, baud: int, deliver: Callable[[bytes], None],
                 latency: float = 0.0) -> None:
        self.clock, self.baud, self.deliver, self.latency = clock, baud, deliver, latency
        self.connected = True
        self.bytes = 0
        self._free = 0.0  # when the line is idle again

    def write(self, data: bytes) -> None:
        if not data or not self.connected:
            return
        self.bytes += len(data)
        start = max(self.clock.now(), self._free)
        self._free = start + len(data) * BITS_PER_BYTE / self.baud
        self.clock.call_at(self._free + self.latency, self._arrive, bytes(data))

    def _arrive(self, data: bytes) -> None:
        if self.connected:
            self.deliver(data)


@dataclass
class Sample:
    t: float
    x: float
    y: float
    th: float
    state: int
    contact: bool
    est_x: float = math.nan   # the pose the MCU navigates by (odometry or fused), carried
                              # on from its SIP to t by the wheel speeds (core.ahead)
    est_y: float = math.nan
    odo_x: float = math.nan   # odometry alone, on the map
    odo_y: float = math.nan


@dataclass
class Rig:
    """Build with a world, a kinematic configuration and (trail mode) a pheromone service."""

    world: World
    config: KinConfig
    service: PheromoneService | None = None
    robot: str = "robot"
    baud: int = 9600
    radio_baud: int = radio.BAUD
    server_delay: float = 0.005   # s the server takes per query (measured: ~1-5 ms)
    sample_every: float = 0.1
    pioneer_options: dict = field(default_factory=dict)
    seed: int = 1
    beacon_map: BeaconMap | None = None  # with the world's beacons: base station, receiver
    base_options: dict = field(default_factory=dict)
    receiver_options: dict = field(default_factory=dict)
    poll_every: float | None = None  # s between ground Echo frames (strobe triggers)
    rfid: tuple[str, ...] = ()       # floor-tag readers to fit: "left", "right"
    reader_options: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.clock = VirtualClock()
        self.device = PioneerDevice({"robot": self.robot, **self.pioneer_options}, self.world,
                                    seed=self.seed)
        self.samples: list[Sample] = []
        self.heard: list[radio.Message] = []   # everything the robot sent on the radio
        self.malformed = 0                     # frames the ground could not decode
        self.server_up = True
        self._server_rx = DleDecoder()
        self._ground_rx = DleDecoder()
        c = self.clock
        self.readers: dict = {}
        to_reader = {side: self._reader_line(side) for side in self.rfid}
        self.core = KinematicCore(self.config, self._to_pioneer, self._to_radio,
                                  self.beacon_map, {s: p.write for s, p in to_reader.items()},
                                  self.baud)
        for side in self.rfid:
            back = Pipe(c, HSU_BAUD, lambda d, side=side: self.core.rfid_bytes(side, d, c.now()))
            self.readers[side].attach(back, c)
        self.down = Pipe(c, self.baud, lambda d: self.core.pioneer_bytes(d, c.now()))
        self.up = Pipe(c, self.baud, self.device.receive)
        self.radio_down = Pipe(c, self.radio_baud, self._robot_hears)
        self.base = self.board = None
        if self.beacon_map is not None:
            self._add_beacons()
        if self.poll_every:
            c.call_at(self.poll_every, self._poll)
        self.radio_up = Pipe(c, self.radio_baud, self._on_air)
        self.device.attach(self.down, c)  # type: ignore[arg-type]
        self.sim = Simulation(self.world, c, self.world.dt)  # type: ignore[arg-type]
        self.sim.add(self.device)
        self.sim.start()
        c.call_at(0.0, self._tick)
        c.call_at(0.0, self._sample)

    def _reader_line(self, side: str) -> Pipe:
        """A PN532 at the ``side`` offset of the kinematic configuration, and the MCU's line
        to it (115200 baud)."""
        from emulators.rfid_reader import Pn532Device
        offset = self.config.rfid_left if side == "left" else self.config.rfid_right
        device = Pn532Device({"robot": self.robot, "offset": list(offset), "save": False,
                              **self.reader_options}, self.world, self.seed)
        self.readers[side] = device
        return Pipe(self.clock, HSU_BAUD, device.receive)

    def _add_beacons(self) -> None:
        """Base station, strobe bus, beacons and receiver board (emulators.dtmf_beacons),
        the base station and the board listening to what the robot's radio receives."""
        from emulators.dtmf_beacons import BaseStation, BeaconBus, ReceiverBoard
        c = self.clock
        rid = self.config.rid
        self.base = BaseStation({"rid": rid, **self.base_options}, self.world, self.seed)
        self.bus = BeaconBus({}, self.world, self.seed)
        self.board = ReceiverBoard({"robot": self.robot, "rid": rid, **self.receiver_options},
                                   self.world, self.seed)
        strobe_down = Pipe(c, STROBE_BAUD, self.bus.receive)
        strobe_up = Pipe(c, STROBE_BAUD, lambda d: self.base.receive_side("strobe", d))
        self.base.attach(Pipe(c, self.radio_baud, lambda d: None), c)  # listens only
        self.base.attach_side("strobe", strobe_down, c)
        self.bus.attach(strobe_up, c)
        self.board.attach(Pipe(c, RX_BAUD, lambda d: self.core.beacon_bytes(d, c.now())), c)

    def _robot_hears(self, data: bytes) -> None:
        self.core.radio_bytes(data, self.clock.now())
        if self.base is not None:
            self.base.receive(data)
            self.board.receive_side("radio", data)

    def _poll(self) -> None:
        self.send_ground(radio.Echo(self.config.rid, b""))
        self.clock.call_later(self.poll_every, self._poll)

    # --- wiring ---
    def _to_pioneer(self, data: bytes) -> None:
        self.up.write(data)

    def _to_radio(self, data: bytes) -> None:
        self.radio_up.write(data)

    def _on_air(self, data: bytes) -> None:
        """The robot's radio bytes reach the server and the ground station."""
        self._ground_rx.feed(data)
        for frame in self._ground_rx.frames():
            try:
                self.heard.append(radio.decode_message(frame.payload))
            except FrameError:  # a known opcode with a bad payload: counted, not heard
                self.malformed += 1
        if self.service is None:
            return
        self._server_rx.feed(data)
        for frame in self._server_rx.frames():
            reply = self.service.handle(frame.payload)
            if reply is not None and self.server_up:
                self.clock.call_later(self.server_delay, self.radio_down.write, reply)

    def send_ground(self, message: radio.Message) -> None:
        """A ground-station frame on the radio (e.g. a DefineTarget)."""
        self.radio_down.write(radio.frame(message))

    def _tick(self) -> None:
        self.core.poll(self.clock.now())
        self.clock.call_later(self.config.tick, self._tick)

    def _sample(self) -> None:
        s, now = self.truth, self.clock.now()
        est = self.core.ahead(self.core.pose, now)
        odo = self.core.ahead(self.core.odometry_pose, now)
        self.samples.append(Sample(now, s.pose.x, s.pose.y, s.pose.th, self.core.nav.state,
                                   bool(s.contact), *est, *odo))
        self.clock.call_later(self.sample_every, self._sample)

    @property
    def truth(self):
        return self.world.robots[self.robot]

    def run_until(self, t: float) -> None:
        self.clock.run_until(t)

    def run_while(self, busy: Callable[[], bool], timeout: float, step: float = 0.1) -> bool:
        """Advance until ``busy()`` is false (True) or ``timeout`` s of robot time (False)."""
        end = self.clock.now() + timeout
        while self.clock.now() < end:
            if not busy():
                return True
            self.clock.run_until(min(end, self.clock.now() + step))
        return not busy()

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t, xy, th) of the recorded true trajectory."""
        t = np.array([s.t for s in self.samples])
        xy = np.array([(s.x, s.y) for s in self.samples]).reshape(-1, 2)
        th = np.array([s.th for s in self.samples])
        return t, xy, th

    def contacts(self) -> int:
        """Contact episodes: samples where the body touches something after not touching."""
        flags = [s.contact for s in self.samples]
        return sum(1 for a, b in zip([False, *flags], flags) if b and not a)
