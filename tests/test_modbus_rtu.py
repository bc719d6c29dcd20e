"""MODBUS RTU codec: golden frames (literal bytes, CRCs included) and decoder resync."""

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.fuzz_budget import examples
from wires import modbus_rtu as mb
from wires.base import NEED_DATA
from wires.registry import PROTOCOLS

pytestmark = pytest.mark.timeout(60)

VALID = bytes.fromhex("01 02 00 00 00 08 79 cc")


@pytest.mark.parametrize("data, wire_crc", [
    ("01 03 00 00 00 0a", "c5 cd"),
    ("01 02 00 00 00 08", "79 cc"),
    ("11 03 00 6b 00 03", "76 87"),
])
def test_crc_vectors(data, wire_crc):
    assert mb.crc_bytes(bytes.fromhex(data)) == bytes.fromhex(wire_crc)
    assert mb.crc16(bytes.fromhex(data + wire_crc)) == 0
    assert mb.crc16(b"123456789") == 0x4B37


@pytest.mark.parametrize("wire, req", [
    ("01 02 00 00 00 10 79 c6", mb.ReadRequest(2, 0, 16)),
    ("01 04 00 00 00 08 f1 cc", mb.ReadRequest(4, 0, 8)),
    ("01 05 00 00 ff 00 8c 3a", mb.WriteCoil(0, 0xFF00)),
    ("01 0f 00 04 00 03 01 05 be 94", mb.WriteCoils(4, (True, False, True))),
    ("01 01 00 00 00 10 3d c6", mb.ReadRequest(1, 0, 16)),
    ("02 06 00 02 04 d2 aa a4", mb.WriteRegister(2, 1234)),
    ("01 11 c0 2c", mb.ReportServerId()),
])
def test_golden_requests(wire, req):
    raw = bytes.fromhex(wire)
    assert mb.encode_frame(raw[0], mb.encode_request(req)) == raw
    d = mb.RtuDecoder("request")
    d.feed(raw)
    frame = d.next_frame()
    assert frame == mb.Frame(raw[0], raw[1:-2])
    assert mb.decode_request(frame.pdu) == req


@pytest.mark.parametrize("wire, resp", [
    ("01 02 02 09 00 bf e8", mb.BitsReply(2, (True, False, False, True) + (False,) * 12)),
    ("01 05 00 00 ff 00 8c 3a", mb.WriteReply(5, 0, 0xFF00)),
    ("01 0f 00 04 00 03 54 0b", mb.WriteReply(15, 4, 3)),
    ("01 01 02 51 00 84 6c", mb.BitsReply(1, (True, False, False, False, True, False, True)
                                          + (False,) * 9)),
    ("01 84 02 c2 c1", mb.ExceptionReply(4, 2)),
    ("01 83 03 01 31", mb.ExceptionReply(3, 3)),
    ("01 c1 01 b0 50", mb.ExceptionReply(0x41, 1)),
    ("05 03 02 00 14 49 8b", mb.RegistersReply(3, (20,))),
])
def test_golden_responses(wire, resp):
    raw = bytes.fromhex(wire)
    assert mb.encode_frame(raw[0], mb.encode_response(resp)) == raw
    d = mb.RtuDecoder("response")
    d.feed(raw)
    frame = d.next_frame()
    assert frame is not NEED_DATA
    count = len(resp.bits) if isinstance(resp, mb.BitsReply) else None
    assert mb.decode_response(frame.pdu, count) == resp


def test_ai_reply_golden():
    raw = bytes.fromhex("01 04 10" + "".join(f"{v:04x}" for v in range(10, 90, 10)) + "d3 39")
    assert mb.decode_response(raw[1:-2]) == mb.RegistersReply(4, tuple(range(10, 90, 10)))
    assert mb.crc16(raw) == 0


@pytest.mark.parametrize("pdu, code", [
    ("01 00 00 00 00", 3),       # count 0
    ("03 00 00 00 7e", 3),       # 126 registers
    ("05 00 02 12 34", 3),       # FC05 value neither FF00 nor 0000
    ("0f 00 00 00 03 02 05 00", 3),  # 3 coils, byte count 2
    ("41 00 00 00 01", 1),
    ("09", 1),
])
def test_request_exceptions(pdu, code):
    with pytest.raises(mb.ModbusException) as e:
        mb.decode_request(bytes.fromhex(pdu))
    assert e.value.code == code
    assert e.value.reply().function == bytes.fromhex(pdu)[0]


def test_back_to_back_frames_split_by_length_table():
    two = VALID + bytes.fromhex("02 04 00 00 00 08 f1 ff")
    d = mb.RtuDecoder("request")
    d.feed(two)
    assert [f.unit for f in d.frames()] == [1, 2]
    assert d.stats.errors == 0


def test_truncated_frame_costs_its_segment_only():
    d = mb.RtuDecoder("request")
    d.feed(bytes.fromhex("01 02 00 00"))
    assert d.next_frame() is NEED_DATA and d.mid_frame
    d.gap()
    assert d.next_frame() is NEED_DATA
    assert (d.stats.errors, d.stats.discarded_bytes) == (1, 4)
    d.feed(VALID)
    assert d.next_frame() == mb.Frame(1, VALID[1:-2])


@pytest.mark.parametrize("junk", ["00", "ff ff", "aa 55"])
def test_garbage_in_front_makes_the_segment_corrupt(junk):
    d = mb.RtuDecoder("request")
    d.feed(bytes.fromhex(junk) + VALID)
    assert d.next_frame() is NEED_DATA
    d.gap()
    assert list(d.frames()) == [] and d.stats.errors == 1
    d.feed(VALID)
    assert d.next_frame().unit == 1


def test_unknown_function_with_good_crc_is_a_frame_at_the_gap():
    d = mb.RtuDecoder("request")
    d.feed(bytes.fromhex("01 41 00 00 00 01 fc 05"))
    assert d.next_frame() is NEED_DATA
    d.gap()
    assert d.next_frame() == mb.Frame(1, bytes.fromhex("41 00 00 00 01"))


def test_overlong_segment_is_dropped():
    d = mb.RtuDecoder("request")
    d.feed(b"\xaa" * 300)
    assert d.next_frame() is NEED_DATA and d.stats.errors == 1
    d.gap()
    d.feed(VALID)
    assert d.next_frame().unit == 1


def test_registry_row_and_annotate():
    info = PROTOCOLS["modbus"]
    d = info.decoder()
    d.feed(bytes.fromhex("01 0f 00 04 00 03 01 05 be 94"))
    assert info.annotate(d.next_frame()) == \
        "modbus @1 write multiple coils addr 4 values [1, 0, 1]"
    d.feed(bytes.fromhex("01 84 02 c2 c1"))
    assert info.annotate(d.next_frame()) == "modbus @1 exception FC04 code 02"


@settings(max_examples=examples(10_000), deadline=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(chunks=st.lists(st.binary(max_size=40), max_size=6), gaps=st.lists(st.booleans()))
def test_fuzz_decoder_never_crashes_and_recovers(chunks, gaps):
    d = mb.RtuDecoder("request")
    for i, chunk in enumerate(chunks):
        d.feed(chunk)
        list(d.frames())
        if i < len(gaps) and gaps[i]:
            d.gap()
            list(d.frames())
    d.gap()
    list(d.frames())
    s = d.stats
    assert d.buffered == 0
    assert s.discarded_bytes <= sum(map(len, chunks))
    d.feed(VALID)
    assert d.next_frame() == mb.Frame(1, VALID[1:-2])
