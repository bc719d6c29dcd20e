"""The device contract every emulator follows (the device/interface split of Lewis).

A device holds behaviour and talks bytes through a :class:`Port` it is given; it never
opens a port itself. The bench attaches it to an ``internal`` wire end, and the standalone
runner (:mod:`bench.standalone`) attaches the very same object to a real port, so the
conformance path and the bench path are one code path.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterable
from typing import Any, Mapping, Protocol

from core.clock import LoopClock
from core.line import LineSettings


class Port(Protocol):
    """Where a device writes its replies. A port may also carry ``line``, the
    :class:`LineSettings` of the wire it is on (the bench's ports do); ``Device.attach``
    keeps it as ``device.line``."""

    name: str

    def write(self, data: bytes) -> None: ...


class CollectingPort:
    """A port that keeps what a device writes: all of it in ``out``, each write in
    ``writes``. For running a device's logic outside a bench (a conformance suite that
    answers through an emulator's own code, the tests); ``line`` is the line it stands
    for (default 9600 8N1)."""

    def __init__(self, name: str = "collect", line: LineSettings | None = None) -> None:
        self.name = name
        self.line = line if line is not None else LineSettings()
        self.out = bytearray()
        self.writes: list[bytes] = []

    def write(self, data: bytes) -> None:
        self.writes.append(bytes(data))
        self.out += data


class Device(ABC):
    """An emulated device. ``options`` come from the ``emulators:`` entry of the wiring;
    ``world`` is the bench's shared world model; ``seed`` seeds the device's randomness.
    A device with a ``tick(dt)`` method is stepped by the bench's simulation loop.

    ``line`` is the line the device is attached to (baud, frame shape; 9600 8N1 until
    then), for a device whose timing follows the line (MODBUS RTU's t3.5). A device that
    frames on the line's silences defines the optional hook
    ``receive_run(data, start, end)``: the bench then delivers each run of back-to-back
    bytes with the line times its first byte began and its last byte was complete, instead
    of calling ``receive`` (docs/devices.md, docs/bench.md "Pacing")."""

    #: Option names and defaults this device accepts; unknown options are an error.
    defaults: Mapping[str, Any] = {}

    def __init__(self, options: Mapping[str, Any] | None = None, world: Any = None,
                 seed: int = 0) -> None:
        options = dict(options or {})
        unknown = sorted(set(options) - set(self.defaults))
        if unknown:
            raise ValueError(f"{type(self).__name__}: unknown option(s) {', '.join(unknown)}"
                             f" (expected: {', '.join(sorted(self.defaults)) or 'none'})")
        self.options = {**self.defaults, **options}
        self.world = world
        self.seed = seed  # for the device's own random streams (sensor noise)
        self.port: Port | None = None
        self.clock: LoopClock | None = None
        self.line = LineSettings()

    def attach(self, port: Port, clock: LoopClock) -> None:
        """Called once the bench has a line for the device; start timers here. The port's
        ``line`` (the wire's settings) becomes ``self.line``; a port without one (a bare
        test port) leaves the default 9600 8N1."""
        self.port = port
        self.clock = clock
        line = getattr(port, "line", None)
        self.line = line if isinstance(line, LineSettings) else LineSettings()

    def detach(self) -> None:
        """The bench is shutting down: stop timers."""
        self.port = None

    def peer_disconnected(self) -> None:  # noqa: B027 - optional hook, most devices ignore it
        """The program at the other end of the line went away: a TCP client closed its
        connection (``tcp-listen`` ends call this; a serial line cannot tell, so nothing
        else does). A device with a session (the Pioneer's) ends it here. Default: nothing."""

    @abstractmethod
    def receive(self, data: bytes) -> None:
        """Bytes that arrived on the device's line."""

    # --- devices with more than one line (a base station on a radio and an RS-485 bus) ---
    #: Roles of the further lines the device can have (a wiring's ``lines: {role: wire.end}``)
    LINES: tuple[str, ...] = ()
    #: The roles it cannot work without
    REQUIRED_LINES: tuple[str, ...] = ()

    def check_lines(self, roles: Any) -> None:
        """ValueError unless ``roles`` (of the wiring's ``lines:``) suit this device."""
        unknown = sorted(set(roles) - set(self.LINES))
        if unknown:
            raise ValueError(f"{type(self).__name__}: unknown line(s) {', '.join(unknown)} "
                             f"(expected: {', '.join(self.LINES) or 'none'})")
        missing = [r for r in self.REQUIRED_LINES if r not in roles]
        if missing:
            raise ValueError(f"{type(self).__name__}: needs lines: {{{missing[0]}: wire.end}}")

    def side(self, role: str) -> DeviceSide:
        return DeviceSide(self, role)

    def attach_side(self, role: str, port: Port, clock: LoopClock) -> None:
        raise NotImplementedError(f"{type(self).__name__} has no {role!r} line")

    def receive_side(self, role: str, data: bytes) -> None:
        raise NotImplementedError(f"{type(self).__name__} has no {role!r} line")

    def detach_side(self, role: str) -> None:
        """The bench is shutting down the ``role`` line."""


class DeviceSide:
    """A device's further line, as the bench sees it: an object with the device contract
    (``attach``/``receive``/``detach``) that hands everything to its owner with the role."""

    def __init__(self, owner: Device, role: str) -> None:
        self.owner, self.role = owner, role

    def attach(self, port: Port, clock: LoopClock) -> None:
        self.owner.attach_side(self.role, port, clock)

    def receive(self, data: bytes) -> None:
        self.owner.receive_side(self.role, data)

    def detach(self) -> None:
        self.owner.detach_side(self.role)

    @property
    def stats(self) -> dict:
        return getattr(self.owner, "stats", {})


def fault_switches(value: Any, known: Iterable[str], kind: str) -> frozenset[str]:
    """An emulator's ``fault`` option (a name, a list of names, or none) as a set of names.

    Fault switches break a device on purpose, so that a conformance suite can be seen to
    catch what they break (docs/conformance.md); every switch is off by default. An
    unknown name is a ValueError that lists the ``known`` ones."""
    names = [] if value is None else [value] if isinstance(value, str) else list(value)
    known = tuple(known)
    unknown = sorted(set(map(str, names)) - set(known))
    if unknown:
        raise ValueError(f"{kind}: unknown fault(s) {', '.join(unknown)} "
                         f"(known: {', '.join(known)})")
    return frozenset(names)

