"""Pioneer ARCOS ("SIP") wire protocol: client commands and the sniffer's view.

Framing (``FA FB COUNT ID payload CK_HI CK_LO``), :class:`Packet` and
:class:`PacketDecoder` are in :mod:`wires.arcos_packet`, re-exported here. A client command
is ``ID`` = the command number, then at most one argument
(ARIA ``include/Aria/ArRobotPacketSender.h:109``, ``src/ArRobotPacketSender.cpp:155-248``)::

    none    (no bytes)
    int     0x3B lo hi          value >= 0
            0x1B lo hi          value < 0, magnitude sent
    str     0x2B len chars...   ARIA's comStr adds a 0x00 that len does not count
    2bytes  an int whose 16-bit word is (high << 8 | low), e.g. VEL2 = left, right

Server packets (SIP, CONFIGpac, ...) are in :mod:`wires.arcos_server`; this module's
:func:`annotate` describes both directions.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import Any, Literal, TypeAlias

from wires import arcos_server
from wires.arcos_packet import (  # re-exported: the framing's names
    HEADER, MAX_COUNT, MAX_PAYLOAD, MIN_COUNT, Packet, PacketDecoder, checksum, encode_packet)
from wires.base import EncodeError, FrameError

INTARG, NINTARG, STRARG = 0x3B, 0x1B, 0x2B   # ArRobotPacketSender.h:109
INT_MIN, INT_MAX = -0x8000, 0x7FFF           # comInt() takes a C short
VEL2_DIVISOR = 20               # mm/s per VEL2 unit (params/p3dx-sh.p:36)


# -- client commands (ARIA include/Aria/ArCommands.h:36-183; P3MAN pp. 37-38) ------------

ArgKind: TypeAlias = Literal["none", "int", "str", "2bytes"]


class Cmd(IntEnum):
    """Client command numbers; 0-2 are SYNC0-2 before the connection."""

    PULSE = SYNC0 = 0
    OPEN = SYNC1 = 1
    CLOSE = SYNC2 = 2
    POLLING = 3
    ENABLE = 4
    SETA = 5
    SETV = 6
    SETO = 7
    MOVE = 8
    ROTATE = 9
    SETRV = 10
    VEL = 11
    HEAD = 12
    DHEAD = 13
    SAY = 15
    JOYREQUEST = JOYINFO = 17
    CONFIG = 18
    ENCODER = 19
    SETRVDIR = 20
    RVEL = 21
    DCHEAD = 22
    SETRA = 23
    IMUREQUEST = 26
    SONAR = 28
    STOP = 29
    DIGOUT = 30
    # 31: ArCommands.h leaves it unnamed ("no clue about this one"); the name is
    # MobileSim's (EmulatePioneer.cc ``case 31: // SETPBIOPORT``). ARIA sends
    # com2Bytes(31, 11, 1), its "legacy method to turn on LRF power"
    # (src/ArLaserConnector.cpp connectLasers), when the CONFIGpac lacks PowerBits bit 1.
    SETPBIOPORT = 31
    VEL2 = 32
    GRIPPER = 33
    ADSEL = 35
    GRIPPERVAL = 36
    GRIPPERPACREQUEST = 37
    GYROCALCW = 38
    GYROCALCCW = 39
    IOREQUEST = 40
    PTUPOS = 41
    TTY2 = 42
    GETAUX = 43
    BUMPSTALL = 44
    TCM2 = 45
    JOYDRIVE = 47
    SONARCYCLE = 48
    MOVINGBLINK = 49
    HOSTBAUD = 50
    AUX1BAUD = 51
    AUX2BAUD = 52
    AUX3BAUD = 53
    ESTOP = 55
    ESTALL = 56
    GYRO = 58
    TTY4 = 60
    GETAUX3 = 61
    BATTERYINFO = 62
    TTY3 = 66
    GETAUX2 = 67
    CHARGE = 68
    ROTKP = 82
    ROTKV = 83
    ROTKI = 84
    TRANSKP = 85
    TRANSKV = 86
    TRANSKI = 87
    REVCOUNT = 88
    DRIFTFACTOR = 89
    SOUNDTOG = 92
    TICKSMM = 93
    LATVEL = 110
    LATACCEL = 113
    SIM_SET_POSE = 224
    SIM_RESET = 225
    SIM_LRF_ENABLE = 230
    SIM_CTRL = 236
    SIM_STAT = 237
    SIM_MESSAGE = 238
    SIM_EXIT = 239
    BATTEST = 250
    RESET = 253
    MAINTENANCE = 255


@dataclass(frozen=True, slots=True)
class CommandInfo:
    """One row of the command table; ``signed`` marks an int shown with its sign."""

    number: int
    name: str
    arg_kind: ArgKind
    units: str
    doc: str
    signed: bool = False


def _row(cmd: Cmd, kind: ArgKind, doc: str, units: str = "", signed: bool = False
         ) -> CommandInfo:
    return CommandInfo(int(cmd), cmd.name, kind, units, doc, signed)


_BAUD = "0=9600 1=19200 2=38400 3=57600 4=115200"
_STREAM = "0 stop, 1 one packet, 2 continuous"

#: The client commands, by number.
COMMANDS: dict[int, CommandInfo] = {info.number: info for info in (
    _row(Cmd.PULSE, "none", "SYNC0 before connection; then watchdog reset"),
    _row(Cmd.OPEN, "none", "SYNC1 before connection; then start servers and SIPs"),
    _row(Cmd.CLOSE, "none", "SYNC2 before connection; then close servers and connection"),
    _row(Cmd.POLLING, "str", "sonar polling sequence, chars are sonar numbers 1-32"),
    _row(Cmd.ENABLE, "int", "1 enable, 0 disable motors"),
    _row(Cmd.SETA, "int", "+ translational accel, - decel", "mm/s²", True),
    _row(Cmd.SETV, "int", "maximum translational velocity", "mm/s"),
    _row(Cmd.SETO, "none", "reset odometry to 0,0,0"),
    _row(Cmd.MOVE, "int", "translate by a distance", "mm", True),
    _row(Cmd.ROTATE, "int", "rotational velocity, same as RVEL", "deg/s", True),
    _row(Cmd.SETRV, "int", "maximum rotational velocity", "deg/s"),
    _row(Cmd.VEL, "int", "translational velocity", "mm/s", True),
    _row(Cmd.HEAD, "int", "turn to absolute heading, + = CCW", "deg", True),
    _row(Cmd.DHEAD, "int", "turn relative to current heading", "deg", True),
    _row(Cmd.SAY, "str", "up to 20 (duration 20 ms units, tone) pairs"),
    _row(Cmd.JOYREQUEST, "int", f"JOYSTICKpac 0xF8: {_STREAM}"),
    _row(Cmd.CONFIG, "int", "request CONFIGpac 0x20 (ARIA sends 1)"),
    _row(Cmd.ENCODER, "int", "ENCODERpac 0x90: 0 stop, 1 one, >=2 continuous"),
    _row(Cmd.SETRVDIR, "int", "rotational velocity max per direction", "deg/s", True),
    _row(Cmd.RVEL, "int", "rotational velocity, + = CCW", "deg/s", True),
    _row(Cmd.DCHEAD, "int", "Colbert relative heading setpoint (obsolete)", "deg", True),
    _row(Cmd.SETRA, "int", "+ rotational accel, - decel", "deg/s²", True),
    _row(Cmd.IMUREQUEST, "int", f"IMU packets (Seekur): {_STREAM}"),
    _row(Cmd.SONAR, "int", "1 enable, 0 disable sonar"),
    _row(Cmd.STOP, "none", "stop, motors stay enabled"),
    _row(Cmd.DIGOUT, "2bytes", "high byte selects output bits, low byte sets them"),
    _row(Cmd.SETPBIOPORT, "2bytes", "switch a power port: high byte port, low byte 1 on, 0 off"),
    _row(Cmd.VEL2, "2bytes", "wheel velocities: high byte left, low byte right, x20 mm/s"),
    _row(Cmd.GRIPPER, "int", "gripper server command"),
    _row(Cmd.ADSEL, "int", "select the A/D port reported in the SIP"),
    _row(Cmd.GRIPPERVAL, "int", "gripper server value"),
    _row(Cmd.GRIPPERPACREQUEST, "int", "gripper packets 0xE0"),
    _row(Cmd.GYROCALCW, "int", "gyro calibration, clockwise"),
    _row(Cmd.GYROCALCCW, "int", "gyro calibration, counter-clockwise"),
    _row(Cmd.IOREQUEST, "int", "IOpac 0xF0: 0 stop, 1 one, >1 continuous"),
    _row(Cmd.PTUPOS, "int", "high byte port, low byte pulse width"),
    _row(Cmd.TTY2, "str", "send the string to AUX1 serial"),
    _row(Cmd.GETAUX, "int", "request bytes from AUX1 (SERAUXpac 0xB0), 0 flushes", "bytes"),
    _row(Cmd.BUMPSTALL, "int", "stall on bumps: 0 none, 1 front, 2 rear, 3 both"),
    _row(Cmd.TCM2, "int", "TCM2 compass command 0-7"),
    _row(Cmd.JOYDRIVE, "int", "1 allow joystick driving while connected"),
    _row(Cmd.SONARCYCLE, "int", "sonar cycle time (2-120, default 40)", "ms"),
    _row(Cmd.MOVINGBLINK, "int", "PatrolBot lamp blink before moving"),
    _row(Cmd.HOSTBAUD, "int", f"host port baud: {_BAUD}"),
    _row(Cmd.AUX1BAUD, "int", f"AUX1 baud: {_BAUD}"),
    _row(Cmd.AUX2BAUD, "int", f"AUX2 baud: {_BAUD}"),
    _row(Cmd.AUX3BAUD, "int", f"AUX3 baud: {_BAUD}"),
    _row(Cmd.ESTOP, "none", "emergency stop, overrides deceleration"),
    _row(Cmd.ESTALL, "int", "0 disable, 1 enable E-stall"),
    _row(Cmd.GYRO, "int", "1 enable gyro packets 0x98"),
    _row(Cmd.TTY4, "str", "send the string to AUX3 serial"),
    _row(Cmd.GETAUX3, "int", "request bytes from AUX3 (SERAUXpac 0xC8)", "bytes"),
    _row(Cmd.BATTERYINFO, "int", f"battery packets 0xFA: {_STREAM}"),
    _row(Cmd.TTY3, "str", "send the string to AUX2 serial"),
    _row(Cmd.GETAUX2, "int", "request bytes from AUX2 (SERAUXpac 0xB8)", "bytes"),
    _row(Cmd.CHARGE, "int", "autocharge: 0 release, 1 deploy"),
    _row(Cmd.ROTKP, "int", "rotational PID proportional gain"),
    _row(Cmd.ROTKV, "int", "rotational PID derivative gain"),
    _row(Cmd.ROTKI, "int", "rotational PID integral gain"),
    _row(Cmd.TRANSKP, "int", "translational PID proportional gain"),
    _row(Cmd.TRANSKV, "int", "translational PID derivative gain"),
    _row(Cmd.TRANSKI, "int", "translational PID integral gain"),
    _row(Cmd.REVCOUNT, "int", "encoder ticks per 180° turn (calibration)"),
    _row(Cmd.DRIFTFACTOR, "int", "drift calibration", "", True),
    _row(Cmd.SOUNDTOG, "int", "0 mute buzzer, 1 enable"),
    _row(Cmd.TICKSMM, "int", "encoder ticks per mm (calibration)"),
    _row(Cmd.LATVEL, "int", "lateral velocity (Seekur)", "mm/s", True),
    _row(Cmd.LATACCEL, "int", "+ lateral accel, - decel (Seekur)", "mm/s²", True),
    _row(Cmd.SIM_SET_POSE, "none", "MobileSim: move the robot; 3 int32 after a type byte"),
    _row(Cmd.SIM_RESET, "none", "MobileSim: reset robot and odometry"),
    _row(Cmd.SIM_LRF_ENABLE, "int", "MobileSim: simulated laser packets 0x60/0x61"),
    _row(Cmd.SIM_CTRL, "int", "MobileSim: simulator meta-command"),
    _row(Cmd.SIM_STAT, "none", "MobileSim: request SIMSTAT 0x62"),
    _row(Cmd.SIM_MESSAGE, "str", "MobileSim: log a message"),
    _row(Cmd.SIM_EXIT, "int", "MobileSim: exit with this code"),
    _row(Cmd.BATTEST, "int", "fake battery voltage, 0 = real", "dV"),
    _row(Cmd.RESET, "none", "power-on-like microcontroller reset"),
    _row(Cmd.MAINTENANCE, "none", "maintenance (ARSHstub) mode"),
)}


@dataclass(frozen=True, slots=True)
class Command:
    """A decoded client command.

    ``arg``: None (no argument), an int (int and 2bytes kinds) or the bytes of a str
    argument. ``extra``: payload bytes after the argument (ARIA's NUL after a string,
    MobileSim's SETO pose), or the whole payload when its type byte is unknown.
    """

    number: int
    arg: int | bytes | None
    extra: bytes = b""

    def encode(self) -> bytes:
        return encode_packet(self.number, _arg_bytes(self.arg) + self.extra)


def _arg_bytes(arg: int | bytes | None) -> bytes:
    if arg is None:
        return b""
    if isinstance(arg, (bytes, bytearray)):
        if len(arg) > 0xFF:
            raise EncodeError(f"string argument of {len(arg)} bytes exceeds 255")
        return bytes([STRARG, len(arg)]) + bytes(arg)
    if not isinstance(arg, int) or not INT_MIN <= arg <= INT_MAX:
        raise EncodeError(f"int argument {arg!r} outside {INT_MIN}..{INT_MAX}")
    return bytes([INTARG if arg >= 0 else NINTARG]) + abs(arg).to_bytes(2, "little")


def encode_command(number: int, arg: int | bytes | None = None) -> bytes:
    """The frame ARIA sends: ``com``, ``comInt`` or ``comStr`` (with its trailing NUL)."""
    return Command(number, arg, b"\0" if isinstance(arg, (bytes, bytearray)) else b"").encode()


def decode_command(packet: Packet) -> Command:
    """The command in a client packet; raises only :class:`FrameError`.

    Tolerant like MobileSim: an int type byte with one or no value bytes reads the
    missing bytes as 0 (p2os sends SETO as ``07 3B``), so ``3B`` alone is 0; ``2B``
    without a length byte is the empty string. The magnitude is read as uint16, so a
    value is within -65535..65535. A string whose length byte runs past the payload is
    a FrameError. An unknown type byte gives ``arg=None`` with the payload in ``extra``.
    """
    data = packet.payload
    if not data:
        return Command(packet.id, None)
    kind = data[0]
    if kind in (INTARG, NINTARG):
        magnitude = int.from_bytes(data[1:3], "little")
        return Command(packet.id, -magnitude if kind == NINTARG else magnitude, data[3:])
    if kind != STRARG:
        return Command(packet.id, None, data)
    if len(data) < 2:
        return Command(packet.id, b"")
    end = 2 + data[1]
    if end > len(data):
        raise FrameError(f"string argument of {data[1]} bytes, only {len(data) - 2} sent")
    return Command(packet.id, data[2:end], data[end:])


def _s8(byte: int) -> int:
    return byte - 0x100 if byte & 0x80 else byte


def join_2bytes(high: int, low: int) -> int:
    """ARIA's ``com2Bytes``: the int16 whose bytes are ``high``, ``low`` (each -128..255)."""
    if not (-0x80 <= high <= 0xFF and -0x80 <= low <= 0xFF):
        raise EncodeError(f"bytes {high}, {low} outside -128..255")
    return _s8(high & 0xFF) << 8 | low & 0xFF


def split_2bytes(arg: int) -> tuple[int, int]:
    """(high, low) of a 2bytes argument, as signed bytes (MobileSim cc:983-1002)."""
    word = arg & 0xFFFF
    return _s8(word >> 8), _s8(word & 0xFF)


def vel2_arg(left_units: int, right_units: int) -> int:
    """VEL2's argument: left in the high byte, right in the low, each -128..127 units."""
    if not (-0x80 <= left_units <= 0x7F and -0x80 <= right_units <= 0x7F):
        raise EncodeError(f"VEL2 units {left_units}, {right_units} outside -128..127")
    return join_2bytes(left_units, right_units)


def describe_command(command: Command) -> str:
    """``VEL +200 mm/s``, ``VEL2 left -100 right +100 mm/s``, ``SAY 'ab'``."""
    info = COMMANDS.get(command.number)
    name = info.name if info else f"CMD{command.number}"
    arg = command.arg
    if arg is None:
        text = f"SYNC{command.number}/{name}" if command.number <= 2 else name
    elif isinstance(arg, bytes):
        text = f"{name} {repr(arg)[1:]}"
    elif info and info.arg_kind == "2bytes":
        text = f"{name} {_describe_2bytes(info.number, arg)}"
    else:
        value = f"{arg:+d}" if info and info.signed else str(arg)
        text = f"{name} {value} {info.units}" if info and info.units else f"{name} {value}"
    if command.extra and not (isinstance(arg, bytes) and command.extra == b"\0"):
        text += f" [{command.extra.hex(' ')}]"
    return text


def _describe_2bytes(number: int, arg: int) -> str:
    high, low = split_2bytes(arg)
    if number == Cmd.VEL2:
        return f"left {high * VEL2_DIVISOR:+d} right {low * VEL2_DIVISOR:+d} mm/s"
    if number == Cmd.DIGOUT:
        return f"mask 0x{high & 0xFF:02x} bits 0x{low & 0xFF:02x}"
    if number == Cmd.SETPBIOPORT:
        return f"port {high & 0xFF} {'on' if low else 'off'}"
    return f"high {high} low {low}"


# -- direction and the sniffer ------------------------------------------------------------

def classify(packet: Packet) -> Literal["client", "server"]:
    """Which side sent ``packet``: command numbers and server IDs overlap (VEL2 = 0x20 =
    CONFIGpac, HOSTBAUD = 0x32 = SIP), so the payload decides.

    Client: no payload; an int argument (0x3B/0x1B and at most 2 value bytes, the
    short forms included); or, for a str command of the table, a str argument (0x2B
    alone, or 0x2B, a length byte, exactly that many bytes and at most one NUL).
    Anything else is a server packet. An empty-payload server packet (a SYNC echo) is
    called client, which describes it identically.
    """
    data = packet.payload
    if not data:
        return "client"
    if data[0] in (INTARG, NINTARG):
        return "client" if len(data) <= 3 else "server"
    info = COMMANDS.get(packet.id)
    if data[0] != STRARG or info is None or info.arg_kind != "str":
        return "server"
    after = len(data) - 2 - data[1] if len(data) > 1 else 0
    return "client" if after == 0 or (after == 1 and data[-1] == 0) else "server"


def annotate(frame: Any) -> str:
    """One sniffer line: a command or server packet decoded per :func:`classify`."""
    if isinstance(frame, Command):
        return describe_command(frame)
    if not isinstance(frame, Packet):
        return arcos_server.describe(frame)
    try:
        if classify(frame) == "client":
            return describe_command(decode_command(frame))
        return arcos_server.describe(arcos_server.decode_server(frame))
    except FrameError as error:
        return f"0x{frame.id:02x} malformed ({error}): {frame.payload.hex(' ')}"


def encode(frame: Any) -> bytes:
    """The frame of a :class:`Packet`, :class:`Command` or server packet."""
    if not isinstance(frame, (Packet, Command, *arcos_server.SERVER_TYPES)):
        raise EncodeError(f"arcos encodes packets, not {type(frame).__name__}")
    return frame.encode()
