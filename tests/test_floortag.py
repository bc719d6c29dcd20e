"""wires.floortag: the floor tag payload, its NDEF record and the tag's TLV layout.

Golden page dumps are literal bytes of a factory NTAG215 (NDEF TLV at page 4) and a factory
NTAG213 (Lock-Control TLV ``01 03 A0 0C 34`` first) holding the example record, laid out per
the NFC Forum Type 2 Tag and NDEF specifications; nfcpy 1.0.4 (``tag/tt2.py``) reads both.
The payload's CRC-8 byte is checked with the bitwise ``ref_crc8`` below, itself checked
against the CRC catalogue's check value.
"""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wires import floortag
from wires.base import EncodeError, FrameError
from wires.floortag import (TYPE, FloorTag, ndef_record, ndef_tlv, parse_payload,
                            parse_user_memory, payload, pheromone_offset, user_memory)

pytestmark = pytest.mark.timeout(60)

h = bytes.fromhex

EXAMPLE = FloorTag(x=1200, y=-350, look=(1500, -350), pheromone=200)
EXAMPLE_PAYLOAD = h("01 03 04 B0 FE A2 05 DC FE A2 C8 70")

# (a) NTAG215 with type "example.com:gp": pages 4..11
NTAG215_PAGES_4_11 = h(
    "03 1D D4 0E  0C 65 78 61  6D 70 6C 65  2E 63 6F 6D"
    "3A 67 70 01  03 04 B0 FE  A2 05 DC FE  A2 C8 70 FE")
# (b) NTAG213 with type "ab.cd:gpt": pages 4..11
NTAG213_PAGES_4_11 = h(
    "01 03 A0 0C  34 03 18 D4  09 0C 61 62  2E 63 64 3A"
    "67 70 74 01  03 04 B0 FE  A2 05 DC FE  A2 C8 70 FE")


def ref_crc8(data: bytes) -> int:
    """CRC-8 bit by bit: poly 0x07, init 0, MSB first, no final XOR."""
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x07) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


def test_crc8() -> None:
    assert ref_crc8(b"123456789") == 0xF4                    # CRC-8/SMBUS check value
    assert floortag.crc8(b"123456789") == 0xF4
    assert ref_crc8(EXAMPLE_PAYLOAD[:11]) == 0x70


def test_payload_golden() -> None:
    assert payload(EXAMPLE) == EXAMPLE_PAYLOAD
    assert parse_payload(EXAMPLE_PAYLOAD) == EXAMPLE
    bare = FloorTag(1200, -350)
    body = h("01 00 04 B0 FE A2 00 00 00 00 00")
    assert payload(bare) == body + bytes([ref_crc8(body)])
    assert parse_payload(payload(bare)) == bare


def test_type_name() -> None:
    assert TYPE == b"pra.io:ft" and len(TYPE) == 9
    assert len(user_memory(EXAMPLE, "ntag213")) == 32           # pages 4..11: two READs
    assert len(user_memory(EXAMPLE, "ntag215")) == 28


def test_ndef_record_and_tlv() -> None:
    record = h("D4 0E 0C") + b"example.com:gp" + EXAMPLE_PAYLOAD
    assert ndef_record(EXAMPLE, b"example.com:gp") == record
    assert ndef_tlv(EXAMPLE, b"example.com:gp") == h("03 1D") + record + h("FE")
    long_type = b"t" * 250
    tlv = ndef_tlv(EXAMPLE, long_type)
    assert tlv[:4] == h("03 FF 01 09") and len(tlv) == 4 + 265 + 1


def test_golden_page_dumps() -> None:
    assert user_memory(EXAMPLE, "ntag215", b"example.com:gp") == NTAG215_PAGES_4_11
    assert user_memory(EXAMPLE, "ntag216", b"example.com:gp") == NTAG215_PAGES_4_11
    assert user_memory(EXAMPLE, "ntag213", b"ab.cd:gpt") == NTAG213_PAGES_4_11
    assert parse_user_memory(NTAG215_PAGES_4_11, b"example.com:gp") == EXAMPLE
    assert parse_user_memory(NTAG213_PAGES_4_11, b"ab.cd:gpt") == EXAMPLE
    # followed by the rest of a blank tag
    assert parse_user_memory(NTAG213_PAGES_4_11 + bytes(112), b"ab.cd:gpt") == EXAMPLE


def test_pheromone_offset() -> None:
    # tag byte 45 = page 11 byte 1; data starts at tag byte 16 (page 4)
    for data, type_ in ((NTAG215_PAGES_4_11, b"example.com:gp"),
                        (NTAG213_PAGES_4_11, b"ab.cd:gpt")):
        offset = pheromone_offset(data, type_)
        assert offset == 45 - 16 == 29
        assert data[offset] == 200 and data[offset + 1] == 0x70
        assert (16 + offset) // 4 == 11 == (16 + offset + 1) // 4
    for model in ("ntag213", "ntag215"):
        memory = user_memory(EXAMPLE, model)
        offset = pheromone_offset(memory)
        assert memory[offset] == 200 and offset // 4 == (offset + 1) // 4
        # the one-page update: new pheromone and CRC, nothing else changes
        new = FloorTag(1200, -350, (1500, -350), 150)
        updated = bytearray(memory)
        updated[offset:offset + 2] = payload(new)[10:12]
        assert bytes(updated) == user_memory(new, model)


def test_other_tlvs_before_ndef() -> None:
    tlv = ndef_tlv(EXAMPLE)
    layouts = [
        h("00 00 00") + tlv,                                        # NULL TLVs
        h("02 03 0A 0B 0C") + tlv,                                  # Memory-Control TLV
        h("FD 04 DE AD BE EF") + tlv,                               # proprietary TLV
        h("FD FF 00 03 01 02 03") + tlv,                            # 3-byte length form
        h("01 03 A0 0C 34 00 02 03 A0 10 44") + tlv,                # mixed
        h("03 00") + tlv,                                           # empty NDEF TLV first
    ]
    for data in layouts:
        assert parse_user_memory(data) == EXAMPLE
        assert data[pheromone_offset(data)] == 200


def test_record_forms() -> None:
    body = EXAMPLE_PAYLOAD
    text = h("91 01 05 54 02 65 6E 68 69")                # MB|SR Well-known "T" record "hi"
    ours_sr = bytes([0x54, len(TYPE), 12]) + TYPE + body  # ME|SR, TNF 4
    ours_long = bytes([0x44, len(TYPE)]) + (12).to_bytes(4, "big") + TYPE + body
    ours_id = bytes([0x5C, len(TYPE), 12, 2]) + TYPE + b"id" + body   # ME|SR|IL
    for second in (ours_sr, ours_long, ours_id):
        message = text + second
        data = bytes([0x03, len(message)]) + message + h("FE")
        assert parse_user_memory(data) == EXAMPLE
        assert data[pheromone_offset(data)] == 200
    upper = ndef_tlv(EXAMPLE, TYPE.upper())
    assert parse_user_memory(upper) == EXAMPLE                # type names ignore case


def _error(data: bytes, match: str, type_: bytes = TYPE) -> None:
    with pytest.raises(FrameError, match=match):
        parse_user_memory(data, type_)
    with pytest.raises(FrameError, match=match):
        pheromone_offset(data, type_)


def test_errors() -> None:
    _error(h("01 03 A0 0C 34 FE 00 00"), "no NDEF TLV")
    _error(bytes(16), "no NDEF TLV")
    _error(h("03 00 FE"), "no external record")
    text = h("D1 01 05 54 02 65 6E 68 69")
    _error(bytes([3, len(text)]) + text + h("FE"), "no external record")
    _error(ndef_tlv(EXAMPLE, b"other:type"), "no external record")
    bad = bytearray(NTAG215_PAGES_4_11)
    bad[29] ^= 1
    _error(bytes(bad), "CRC", b"example.com:gp")
    _error(NTAG215_PAGES_4_11[:20], "truncated", b"example.com:gp")
    _error(h("01 03 A0"), "truncated")
    _error(h("03"), "truncated")
    _error(h("03 FF 00"), "truncated")
    chunked = bytes([0xB4, len(TYPE), 12]) + TYPE + EXAMPLE_PAYLOAD
    _error(bytes([3, len(chunked)]) + chunked + h("FE"), "chunked")
    no_me = bytes([0x94, len(TYPE), 12]) + TYPE + EXAMPLE_PAYLOAD
    _error(bytes([3, len(no_me)]) + no_me + h("FE"), "ME")
    short = bytes([0xD4, len(TYPE), 11]) + TYPE + EXAMPLE_PAYLOAD[:11]
    _error(bytes([3, len(short)]) + short + h("FE"), "11 bytes")


def test_parse_payload_errors() -> None:
    with pytest.raises(FrameError, match="13 bytes"):
        parse_payload(EXAMPLE_PAYLOAD + b"\x00")
    with pytest.raises(FrameError, match="CRC"):
        parse_payload(EXAMPLE_PAYLOAD[:11] + b"\x71")
    v2 = payload(FloorTag(1, 2, version=2))
    with pytest.raises(FrameError, match="version 2"):
        parse_payload(v2)
    body = h("01 04 00 00 00 00 00 00 00 00 00")
    with pytest.raises(FrameError, match="reserved"):
        parse_payload(body + bytes([ref_crc8(body)]))


def test_encode_errors() -> None:
    for tag in (FloorTag(0x8000, 0), FloorTag(0, -0x8001), FloorTag(0, 0, (0, 40000)),
                FloorTag(0, 0, pheromone=256), FloorTag(0, 0, pheromone=-1),
                FloorTag(0, 0, version=256)):
        with pytest.raises(EncodeError):
            payload(tag)
    with pytest.raises(EncodeError):
        user_memory(EXAMPLE, "ntag999")
    with pytest.raises(EncodeError):
        user_memory(EXAMPLE, "ntag213", b"t" * 200)          # more than 144 bytes
    with pytest.raises(EncodeError):
        ndef_record(EXAMPLE, b"")


int16 = st.integers(-0x8000, 0x7FFF)
tags = st.builds(FloorTag, int16, int16, st.none() | st.tuples(int16, int16),
                 st.none() | st.integers(0, 255))


@settings(max_examples=200, deadline=None)
@given(tag=tags, model=st.sampled_from(["ntag213", "ntag215", "ntag216"]))
def test_round_trip(tag: FloorTag, model: str) -> None:
    assert parse_payload(payload(tag)) == tag
    memory = user_memory(tag, model)
    assert len(memory) % 4 == 0
    assert parse_user_memory(memory) == tag
    offset = pheromone_offset(memory)
    assert memory[offset] == (tag.pheromone or 0)
    assert memory[offset + 1] == ref_crc8(payload(tag)[:11])
