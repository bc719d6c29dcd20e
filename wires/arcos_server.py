"""ARCOS server packets: the SYNC2 reply, SIP, CONFIGpac, ENCODERpac, IOpac, JOYSTICKpac.

Framing is in :mod:`wires.arcos_packet`; commands and :func:`wires.arcos.annotate` (both
directions) in :mod:`wires.arcos`, which builds on this module. Offsets
below count from the ID byte; every field is little-endian.

Standard SIP, ID 0x32 (stopped) or 0x33 (moving) (ARIA ``src/ArRobot.cpp``
``processMotorPacket`` 5214-5600; P3MAN Table 4)::

     0 ID     1 XPOS u16     3 YPOS u16      5 THPOS i16    7 L VEL i16    9 R VEL i16
    11 BATTERY u8           12 STALL+BUMPERS u16           14 CONTROL i16
    16 FLAGS u16            18 COMPASS u8   19 SONAR COUNT u8
    20 COUNT x (NUMBER u8, RANGE u16)
    optional tail: whole groups, in order, each read only if bytes remain
       GRIP_STATE ANPORT ANALOG DIGIN DIGOUT (5 x u8) | BATTERYX10 u16 | CHARGESTATE u8
       | ROTVEL i16 (deg/s x10) | FAULTFLAGS u16 | LATVEL i16 | TEMPERATURE i8
       | STATEOFCHARGE i8 | UC TIME u32 | FLAGS3 u32

Each packet type is a frozen dataclass whose numeric and string fields carry their
wire code (struct codes ``B b H h I i``, ``z`` = NUL-terminated string) in the field
metadata; one packer and one reader serve every packet. Decoders raise only
:class:`~wires.base.FrameError` on malformed payloads.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from typing import Any, TypeAlias

from wires import base
from wires.arcos_packet import Packet, encode_packet
from wires.base import EncodeError, FrameError

SYNC_REPLY, CONFIG_PAC, ENCODER_PAC, IO_PAC, JOYSTICK_PAC = 0x02, 0x20, 0x90, 0xF0, 0xF8
SIP_STOPPED, SIP_MOVING = 0x32, 0x33
TH_UNITS_PER_TURN = 4096  # AngleConvFactor 0.001534 rad (params/p3dx-sh.p:30)

Layout: TypeAlias = tuple[tuple[str, str], ...]  # (field name, wire code)


def _f(code: str, default: Any = 0, group: int | None = None) -> Any:
    """A dataclass field sent as ``code``; ``group`` numbers an optional tail group."""
    return field(default=default, metadata={"code": code, "group": group})


def _layout(cls: type) -> tuple[Layout, tuple[Layout, ...]]:
    """(required fields, optional groups in order) from ``cls``'s field metadata."""
    required: list[tuple[str, str]] = []
    groups: dict[int, list[tuple[str, str]]] = {}
    for f in fields(cls):
        if "code" in f.metadata:
            group = f.metadata["group"]
            (required if group is None else groups.setdefault(group, [])).append(
                (f.name, f.metadata["code"]))
    return tuple(required), tuple(tuple(groups[k]) for k in sorted(groups))


def _pack_value(code: str, value: Any, name: str) -> bytes:
    if code == "z":
        try:
            data = value.encode("latin-1")
        except (AttributeError, UnicodeEncodeError):
            raise EncodeError(f"{name}={value!r} is not a latin-1 string") from None
        if b"\0" in data:
            raise EncodeError(f"{name}={value!r} holds a NUL")
        return data + b"\0"
    try:
        return struct.pack("<" + code, *(value if len(code) > 1 else (value,)))
    except (struct.error, TypeError) as error:
        raise EncodeError(f"{name}={value!r}: {error}") from None


def _pack(layout: Layout, obj: Any) -> bytes:
    return b"".join(_pack_value(code, getattr(obj, name), name) for name, code in layout)


def _pack_array(code: str, items: Sequence[Any], name: str) -> bytes:
    """A count byte, then each item as ``code``."""
    if len(items) > 0xFF:
        raise EncodeError(f"{name}: {len(items)} items exceed 255")
    return bytes([len(items)]) + b"".join(_pack_value(code, item, name) for item in items)


def _pack_groups(groups: tuple[Layout, ...], obj: Any) -> tuple[bytes, bool]:
    """The set groups up to the first unset one; (bytes, every group was sent)."""
    out, unset = [], ""
    for group in groups:
        values = [getattr(obj, name) for name, _ in group]
        if all(v is None for v in values):
            unset = unset or group[0][0]
        elif unset or any(v is None for v in values):
            why = f"{unset} is not" if unset else "its whole group must be"
            raise EncodeError(f"{group[0][0]} is set but {why}")
        else:
            out.append(_pack(group, obj))
    return b"".join(out), not unset


def _show(text: str) -> str:
    """A wire string made safe for one sniffer line (control bytes escaped)."""
    return repr(text)[1:-1]


class _Reader:
    """Reads wire codes off a payload; ``tolerant`` reads 0 / "" past the end as ARIA."""

    def __init__(self, data: bytes, tolerant: bool = False) -> None:
        self.data, self.pos, self.tolerant = data, 0, tolerant

    @property
    def left(self) -> int:
        return len(self.data) - self.pos

    def take(self, code: str) -> Any:
        if code == "z":
            end = self.data.find(b"\0", self.pos)
            if end < 0 and not self.tolerant:
                raise FrameError(f"string at offset {self.pos + 1} lacks its NUL")
            end = len(self.data) if end < 0 else end
            text, self.pos = self.data[self.pos:end].decode("latin-1"), min(end + 1, len(self.data))
            return text
        size = struct.calcsize("<" + code)
        if size > self.left:
            if not self.tolerant:
                raise FrameError(f"payload ends at offset {len(self.data) + 1}, "
                                 f"{size - self.left} bytes short")
            self.pos = len(self.data)
            return 0
        values = struct.unpack_from("<" + code, self.data, self.pos)
        self.pos += size
        return values if len(code) > 1 else values[0]

    def fields(self, layout: Layout) -> dict[str, Any]:
        return {name: self.take(code) for name, code in layout}

    def groups(self, groups: tuple[Layout, ...]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for group in groups:
            if self.left <= 0:  # ARIA: a group is read only if bytes remain
                break
            out |= self.fields(group)
        return out

    def array(self, code: str) -> tuple[Any, ...]:
        return tuple(self.take(code) for _ in range(self.take("B")))

    def rest(self) -> bytes:
        data, self.pos = self.data[self.pos:], len(self.data)
        return data

    def done(self) -> None:
        if self.left:
            raise FrameError(f"{self.left} unexpected bytes after the last field")


# -- SYNC2 reply ---------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class SyncReply:
    """The SYNC2 answer: three NUL-terminated strings (MobileSim cc:603-611).

    Decoded as ARIA's ``bufToStr`` does (ArRobot.cpp:1413-1428): a string missing its NUL
    takes the rest, missing strings are "", bytes after the third are ignored.
    """

    name: str = _f("z", "")
    robot_class: str = _f("z", "Pioneer")
    subclass: str = _f("z", "p3dx-sh")

    def encode(self) -> bytes:
        return encode_packet(SYNC_REPLY, _pack(_SYNC_LAYOUT[0], self))

    def describe(self) -> str:
        return f"SYNC2 reply {_show(self.name)}/{_show(self.robot_class)}/{_show(self.subclass)}"


_SYNC_LAYOUT = _layout(SyncReply)


# -- SIP -----------------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class Sip:
    """The standard SIP; an optional field left None is not sent (nor any after it).

    ``x``/``y`` are the raw 16-bit values (ARIA masks 15 bits, ArRobot.cpp:5229), ``th``
    is in 4096ths of a turn, ``compass`` in 2° units, ``rot_vel`` in deg/s x10.
    ``sonars`` are (number 0-31, range mm) pairs. ``extra`` holds bytes a newer
    firmware sends after FLAGS3.
    """

    moving: bool = False
    x: int = _f("H")
    y: int = _f("H")
    th: int = _f("h")
    l_vel: int = _f("h")
    r_vel: int = _f("h")
    battery: int = _f("B")
    stall_bumpers: int = _f("H")
    control: int = _f("h")
    flags: int = _f("H")
    compass: int = _f("B")
    sonars: tuple[tuple[int, int], ...] = ()
    grip_state: int | None = _f("B", None, 1)
    anport: int | None = _f("B", None, 1)
    analog: int | None = _f("B", None, 1)
    digin: int | None = _f("B", None, 1)
    digout: int | None = _f("B", None, 1)
    battery_x10: int | None = _f("H", None, 2)
    charge_state: int | None = _f("B", None, 3)
    rot_vel: int | None = _f("h", None, 4)
    fault_flags: int | None = _f("H", None, 5)
    lat_vel: int | None = _f("h", None, 6)
    temperature: int | None = _f("b", None, 7)
    state_of_charge: int | None = _f("b", None, 8)
    uc_time: int | None = _f("I", None, 9)
    flags3: int | None = _f("I", None, 10)
    extra: bytes = b""

    def encode(self) -> bytes:
        head, groups = _SIP_LAYOUT
        tail, whole = _pack_groups(groups, self)
        if self.extra and not whole:
            raise EncodeError("extra bytes need every optional group set")
        payload = _pack(head, self) + _pack_array("BH", self.sonars, "sonars") + tail
        return encode_packet(SIP_MOVING if self.moving else SIP_STOPPED, payload + self.extra)

    def describe(self) -> str:
        th = self.th * 360 / TH_UNITS_PER_TURN
        return (f"SIP {'moving' if self.moving else 'stopped'} x={self.x} y={self.y} "
                f"th={th:.1f}° L={self.l_vel} R={self.r_vel} sonar {len(self.sonars)}")


_SIP_LAYOUT = _layout(Sip)


def _decode_sip(packet: Packet) -> Sip:
    reader = _Reader(packet.payload)
    head, groups = _SIP_LAYOUT
    values = reader.fields(head)
    sonars = reader.array("BH")
    values |= reader.groups(groups)
    return Sip(moving=packet.id == SIP_MOVING, sonars=sonars, extra=reader.rest(), **values)


# -- CONFIGpac -----------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class ConfigPac:
    """CONFIGpac 0x20, fields in ARIA's parse order (ArRobotConfigPacketReader.cpp:84-199).

    Defaults are MobileSim's values (cc:1186-1286) except the identity strings and
    ``auto_baud`` 0 (2 makes ARIA try HOSTBAUD on a serial line). Fields after
    ``powerbot_charge_threshold`` (the last one MobileSim sends) are None = not sent.
    Decoding is tolerant as ARIA: fields past the end read 0 / "" (None for the
    optional ones), bytes after the last field are ignored.
    """

    robot_type: str = _f("z", "Pioneer")
    subtype: str = _f("z", "p3dx-sh")
    serial_number: str = _f("z", "PRA-0")
    four_motors: int = _f("B")
    rot_vel_top: int = _f("H", 9999)
    trans_vel_top: int = _f("H", 9999)
    rot_acc_top: int = _f("H", 9999)
    trans_acc_top: int = _f("H", 9999)
    pwm_max: int = _f("H", 400)
    name: str = _f("z", "PRAbench")
    sip_cycle: int = _f("B", 100)
    host_baud: int = _f("B")
    aux1_baud: int = _f("B")
    has_gripper: int = _f("H")
    front_sonar: int = _f("H", 1)
    rear_sonar: int = _f("B", 1)  # a byte, not two (MobileSim's comment)
    low_battery: int = _f("H")
    rev_count: int = _f("H")
    watchdog: int = _f("H", 2000)
    normal_mpacs: int = _f("B")
    stall_val: int = _f("H")
    stall_count: int = _f("H")
    joy_vel: int = _f("H")
    joy_rot_vel: int = _f("H")
    rot_vel_max: int = _f("H", 150)
    trans_vel_max: int = _f("H", 3000)
    rot_accel: int = _f("H", 100)
    rot_decel: int = _f("H", 100)
    rot_kp: int = _f("H")
    rot_kv: int = _f("H")
    rot_ki: int = _f("H")
    trans_accel: int = _f("H", 300)
    trans_decel: int = _f("H", 300)
    trans_kp: int = _f("H")
    trans_kv: int = _f("H")
    trans_ki: int = _f("H")
    front_bumps: int = _f("B")
    rear_bumps: int = _f("B")
    charger: int = _f("B")
    sonar_cycle: int = _f("B")
    auto_baud: int = _f("B")
    gyro_type: int = _f("B")
    drift_factor: int = _f("h")
    aux2_baud: int = _f("B")
    aux3_baud: int = _f("B")
    ticks_mm: int = _f("H")
    shutdown_voltage: int = _f("H")
    firmware_version: str = _f("z", "S.0")
    gyro_cw: int = _f("H")
    gyro_ccw: int = _f("H")
    kinematics_delay: int = _f("B")
    lat_vel_top: int = _f("H", 9999)
    lat_acc_top: int = _f("H", 9999)
    lat_vel_max: int = _f("H")
    lat_accel: int = _f("H")
    lat_decel: int = _f("H")
    powerbot_charge_threshold: int = _f("H")
    pdb_port: int | None = _f("B", None, 1)
    gyro_rate_limit: int | None = _f("H", None, 2)
    high_temperature_shutdown: int | None = _f("b", None, 3)
    power_bits: int | None = _f("H", None, 4)
    battery_type: int | None = _f("B", None, 5)
    state_of_charge_low: int | None = _f("H", None, 6)
    state_of_charge_shutdown: int | None = _f("H", None, 7)
    firmware_boot_version: str | None = _f("z", None, 8)
    config_flags: int | None = _f("I", None, 9)
    gyro_fw_version: int | None = _f("h", None, 10)

    def encode(self) -> bytes:
        required, groups = _CONFIG_LAYOUT
        return encode_packet(CONFIG_PAC, _pack(required, self) + _pack_groups(groups, self)[0])

    def describe(self) -> str:
        return (f"CONFIGpac {_show(self.robot_type)}/{_show(self.subtype)} name "
                f"{_show(self.name)} serial {_show(self.serial_number)} fw "
                f"{_show(self.firmware_version)} sip {self.sip_cycle} ms")


_CONFIG_LAYOUT = _layout(ConfigPac)


# -- ENCODERpac, IOpac and JOYSTICKpac ----------------------------------------------------

@dataclass(frozen=True, slots=True)
class EncoderPac:
    """ENCODERpac 0x90: two int32 encoder counts (ARIA ArRobot.cpp:5689-5696)."""

    left: int = _f("i")
    right: int = _f("i")

    def encode(self) -> bytes:
        return encode_packet(ENCODER_PAC, _pack(_ENCODER_LAYOUT[0], self))

    def describe(self) -> str:
        return f"ENCODERpac left {self.left} right {self.right}"


_ENCODER_LAYOUT = _layout(EncoderPac)


@dataclass(frozen=True, slots=True)
class IoPac:
    """IOpac 0xF0: counted digital inputs, outputs (bytes) and analogs (uint16)
    (ARIA ``processIOPacket``, ArRobot.cpp:5698-5724)."""

    digin: tuple[int, ...] = ()
    digout: tuple[int, ...] = ()
    analog: tuple[int, ...] = ()

    def encode(self) -> bytes:
        return encode_packet(IO_PAC, _pack_array("B", self.digin, "digin")
                             + _pack_array("B", self.digout, "digout")
                             + _pack_array("H", self.analog, "analog"))

    def describe(self) -> str:
        return (f"IOpac digin {bytes(self.digin).hex(' ') or '-'} digout "
                f"{bytes(self.digout).hex(' ') or '-'} analog {list(self.analog)}")


@dataclass(frozen=True, slots=True)
class JoystickPac:
    """JOYSTICKpac 0xF8, the answer to JOYREQUEST #17 (P3MAN p43: sent "immediately
    before" the SIP): two button bytes (0 = up), then X, Y and throttle as uint16, as ARIA
    reads them (``src/ArRobotJoyHandler.cpp`` ``handleJoystickPacket``: X and Y centred on
    512, throttle / 1024)."""

    button1: int = _f("B")
    button2: int = _f("B")
    x: int = _f("H", 512)
    y: int = _f("H", 512)
    throttle: int = _f("H")

    def encode(self) -> bytes:
        return encode_packet(JOYSTICK_PAC, _pack(_JOYSTICK_LAYOUT[0], self))

    def describe(self) -> str:
        return (f"JOYSTICKpac buttons {self.button1} {self.button2} x {self.x} y {self.y} "
                f"throttle {self.throttle}")


_JOYSTICK_LAYOUT = _layout(JoystickPac)

ServerPacket: TypeAlias = SyncReply | Sip | ConfigPac | EncoderPac | IoPac | JoystickPac
SERVER_TYPES = (SyncReply, Sip, ConfigPac, EncoderPac, IoPac, JoystickPac)


def _decode_sync(packet: Packet) -> SyncReply:
    return SyncReply(**_Reader(packet.payload, tolerant=True).fields(_SYNC_LAYOUT[0]))


def _decode_config(packet: Packet) -> ConfigPac:
    reader = _Reader(packet.payload, tolerant=True)
    required, groups = _CONFIG_LAYOUT
    return ConfigPac(**reader.fields(required), **reader.groups(groups))


def _decode_fixed(cls: type, layout: Layout) -> Callable[[Packet], Any]:
    """A strict decoder of a fixed-layout packet: short or long payloads are FrameErrors."""
    def decode(packet: Packet) -> Any:
        reader = _Reader(packet.payload)
        values = reader.fields(layout)
        reader.done()
        return cls(**values)
    return decode


def _decode_io(packet: Packet) -> IoPac:
    reader = _Reader(packet.payload)
    frame = IoPac(reader.array("B"), reader.array("B"), reader.array("H"))
    reader.done()
    return frame


_DECODERS = {SYNC_REPLY: _decode_sync, SIP_STOPPED: _decode_sip, SIP_MOVING: _decode_sip,
             CONFIG_PAC: _decode_config,
             ENCODER_PAC: _decode_fixed(EncoderPac, _ENCODER_LAYOUT[0]),
             IO_PAC: _decode_io, JOYSTICK_PAC: _decode_fixed(JoystickPac, _JOYSTICK_LAYOUT[0])}


def decode_server(packet: Packet) -> ServerPacket | Packet:
    """The server packet in ``packet``; other IDs (the SYNC0/1 echoes, an ID 2 with no
    payload, laser, AUX serial...) come back as the Packet. Raises only FrameError."""
    decode = _DECODERS.get(packet.id)
    if decode is None or (packet.id == SYNC_REPLY and not packet.payload):
        return packet
    return decode(packet)


# Server packet types ARIA names (src/Aria.cpp:1263-1326).
_PACKET_NAMES = {0x60: "sim laser", 0x61: "sim laser", 0x62: "SIMSTAT", 0x63: "SIMINFO",
                 0x66: "sim map changed", 0x7B: "accel", 0x7C: "torque", 0x95: "heading",
                 0x98: "gyro", 0x9A: "IMU", 0xA0: "arm", 0xA1: "arm", 0xB0: "AUX1 serial",
                 0xB8: "AUX2 serial", 0xC0: "compass", 0xC8: "AUX3 serial",
                 0xD3: "MARC debug", 0xD5: "abs max", 0xDA: "wheel info", 0xE0: "gripper",
                 0xF8: "joystick", 0xFA: "battery info", 0xFE: "controller reset",
                 0xFF: "controller reset"}


def describe(frame: Any) -> str:
    """One line for a server packet, or for an undecoded :class:`Packet`."""
    if isinstance(frame, SERVER_TYPES):
        return frame.describe()
    if isinstance(frame, Packet):
        name = _PACKET_NAMES.get(frame.id, "packet")
        return f"{name} 0x{frame.id:02x} [{frame.payload.hex(' ')}]"
    return base.annotate(frame)
