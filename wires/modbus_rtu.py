"""MODBUS RTU: CRC, frames, request/response PDUs and a streaming frame decoder.

One RTU frame (MODBUS over Serial Line V1.02, §2.5.1)::

    +---------+----------+----------------------+--------+--------+
    | address | function | data ...             | CRC lo | CRC hi |
    +---------+----------+----------------------+--------+--------+
      0 = broadcast, 1..247 = a server; at most 256 bytes in all
      CRC-16/MODBUS (poly 0xA001 reflected, init 0xFFFF) over address..data, low byte first

A frame ends with at least 3.5 character times of silence (t3.5), and a silence of more
than 1.5 character times inside a frame breaks it (t1.5); :func:`rtu_timing` gives both for
a line, the one place their values are defined. This module has no clock: the owner of a
:class:`RtuDecoder` tells it about a silence by calling :meth:`RtuDecoder.gap` (see there
for the resync rules).

PDUs covered: 01 read coils, 02 read discrete inputs, 03 read holding registers, 04 read
input registers, 05 write single coil, 06 write single register, 0F write multiple coils,
10 write multiple registers, 11 report server id, and exception responses (function | 0x80).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, TypeAlias

import crcmod.predefined

from core.line import LineSettings
from wires.base import DEFAULT_MAX_BUFFER, NEED_DATA, Decoder, EncodeError, FrameError, NeedData

crc16 = crcmod.predefined.mkCrcFun("modbus")  # check("123456789") == 0x4B37

BROADCAST = 0
MAX_ADU = 256
MIN_ADU = 4                     # address + function + CRC

READ_COILS, READ_DISCRETE_INPUTS, READ_HOLDING, READ_INPUT = 0x01, 0x02, 0x03, 0x04
WRITE_COIL, WRITE_REGISTER, WRITE_COILS, WRITE_REGISTERS = 0x05, 0x06, 0x0F, 0x10
REPORT_SERVER_ID = 0x11

ILLEGAL_FUNCTION, ILLEGAL_DATA_ADDRESS, ILLEGAL_DATA_VALUE, SERVER_DEVICE_FAILURE = 1, 2, 3, 4

#: Quantity limits of the read/write functions (MODBUS Application Protocol V1.1b3, §6).
MAX_COUNT = {READ_COILS: 2000, READ_DISCRETE_INPUTS: 2000, READ_HOLDING: 125,
             READ_INPUT: 125, WRITE_COILS: 1968, WRITE_REGISTERS: 123}
COIL_ON, COIL_OFF = 0xFF00, 0x0000

FUNCTION_NAMES = {
    READ_COILS: "read coils", READ_DISCRETE_INPUTS: "read discrete inputs",
    READ_HOLDING: "read holding registers", READ_INPUT: "read input registers",
    WRITE_COIL: "write single coil", WRITE_REGISTER: "write single register",
    WRITE_COILS: "write multiple coils", WRITE_REGISTERS: "write multiple registers",
    REPORT_SERVER_ID: "report server id",
}


#: Above this rate t1.5 and t3.5 are fixed (SL §2.5.1.1), the spec's relief for a receiver
#: that would otherwise time intervals of a few hundred microseconds.
FIXED_TIMING_ABOVE = 19200
T15_FIXED, T35_FIXED = 0.000750, 0.001750


@dataclass(frozen=True, slots=True)
class RtuTiming:
    """The silences of one line, in seconds: ``char`` one character, ``t15`` the longest
    silence allowed inside a frame, ``t35`` the silence that ends a frame."""

    char: float
    t15: float
    t35: float


def rtu_timing(line: LineSettings) -> RtuTiming:
    """t1.5 and t3.5 of ``line`` (MODBUS over Serial Line V1.02, §2.5.1.1): 1.5 and 3.5
    character times, fixed at 0.750 ms and 1.750 ms above 19200 baud.

    A character is the line's own (:attr:`LineSettings.char_time`, the one byte-time rule
    of the bench's pacing): 11 bits on the 8E1 or 8N2 line the spec asks for, 10 bits on the
    8N1 line most modules ship with (3.646 ms t3.5 at 9600 8N1, 4.010 ms at 9600 8E1)."""
    char = line.char_time
    if line.baud > FIXED_TIMING_ABOVE:
        return RtuTiming(char, T15_FIXED, T35_FIXED)
    return RtuTiming(char, 1.5 * char, 3.5 * char)


def crc_bytes(data: bytes) -> bytes:
    """The two CRC bytes that follow ``data`` on the wire (low byte first)."""
    return crc16(data).to_bytes(2, "little")


def encode_frame(unit: int, pdu: bytes) -> bytes:
    """``unit pdu CRC``."""
    if not 0 <= unit <= 0xFF:
        raise EncodeError(f"address {unit} is not a byte")
    if not 1 <= len(pdu) <= MAX_ADU - 3:
        raise EncodeError(f"PDU of {len(pdu)} bytes (1..{MAX_ADU - 3})")
    body = bytes([unit]) + bytes(pdu)
    return body + crc_bytes(body)


@dataclass(frozen=True, slots=True)
class Frame:
    """One CRC-checked RTU frame: address and PDU (function code first)."""

    unit: int
    pdu: bytes

    @property
    def function(self) -> int:
        return self.pdu[0]

    def encode(self) -> bytes:
        return encode_frame(self.unit, self.pdu)


# -- PDUs ---------------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class ReadRequest:
    """FC 01/02/03/04: ``count`` items from ``address``."""

    function: int
    address: int
    count: int


@dataclass(frozen=True, slots=True)
class WriteCoil:
    """FC 05; ``value`` is the raw word (only FF00 = on and 0000 = off are legal)."""

    address: int
    value: int
    function: int = WRITE_COIL

    @property
    def on(self) -> bool:
        return self.value == COIL_ON


@dataclass(frozen=True, slots=True)
class WriteRegister:
    """FC 06."""

    address: int
    value: int
    function: int = WRITE_REGISTER


@dataclass(frozen=True, slots=True)
class WriteCoils:
    """FC 0F."""

    address: int
    values: tuple[bool, ...]
    function: int = WRITE_COILS


@dataclass(frozen=True, slots=True)
class WriteRegisters:
    """FC 10."""

    address: int
    values: tuple[int, ...]
    function: int = WRITE_REGISTERS


@dataclass(frozen=True, slots=True)
class ReportServerId:
    """FC 11 request (no data)."""

    function: int = REPORT_SERVER_ID


Request: TypeAlias = ReadRequest | WriteCoil | WriteRegister | WriteCoils | WriteRegisters \
    | ReportServerId


@dataclass(frozen=True, slots=True)
class BitsReply:
    """FC 01/02 response; ``bits`` as many as requested (padding bits are zero)."""

    function: int
    bits: tuple[bool, ...]


@dataclass(frozen=True, slots=True)
class RegistersReply:
    """FC 03/04 response."""

    function: int
    values: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class WriteReply:
    """FC 05/06 (address, value echoed) and 0F/10 (address, count) responses."""

    function: int
    address: int
    value: int


@dataclass(frozen=True, slots=True)
class ServerIdReply:
    """FC 11 response: server id byte, run indicator (FF = on), then device-specific data."""

    server_id: int
    running: bool
    data: bytes
    function: int = REPORT_SERVER_ID


@dataclass(frozen=True, slots=True)
class ExceptionReply:
    """``function | 0x80``, exception code."""

    function: int
    code: int


Response: TypeAlias = BitsReply | RegistersReply | WriteReply | ServerIdReply | ExceptionReply


class ModbusException(FrameError):
    """A CRC-valid request the server must refuse with exception ``code`` (01/02/03)."""

    def __init__(self, function: int, code: int, why: str) -> None:
        super().__init__(why)
        self.function = function
        self.code = code

    def reply(self) -> ExceptionReply:
        return ExceptionReply(self.function & 0x7F, self.code)


def pack_bits(bits: tuple[bool, ...] | list[bool]) -> bytes:
    """Bit 0 = LSB of the first byte; the last byte is zero-padded."""
    out = bytearray((len(bits) + 7) // 8)
    for i, bit in enumerate(bits):
        if bit:
            out[i // 8] |= 1 << (i % 8)
    return bytes(out)


def unpack_bits(data: bytes, count: int) -> tuple[bool, ...]:
    return tuple(bool(data[i // 8] >> (i % 8) & 1) for i in range(count))


def _word(pdu: bytes, at: int) -> int:
    return pdu[at] << 8 | pdu[at + 1]


def decode_request(pdu: bytes) -> Request:
    """A request PDU; :class:`ModbusException` with the code a server answers otherwise.

    Checks, in the order of the spec's server state diagrams: unknown function → 01;
    wrong PDU length, quantity outside the function's range, byte count not matching the
    quantity, FC 05 value other than FF00/0000 → 03. Addresses are the server's business
    (02): they depend on its map.
    """
    fc = pdu[0]
    size = len(pdu)

    def bad(why: str) -> ModbusException:
        return ModbusException(fc, ILLEGAL_DATA_VALUE, why)

    if fc in (READ_COILS, READ_DISCRETE_INPUTS, READ_HOLDING, READ_INPUT):
        if size != 5:
            raise bad(f"FC{fc:02X} PDU of {size} bytes, not 5")
        count = _word(pdu, 3)
        if not 1 <= count <= MAX_COUNT[fc]:
            raise bad(f"FC{fc:02X} count {count} outside 1..{MAX_COUNT[fc]}")
        return ReadRequest(fc, _word(pdu, 1), count)
    if fc in (WRITE_COIL, WRITE_REGISTER):
        if size != 5:
            raise bad(f"FC{fc:02X} PDU of {size} bytes, not 5")
        value = _word(pdu, 3)
        if fc == WRITE_COIL:
            if value not in (COIL_ON, COIL_OFF):
                raise bad(f"FC05 value {value:04X}, not FF00/0000")
            return WriteCoil(_word(pdu, 1), value)
        return WriteRegister(_word(pdu, 1), value)
    if fc in (WRITE_COILS, WRITE_REGISTERS):
        if size < 6:
            raise bad(f"FC{fc:02X} PDU of {size} bytes")
        count, nbytes = _word(pdu, 3), pdu[5]
        want = (count + 7) // 8 if fc == WRITE_COILS else 2 * count
        if not 1 <= count <= MAX_COUNT[fc] or nbytes != want or size != 6 + nbytes:
            raise bad(f"FC{fc:02X} count {count}, byte count {nbytes}, {size - 6} data bytes")
        data = bytes(pdu[6:])
        if fc == WRITE_COILS:
            return WriteCoils(_word(pdu, 1), unpack_bits(data, count))
        return WriteRegisters(_word(pdu, 1),
                              tuple(_word(data, i) for i in range(0, nbytes, 2)))
    if fc == REPORT_SERVER_ID:
        if size != 1:
            raise bad(f"FC11 PDU of {size} bytes, not 1")
        return ReportServerId()
    raise ModbusException(fc, ILLEGAL_FUNCTION, f"function {fc:02X} not supported")


def encode_request(req: Request) -> bytes:
    """The PDU of a request (for masters and tests of masters)."""
    fc = req.function
    if isinstance(req, ReadRequest):
        return bytes([fc]) + req.address.to_bytes(2, "big") + req.count.to_bytes(2, "big")
    if isinstance(req, (WriteCoil, WriteRegister)):
        return bytes([fc]) + req.address.to_bytes(2, "big") + req.value.to_bytes(2, "big")
    if isinstance(req, WriteCoils):
        data = pack_bits(req.values)
        return bytes([fc]) + req.address.to_bytes(2, "big") \
            + len(req.values).to_bytes(2, "big") + bytes([len(data)]) + data
    if isinstance(req, WriteRegisters):
        data = b"".join(v.to_bytes(2, "big") for v in req.values)
        return bytes([fc]) + req.address.to_bytes(2, "big") \
            + len(req.values).to_bytes(2, "big") + bytes([len(data)]) + data
    if isinstance(req, ReportServerId):
        return bytes([fc])
    raise EncodeError(f"not a request: {req!r}")


def encode_response(resp: Response) -> bytes:
    """The PDU of a response."""
    if isinstance(resp, ExceptionReply):
        return bytes([resp.function | 0x80, resp.code])
    if isinstance(resp, BitsReply):
        data = pack_bits(resp.bits)
        return bytes([resp.function, len(data)]) + data
    if isinstance(resp, RegistersReply):
        if any(not 0 <= v <= 0xFFFF for v in resp.values):
            raise EncodeError(f"register value outside 0..65535 in {resp.values}")
        data = b"".join(v.to_bytes(2, "big") for v in resp.values)
        return bytes([resp.function, len(data)]) + data
    if isinstance(resp, WriteReply):
        return bytes([resp.function]) + resp.address.to_bytes(2, "big") \
            + resp.value.to_bytes(2, "big")
    if isinstance(resp, ServerIdReply):
        data = bytes([resp.server_id, 0xFF if resp.running else 0x00]) + resp.data
        return bytes([REPORT_SERVER_ID, len(data)]) + data
    raise EncodeError(f"not a response: {resp!r}")


def decode_response(pdu: bytes, count: int | None = None) -> Response:
    """A response PDU (``count``: the number of bits asked for, for FC 01/02).

    Raises :class:`FrameError` for a PDU that is not a well-formed response.
    """
    fc = pdu[0]
    if fc & 0x80:
        if len(pdu) != 2:
            raise FrameError(f"exception PDU of {len(pdu)} bytes")
        return ExceptionReply(fc & 0x7F, pdu[1])
    if fc in (READ_COILS, READ_DISCRETE_INPUTS, READ_HOLDING, READ_INPUT, REPORT_SERVER_ID):
        if len(pdu) < 2 or len(pdu) != 2 + pdu[1]:
            raise FrameError(f"FC{fc:02X} byte count does not match the PDU")
        data = bytes(pdu[2:])
        if fc in (READ_COILS, READ_DISCRETE_INPUTS):
            return BitsReply(fc, unpack_bits(data, 8 * len(data) if count is None else count))
        if fc == REPORT_SERVER_ID:
            if len(data) < 2:
                raise FrameError("FC11 reply without server id and run indicator")
            return ServerIdReply(data[0], data[1] == 0xFF, data[2:])
        if len(data) % 2:
            raise FrameError(f"FC{fc:02X} odd byte count")
        return RegistersReply(fc, tuple(_word(data, i) for i in range(0, len(data), 2)))
    if fc in (WRITE_COIL, WRITE_REGISTER, WRITE_COILS, WRITE_REGISTERS):
        if len(pdu) != 5:
            raise FrameError(f"FC{fc:02X} reply of {len(pdu)} bytes")
        return WriteReply(fc, _word(pdu, 1), _word(pdu, 3))
    raise FrameError(f"function {fc:02X} unknown")


# -- the frame length table ---------------------------------------------------------------

#: Which length table a decoder uses; ``none``: no table, a frame is a whole segment (the
#: bytes between two silences), as a receiver that frames on silences alone takes it.
Direction: TypeAlias = Literal["request", "response", "both", "none"]


def _request_length(buf: bytearray) -> int | None:
    fc = buf[1]
    if fc in (1, 2, 3, 4, 5, 6, 8):
        return 8
    if fc in (7, 0x0B, 0x0C, 0x11):
        return 4
    if fc in (0x0F, 0x10):
        return 9 + buf[6] if len(buf) >= 7 else None
    return None


def _response_length(buf: bytearray) -> int | None:
    fc = buf[1]
    if fc & 0x80:
        return 5
    if fc in (1, 2, 3, 4, 0x0C, 0x11):
        return 5 + buf[2] if len(buf) >= 3 else None
    if fc in (5, 6, 8, 0x0B, 0x0F, 0x10):
        return 8
    if fc == 7:
        return 5
    return None


def frame_lengths(buf: bytearray, direction: Direction = "both") -> list[int]:
    """The lengths a frame at the front of ``buf`` may have, as far as known yet."""
    if len(buf) < 2:
        return []
    found = []
    if direction in ("request", "both"):
        found.append(_request_length(buf))
    if direction in ("response", "both"):
        found.append(_response_length(buf))
    return sorted({n for n in found if n is not None})


class RtuDecoder(Decoder[Frame]):
    """Frames from an RTU byte stream; the owner reports each t3.5 silence with :meth:`gap`.

    Rules (all bytes between two gaps are one *segment*, as on a real line):

    * a frame is taken as soon as the function code's length table (``direction``:
      request, response or both) says it is complete and its CRC is good, so frames that
      arrive back to back without a gap come out one by one; with ``none`` there is no
      table and a frame is only ever a whole segment, taken at its gap;
    * otherwise the decoder waits; at :meth:`gap` whatever is left of the segment is one
      frame candidate: with 4+ bytes and a good CRC it is a frame (a function this table
      does not know, or a reply on the wire), else it is one error and all of its bytes are
      discarded;
    * hunting is only ever at the start of a segment or right after a frame: garbage in
      front of a valid frame makes the whole segment corrupt, as on a real line;
    * a segment that grows beyond 256 bytes without a gap is one error and discarded.

    Garbage and partial frames therefore cost at most their own segment: the first valid
    frame after the next gap is always decoded.
    """

    def __init__(self, direction: Direction = "both",
                 max_buffer: int = DEFAULT_MAX_BUFFER) -> None:
        super().__init__(max_buffer)
        self.direction = direction
        self._closed = 0  # bytes at the front that ended before the last gap()

    def gap(self) -> None:
        """A t3.5 silence: every byte buffered so far belongs to a finished segment."""
        self._closed = len(self._buffer)

    def discard(self) -> int:
        """Drop the bytes of the open segment (not yet closed by a gap) as one error: a
        frame broken by a silence of more than t1.5 (SL §2.5.1.1). Returns how many."""
        size = len(self._buffer) - self._closed
        if size > 0:
            del self._buffer[self._closed:]
            self.stats.errors += 1
            self.stats.discarded_bytes += size
        return max(size, 0)

    @property
    def mid_frame(self) -> bool:
        """True while bytes are buffered that a gap would close."""
        return len(self._buffer) > self._closed

    def _dropped_oldest(self, count: int) -> None:
        self._closed = max(0, self._closed - count)

    def _take(self, buf: bytearray, size: int) -> Frame:
        frame = Frame(buf[0], bytes(buf[1:size - 2]))
        del buf[:size]
        self._closed = max(0, self._closed - size)
        return frame

    def _parse(self, buf: bytearray) -> Frame | NeedData:
        if not buf:
            return NEED_DATA
        for size in frame_lengths(buf, self.direction):
            if MIN_ADU <= size <= len(buf) and crc16(bytes(buf[:size])) == 0:
                return self._take(buf, size)
        if self._closed:
            size = self._closed
            if size >= MIN_ADU and crc16(bytes(buf[:size])) == 0:
                return self._take(buf, size)
            del buf[:size]
            self._closed = 0
            raise FrameError(f"{size}-byte segment is not a frame (CRC or length)")
        if len(buf) > MAX_ADU:
            size = len(buf)
            del buf[:size]
            raise FrameError(f"{size} bytes without a silence")
        return NEED_DATA


def annotate(frame: Frame) -> str:
    """One line: address, function name and the PDU's fields."""
    fc = frame.function
    head = f"modbus @{frame.unit}"
    if fc & 0x80:
        code = frame.pdu[1] if len(frame.pdu) > 1 else None
        return f"{head} exception FC{fc & 0x7F:02X} code {code:02X}" if code is not None \
            else f"{head} exception FC{fc & 0x7F:02X}"
    name = FUNCTION_NAMES.get(fc, f"FC{fc:02X}")
    try:
        req = decode_request(frame.pdu)
    except FrameError:
        req = None
    if isinstance(req, ReadRequest):
        return f"{head} {name} addr {req.address} count {req.count}"
    if isinstance(req, (WriteCoil, WriteRegister)):
        return f"{head} {name} addr {req.address} value {req.value:04X}"
    if isinstance(req, (WriteCoils, WriteRegisters)):
        return f"{head} {name} addr {req.address} values {list(map(int, req.values))}"
    return f"{head} {name} {frame.pdu[1:].hex(' ')}".rstrip()
