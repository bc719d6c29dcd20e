"""wires.pn532: the PN532 HSU frames, CRC_A and the decoder.

Golden frames are literal bytes from NXP UM0701-02's frame format as implemented by nfcpy
1.0.4 (``src/nfc/clf/pn53x.py``, ``pn532.py``), Adafruit_CircuitPython_PN532
(``adafruit_pn532/adafruit_pn532.py``) and libnfc (``libnfc/chips/pn53x.c``); host frames
are the bytes those clients send. Their LCS/DCS are checked by the independent ``ref_sum``
below; CRC_A vectors come from nfcpy's tests and from NTAG responses checked with the
bitwise reference ``ref_crc_a``. ``wires.pn532.encode`` never builds an expected value.
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.codec_helpers import check_resync, tr
from wires import pn532
from wires.base import NEED_DATA, EncodeError
from wires.pn532 import (Ack, ErrorFrame, InfoFrame, Nack, Pn532Decoder, annotate,
                         chip_response, crc_a, encode, host_command)
from wires.registry import PROTOCOLS

pytestmark = pytest.mark.timeout(60)

h = bytes.fromhex


def ref_sum(data: bytes) -> bool:
    """A checksum field is right when the covered bytes plus it sum to 0 mod 256."""
    return sum(data) % 256 == 0


def ref_crc_a(data: bytes) -> bytes:
    """ISO/IEC 14443-3 CRC_A, written from the standard's description (x^16+x^12+x^5+1)."""
    reg = 0x6363
    for byte in data:
        byte ^= reg & 0xFF
        byte = (byte ^ (byte << 4)) & 0xFF
        reg = (reg >> 8) ^ (byte << 8) ^ (byte << 3) ^ (byte >> 4)
    return bytes([reg & 0xFF, reg >> 8])


def decode(data: bytes) -> list[object]:
    decoder = Pn532Decoder()
    decoder.feed(data)
    frames = list(decoder.frames())
    assert decoder.stats.errors == 0
    return frames


def tr_wire(data: bytes, expected: list[object]) -> None:
    """``tr`` on ``data`` minus its final postamble (the decoder never waits for it)."""
    assert data.endswith(b"\x00")
    tr(Pn532Decoder, data[:-1], expected)
    assert decode(data) == expected


# -- golden frames ---------------------------------------------------------------------------

# (frame bytes, TFI, data) from UM0701-02 section 6.2 as the clients build them; the
# research traces of nfcpy, Adafruit and libnfc hold the same bytes.
GOLDEN = [
    ("00 00 FF 02 FE D4 02 2A 00", 0xD4, "02"),                               # GetFirmwareVersion
    ("00 00 FF 06 FA D5 03 32 01 06 07 E8 00", 0xD5, "03 32 01 06 07"),
    ("00 00 FF 05 FB D4 14 01 00 00 17 00", 0xD4, "14 01 00 00"),              # SAMConfiguration
    ("00 00 FF 05 FB D4 14 01 14 01 02 00", 0xD4, "14 01 14 01"),
    ("00 00 FF 03 FD D4 14 01 17 00", 0xD4, "14 01"),                          # libnfc
    ("00 00 FF 02 FE D5 15 16 00", 0xD5, "15"),
    ("00 00 FF 03 FD D4 12 00 1A 00", 0xD4, "12 00"),                          # SetParameters
    ("00 00 FF 06 FA D4 32 05 FF 01 01 F4 00", 0xD4, "32 05 FF 01 01"),        # RFConfiguration
    ("00 00 FF 02 FE D5 33 F8 00", 0xD5, "33"),
    ("00 00 FF 04 FC D4 06 63 03 C0 00", 0xD4, "06 63 03"),                    # ReadRegister
    ("00 00 FF 03 FD D5 07 80 A4 00", 0xD5, "07 80"),
    ("00 00 FF 05 FB D4 08 63 03 00 BE 00", 0xD4, "08 63 03 00"),              # WriteRegister
    ("00 00 FF 04 FC D4 4A 01 00 E1 00", 0xD4, "4A 01 00"),                    # InListPassiveTarget
    ("00 00 FF 0F F1 D5 4B 01 01 00 44 00 07 04 A1 B2 C3 D4 E5 F6 CA 00", 0xD5,
     "4B 01 01 00 44 00 07 04 A1 B2 C3 D4 E5 F6"),
    ("00 00 FF 03 FD D5 4B 00 E0 00", 0xD5, "4B 00"),
    ("00 00 FF 0C F4 D4 4A 01 00 88 04 A1 B2 C3 D4 E5 F6 90 00", 0xD4,
     "4A 01 00 88 04 A1 B2 C3 D4 E5 F6"),
    ("00 00 FF 05 FB D4 40 01 30 04 B7 00", 0xD4, "40 01 30 04"),              # READ page 4
    ("00 00 FF 13 ED D5 41 00 03 1D D4 0E 0C 65 78 61 6D 70 6C 65 2E 63 6F 6D 83 00", 0xD5,
     "41 00 03 1D D4 0E 0C 65 78 61 6D 70 6C 65 2E 63 6F 6D"),
    ("00 00 FF 09 F7 D4 40 01 A2 04 03 00 FE 00 44 00", 0xD4, "40 01 A2 04 03 00 FE 00"),
    ("00 00 FF 03 FD D5 41 00 EA 00", 0xD5, "41 00"),
    ("00 00 FF 03 FD D5 41 01 E9 00", 0xD5, "41 01"),                          # tag timeout
    ("00 00 FF 04 FC D4 42 30 00 BA 00", 0xD4, "42 30 00"),                    # InCommunicateThru
    ("00 00 FF 15 EB D5 43 00 04 A1 B2 9F C3 D4 E5 F6 04 48 00 00 E1 10 12 00 9C 3D 58 00",
     0xD5, "43 00 04 A1 B2 9F C3 D4 E5 F6 04 48 00 00 E1 10 12 00 9C 3D"),
    ("00 00 FF 03 FD D4 42 60 8A 00", 0xD4, "42 60"),
    ("00 00 FF 0D F3 D5 43 00 00 04 04 02 01 00 0F 03 80 91 BA 00", 0xD5,
     "43 00 00 04 04 02 01 00 0F 03 80 91"),
    ("00 00 FF 04 FC D5 43 00 0A DE 00", 0xD5, "43 00 0A"),
    ("00 00 FF 03 FD D4 52 00 DA 00", 0xD4, "52 00"),                          # InRelease
    ("00 00 FF 03 FD D4 44 00 E8 00", 0xD4, "44 00"),                          # InDeselect
    ("00 00 FF 04 FC D4 16 B0 00 66 00", 0xD4, "16 B0 00"),                    # PowerDown
    ("00 00 FF 03 FD D5 17 00 14 00", 0xD5, "17 00"),
    ("00 00 FF 03 FD D4 10 07 15 00", 0xD4, "10 07"),                          # SetSerialBaudrate
    ("00 00 FF 09 F7 D4 00 00 6C 69 62 6E 66 63 BE 00", 0xD4, "00 00 6C 69 62 6E 66 63"),
]


@pytest.mark.parametrize(("wire", "tfi", "data"), GOLDEN, ids=[g[2][:11] for g in GOLDEN])
def test_golden_frame(wire: str, tfi: int, data: str) -> None:
    raw = h(wire)
    assert ref_sum(raw[3:5]) and ref_sum(raw[5:-1])          # the literals are self-consistent
    frame = InfoFrame(tfi, h(data))
    assert encode(frame) == raw
    tr_wire(raw, [frame])


def test_helpers_and_constants() -> None:
    assert host_command(pn532.GET_FIRMWARE_VERSION) == h("00 00 FF 02 FE D4 02 2A 00")
    assert chip_response(pn532.GET_FIRMWARE_VERSION + 1, pn532.FIRMWARE) \
        == h("00 00 FF 06 FA D5 03 32 01 06 07 E8 00")
    assert host_command(pn532.IN_LIST_PASSIVE_TARGET, h("01 00")) \
        == h("00 00 FF 04 FC D4 4A 01 00 E1 00")
    assert host_command(pn532.IN_DATA_EXCHANGE, bytes([1, pn532.NTAG_READ, 8])) \
        == h("00 00 FF 05 FB D4 40 01 30 08 B3 00")
    assert pn532.FIRMWARE == h("32 01 06 07")
    assert pn532.BAUD_RATES[7] == 921600 and pn532.HSU_BAUD == 115200
    assert pn532.COMMAND_NAMES[0x4A] == "InListPassiveTarget"
    assert len(pn532.COMMAND_NAMES) == 16
    assert pn532.STATUS_UNSUPPORTED == 0x12 and pn532.STATUS_RELEASED == 0x29
    assert pn532.NTAG_CC["ntag215"] == h("E1 10 3E 00")
    frame = InfoFrame(0xD4, h("4A 01 00"))
    assert frame.code == 0x4A and frame.params == h("01 00") and not frame.extended


def test_ack_nack_error() -> None:
    assert encode(Ack()) == pn532.ACK == h("00 00 FF 00 FF 00")
    assert encode(Nack()) == pn532.NACK == h("00 00 FF FF 00 00")
    assert encode(ErrorFrame()) == pn532.ERROR_FRAME == h("00 00 FF 01 FF 7F 81 00")
    tr_wire(pn532.ACK, [Ack()])
    tr_wire(pn532.NACK, [Nack()])
    tr_wire(pn532.ERROR_FRAME, [ErrorFrame()])
    # the usual exchange: ACK then the response, back to back
    stream = pn532.ACK + h("00 00 FF 06 FA D5 03 32 01 06 07 E8 00")
    tr_wire(stream, [Ack(), InfoFrame(0xD5, h("03 32 01 06 07"))])
    # ACK without its postamble, the next frame's preamble right behind
    assert decode(h("00 00 FF 00 FF") + h("00 00 FF 02 FE D5 15 16 00")) \
        == [Ack(), InfoFrame(0xD5, h("15"))]


# nfcpy's Diagnose line test (extended frames both ways): NumTst 00, then bytes 0..255, 0..5
DIAG_HOST = h("00 00 FF FF FF 01 09 F6 D4 00 00") + bytes(range(256)) + bytes(range(6)) \
    + h("9D 00")
DIAG_CHIP = h("00 00 FF FF FF 01 09 F6 D5 01 00") + bytes(range(256)) + bytes(range(6)) \
    + h("9B 00")


def test_extended_frames() -> None:
    for raw, tfi, code in ((DIAG_HOST, 0xD4, 0x00), (DIAG_CHIP, 0xD5, 0x01)):
        assert len(raw) == 275
        assert ref_sum(raw[5:8]) and ref_sum(raw[8:-1])
        frame = InfoFrame(tfi, raw[9:-2])
        assert frame.extended and frame.code == code and len(frame.data) == 264
        assert encode(frame) == raw
        tr_wire(raw, [frame])
    # an extended header is accepted for a short LEN too
    short = h("00 00 FF FF FF 00 02 FE D4 02 2A 00")
    assert decode(short) == [InfoFrame(0xD4, h("02"))]
    # 255 is the largest normal LEN, 256 the smallest extended one
    assert encode(InfoFrame(0xD4, bytes(254)))[3:5] == h("FF 01")
    assert encode(InfoFrame(0xD4, bytes(255)))[3:8] == h("FF FF 01 00 FF")


def test_encode_refuses() -> None:
    with pytest.raises(EncodeError):
        encode(InfoFrame(0xD4, b""))
    with pytest.raises(EncodeError):
        encode(InfoFrame(0x1D4, b"\x02"))
    with pytest.raises(EncodeError):
        encode(InfoFrame(0xD4, bytes(65535)))
    assert len(encode(InfoFrame(0xD4, bytes(65534)))) == 65534 + 11


# -- CRC_A -----------------------------------------------------------------------------------

def test_crc_a() -> None:
    assert ref_crc_a(bytes(range(16))) == h("77 F5")         # nfcpy test vector
    assert crc_a(bytes(range(16))) == h("77 F5")
    vectors = [
        ("04 A1 B2 9F C3 D4 E5 F6 04 48 00 00 E1 10 12 00", "9C 3D"),    # READ page 0
        ("00 04 04 02 01 00 0F 03", "80 91"),                              # NTAG213 GET_VERSION
        ("00 04 04 02 01 00 11 03", "01 9E"),                              # NTAG215 (trace)
        ("3A 67 70 01 03 04 B0 FE A2 05 DC FE A2 C8 70 FE", "FA B5"),      # READ page 8
    ]
    for data, crc in vectors:
        assert ref_crc_a(h(data)) == h(crc)
        assert crc_a(h(data)) == h(crc)


def test_ntag_versions() -> None:
    assert pn532.NTAG_VERSIONS["ntag213"] == h("00 04 04 02 01 00 0F 03")
    assert pn532.NTAG_PAGES == {"ntag213": 45, "ntag215": 135, "ntag216": 231}


# -- decoder behaviour -----------------------------------------------------------------------

FW_CMD = h("00 00 FF 02 FE D4 02 2A 00")
FW = InfoFrame(0xD4, h("02"))


def test_wakeup_and_long_preamble_are_fill() -> None:
    decoder = Pn532Decoder()
    decoder.feed(h("55 55") + bytes(15) + h("00 00 FF 05 FB D4 14 01 14 01 02 00"))
    assert list(decoder.frames()) == [InfoFrame(0xD4, h("14 01 14 01"))]
    assert decoder.stats.errors == 0 and decoder.stats.frames == 1
    assert decoder.stats.discarded_bytes == 2 + 15 + 1       # wake-up and preamble
    assert decode(bytes(10) + FW_CMD) == [FW]                # nfcpy's ten-zero preamble


def test_bad_checksums_resync() -> None:
    bad_lcs = h("00 00 FF 02 FF D4 02 2A 00")
    bad_dcs = h("00 00 FF 02 FE D4 02 2B 00")
    for bad in (bad_lcs, bad_dcs):
        decoder = check_resync(Pn532Decoder, bad, FW_CMD, [FW])
        assert decoder.stats.errors == 1 and decoder.stats.frames == 1
    for bad in (h("00 00 FF 01 FF D4 2C 00"),               # no command code
                h("00 00 FF 02 FE 12 02 EC 00"),            # unknown TFI
                h("00 00 FF 02 FE 7F 81 00 00"),            # 7F with data
                h("00 00 FF 00 00 00")):                    # LEN 0
        decoder = check_resync(Pn532Decoder, bad, FW_CMD, [FW])
        assert decoder.stats.errors >= 1 and decoder.last_error is not None


def test_good_frame_inside_false_header_is_found() -> None:
    # a start code in noise announcing 16 bytes: the real frame inside is found after them
    decoder = Pn532Decoder()
    decoder.feed(h("00 FF 10 F0") + FW_CMD)
    assert decoder.next_frame() is NEED_DATA
    decoder.feed(bytes(8))
    assert list(decoder.frames()) == [FW]
    assert decoder.stats.errors == 1


def test_truncated_needs_data() -> None:
    raw = h("00 00 FF 0F F1 D5 4B 01 01 00 44 00 07 04 A1 B2 C3 D4 E5 F6 CA 00")
    for cut in range(len(raw) - 1):
        decoder = Pn532Decoder()
        decoder.feed(raw[:cut])
        assert decoder.next_frame() is NEED_DATA
        assert decoder.stats.errors == 0
    for cut in range(len(DIAG_HOST) - 2):
        decoder = Pn532Decoder()
        decoder.feed(DIAG_HOST[:cut])
        assert decoder.next_frame() is NEED_DATA


def test_annotate() -> None:
    assert annotate(Ack()) == "ACK"
    assert annotate(Nack()) == "NACK"
    assert annotate(ErrorFrame()) == "error frame (syntax error)"
    assert annotate(InfoFrame(0xD4, h("4A 01 00"))) == "host InListPassiveTarget 01 00"
    assert annotate(InfoFrame(0xD4, h("02"))) == "host GetFirmwareVersion"
    assert annotate(InfoFrame(0xD5, h("41 00") + bytes(range(16)))) \
        == "chip InDataExchange response 00 " + bytes(range(16)).hex(" ").upper()
    assert annotate(InfoFrame(0xD5, h("4B 00"))) == "chip InListPassiveTarget response 00"
    assert annotate(InfoFrame(0xD4, h("7A"))) == "host command 0x7A"
    assert annotate(InfoFrame(0xD5, h("02"))) == "chip response 0x02"
    line = annotate(InfoFrame(0xD4, DIAG_HOST[9:-2]))
    assert line.startswith("host Diagnose (extended) 00 00 01") and line.endswith("(263 bytes)")


def test_registry_row() -> None:
    info = PROTOCOLS["pn532"]
    assert info.name == "pn532" and info.annotate is annotate
    decoder = info.decoder()
    decoder.feed(FW_CMD)
    assert list(decoder.frames()) == [FW]


# -- fuzzing ---------------------------------------------------------------------------------

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

info_frames = st.builds(InfoFrame, st.sampled_from([0xD4, 0xD5]),
                        st.binary(min_size=1, max_size=300))
frames = st.one_of(st.just(Ack()), st.just(Nack()), st.just(ErrorFrame()), info_frames)


@FUZZ
@given(chunks=st.lists(st.binary(max_size=60), max_size=8))
def test_random_bytes_never_raise(chunks: list[bytes]) -> None:
    decoder = Pn532Decoder()
    for chunk in chunks:
        decoder.feed(chunk)
        for frame in decoder.frames():
            annotate(frame)
    assert decoder.buffered <= sum(map(len, chunks))


@FUZZ
@given(sent=st.lists(frames, min_size=1, max_size=4), split=st.integers(1, 40))
def test_round_trip(sent: list[object], split: int) -> None:
    wire = b"".join(encode(f) for f in sent)  # type: ignore[arg-type]
    decoder = Pn532Decoder()
    got = []
    for i in range(0, len(wire), split):
        decoder.feed(wire[i:i + split])
        got += decoder.frames()
    assert got == sent
    assert decoder.stats.errors == 0


def _no_start_code(garbage: bytes) -> bytes:
    """Break every ``00 FF`` in the noise: a false start code can hold back or, with a lucky
    checksum, swallow the good frame (see Pn532Decoder); that case is tested above."""
    out = bytearray(garbage)
    for i in range(1, len(out)):
        if out[i - 1] == 0x00 and out[i] == 0xFF:
            out[i] = 0xFE
    return bytes(out)


@FUZZ
@given(garbage=st.binary(max_size=80), frame=frames)
def test_good_frame_after_garbage(garbage: bytes, frame: object) -> None:
    decoder = check_resync(Pn532Decoder, _no_start_code(garbage), encode(frame), [frame])
    assert decoder.stats.errors == 0
