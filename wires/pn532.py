"""The NXP PN532 NFC reader's host link (HSU, i.e. UART) and the NTAG21x tag constants.

Sources: NXP UM0701-02 "PN532 User Manual" (frames, commands, status codes), the client code
that implements it (nfcpy 1.0.4 ``src/nfc/clf/pn53x.py`` and ``pn532.py``;
Adafruit_CircuitPython_PN532 ``adafruit_pn532/adafruit_pn532.py`` and ``uart.py``; libnfc
``libnfc/chips/pn53x.c`` and ``libnfc/drivers/pn532_uart.c``), the NTAG213/215/216 datasheet
(tag commands and memory) and ISO/IEC 14443-3 (CRC_A). Frames, both directions::

    normal     00 | 00 FF | LEN | LCS | TFI PD0..PDn | DCS | 00       LEN = 1 + n+1 <= 255
    extended   00 | 00 FF | FF FF | LENM LENL | LCS | TFI PD0..PDn | DCS | 00
    ACK        00 00 FF 00 FF 00
    NACK       00 00 FF FF 00 00          (host: "send your last response again")
    error      00 00 FF 01 FF 7F 81 00    (PN532: application-level syntax error)

    LCS: (LEN + LCS) & 0xFF == 0, extended (LENM + LENL + LCS) & 0xFF == 0
    DCS: (TFI + PD0 + ... + PDn + DCS) & 0xFF == 0
    TFI: D4 host -> PN532, D5 PN532 -> host; PD0 = command code, a response's = command + 1

The first 00 (preamble) and the last 00 (postamble) are not part of a frame for
:class:`Pn532Decoder`: it hunts for the start code ``00 FF``, so HSU wake-up bytes
(``55 55 00 ...``), long preambles and postambles are all idle fill.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TypeAlias

from wires.base import NEED_DATA, Decoder, EncodeError, FrameError, NeedData

# -- frames --------------------------------------------------------------------------------

TFI_HOST = 0xD4
TFI_CHIP = 0xD5
TFI_ERROR = 0x7F

PREAMBLE = b"\x00"
START_CODE = b"\x00\xff"
POSTAMBLE = b"\x00"
ACK = bytes.fromhex("0000FF00FF00")
NACK = bytes.fromhex("0000FFFF0000")
ERROR_FRAME = bytes.fromhex("0000FF01FF7F8100")

#: LEN counts TFI and data; a normal frame holds up to 255, an extended one up to 65535.
MAX_NORMAL_LEN = 0xFF
MAX_LEN = 0xFFFF

#: The link's power-on speed, 8N1 (UM0701-02; every client opens at it).
HSU_BAUD = 115200

# -- commands (UM0701-02 section 7) ---------------------------------------------------------

DIAGNOSE = 0x00
GET_FIRMWARE_VERSION = 0x02
GET_GENERAL_STATUS = 0x04
READ_REGISTER = 0x06
WRITE_REGISTER = 0x08
SET_SERIAL_BAUDRATE = 0x10
SET_PARAMETERS = 0x12
SAM_CONFIGURATION = 0x14
POWER_DOWN = 0x16
RF_CONFIGURATION = 0x32
IN_DATA_EXCHANGE = 0x40
IN_COMMUNICATE_THRU = 0x42
IN_DESELECT = 0x44
IN_LIST_PASSIVE_TARGET = 0x4A
IN_RELEASE = 0x52
IN_AUTO_POLL = 0x60

COMMAND_NAMES: dict[int, str] = {
    DIAGNOSE: "Diagnose",
    GET_FIRMWARE_VERSION: "GetFirmwareVersion",
    GET_GENERAL_STATUS: "GetGeneralStatus",
    READ_REGISTER: "ReadRegister",
    WRITE_REGISTER: "WriteRegister",
    SET_SERIAL_BAUDRATE: "SetSerialBaudrate",
    SET_PARAMETERS: "SetParameters",
    SAM_CONFIGURATION: "SAMConfiguration",
    POWER_DOWN: "PowerDown",
    RF_CONFIGURATION: "RFConfiguration",
    IN_DATA_EXCHANGE: "InDataExchange",
    IN_COMMUNICATE_THRU: "InCommunicateThru",
    IN_DESELECT: "InDeselect",
    IN_LIST_PASSIVE_TARGET: "InListPassiveTarget",
    IN_RELEASE: "InRelease",
    IN_AUTO_POLL: "InAutoPoll",
}

#: SetSerialBaudrate's BR parameter -> bit/s.
BAUD_RATES = {0: 9600, 1: 19200, 2: 38400, 3: 57600, 4: 115200, 5: 230400, 6: 460800,
              7: 921600, 8: 1288000}

#: GetFirmwareVersion's answer: IC 0x32 (PN532), version 1, revision 6, support 7
#: (ISO 18092 | ISO/IEC 14443 type B | type A). nfcpy requires IC == 0x32.
FIRMWARE = bytes.fromhex("32010607")

# -- status byte (InDataExchange, InCommunicateThru, InDeselect, InRelease, PowerDown) ------

STATUS_ERROR_MASK = 0x3F   # bits 0..5: error code
STATUS_MI = 0x40           # bit 6: more information (chained data follows)
STATUS_NAD = 0x80          # bit 7: NAD present

STATUS_OK = 0x00
STATUS_TIMEOUT = 0x01
STATUS_CRC = 0x02
STATUS_PARITY = 0x03
STATUS_BIT_COUNT = 0x04
STATUS_FRAMING = 0x05
STATUS_BIT_COLLISION = 0x06
STATUS_BUFFER_SIZE = 0x07
STATUS_RF_BUFFER_OVERFLOW = 0x09
STATUS_RF_FIELD_TIMEOUT = 0x0A
STATUS_RF_PROTOCOL = 0x0B
STATUS_OVERHEATED = 0x0D
STATUS_INTERNAL_BUFFER_OVERFLOW = 0x0E
STATUS_INVALID_PARAMETER = 0x10
STATUS_UNSUPPORTED = 0x12
STATUS_FORMAT = 0x13
STATUS_AUTHENTICATION = 0x14
STATUS_UID_CHECK = 0x23
STATUS_DEP_STATE = 0x25
STATUS_NOT_ALLOWED = 0x26
STATUS_NOT_ACCEPTABLE = 0x27
STATUS_RELEASED = 0x29
STATUS_CARD_EXCHANGED = 0x2A
STATUS_CARD_DISAPPEARED = 0x2B
STATUS_NFCID3_MISMATCH = 0x2C
STATUS_OVER_CURRENT = 0x2D
STATUS_NAD_MISSING = 0x2E

STATUS_NAMES: dict[int, str] = {
    STATUS_OK: "ok",
    STATUS_TIMEOUT: "timeout (target did not answer)",
    STATUS_CRC: "CRC error",
    STATUS_PARITY: "parity error",
    STATUS_BIT_COUNT: "erroneous bit count in anticollision",
    STATUS_FRAMING: "Mifare framing error",
    STATUS_BIT_COLLISION: "abnormal bit collision",
    STATUS_BUFFER_SIZE: "insufficient communication buffer",
    STATUS_RF_BUFFER_OVERFLOW: "RF buffer overflow",
    STATUS_RF_FIELD_TIMEOUT: "RF field not activated in time",
    STATUS_RF_PROTOCOL: "RF protocol error",
    STATUS_OVERHEATED: "overheated",
    STATUS_INTERNAL_BUFFER_OVERFLOW: "internal buffer overflow",
    STATUS_INVALID_PARAMETER: "invalid parameter",
    STATUS_UNSUPPORTED: "unsupported command from initiator",
    STATUS_FORMAT: "format error",
    STATUS_AUTHENTICATION: "Mifare authentication error",
    STATUS_UID_CHECK: "UID check byte wrong",
    STATUS_DEP_STATE: "invalid DEP state",
    STATUS_NOT_ALLOWED: "operation not allowed in this configuration",
    STATUS_NOT_ACCEPTABLE: "command not acceptable in the current context",
    STATUS_RELEASED: "target released by initiator",
    STATUS_CARD_EXCHANGED: "type B card ID does not match (card exchanged)",
    STATUS_CARD_DISAPPEARED: "type B card disappeared",
    STATUS_NFCID3_MISMATCH: "NFCID3 mismatch",
    STATUS_OVER_CURRENT: "over-current",
    STATUS_NAD_MISSING: "NAD missing",
}

# -- NTAG21x (NTAG213/215/216 datasheet; nfcpy ``tag/tt2_nxp.py``) ---------------------------

NTAG_READ = 0x30          # READ page -> 16 bytes (4 pages, wrapping past the last page)
NTAG_WRITE = 0xA2         # WRITE page d0 d1 d2 d3 -> 4-bit ACK
NTAG_GET_VERSION = 0x60   # -> 8 bytes
NTAG_ACK = 0x0A           # 4-bit ACK
NTAG_NAK = 0x00           # 4-bit NAK "invalid argument"

NTAG_VERSIONS = {
    "ntag213": bytes.fromhex("0004040201000F03"),
    "ntag215": bytes.fromhex("0004040201001103"),
    "ntag216": bytes.fromhex("0004040201001303"),
}
NTAG_PAGES = {"ntag213": 45, "ntag215": 135, "ntag216": 231}
#: Capability Container (page 3): E1 = NDEF magic, 10 = mapping 1.0, data area / 8, 00 = r/w.
NTAG_CC = {
    "ntag213": bytes.fromhex("E1101200"),
    "ntag215": bytes.fromhex("E1103E00"),
    "ntag216": bytes.fromhex("E1106D00"),
}


def crc_a(data: bytes) -> bytes:
    """ISO/IEC 14443-3 CRC_A of ``data``: two bytes, least significant first.

    Initial value 0x6363, polynomial x^16 + x^12 + x^5 + 1 processed reflected (0x8408),
    no final XOR. ``crc_a(bytes(range(16))) == b"\\x77\\xf5"`` (nfcpy's tests).
    """
    crc = 0x6363
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0x8408 if crc & 1 else crc >> 1
    return crc.to_bytes(2, "little")


# -- frame types -----------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class Ack:
    """``00 00 FF 00 FF 00``: PN532 -> host "command received"; host -> PN532 "abort"."""


@dataclass(frozen=True, slots=True)
class Nack:
    """``00 00 FF FF 00 00``: host -> PN532 "send the last response again"."""


@dataclass(frozen=True, slots=True)
class ErrorFrame:
    """``00 00 FF 01 FF 7F 81 00``: the PN532 found a syntax error in a command frame."""


@dataclass(frozen=True, slots=True)
class InfoFrame:
    """An information frame: ``tfi`` (D4 host, D5 chip) and ``data`` = PD0..PDn."""

    tfi: int
    data: bytes

    @property
    def code(self) -> int:
        """PD0: the command code (host) or response code = command + 1 (chip)."""
        return self.data[0]

    @property
    def params(self) -> bytes:
        """PD1..PDn."""
        return self.data[1:]

    @property
    def extended(self) -> bool:
        """True when :func:`encode` sends it as an extended frame (LEN > 255)."""
        return 1 + len(self.data) > MAX_NORMAL_LEN


Frame: TypeAlias = Ack | Nack | ErrorFrame | InfoFrame


def _checksum(data: bytes) -> int:
    return -sum(data) & 0xFF


def encode(frame: Frame) -> bytes:
    """The frame's bytes with one 0x00 preamble and the 0x00 postamble.

    :class:`EncodeError` for an :class:`InfoFrame` with empty data, a ``tfi`` that is not a
    byte, or LEN = 1 + len(data) above 65535.
    """
    if isinstance(frame, Ack):
        return ACK
    if isinstance(frame, Nack):
        return NACK
    if isinstance(frame, ErrorFrame):
        return ERROR_FRAME
    if not isinstance(frame, InfoFrame):
        raise EncodeError(f"not a PN532 frame: {frame!r}")
    if not isinstance(frame.tfi, int) or not 0 <= frame.tfi <= 0xFF:
        raise EncodeError(f"tfi {frame.tfi!r} is not a byte")
    if not frame.data:
        raise EncodeError("an information frame needs at least a command code")
    length = 1 + len(frame.data)
    if length > MAX_LEN:
        raise EncodeError(f"LEN {length} exceeds {MAX_LEN}")
    body = bytes([frame.tfi]) + bytes(frame.data)
    if length > MAX_NORMAL_LEN:
        size = length.to_bytes(2, "big")
        head = b"\xff\xff" + size + bytes([_checksum(size)])
    else:
        head = bytes([length, _checksum(bytes([length]))])
    return PREAMBLE + START_CODE + head + body + bytes([_checksum(body)]) + POSTAMBLE


def host_command(code: int, params: bytes = b"") -> bytes:
    """A host -> PN532 command frame: ``D4 code params``."""
    if not 0 <= code <= 0xFF:
        raise EncodeError(f"command code {code} is not a byte")
    return encode(InfoFrame(TFI_HOST, bytes([code]) + bytes(params)))


def chip_response(code: int, params: bytes = b"") -> bytes:
    """A PN532 -> host response frame: ``D5 code params``; ``code`` is the command + 1."""
    if not 0 <= code <= 0xFF:
        raise EncodeError(f"response code {code} is not a byte")
    return encode(InfoFrame(TFI_CHIP, bytes([code]) + bytes(params)))


# -- decoder ---------------------------------------------------------------------------------

class Pn532Decoder(Decoder[Frame]):
    """Frames of either direction of a PN532 HSU link.

    * Every byte before a start code ``00 FF`` is idle fill (wake-up 0x55s, preambles,
      postambles, line noise): discarded, not an error. The postamble is never waited for.
    * ``00 FF 00 FF`` is an :class:`Ack`, ``00 FF FF 00`` a :class:`Nack`,
      ``00 FF FF FF LENM LENL LCS`` starts an extended frame (accepted for any LEN >= 1),
      anything else ``00 FF LEN LCS`` a normal frame.
    * A bad LCS or DCS, LEN 0, a TFI other than D4/D5/7F, a D4/D5 frame without a command
      code or a 7F frame other than the error frame is one error and costs only the start
      code's first byte: hunting resumes at the next byte, so a good frame that starts
      inside the bad one is still found.
    * Noise holding a start code with a valid LCS makes the decoder wait for the LEN + 1
      bytes it announces (up to 65537 for an extended header); the good frames inside
      are found once those bytes are in and the DCS fails. A good frame is lost only if
      the false frame's DCS passes by chance (1 in 256) with a valid TFI. ``00 FF 00 FF``
      and ``00 FF FF 00`` in noise decode as ACK/NACK: they carry no checksum.
    """

    def _parse(self, buf: bytearray) -> Frame | NeedData:
        start = buf.find(START_CODE)
        if start < 0:
            # keep a trailing 00: it may be the first half of a start code
            keep = 1 if buf and buf[-1] == 0 else 0
            del buf[:len(buf) - keep]
            return NEED_DATA
        del buf[:start]
        frame = self._frame(buf)
        if frame is not NEED_DATA:  # the base counts what NEED_DATA and errors remove
            self.stats.discarded_bytes += start
        return frame

    @staticmethod
    def _frame(buf: bytearray) -> Frame | NeedData:
        if len(buf) < 4:
            return NEED_DATA
        first, second = buf[2], buf[3]
        if first == 0x00 and second == 0xFF:
            del buf[:4]
            return Ack()
        if first == 0xFF and second == 0x00:
            del buf[:4]
            return Nack()
        if first == 0xFF and second == 0xFF:
            if len(buf) < 7:
                return NEED_DATA
            length = int.from_bytes(buf[4:6], "big")
            if (buf[4] + buf[5] + buf[6]) & 0xFF:
                sent = buf[6]
                del buf[:1]
                raise FrameError(f"bad extended LCS {sent:02x} for LEN {length}")
            head = 7
        else:
            length = first
            if (first + second) & 0xFF:
                del buf[:1]
                raise FrameError(f"bad LCS {second:02x} for LEN {length}")
            head = 4
        if length == 0:
            del buf[:1]
            raise FrameError("LEN 0")
        size = head + length + 1
        if len(buf) < size:
            return NEED_DATA
        body = bytes(buf[head:size - 1])
        if (sum(body) + buf[size - 1]) & 0xFF:
            sent = buf[size - 1]
            del buf[:1]
            raise FrameError(f"bad DCS {sent:02x}, computed {_checksum(body):02x}")
        tfi, data = body[0], body[1:]
        if tfi == TFI_ERROR:
            if data:
                del buf[:1]
                raise FrameError(f"TFI 7F frame with {len(data)} data bytes")
            del buf[:size]
            return ErrorFrame()
        if tfi not in (TFI_HOST, TFI_CHIP):
            del buf[:1]
            raise FrameError(f"unknown TFI {tfi:02x}")
        if not data:
            del buf[:1]
            raise FrameError(f"TFI {tfi:02x} frame without a command code")
        del buf[:size]
        return InfoFrame(tfi, data)


# -- annotation ------------------------------------------------------------------------------

ANNOTATE_MAX_BYTES = 32


def _hex(data: bytes) -> str:
    if len(data) > ANNOTATE_MAX_BYTES:
        return f"{data[:ANNOTATE_MAX_BYTES].hex(' ').upper()} ... ({len(data)} bytes)"
    return data.hex(" ").upper()


def annotate(frame: Frame) -> str:
    """One line, e.g. ``host InListPassiveTarget 01 00`` or ``chip InDataExchange response 00 ...``.

    Parameters are shown in hex, cut after 32 bytes; extended frames are marked.
    """
    if isinstance(frame, Ack):
        return "ACK"
    if isinstance(frame, Nack):
        return "NACK"
    if isinstance(frame, ErrorFrame):
        return "error frame (syntax error)"
    if frame.tfi == TFI_HOST:
        head = f"host {COMMAND_NAMES.get(frame.code, f'command 0x{frame.code:02X}')}"
    elif frame.tfi == TFI_CHIP:
        name = COMMAND_NAMES.get(frame.code - 1) if frame.code & 1 else None
        head = f"chip {name} response" if name else f"chip response 0x{frame.code:02X}"
    else:
        head = f"TFI 0x{frame.tfi:02X} code 0x{frame.code:02X}"
    if frame.extended:
        head += " (extended)"
    return f"{head} {_hex(frame.params)}".rstrip()
