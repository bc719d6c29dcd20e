"""``internal`` endpoint: an in-process emulator attached straight to a wire (no pty).

The device sees a :class:`DevicePort`: what it writes enters the wire exactly as bytes read
from a pty would (paced, tapped, faulted); the port's ``line`` is the wire's line settings
(``Device.attach`` keeps them as ``device.line``). What the wire delivers reaches
``device.receive(data)``, or, for a device that defines the optional hook
``receive_run(data, start, end)``, that hook with the line times of each run of
back-to-back bytes (:meth:`bench.lane.Lane.take_runs`), so that it can time the line's
silences from when the bytes really were complete rather than from when it was woken; and
before it decides that the line went quiet it can ask its port when the next byte on its
way completes (:meth:`DevicePort.next_due`), as the relay may hold a few bytes back to save
wake-ups (bench.scheduler, coalescing).
"""

from __future__ import annotations

from bench.config import EndSpec, WireSpec
from bench.endpoints.base import Endpoint, EndpointContext
from bench.lane import Lane
from core.errors import EndpointError
from core.line import LineSettings


class DevicePort:
    """The device's side of an internal end."""

    def __init__(self, endpoint: "InternalEndpoint") -> None:
        self._ep = endpoint

    @property
    def name(self) -> str:
        return self._ep.ref

    @property
    def line(self) -> LineSettings:
        """The wire's line settings (baud, frame shape): what the device's UART would use."""
        return self._ep.wire.line_settings

    def next_due(self) -> float | None:
        """When the first byte on its way to the device (read by the bench, not yet
        delivered) is complete on the line; None when nothing is on its way."""
        dues = [due for lane in self._ep.lanes_in if (due := lane.next_due()) is not None]
        return min(dues) if dues else None

    def write(self, data: bytes) -> None:
        if data:
            self._ep._received(bytes(data))


class InternalEndpoint(Endpoint):
    kind = "internal"
    #: Whether the wire hands this end runs with their line times (:meth:`write_run`):
    #: set when a device with a ``receive_run`` hook is attached.
    line_times = False
    needs_real_time = False

    def __init__(self, spec: EndSpec, wire: WireSpec, ctx: EndpointContext) -> None:
        super().__init__(spec, wire, ctx)
        self.lanes_in: list[Lane] = []  # the wire's lanes that deliver here (bench.wire)

    @property
    def published(self) -> str:
        device = self.ctx.devices.get(self.ref)
        return f"(in-process {type(device).__name__})" if device else "(in-process)"

    async def open(self) -> None:
        device = self.ctx.devices.get(self.ref)
        if device is None:
            raise EndpointError(f"{self.ref}: no emulator is attached to this internal end")
        self._device = device
        self._receive_run = getattr(device, "receive_run", None)
        self.line_times = callable(self._receive_run)
        device.attach(DevicePort(self), self.ctx.clock)  # type: ignore[attr-defined]

    def write(self, data: bytes) -> None:
        self.stats.bytes_written += len(data)
        self._device.receive(data)  # type: ignore[attr-defined]

    def write_run(self, data: bytes, start: float, end: float) -> None:
        """Bytes that were back to back on the line from ``start`` to ``end`` (line times on
        the bench's clock): to the device's ``receive_run`` hook."""
        self.stats.bytes_written += len(data)
        self._receive_run(data, start, end)

    def close(self) -> None:
        device = getattr(self, "_device", None)
        if device is not None:
            device.detach()
