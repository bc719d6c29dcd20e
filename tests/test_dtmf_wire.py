"""wires.dtmf: DTMF/MT8870 tables, the strobe wire and the receiver wire.

The tables are literal copies of ITU-T Q.23 (key frequencies) and the MT8870D datasheet,
Table 1 "Functional Decode Table". Golden frames are literal bytes; their CRC-8/MAXIM
bytes come from the bitwise reference ``ref_crc8`` below (checked first against the
catalogue check value and Maxim Application Note 27's ROM-code example) and, for one
frame, from the hand computation written out next to it. ``wires.dtmf.encode`` never
builds an expected value.
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.codec_helpers import check_resync, tr
from wires import dtmf
from wires.base import NEED_DATA, EncodeError, FrameError
from wires.dtmf import (Detection, DetectionDecoder, StrobeDecoder, StrobeReply, StrobeRequest,
                        annotate, encode, validate)
from wires.registry import PROTOCOLS

pytestmark = pytest.mark.timeout(60)

h = bytes.fromhex


def ref_crc8(data: bytes) -> int:
    """CRC-8/MAXIM bit by bit: reflected poly 0x31 = 0x8C, init 0, no final XOR."""
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = (crc >> 1) ^ 0x8C if crc & 1 else crc >> 1
    return crc


def test_reference_crc_against_published_values() -> None:
    assert ref_crc8(b"123456789") == 0xA1                # CRC catalogue check value
    assert ref_crc8(h("02 1C B8 01 00 00 00")) == 0xA2   # Maxim AN27 ROM code example
    assert dtmf.crc8(b"123456789") == 0xA1
    assert dtmf.crc8(h("02 1C B8 01 00 00 00")) == 0xA2


# -- tables --------------------------------------------------------------------------------

# ITU-T Q.23: key -> (low/row group Hz, high/column group Hz)
Q23 = {
    "1": (697, 1209), "2": (697, 1336), "3": (697, 1477), "A": (697, 1633),
    "4": (770, 1209), "5": (770, 1336), "6": (770, 1477), "B": (770, 1633),
    "7": (852, 1209), "8": (852, 1336), "9": (852, 1477), "C": (852, 1633),
    "*": (941, 1209), "0": (941, 1336), "#": (941, 1477), "D": (941, 1633),
}

# MT8870D datasheet Table 1: key -> Q4 Q3 Q2 Q1
TABLE_1 = {
    "1": 0b0001, "2": 0b0010, "3": 0b0011, "4": 0b0100, "5": 0b0101, "6": 0b0110,
    "7": 0b0111, "8": 0b1000, "9": 0b1001, "0": 0b1010, "*": 0b1011, "#": 0b1100,
    "A": 0b1101, "B": 0b1110, "C": 0b1111, "D": 0b0000,
}


def test_frequency_table() -> None:
    assert dtmf.ROW_HZ == (697, 770, 852, 941)
    assert dtmf.COL_HZ == (1209, 1336, 1477, 1633)
    assert dtmf.KEYS == ("123A", "456B", "789C", "*0#D")
    assert dtmf.TONES == Q23


def test_mt8870_code_table() -> None:
    assert dtmf.MT8870_CODE == TABLE_1
    assert sorted(dtmf.MT8870_CODE.values()) == list(range(16))


def test_key_of_code_round_trip() -> None:
    for key, code in TABLE_1.items():
        assert dtmf.key_of_code(code) == key
    assert [dtmf.key_of_code(c) for c in range(16)] == list("D1234567890*#ABC")


@pytest.mark.parametrize("code", [-1, 16, 0x15, 255, "5", None])
def test_key_of_code_outside_range(code) -> None:
    with pytest.raises(ValueError, match="not in 0..15"):
        dtmf.key_of_code(code)


# -- strobe golden frames ------------------------------------------------------------------

# Hand computation for PING beacon 3, CRC over 03 02 00 (shift right; if the bit shifted
# out is 1, XOR 0x8C), each step after one bit:
#   crc 00 ^ 03 = 03 -> 8D CA 65 BE 5F A3 DD E2
#   crc E2 ^ 02 = E0 -> 70 38 1C 0E 07 8F CB E9
#   crc E9 ^ 00 = E9 -> F8 7C 3E 1F 83 CD EA 75      => crc8 = 0x75
STROBE_GOLDEN = [
    (h("A5 03 01 02 64 07 6C"), StrobeRequest(3, 0x01, h("64 07")),
     "fire beacon 3 burst 100 ms seq 7"),
    (h("A5 01 01 02 C8 FF FA"), StrobeRequest(1, 0x01, h("C8 FF")),
     "fire beacon 1 burst 200 ms seq 255"),
    (h("A5 03 02 00 75"), StrobeRequest(3, 0x02, b""), "ping beacon 3"),
    (h("A5 00 03 02 35 14 E9"), StrobeRequest(0, 0x03, b"5\x14"),
     "set all beacons key 5 level 20 dB"),
    (h("A5 0C 03 02 23 06 AF"), StrobeRequest(12, 0x03, b"#\x06"),
     "set beacon 12 key # level 6 dB"),
    (h("5A 03 82 03 35 14 02 19"), StrobeReply(3, 0x82, b"5\x14\x02"),
     "beacon 3 pong key 5 level 20 dB firmware 2"),
    (h("5A 03 83 00 9E"), StrobeReply(3, 0x83, b""), "beacon 3 ack set"),
]


@pytest.mark.parametrize("wire, frame, text", STROBE_GOLDEN)
def test_strobe_golden(wire, frame, text) -> None:
    assert ref_crc8(wire[1:-1]) == wire[-1]
    assert encode(frame) == wire
    d = StrobeDecoder()
    d.feed(wire)
    assert d.next_frame() == frame
    assert d.next_frame() is NEED_DATA
    validate(frame)
    assert annotate(frame) == text


def test_strobe_constructors_match_golden() -> None:
    assert dtmf.fire(3, 100, 7) == STROBE_GOLDEN[0][1]
    assert dtmf.fire(1, burst_ms=200, seq=255) == STROBE_GOLDEN[1][1]
    assert dtmf.ping(3) == STROBE_GOLDEN[2][1]
    assert dtmf.set_level(0, "5", 20) == STROBE_GOLDEN[3][1]
    assert dtmf.set_level(12, "#", 6) == STROBE_GOLDEN[4][1]
    assert dtmf.pong(3, "5", 20, 2) == STROBE_GOLDEN[5][1]
    assert dtmf.ack(3) == STROBE_GOLDEN[6][1]
    assert dtmf.fire(5) == StrobeRequest(5, dtmf.FIRE, bytes([100, 0]))
    assert (dtmf.FIRE, dtmf.PING, dtmf.SET) == (0x01, 0x02, 0x03)


def test_fire_frame_wire_time() -> None:
    assert dtmf.STROBE_BAUD == 19200
    assert dtmf.FIRE_FRAME_BYTES == 7 == len(STROBE_GOLDEN[0][0])
    assert dtmf.FIRE_FRAME_SECONDS == pytest.approx(3.646e-3, abs=1e-6)


# -- detection golden frames ---------------------------------------------------------------

DETECTION_GOLDEN = [
    (h("D7 03 05 03 7B 00 6E B2 00 00 F2"), Detection(0x03, 5, 3, 123, 45678),
     "key 5 itd +123 µs dt 45678 µs seq 3"),
    (h("D7 01 0A 00 06 FF 00 00 00 00 73"), Detection(0x01, 10, 0, -250, 0),
     "key 0 itd -250 µs dt -- seq 0"),
    (h("D7 00 00 FF 00 00 00 00 00 00 06"), Detection(0x00, 0, 255, 0, 0),
     "key D itd -- dt -- seq 255"),
    (h("D7 07 0B 2A 00 80 FF FF FF FF 9A"), Detection(0x07, 11, 42, -32768, 0xFFFF_FFFF),
     "key * itd -32768 µs dt 4294967295 µs seq 42 overrun"),
]


@pytest.mark.parametrize("wire, frame, text", DETECTION_GOLDEN)
def test_detection_golden(wire, frame, text) -> None:
    assert len(wire) == dtmf.DETECTION_BYTES == 11
    assert ref_crc8(wire[1:-1]) == wire[-1]
    assert encode(frame) == wire
    d = DetectionDecoder()
    d.feed(wire)
    assert d.next_frame() == frame
    assert d.next_frame() is NEED_DATA
    validate(frame)
    assert annotate(frame) == text


def test_detection_properties_and_constructor() -> None:
    full = DETECTION_GOLDEN[3][1]
    assert (full.key, full.itd_valid, full.dt_valid, full.overrun) == ("*", True, True, True)
    bare = DETECTION_GOLDEN[2][1]
    assert (bare.key, bare.itd_valid, bare.dt_valid, bare.overrun) == ("D", False, False, False)
    assert DETECTION_GOLDEN[1][1].itd_valid and not DETECTION_GOLDEN[1][1].dt_valid
    assert dtmf.detection("5", 3, itd_us=123, dt_us=45678) == DETECTION_GOLDEN[0][1]
    assert dtmf.detection("0", 0, itd_us=-250) == DETECTION_GOLDEN[1][1]
    assert dtmf.detection("D", 255) == DETECTION_GOLDEN[2][1]
    assert dtmf.detection("*", 42, -32768, 0xFFFF_FFFF, overrun=True) == DETECTION_GOLDEN[3][1]
    assert (dtmf.ITD_VALID, dtmf.DT_VALID, dtmf.OVERRUN) == (1, 2, 4)
    assert dtmf.RX_BAUD == 9600
    with pytest.raises(ValueError):
        Detection(0, 0x15, 0).key
    with pytest.raises(EncodeError):
        dtmf.detection("x", 0)


# -- decoding ------------------------------------------------------------------------------

STROBE_STREAM = b"".join(w for w, _, _ in STROBE_GOLDEN)
STROBE_FRAMES = [f for _, f, _ in STROBE_GOLDEN]
DETECTION_STREAM = b"".join(w for w, _, _ in DETECTION_GOLDEN)
DETECTION_FRAMES = [f for _, f, _ in DETECTION_GOLDEN]


def test_strobe_tr() -> None:
    tr(StrobeDecoder, STROBE_STREAM, STROBE_FRAMES)


def test_detection_tr() -> None:
    tr(DetectionDecoder, DETECTION_STREAM, DETECTION_FRAMES)


@pytest.mark.parametrize("garbage", [h("00 11 22"), h("FF") * 20, b"hello\r\n", h("5A"),
                                     h("A5 03"), h("A5 03 01 09")])
def test_strobe_garbage_before(garbage) -> None:
    check_resync(StrobeDecoder, garbage, STROBE_STREAM, STROBE_FRAMES)


@pytest.mark.parametrize("garbage", [h("00 11 22"), h("FF") * 20, h("D7"), h("D7 01 02")])
def test_detection_garbage_before(garbage) -> None:
    check_resync(DetectionDecoder, garbage, DETECTION_STREAM, DETECTION_FRAMES)


def test_strobe_noise_between_frames_is_discarded_not_an_error() -> None:
    d = StrobeDecoder()
    d.feed(h("00 FF") + STROBE_GOLDEN[0][0] + b"xyz" + STROBE_GOLDEN[2][0] + h("01"))
    assert list(d.frames()) == [STROBE_GOLDEN[0][1], STROBE_GOLDEN[2][1]]
    assert (d.stats.frames, d.stats.errors, d.stats.discarded_bytes) == (2, 0, 6)
    assert d.buffered == 0


def test_detection_noise_between_frames_is_discarded_not_an_error() -> None:
    d = DetectionDecoder()
    d.feed(h("00") + DETECTION_GOLDEN[0][0] + h("11 22") + DETECTION_GOLDEN[1][0])
    assert list(d.frames()) == DETECTION_FRAMES[:2]
    assert (d.stats.frames, d.stats.errors, d.stats.discarded_bytes) == (2, 0, 3)


def test_strobe_bad_crc_then_good_frame() -> None:
    d = StrobeDecoder()
    d.feed(h("A5 03 01 02 64 07 6D") + STROBE_GOLDEN[2][0])   # last byte of FIRE flipped
    assert list(d.frames()) == [STROBE_GOLDEN[2][1]]
    assert (d.stats.frames, d.stats.errors, d.stats.discarded_bytes) == (1, 1, 7)
    assert "bad crc8 6d, computed 6c" in str(d.last_error)


def test_strobe_good_frame_starting_inside_a_bad_one() -> None:
    # a FIRE header cut short after its len byte: its "payload" and "crc" are the first
    # three bytes of the PING frame that follows
    broken = h("A5 03 01 02") + STROBE_GOLDEN[2][0]
    assert ref_crc8(broken[1:6]) == 0x7D != broken[6]
    d = StrobeDecoder()
    d.feed(broken)
    assert list(d.frames()) == [STROBE_GOLDEN[2][1]]
    assert (d.stats.errors, d.stats.discarded_bytes) == (1, 4)


def test_strobe_len_above_8_costs_the_sync_byte() -> None:
    d = StrobeDecoder()
    d.feed(h("A5 03 01 09"))
    assert d.next_frame() is NEED_DATA
    assert (d.stats.errors, d.stats.discarded_bytes, d.buffered) == (1, 4, 0)
    assert "len 9 exceeds 8" in str(d.last_error)
    d.feed(STROBE_GOLDEN[0][0])
    assert d.next_frame() == STROBE_GOLDEN[0][1]


@pytest.mark.parametrize("wire, why", [
    (h("5A 03 02 00 75"), "bit 7 clear in a reply"),   # good CRC, request cmd after 5A
    (h("A5 04 82 00 20"), "bit 7 set in a request"),   # good CRC, reply cmd after A5
])
def test_strobe_direction_bit_must_match_sync(wire, why) -> None:
    assert ref_crc8(wire[1:-1]) == wire[-1]
    d = StrobeDecoder()
    d.feed(wire + STROBE_GOLDEN[6][0])
    assert list(d.frames()) == [STROBE_GOLDEN[6][1]]
    assert d.stats.errors == 1
    assert why in str(d.last_error)


def test_strobe_truncated_frame_waits() -> None:
    d = StrobeDecoder()
    wire = STROBE_GOLDEN[5][0]
    d.feed(wire[:-1])
    assert d.next_frame() is NEED_DATA
    assert d.buffered == len(wire) - 1 and d.stats.errors == 0
    d.feed(wire[-1:])
    assert d.next_frame() == STROBE_GOLDEN[5][1]
    assert (d.stats.frames, d.stats.errors, d.stats.discarded_bytes) == (1, 0, 0)


def test_strobe_decoder_returns_crc_valid_invalid_frames() -> None:
    # unknown command 0x09 with a good CRC: framing is fine, validate() refuses it
    d = StrobeDecoder()
    d.feed(h("A5 03 09 00 56"))
    frame = d.next_frame()
    assert frame == StrobeRequest(3, 0x09, b"") and d.stats.errors == 0
    with pytest.raises(FrameError, match="unknown command 0x09"):
        validate(frame)
    assert annotate(frame) == \
        "strobe request addr 3 cmd 0x09 payload - (invalid: unknown command 0x09)"


def test_detection_bad_crc_then_good_frame() -> None:
    d = DetectionDecoder()
    d.feed(h("D7 03 05 03 7B 00 6E B2 00 00 F3") + DETECTION_GOLDEN[1][0])
    assert list(d.frames()) == [DETECTION_FRAMES[1]]
    assert (d.stats.frames, d.stats.errors, d.stats.discarded_bytes) == (1, 1, 11)


def test_detection_good_frame_starting_inside_a_bad_one() -> None:
    broken = h("D7 03 05 03") + DETECTION_GOLDEN[0][0]   # a frame cut after its seq byte
    assert ref_crc8(broken[1:10]) != broken[10]
    d = DetectionDecoder()
    d.feed(broken)
    assert list(d.frames()) == [DETECTION_FRAMES[0]]
    assert (d.stats.errors, d.stats.discarded_bytes) == (1, 4)


def test_detection_truncated_frame_waits() -> None:
    d = DetectionDecoder()
    d.feed(DETECTION_GOLDEN[0][0][:10])
    assert d.next_frame() is NEED_DATA and d.buffered == 10
    d.feed(DETECTION_GOLDEN[0][0][10:])
    assert d.next_frame() == DETECTION_FRAMES[0]


@pytest.mark.parametrize("wire, why", [
    (h("D7 08 05 03 7B 00 6E B2 00 00 5A"), "reserved flag bits set in 0x08"),
    (h("D7 03 15 03 7B 00 6E B2 00 00 A6"), "code 0x15 has a nonzero high nibble"),
])
def test_detection_invalid_but_crc_valid(wire, why) -> None:
    assert ref_crc8(wire[1:-1]) == wire[-1]
    d = DetectionDecoder()
    d.feed(wire)
    frame = d.next_frame()
    assert isinstance(frame, Detection) and d.stats.errors == 0
    with pytest.raises(FrameError, match=why):
        validate(frame)
    assert annotate(frame).endswith(f"(invalid: {why})")


# -- validate and encode errors ------------------------------------------------------------

@pytest.mark.parametrize("frame, why", [
    (StrobeRequest(3, 0x09), "unknown command 0x09"),
    (StrobeRequest(3, 0x01, h("64")), "fire request payload of 1 bytes, not 2"),
    (StrobeRequest(3, 0x01, h("64 07 00")), "fire request payload of 3 bytes, not 2"),
    (StrobeRequest(3, 0x02, h("00")), "ping request payload of 1 bytes, not 0"),
    (StrobeRequest(3, 0x03, b"5"), "set request payload of 1 bytes, not 2"),
    (StrobeRequest(3, 0x03, b"5\x14\x00"), "set request payload of 3 bytes, not 2"),
    (StrobeRequest(0, 0x01, h("64 07")), "fire cannot be broadcast"),
    (StrobeRequest(0, 0x02), "ping cannot be broadcast"),
    (StrobeRequest(31, 0x02), "address 31 outside 0..30"),
    (StrobeRequest(3, 0x01, h("00 07")), "fire burst of 0 ms"),
    (StrobeRequest(3, 0x03, b"x\x14"), "key byte 0x78 is not a DTMF key"),
    (StrobeReply(3, 0x81), "fire has no reply"),
    (StrobeReply(0, 0x83), "address 0 outside 1..30"),
    (StrobeReply(3, 0x82, b"5\x14"), "ping reply payload of 2 bytes, not 3"),
    (StrobeReply(3, 0x82, b"E\x14\x02"), "key byte 0x45 is not a DTMF key"),
    (StrobeReply(3, 0x83, h("00")), "set reply payload of 1 bytes, not 0"),
    (StrobeReply(3, 0x02, b"5\x14\x02"), "cmd 0x02 has bit 7 clear in a reply"),
    (StrobeRequest(3, 0x81, h("64 07")), "cmd 0x81 has bit 7 set in a request"),
    (StrobeReply(3, 0x89), "unknown command 0x89"),
    (Detection(0x80, 5, 0), "reserved flag bits set in 0x80"),
    (Detection(0x03, 0x10, 0), "code 0x10 has a nonzero high nibble"),
])
def test_validate_errors(frame, why) -> None:
    with pytest.raises(FrameError, match=why):
        validate(frame)
    with pytest.raises(EncodeError):   # bit 7 is refused before validate() runs
        encode(frame)
    assert annotate(frame).endswith(f"(invalid: {why})")


def test_validate_errors_also_fail_encode_for_bit_7() -> None:
    with pytest.raises(EncodeError, match="reply cmd 2 outside 0x80..0xff"):
        encode(StrobeReply(3, 0x02), strict=False)


def test_encode_not_strict_sends_invalid_frames() -> None:
    assert encode(StrobeRequest(3, 0x09), strict=False) == h("A5 03 09 00 56")
    assert encode(Detection(0x08, 5, 3, 123, 45678), strict=False) == \
        h("D7 08 05 03 7B 00 6E B2 00 00 5A")


@pytest.mark.parametrize("frame", [
    StrobeRequest(256, 0x02), StrobeRequest(-1, 0x02), StrobeRequest(3, 0x80),
    StrobeReply(3, 0x02), StrobeRequest(3, 0x01, bytes(9)),
    Detection(256, 5, 0), Detection(0, 5, -1), Detection(0, 256, 0),
    Detection(1, 5, 0, itd_us=32768), Detection(1, 5, 0, itd_us=-32769),
    Detection(2, 5, 0, dt_us=-1), Detection(2, 5, 0, dt_us=1 << 32),
])
def test_encode_refuses_what_does_not_fit_even_if_not_strict(frame) -> None:
    with pytest.raises(EncodeError):
        encode(frame, strict=False)


def test_encode_rejects_other_objects_and_constructors_check_values() -> None:
    with pytest.raises(EncodeError):
        encode(b"\x00")
    for bad in (lambda: dtmf.fire(3, burst_ms=0), lambda: dtmf.fire(3, burst_ms=256),
                lambda: dtmf.fire(3, seq=256), lambda: dtmf.set_level(3, "E", 10),
                lambda: dtmf.set_level(3, "5", 256), lambda: dtmf.pong(3, "x", 0, 0),
                lambda: dtmf.pong(3, "5", 0, 300)):
        with pytest.raises(EncodeError):
            bad()
    with pytest.raises(EncodeError, match="address 31"):
        encode(dtmf.fire(31))


def test_registry_rows() -> None:
    strobe, det = PROTOCOLS["strobe"], PROTOCOLS["dtmf"]
    assert isinstance(strobe.decoder(), StrobeDecoder)
    assert isinstance(det.decoder(), DetectionDecoder)
    d = strobe.decoder()
    d.feed(STROBE_GOLDEN[0][0])
    assert strobe.annotate(d.next_frame()) == "fire beacon 3 burst 100 ms seq 7"
    d = det.decoder()
    d.feed(DETECTION_GOLDEN[0][0])
    assert det.annotate(d.next_frame()) == "key 5 itd +123 µs dt 45678 µs seq 3"


# -- fuzzing -------------------------------------------------------------------------------

FUZZ = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])

addrs = st.integers(1, dtmf.MAX_ADDR)
keys = st.sampled_from(sorted(dtmf.TONES))
u8 = st.integers(0, 255)
strobe_frames = st.one_of(
    st.builds(dtmf.fire, addrs, st.integers(1, 255), u8),
    st.builds(dtmf.ping, addrs),
    st.builds(dtmf.set_level, st.integers(0, dtmf.MAX_ADDR), keys, u8),
    st.builds(dtmf.pong, addrs, keys, u8, u8),
    st.builds(dtmf.ack, addrs),
)
detections = st.builds(Detection, st.integers(0, 7), st.integers(0, 15), u8,
                       st.integers(-32768, 32767), st.integers(0, 0xFFFF_FFFF))


@FUZZ
@given(chunks=st.lists(st.binary(max_size=40), max_size=8))
def test_fuzz_random_bytes_never_raise(chunks) -> None:
    for make in (StrobeDecoder, DetectionDecoder):
        d = make()
        for chunk in chunks:
            d.feed(chunk)
            for frame in d.frames():
                annotate(frame)
        assert d.stats.discarded_bytes + d.buffered <= sum(map(len, chunks))


@FUZZ
@given(frames=st.lists(strobe_frames, min_size=1, max_size=5))
def test_fuzz_strobe_round_trip(frames) -> None:
    d = StrobeDecoder()
    d.feed(b"".join(encode(f) for f in frames))
    assert list(d.frames()) == frames
    assert d.stats.errors == 0 and d.buffered == 0


@FUZZ
@given(frames=st.lists(detections, min_size=1, max_size=5))
def test_fuzz_detection_round_trip(frames) -> None:
    d = DetectionDecoder()
    d.feed(b"".join(encode(f) for f in frames))
    assert list(d.frames()) == frames
    assert d.stats.errors == 0 and d.buffered == 0


def _no_sync_tail(garbage: bytes, syncs: bytes, window: int) -> bytes:
    """Garbage whose last ``window`` bytes hold no sync byte.

    A false frame start that close to a good frame makes the good frame's bytes part of a
    false frame; the good frame is then lost only if that CRC matches by chance, which
    the decoder's docstring states as the codec's one loss case.
    """
    head, tail = garbage[:-window], garbage[-window:]
    return head + bytes(b for b in tail if b not in syncs)


@FUZZ
@given(garbage=st.binary(max_size=60), frame=strobe_frames)
def test_fuzz_strobe_frame_survives_garbage(garbage, frame) -> None:
    garbage = _no_sync_tail(garbage, h("A5 5A"), dtmf.STROBE_OVERHEAD + dtmf.MAX_LEN - 1)
    check_resync(StrobeDecoder, garbage, encode(frame), [frame])


@FUZZ
@given(garbage=st.binary(max_size=60), frame=detections)
def test_fuzz_detection_survives_garbage(garbage, frame) -> None:
    garbage = _no_sync_tail(garbage, h("D7"), dtmf.DETECTION_BYTES - 1)
    check_resync(DetectionDecoder, garbage, encode(frame), [frame])
