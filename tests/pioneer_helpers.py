"""In-process harness for the Pioneer emulator: a world, a device, simulated time.

Drives the device with no event loop and no real time: ``step(seconds)`` advances the
simulation; SIPs are produced on the same simulated grid as the bench's SIP timer would.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from bench.simulation import Simulation
from emulators.base import CollectingPort
from emulators.pioneer_sip import PioneerDevice
from emulators.world import World
from wires.arcos import PacketDecoder, encode_command
from wires.arcos_server import Sip, decode_server


@dataclass
class Harness:
    world_config: dict[str, Any] = field(default_factory=dict)
    options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.world = World.from_config(self.world_config)
        self.device = PioneerDevice(self.options, self.world, seed=1)
        self.port = CollectingPort()
        self.device.attach(self.port, None)  # no clock: SIPs come from step()
        self.sim = Simulation(self.world, None, self.world.dt)  # type: ignore[arg-type]
        self.sim.add(self.device)
        self._decoder = PacketDecoder()
        self.sips: list[Sip] = []
        self.packets: list[object] = []  # every server packet, in order
        self._since_sip = 0.0

    @property
    def truth(self):
        return self.world.robots[self.device.options["robot"]]

    def send(self, number: int, arg: int | bytes | None = None) -> None:
        self.device.receive(encode_command(number, arg))

    def open(self, enable: bool = True) -> None:
        for n in (0, 1, 2):
            self.send(n)
        self.send(1, 1)
        if enable:
            self.send(4, 1)

    def step(self, seconds: float, pulse_every: float | None = None) -> Sip | None:
        """Advance simulated time; a SIP every sip_cycle while open; PULSEs if asked."""
        dt = self.world.dt
        cycle = self.device.options["sip_cycle"]
        since_pulse = 0.0
        for _ in range(round(seconds / dt)):
            self.sim.advance(dt)
            self._since_sip += dt
            since_pulse += dt
            if pulse_every is not None and since_pulse >= pulse_every - 1e-9:
                self.send(0)
                since_pulse = 0.0
            if self.device.state == "open" and self._since_sip >= cycle - 1e-9:
                self._since_sip = 0.0
                self.device.send_sip()
        self._decoder.feed(bytes(self.port.out))
        self.port.out.clear()
        for frame in self._decoder.frames():
            packet = decode_server(frame)
            self.packets.append(packet)
            if isinstance(packet, Sip):
                self.sips.append(packet)
        return self.sips[-1] if self.sips else None
