"""``internal`` endpoint: an in-process emulator attached straight to a wire (no pty).

The device sees a :class:`DevicePort`: what it writes enters the wire exactly as bytes read
from a pty would (paced, tapped, faulted); what the wire delivers reaches
``device.receive``.
"""

from __future__ import annotations

from bench.endpoints.base import Endpoint
from core.errors import EndpointError


class DevicePort:
    """The device's side of an internal end."""

    def __init__(self, endpoint: "InternalEndpoint") -> None:
        self._ep = endpoint

    @property
    def name(self) -> str:
        return self._ep.ref

    def write(self, data: bytes) -> None:
        if data:
            self._ep._received(bytes(data))


class InternalEndpoint(Endpoint):
    kind = "internal"

    @property
    def published(self) -> str:
        device = self.ctx.devices.get(self.ref)
        return f"(in-process {type(device).__name__})" if device else "(in-process)"

    async def open(self) -> None:
        device = self.ctx.devices.get(self.ref)
        if device is None:
            raise EndpointError(f"{self.ref}: no emulator is attached to this internal end")
        self._device = device
        device.attach(DevicePort(self), self.ctx.clock)  # type: ignore[attr-defined]

    def write(self, data: bytes) -> None:
        self.stats.bytes_written += len(data)
        self._device.receive(data)  # type: ignore[attr-defined]

    def close(self) -> None:
        device = getattr(self, "_device", None)
        if device is not None:
            device.detach()
