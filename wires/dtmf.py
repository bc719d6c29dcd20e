"""Ultrasonic beacons identified by DTMF: the key tables and the two wires around them.

Every beacon sends its own DTMF key as a 40 kHz-carried tone burst; the robot's receiver
board decodes it with an MT8870 and reports each detection to the kinematic MCU.

DTMF (ITU-T Q.23) and the MT8870's output code (MT8870D datasheet, Table 1 "Functional
Decode Table")::

             1209   1336   1477   1633 Hz       key  Q4..Q1     key  Q4..Q1
     697 Hz    1      2      3      A            1   0001        9   1001
     770 Hz    4      5      6      B            2   0010        0   1010
     852 Hz    7      8      9      C           ...              *   1011
     941 Hz    *      0      #      D            8   1000        #   1100
                                                                 A..C 1101..1111, D 0000

Strobe wire (our design): base station -> beacons on an RS-485 multidrop line,
:data:`STROBE_BAUD` 8N1. CRC-8/MAXIM over addr..payload, not the sync byte::

    request (base station -> beacon)            reply (beacon -> base station)
    +------+------+-----+-----+---------+------+  +------+------+----------+-----+---------+------+
    | 0xA5 | addr | cmd | len | payload | crc8 |  | 0x5A | addr | cmd|0x80 | len | payload | crc8 |
    +------+------+-----+-----+---------+------+  +------+------+----------+-----+---------+------+
      addr 1..30 = a beacon, 0 = broadcast (SET only); len 0..8

    FIRE 0x01  [burst_ms u8 1..255, seq u8]       no reply; fires on the frame's last byte
    PING 0x02  []                              -> [key ASCII, level_db u8, firmware u8]
    SET  0x03  [key ASCII, level_db u8]        -> [] (ack; none after a broadcast)

Receiver wire (our design): receiver board -> kinematic MCU, :data:`RX_BAUD` 8N1, one
frame when the MT8870's StD rises. CRC-8/MAXIM over flags..dt, not the sync byte::

    +------+-------+------+-----+------------+-----------+------+
    | 0xD7 | flags | code | seq | itd i16 LE | dt u32 LE | crc8 |    11 bytes
    +------+-------+------+-----+------------+-----------+------+
      flags bit0 ITD_VALID, bit1 DT_VALID, bit2 OVERRUN, bits 3..7 reserved (0)
      code  MT8870 Q4..Q1 in the low nibble, high nibble 0
      itd   t(mic B) - t(mic A) in us, A = left microphone: positive = source to the left
      dt    us from the last sync event (end of a radio frame to the robot) to StD rising

Decoders check framing and CRC only; :func:`validate` checks what a frame means and raises
:class:`~wires.base.FrameError`, so a device can count invalid frames apart from CRC
errors. :func:`encode` refuses what :func:`validate` refuses unless ``strict=False``
(for fault injection: then only what fits on the wire is checked).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeAlias

import crcmod.predefined

from core.line import LineSettings
from wires.base import NEED_DATA, Decoder, EncodeError, FrameError, NeedData

#: CRC-8/MAXIM (Dallas 1-Wire): poly 0x31 reflected, init 0x00, no final XOR;
#: check value crc8(b"123456789") == 0xA1.
crc8 = crcmod.predefined.mkPredefinedCrcFun("crc-8-maxim")

# -- DTMF and the MT8870 code --------------------------------------------------------------

ROW_HZ = (697, 770, 852, 941)
COL_HZ = (1209, 1336, 1477, 1633)
KEYS = ("123A", "456B", "789C", "*0#D")   # KEYS[row][col]

#: key -> (row Hz, column Hz), ITU-T Q.23.
TONES: dict[str, tuple[int, int]] = {
    key: (row_hz, col_hz)
    for row_hz, row in zip(ROW_HZ, KEYS)
    for col_hz, key in zip(COL_HZ, row)
}

#: key -> MT8870 output Q4..Q1 (MT8870D datasheet Table 1); note '0' is 10 and 'D' is 0.
MT8870_CODE: dict[str, int] = {
    **{str(n): n for n in range(1, 10)},
    "0": 10, "*": 11, "#": 12, "A": 13, "B": 14, "C": 15, "D": 0,
}
_KEY_OF_CODE = {code: key for key, code in MT8870_CODE.items()}


def key_of_code(code: int) -> str:
    """The key whose MT8870 code is ``code``; ``ValueError`` outside 0..15."""
    try:
        return _KEY_OF_CODE[code]
    except (KeyError, TypeError):
        raise ValueError(f"MT8870 code {code!r} is not in 0..15") from None


def _is_key_byte(value: int) -> bool:
    return 0 <= value <= 0x7F and chr(value) in TONES


# -- strobe wire ---------------------------------------------------------------------------

STROBE_BAUD = 19200
REQUEST_SYNC, REPLY_SYNC = 0xA5, 0x5A
REPLY_BIT = 0x80                # set in a reply's cmd byte
BROADCAST = 0
MAX_ADDR = 30
MAX_LEN = 8
STROBE_OVERHEAD = 5             # sync, addr, cmd, len, crc8

FIRE, PING, SET = 0x01, 0x02, 0x03
COMMAND_NAMES = {FIRE: "fire", PING: "ping", SET: "set"}
#: payload length of each request and of its reply (None: the command has no reply).
REQUEST_LEN = {FIRE: 2, PING: 0, SET: 2}
REPLY_LEN: dict[int, int | None] = {FIRE: None, PING: 3, SET: 0}

#: A FIRE request on the wire: A5 addr 01 02 burst seq crc8. The beacon fires when the last
#: byte is in, FIRE_FRAME_SECONDS (7 * 10 / 19200 = 3.646 ms) after the first start bit.
FIRE_FRAME_BYTES = 7
FIRE_FRAME_SECONDS = FIRE_FRAME_BYTES * LineSettings(STROBE_BAUD).char_time


@dataclass(frozen=True, slots=True)
class StrobeRequest:
    """Base station -> beacon ``addr`` (0 = broadcast)."""

    addr: int
    cmd: int
    payload: bytes = b""


@dataclass(frozen=True, slots=True)
class StrobeReply:
    """Beacon ``addr`` -> base station; ``cmd`` is the byte on the wire (request | 0x80)."""

    addr: int
    cmd: int
    payload: bytes = b""


StrobeFrame: TypeAlias = StrobeRequest | StrobeReply


def fire(addr: int, burst_ms: int = 100, seq: int = 0) -> StrobeRequest:
    """FIRE: beacon ``addr`` sends a ``burst_ms`` tone burst; ``seq`` tags the shot."""
    if not 1 <= burst_ms <= 0xFF:
        raise EncodeError(f"burst of {burst_ms} ms outside 1..255")
    if not 0 <= seq <= 0xFF:
        raise EncodeError(f"seq {seq} is not a byte")
    return StrobeRequest(addr, FIRE, bytes([burst_ms, seq]))


def ping(addr: int) -> StrobeRequest:
    """PING: beacon ``addr`` replies with its key, level and firmware version."""
    return StrobeRequest(addr, PING)


def set_level(addr: int, key: str, level_db: int) -> StrobeRequest:
    """SET: beacon ``addr`` (0 = all) sends DTMF ``key`` at ``level_db``."""
    if key not in TONES:
        raise EncodeError(f"{key!r} is not a DTMF key")
    if not 0 <= level_db <= 0xFF:
        raise EncodeError(f"level {level_db} dB is not a byte")
    return StrobeRequest(addr, SET, key.encode("ascii") + bytes([level_db]))


def pong(addr: int, key: str, level_db: int, firmware: int) -> StrobeReply:
    """A beacon's reply to PING."""
    if key not in TONES:
        raise EncodeError(f"{key!r} is not a DTMF key")
    if not (0 <= level_db <= 0xFF and 0 <= firmware <= 0xFF):
        raise EncodeError(f"level {level_db} or firmware {firmware} is not a byte")
    payload = key.encode("ascii") + bytes([level_db, firmware])
    return StrobeReply(addr, PING | REPLY_BIT, payload)


def ack(addr: int) -> StrobeReply:
    """A beacon's reply to SET."""
    return StrobeReply(addr, SET | REPLY_BIT)


def _validate_strobe(frame: StrobeFrame) -> None:
    addr, cmd, payload = frame.addr, frame.cmd & ~REPLY_BIT, frame.payload
    reply = isinstance(frame, StrobeReply)
    if bool(frame.cmd & REPLY_BIT) != reply:
        raise FrameError(f"cmd 0x{frame.cmd:02x} has bit 7 "
                         f"{'clear in a reply' if reply else 'set in a request'}")
    name = COMMAND_NAMES.get(cmd)
    if name is None:
        raise FrameError(f"unknown command 0x{frame.cmd:02x}")
    low = 1 if reply else BROADCAST
    if not low <= addr <= MAX_ADDR:
        raise FrameError(f"address {addr} outside {low}..{MAX_ADDR}")
    want = REPLY_LEN[cmd] if reply else REQUEST_LEN[cmd]
    if want is None:
        raise FrameError(f"{name} has no reply")
    if len(payload) != want:
        kind = "reply" if reply else "request"
        raise FrameError(f"{name} {kind} payload of {len(payload)} bytes, not {want}")
    if not reply and addr == BROADCAST and cmd != SET:
        raise FrameError(f"{name} cannot be broadcast")
    if cmd == FIRE and payload[0] == 0:
        raise FrameError("fire burst of 0 ms")
    if (cmd == SET and not reply or cmd == PING and reply) and not _is_key_byte(payload[0]):
        raise FrameError(f"key byte 0x{payload[0]:02x} is not a DTMF key")


def _encode_strobe(frame: StrobeFrame, strict: bool) -> bytes:
    reply = isinstance(frame, StrobeReply)
    if not 0 <= frame.addr <= 0xFF:
        raise EncodeError(f"address {frame.addr} is not a byte")
    low, high = (REPLY_BIT, 0xFF) if reply else (0, REPLY_BIT - 1)
    if not low <= frame.cmd <= high:
        raise EncodeError(f"{'reply' if reply else 'request'} cmd {frame.cmd} outside "
                          f"0x{low:02x}..0x{high:02x}")
    if len(frame.payload) > MAX_LEN:
        raise EncodeError(f"payload of {len(frame.payload)} bytes exceeds {MAX_LEN}")
    if strict:
        try:
            _validate_strobe(frame)
        except FrameError as error:
            raise EncodeError(str(error)) from None
    body = bytes([frame.addr, frame.cmd, len(frame.payload)]) + bytes(frame.payload)
    return bytes([REPLY_SYNC if reply else REQUEST_SYNC]) + body + bytes([crc8(body)])


def _skip_to(buf: bytearray, syncs: bytes) -> int:
    """Offset of the first byte in ``syncs`` (``len(buf)`` if none)."""
    return next((i for i, byte in enumerate(buf) if byte in syncs), len(buf))


class StrobeDecoder(Decoder[StrobeFrame]):
    """Requests and replies from a strobe line (both directions share the wire).

    * Bytes before a sync byte (0xA5 or 0x5A) are line noise: discarded, not errors.
    * A len above 8, a bad CRC, or a cmd whose bit 7 disagrees with the sync byte (set in
      replies only) is one error and costs only the sync byte: hunting resumes at the next
      byte, so a good frame that starts inside the bad one is still found.
    * A sync byte in noise makes the decoder wait for the frame it announces; when that
      "frame" ends inside a real one, its CRC fails and the real one is found. The real one
      is lost only if the false frame's CRC matches by chance (1 in 256).
    """

    def _parse(self, buf: bytearray) -> StrobeFrame | NeedData:
        skipped = _skip_to(buf, bytes([REQUEST_SYNC, REPLY_SYNC]))
        del buf[:skipped]
        frame = self._frame(buf)
        if frame is not NEED_DATA:  # the base counts what NEED_DATA and errors remove
            self.stats.discarded_bytes += skipped
        return frame

    @staticmethod
    def _frame(buf: bytearray) -> StrobeFrame | NeedData:
        if len(buf) < 4:
            return NEED_DATA
        length = buf[3]
        if length > MAX_LEN:
            del buf[:1]
            raise FrameError(f"len {length} exceeds {MAX_LEN}")
        size = STROBE_OVERHEAD + length
        if len(buf) < size:
            return NEED_DATA
        body = bytes(buf[1:size - 1])
        if crc8(body) != buf[size - 1]:
            sent = buf[size - 1]
            del buf[:1]
            raise FrameError(f"bad crc8 {sent:02x}, computed {crc8(body):02x}")
        reply = buf[0] == REPLY_SYNC
        if bool(body[1] & REPLY_BIT) != reply:
            del buf[:1]
            where = "clear in a reply" if reply else "set in a request"
            raise FrameError(f"cmd byte 0x{body[1]:02x} has bit 7 {where}")
        del buf[:size]
        if reply:
            return StrobeReply(body[0], body[1], body[3:])
        return StrobeRequest(body[0], body[1], body[3:])


# -- receiver wire ---------------------------------------------------------------------------

RX_BAUD = 9600
DETECTION_SYNC = 0xD7
DETECTION_BYTES = 11
ITD_VALID, DT_VALID, OVERRUN = 0x01, 0x02, 0x04
RESERVED_FLAGS = 0xFF & ~(ITD_VALID | DT_VALID | OVERRUN)
ITD_MIN, ITD_MAX = -0x8000, 0x7FFF
DT_MAX = 0xFFFF_FFFF


@dataclass(frozen=True, slots=True)
class Detection:
    """One MT8870 detection (StD rising) as the receiver board reports it.

    ``itd_us`` is meaningful only with :attr:`itd_valid`, ``dt_us`` only with
    :attr:`dt_valid` (the board sends 0 otherwise; without it the MCU time-stamps the
    frame's arrival itself).
    """

    flags: int
    code: int
    seq: int
    itd_us: int = 0
    dt_us: int = 0

    @property
    def key(self) -> str:
        """The DTMF key (``ValueError`` if ``code`` is outside 0..15)."""
        return key_of_code(self.code)

    @property
    def itd_valid(self) -> bool:
        return bool(self.flags & ITD_VALID)

    @property
    def dt_valid(self) -> bool:
        return bool(self.flags & DT_VALID)

    @property
    def overrun(self) -> bool:
        return bool(self.flags & OVERRUN)


def detection(key: str, seq: int, itd_us: int | None = None, dt_us: int | None = None,
              overrun: bool = False) -> Detection:
    """A detection of ``key``; a ``None`` itd or dt leaves its valid flag clear."""
    if key not in MT8870_CODE:
        raise EncodeError(f"{key!r} is not a DTMF key")
    flags = (ITD_VALID if itd_us is not None else 0) | (DT_VALID if dt_us is not None else 0) \
        | (OVERRUN if overrun else 0)
    return Detection(flags, MT8870_CODE[key], seq, itd_us or 0, dt_us or 0)


def _validate_detection(frame: Detection) -> None:
    if frame.flags & RESERVED_FLAGS:
        raise FrameError(f"reserved flag bits set in 0x{frame.flags:02x}")
    if frame.code & 0xF0:
        raise FrameError(f"code 0x{frame.code:02x} has a nonzero high nibble")


def _encode_detection(frame: Detection, strict: bool) -> bytes:
    for name, value in (("flags", frame.flags), ("code", frame.code), ("seq", frame.seq)):
        if not 0 <= value <= 0xFF:
            raise EncodeError(f"{name} {value} is not a byte")
    if not ITD_MIN <= frame.itd_us <= ITD_MAX:
        raise EncodeError(f"itd {frame.itd_us} us outside {ITD_MIN}..{ITD_MAX}")
    if not 0 <= frame.dt_us <= DT_MAX:
        raise EncodeError(f"dt {frame.dt_us} us outside 0..{DT_MAX}")
    if strict:
        try:
            _validate_detection(frame)
        except FrameError as error:
            raise EncodeError(str(error)) from None
    body = bytes([frame.flags, frame.code, frame.seq]) \
        + frame.itd_us.to_bytes(2, "little", signed=True) + frame.dt_us.to_bytes(4, "little")
    return bytes([DETECTION_SYNC]) + body + bytes([crc8(body)])


class DetectionDecoder(Decoder[Detection]):
    """Detections from the receiver wire.

    Bytes before 0xD7 are line noise (discarded, not errors). A bad CRC is one error and
    costs only the sync byte, so a good frame that starts inside the bad one is found; a
    0xD7 in noise within 10 bytes of a good frame loses that frame only if the false
    frame's CRC matches by chance (1 in 256).
    """

    def _parse(self, buf: bytearray) -> Detection | NeedData:
        skipped = _skip_to(buf, bytes([DETECTION_SYNC]))
        del buf[:skipped]
        frame = self._frame(buf)
        if frame is not NEED_DATA:
            self.stats.discarded_bytes += skipped
        return frame

    @staticmethod
    def _frame(buf: bytearray) -> Detection | NeedData:
        if len(buf) < DETECTION_BYTES:
            return NEED_DATA
        body = bytes(buf[1:DETECTION_BYTES - 1])
        sent = buf[DETECTION_BYTES - 1]
        if crc8(body) != sent:
            del buf[:1]
            raise FrameError(f"bad crc8 {sent:02x}, computed {crc8(body):02x}")
        del buf[:DETECTION_BYTES]
        return Detection(body[0], body[1], body[2],
                         int.from_bytes(body[3:5], "little", signed=True),
                         int.from_bytes(body[5:9], "little"))


# -- both wires ------------------------------------------------------------------------------

Frame: TypeAlias = StrobeRequest | StrobeReply | Detection


def validate(frame: Frame) -> None:
    """Raise :class:`FrameError` if a (CRC-valid) frame breaks the protocol's rules."""
    if isinstance(frame, Detection):
        _validate_detection(frame)
    else:
        _validate_strobe(frame)


def encode(frame: Frame, *, strict: bool = True) -> bytes:
    """The frame's bytes, sync byte and CRC included.

    :class:`EncodeError` if a field does not fit its bytes, or (``strict``) if
    :func:`validate` would refuse the frame.
    """
    if isinstance(frame, Detection):
        return _encode_detection(frame, strict)
    if isinstance(frame, (StrobeRequest, StrobeReply)):
        return _encode_strobe(frame, strict)
    raise EncodeError(f"not a dtmf frame: {frame!r}")


def annotate(frame: Frame) -> str:
    """One line for the sniffer, e.g. ``fire beacon 3 burst 100 ms seq 7``."""
    try:
        validate(frame)
    except FrameError as error:
        return f"{_raw(frame)} (invalid: {error})"
    if isinstance(frame, Detection):
        itd = f"{frame.itd_us:+d} µs" if frame.itd_valid else "--"
        dt = f"{frame.dt_us} µs" if frame.dt_valid else "--"
        tail = " overrun" if frame.overrun else ""
        return f"key {frame.key} itd {itd} dt {dt} seq {frame.seq}{tail}"
    p = frame.payload
    if isinstance(frame, StrobeReply):
        if frame.cmd == PING | REPLY_BIT:
            return f"beacon {frame.addr} pong key {chr(p[0])} level {p[1]} dB firmware {p[2]}"
        return f"beacon {frame.addr} ack set"
    who = "all beacons" if frame.addr == BROADCAST else f"beacon {frame.addr}"
    if frame.cmd == FIRE:
        return f"fire {who} burst {p[0]} ms seq {p[1]}"
    if frame.cmd == PING:
        return f"ping {who}"
    return f"set {who} key {chr(p[0])} level {p[1]} dB"


def _raw(frame: Frame) -> str:
    if isinstance(frame, Detection):
        return (f"detection flags 0x{frame.flags:02x} code 0x{frame.code:02x} seq {frame.seq} "
                f"itd {frame.itd_us} dt {frame.dt_us}")
    kind = "reply" if isinstance(frame, StrobeReply) else "request"
    payload = frame.payload.hex(" ") or "-"
    return f"strobe {kind} addr {frame.addr} cmd 0x{frame.cmd:02x} payload {payload}"
