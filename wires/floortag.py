"""What a floor RFID tag holds: position, optional look-ahead point and pheromone intensity.

One NDEF message (NFC Forum NDEF 1.0) in the tag's NDEF TLV (NFC Forum Type 2 Tag
Operation), holding one NFC Forum external type record (TNF 4, type :data:`TYPE`) whose
payload is 12 bytes, big-endian::

    off size field
     0   1   version = 1
     1   1   flags: bit0 look-ahead valid, bit1 pheromone valid, bits 2..7 reserved (0)
     2   2   x mm, int16
     4   2   y mm, int16
     6   2   look-ahead x mm, int16 (0 when absent)
     8   2   look-ahead y mm, int16 (0 when absent)
    10   1   pheromone intensity, uint8 (0 when absent)
    11   1   CRC-8 over bytes 0..10: poly 0x07, init 0, not reflected, no final XOR

Example x=1200, y=-350, look-ahead (1500, -350), pheromone 200:
``01 03 04 B0 FE A2 05 DC FE A2 C8 70``.

A phone or nfcpy writes the record behind whatever TLVs the tag already holds (NTAG213's
factory memory starts with a Lock-Control TLV, NTAG215/216's does not), so readers walk the
TLV chain (:func:`parse_user_memory`) instead of assuming offsets. With a type name of at
most 9 characters the whole NDEF TLV fits pages 4..11 on every layout (5 Lock-Control +
2 TLV head + 3 record head + 9 type + 12 payload + 1 terminator = 32 bytes): two READs.
"""

from __future__ import annotations

from dataclasses import dataclass

import crcmod.predefined

from wires.base import EncodeError, FrameError

#: The project's external type name ("<domain>:<type>"); every function takes ``type_``
#: to use another one.
TYPE = b"pra.io:ft"

VERSION = 1
PAYLOAD_BYTES = 12
LOOK_VALID = 0x01
PHEROMONE_VALID = 0x02
RESERVED_FLAGS = 0xFF & ~(LOOK_VALID | PHEROMONE_VALID)
PHEROMONE_INDEX = 10     # within the payload; the CRC byte follows it
INT16_MIN, INT16_MAX = -0x8000, 0x7FFF

#: CRC-8 (crcmod "crc-8", CRC-8/SMBUS): poly 0x07, init 0; crc8(b"123456789") == 0xF4.
crc8 = crcmod.predefined.mkPredefinedCrcFun("crc-8")

# NFC Forum Type 2 Tag TLV types
TLV_NULL = 0x00
TLV_LOCK_CONTROL = 0x01
TLV_MEMORY_CONTROL = 0x02
TLV_NDEF = 0x03
TLV_PROPRIETARY = 0xFD
TLV_TERMINATOR = 0xFE

# NDEF record header bits
MB, ME, CF, SR, IL = 0x80, 0x40, 0x20, 0x10, 0x08
TNF_MASK = 0x07
TNF_EXTERNAL = 0x04

#: NTAG213's factory Lock-Control TLV at page 4 (nfcpy ``tag/tt2_nxp.py`` NTAG213 format;
#: the same bytes in dumps of new tags).
NTAG213_LOCK_CONTROL = bytes.fromhex("0103A00C34")
#: User memory from page 4 on, in bytes (NTAG213/215/216 datasheet: pages 4..39/129/225).
USER_BYTES = {"ntag213": 144, "ntag215": 504, "ntag216": 888}
PAGE_BYTES = 4


@dataclass(frozen=True)
class FloorTag:
    """One floor tag's content; coordinates in mm (int16), pheromone 0..255."""

    x: int
    y: int
    look: tuple[int, int] | None = None
    pheromone: int | None = None
    version: int = VERSION


def _int16(name: str, value: int) -> bytes:
    if not isinstance(value, int) or not INT16_MIN <= value <= INT16_MAX:
        raise EncodeError(f"{name} {value!r} outside {INT16_MIN}..{INT16_MAX}")
    return value.to_bytes(2, "big", signed=True)


def payload(tag: FloorTag) -> bytes:
    """The 12-byte record payload; :class:`EncodeError` for a field that does not fit."""
    if not isinstance(tag.version, int) or not 0 <= tag.version <= 0xFF:
        raise EncodeError(f"version {tag.version!r} is not a byte")
    flags = 0
    look_x = look_y = 0
    if tag.look is not None:
        if len(tag.look) != 2:
            raise EncodeError(f"look-ahead {tag.look!r} is not an (x, y) pair")
        look_x, look_y = tag.look
        flags |= LOOK_VALID
    pheromone = 0
    if tag.pheromone is not None:
        if not isinstance(tag.pheromone, int) or not 0 <= tag.pheromone <= 0xFF:
            raise EncodeError(f"pheromone {tag.pheromone!r} outside 0..255")
        pheromone = tag.pheromone
        flags |= PHEROMONE_VALID
    body = bytes([tag.version, flags]) + _int16("x", tag.x) + _int16("y", tag.y) \
        + _int16("look-ahead x", look_x) + _int16("look-ahead y", look_y) + bytes([pheromone])
    return body + bytes([crc8(body)])


def parse_payload(data: bytes) -> FloorTag:
    """The tag a payload describes; :class:`FrameError` if it is not a valid version 1 one."""
    data = bytes(data)
    if len(data) != PAYLOAD_BYTES:
        raise FrameError(f"floor tag payload of {len(data)} bytes, not {PAYLOAD_BYTES}")
    if crc8(data[:-1]) != data[-1]:
        raise FrameError(f"bad floor tag CRC-8 {data[-1]:02x}, computed {crc8(data[:-1]):02x}")
    version, flags = data[0], data[1]
    if version != VERSION:
        raise FrameError(f"floor tag version {version}, only {VERSION} is known")
    if flags & RESERVED_FLAGS:
        raise FrameError(f"reserved floor tag flag bits set in {flags:02x}")

    def field(offset: int) -> int:
        return int.from_bytes(data[offset:offset + 2], "big", signed=True)

    look = (field(6), field(8)) if flags & LOOK_VALID else None
    pheromone = data[PHEROMONE_INDEX] if flags & PHEROMONE_VALID else None
    return FloorTag(field(2), field(4), look, pheromone, version)


def _type_bytes(type_: bytes) -> bytes:
    type_ = bytes(type_)
    if not 1 <= len(type_) <= 0xFF:
        raise EncodeError(f"type name of {len(type_)} bytes outside 1..255")
    return type_


def ndef_record(tag: FloorTag, type_: bytes = TYPE) -> bytes:
    """One short external record, the whole message: ``D4 <type len> 0C <type> <payload>``."""
    type_ = _type_bytes(type_)
    return bytes([MB | ME | SR | TNF_EXTERNAL, len(type_), PAYLOAD_BYTES]) + type_ \
        + payload(tag)


def ndef_tlv(tag: FloorTag, type_: bytes = TYPE) -> bytes:
    """The NDEF TLV and the terminator: ``03 <len> <record> FE`` (3-byte length above 254)."""
    record = ndef_record(tag, type_)
    if len(record) < 0xFF:
        head = bytes([TLV_NDEF, len(record)])
    else:
        head = bytes([TLV_NDEF, 0xFF]) + len(record).to_bytes(2, "big")
    return head + record + bytes([TLV_TERMINATOR])


def user_memory(tag: FloorTag, model: str = "ntag213", type_: bytes = TYPE) -> bytes:
    """The tag's bytes from page 4 on, as on a factory tag written by a phone.

    NTAG213: the factory Lock-Control TLV ``01 03 A0 0C 34``, then the NDEF TLV;
    NTAG215/216: the NDEF TLV. Padded with 00 to whole pages.
    """
    if model not in USER_BYTES:
        raise EncodeError(f"unknown tag model {model!r} (known: {', '.join(USER_BYTES)})")
    data = (NTAG213_LOCK_CONTROL if model == "ntag213" else b"") + ndef_tlv(tag, type_)
    data += bytes(-len(data) % PAGE_BYTES)
    if len(data) > USER_BYTES[model]:
        raise EncodeError(f"{len(data)} bytes exceed {model}'s {USER_BYTES[model]}")
    return data


# -- reading ---------------------------------------------------------------------------------

def _records(message: bytes, base: int) -> list[tuple[int, bytes, int, int]]:
    """(TNF, type, payload offset, payload length) of each record; offsets from ``base``."""
    records = []
    i = 0
    first = True
    while True:
        if i >= len(message):
            raise FrameError("NDEF message ends without an ME record")
        header = message[i]
        if first and not header & MB:
            raise FrameError("first NDEF record lacks MB")
        if header & CF:
            raise FrameError("chunked NDEF records are not supported")
        fixed = 2 + (1 if header & SR else 4) + (1 if header & IL else 0)
        if i + fixed > len(message):
            raise FrameError("NDEF record header truncated")
        type_len = message[i + 1]
        j = i + 2
        if header & SR:
            payload_len = message[j]
            j += 1
        else:
            payload_len = int.from_bytes(message[j:j + 4], "big")
            j += 4
        id_len = 0
        if header & IL:
            id_len = message[j]
            j += 1
        type_ = message[j:j + type_len]
        start = j + type_len + id_len
        end = start + payload_len
        if end > len(message):
            raise FrameError("NDEF record truncated")
        records.append((header & TNF_MASK, type_, base + start, payload_len))
        i = end
        first = False
        if header & ME:
            return records


class _Short(Exception):
    """The memory stops inside a TLV (at ``at``)."""


def _tlvs(data: bytes):
    """(type, offset of the value, length) of each TLV, the terminator last as
    ``(FE, offset after it, 0)`` (NULL TLVs skipped; lengths in the 1- or 3-byte form);
    :class:`_Short` when ``data`` stops inside one — the one walker both the parser and
    :func:`ndef_end` use."""
    i = 0
    while i < len(data):
        kind = data[i]
        if kind == TLV_NULL:
            i += 1
            continue
        if kind == TLV_TERMINATOR:
            yield kind, i + 1, 0
            return
        if i + 2 > len(data):
            raise _Short(f"TLV {kind:02x} at byte {i} truncated")
        length, value = data[i + 1], i + 2
        if length == 0xFF:
            if i + 4 > len(data):
                raise _Short(f"TLV {kind:02x} at byte {i} truncated")
            length, value = int.from_bytes(data[i + 2:i + 4], "big"), i + 4
        yield kind, value, length
        i = value + length


def ndef_end(data: bytes) -> int | None:
    """Bytes of memory (from page 4) needed to hold the whole NDEF TLV (or up to the
    terminator when it comes first); None when ``data`` stops before that is known — how
    a reader knows whether to READ more pages."""
    try:
        for kind, value, length in _tlvs(bytes(data)):
            if kind in (TLV_NDEF, TLV_TERMINATOR):
                return value + length
    except _Short:
        pass
    return None


def _find(data: bytes, type_: bytes) -> tuple[int, FloorTag]:
    """(offset of the payload in ``data``, the tag) of the first matching record."""
    data = bytes(data)
    wanted = bytes(type_).lower()
    seen_ndef = False
    try:
        for kind, value, length in _tlvs(data):
            if value + length > len(data):
                raise FrameError(f"TLV {kind:02x} of {length} bytes at byte {value} "
                                 "truncated")
            if kind != TLV_NDEF:
                continue  # Lock-Control, Memory-Control, proprietary and unknown TLVs
            seen_ndef = True
            if length:
                for tnf, rtype, start, size in _records(data[value:value + length], value):
                    if tnf == TNF_EXTERNAL and rtype.lower() == wanted:
                        return start, parse_payload(data[start:start + size])
    except _Short as e:
        raise FrameError(str(e)) from None
    if not seen_ndef:
        raise FrameError("no NDEF TLV in the tag's memory")
    raise FrameError(f"no external record of type {bytes(type_)!r}")


def parse_user_memory(data: bytes, type_: bytes = TYPE) -> FloorTag:
    """The tag described by memory from page 4 on (any TLV layout).

    Walks the TLVs (NULL skipped; Lock-Control, Memory-Control, proprietary and unknown ones
    skipped by their length; NDEF parsed; terminator ends) and decodes the first external
    record whose type is ``type_`` (compared ignoring ASCII case). :class:`FrameError` if
    there is none, a TLV or record is truncated, or the payload is invalid.
    """
    return _find(data, type_)[1]


def pheromone_offset(data: bytes, type_: bytes = TYPE) -> int:
    """Offset within ``data`` (memory from page 4) of the record's pheromone byte.

    The CRC-8 byte follows it; both sit in page ``4 + offset // 4`` unless
    ``offset % 4 == 3``. For both default layouts (NTAG213 with a 9-character type,
    NTAG215/216 with a 14-character one) it is 29: page 11, bytes 1 and 2.
    """
    return _find(data, type_)[0] + PHEROMONE_INDEX
