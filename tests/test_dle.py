"""wires.dle: the radio link's DLE framing and the thesis's receive ISR (L9035-9350).

Golden frames are literal bytes written from the thesis rules (header 10 02 10 10, every
payload 10 doubled, trailer 10 03); the fuzz oracle is a line-by-line transliteration of
``int_svc`` in this file, never the code under test.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest
from hypothesis import assume, given, settings, strategies as st

from tests.codec_helpers import check_resync, tr
from tests.fuzz_budget import examples
from wires import dle
from wires.base import NEED_DATA, DecoderStats, EncodeError
from wires.dle import MAX_PAYLOAD, RBSIZE, DleDecoder, DleFrame, RxState, annotate, encode

pytestmark = pytest.mark.timeout(60)

h = bytes.fromhex

REPLY = h("83 01 25 0C 00 00")                          # make_packet: rid 1, PL 37, PR 12
REPLY_WIRE = h("10 02 10 10 83 01 25 0C 00 00 10 03")
OTHER = h("41 42")
OTHER_WIRE = h("10 02 10 10 41 42 10 03")

GOLDEN = [
    # (payload, wire)
    (b"", h("10 02 10 10 10 03")),
    (h("10"), h("10 02 10 10 10 10 10 03")),
    (h("10 03"), h("10 02 10 10 10 10 03 10 03")),
    (h("10 02"), h("10 02 10 10 10 10 02 10 03")),
    (h("10 10"), h("10 02 10 10 10 10 10 10 10 03")),
    (h("02 10 10 03"), h("10 02 10 10 02 10 10 10 10 03 10 03")),
    (h("03"), h("10 02 10 10 03 10 03")),
    (REPLY, REPLY_WIRE),
    (h("03 01 B0 04 70 FE 5A 00"), h("10 02 10 10 03 01 B0 04 70 FE 5A 00 10 03")),
]


def decode(data: bytes, **kwargs: Any) -> tuple[list[DleFrame], DleDecoder]:
    decoder = DleDecoder(**kwargs)
    decoder.feed(data)
    return list(decoder.frames()), decoder


# -- golden frames -------------------------------------------------------------------------

@pytest.mark.parametrize("payload, wire", GOLDEN)
def test_golden(payload: bytes, wire: bytes) -> None:
    assert encode(payload) == wire
    assert encode(DleFrame(payload)) == wire
    tr(DleDecoder, wire, [DleFrame(payload)])
    frames, decoder = decode(wire)
    assert frames == [DleFrame(payload)]
    assert decoder.idle and decoder.buffered == 0
    assert decoder.stats == DecoderStats(frames=1, errors=0, discarded_bytes=0)


def test_tr_several_frames() -> None:
    data = b"".join(wire for _, wire in GOLDEN)
    tr(DleDecoder, data, [DleFrame(payload) for payload, _ in GOLDEN])


def test_header_marker_is_not_payload() -> None:
    # states 2 and 3 check the header's 10 10 and store nothing: a generic unstuffer
    # would read it as a payload 0x10, the ISR does not
    assert decode(h("10 02 10 10 41 10 03"))[0] == [DleFrame(h("41"))]


def test_annotate() -> None:
    assert annotate(DleFrame(REPLY)) == "DLE 6 bytes: 83 01 25 0c 00 00"
    assert annotate(DleFrame(b"")) == "DLE 0 bytes"


# -- the thesis's unstuffed sender ---------------------------------------------------------

def test_unstuffed_sender_without_dle_is_the_same_frame() -> None:
    assert encode(REPLY, stuff=False) == REPLY_WIRE


def test_unstuffed_dle_breaks_the_frame() -> None:
    # make_packet with PL = 0x10 as send_packet sends it: 10 0C inside a frame drops it,
    # then the trailer's 10 03 is a header error
    wire = encode(h("83 01 10 0C 00 00"), stuff=False)
    assert wire == h("10 02 10 10 83 01 10 0C 00 00 10 03")
    frames, decoder = decode(wire)
    assert frames == []
    assert decoder.stats == DecoderStats(frames=0, errors=2, discarded_bytes=12)
    assert decoder.error_count == 1  # the ISR does not count the dropped frame


def test_unstuffed_dle_pair_loses_a_byte() -> None:
    wire = encode(h("83 01 10 10 00 00"), stuff=False)
    assert wire == h("10 02 10 10 83 01 10 10 00 00 10 03")
    assert decode(wire)[0] == [DleFrame(h("83 01 10 00 00"))]


def test_unstuffed_dle_etx_ends_the_frame_early() -> None:
    wire = encode(h("83 01 10 03 00 00"), stuff=False)
    assert wire == h("10 02 10 10 83 01 10 03 00 00 10 03")
    frames, decoder = decode(wire)
    assert frames == [DleFrame(h("83 01"))]
    assert decoder.stats.errors == 1 and decoder.error_count == 1  # the stray 10 03


def test_encode_limits() -> None:
    assert len(encode(bytes(MAX_PAYLOAD))) == MAX_PAYLOAD + 6
    with pytest.raises(EncodeError):
        encode(bytes(MAX_PAYLOAD + 1))
    with pytest.raises(EncodeError):
        encode(bytes(MAX_PAYLOAD + 1), stuff=False)
    with pytest.raises(EncodeError):
        encode("text")  # type: ignore[arg-type]


# -- garbage and resync --------------------------------------------------------------------

@pytest.mark.parametrize("garbage, errors, isr_errors", [
    (b"", 0, 0),
    (h("00 FF 41 03 02"), 0, 0),          # no 0x10: idle fill
    (h("10 41"), 1, 1),                    # 10 then not 02
    (h("10 10"), 1, 1),                    # the second 10 is consumed by the error
    (h("10 02 41"), 1, 1),
    (h("10 02 10 41"), 1, 1),
    (h("10 02 10 10 41 10 41"), 1, 0),     # 10 41 inside a frame: dropped, not counted
    (h("10 03"), 1, 1),                    # a stray trailer
])
def test_garbage_before_a_frame(garbage: bytes, errors: int, isr_errors: int) -> None:
    decoder = check_resync(DleDecoder, garbage, REPLY_WIRE, [DleFrame(REPLY)])
    assert decoder.stats == DecoderStats(frames=1, errors=errors,
                                         discarded_bytes=len(garbage))
    assert decoder.error_count == isr_errors
    assert decoder.idle


def test_garbage_between_frames() -> None:
    data = h("FF 00") + REPLY_WIRE + h("55 AA 03 02") + OTHER_WIRE + h("00")
    frames, decoder = decode(data)
    assert frames == [DleFrame(REPLY), DleFrame(OTHER)]
    assert decoder.stats == DecoderStats(frames=2, errors=0, discarded_bytes=7)


def test_error_byte_is_consumed() -> None:
    # 10 10 02 10 10 ...: state 1 takes the second 10 as an error and it starts nothing,
    # so the frame behind it is lost (its own header bytes then count as errors)
    frames, decoder = decode(h("10") + REPLY_WIRE + OTHER_WIRE)
    assert frames == [DleFrame(OTHER)]
    # 10|10 err, 02 idle, 10 10 err, payload idle, 10 03 err
    assert decoder.stats.errors == 3 and decoder.error_count == 3


@pytest.mark.parametrize("garbage, state", [
    (h("41 10"), RxState.WAIT_STX),
    (h("10 02"), RxState.WAIT_DLE2),
    (h("10 02 10"), RxState.WAIT_DLE3),
    (h("10 02 10 10 41"), RxState.DATA),
    (h("10 02 10 10 41 10"), RxState.DATA_DLE),
])
def test_garbage_leaving_the_receiver_busy(garbage: bytes, state: RxState) -> None:
    decoder = DleDecoder()
    decoder.feed(garbage)
    assert list(decoder.frames()) == []
    assert decoder.state is state and not decoder.idle
    decoder.feed(REPLY_WIRE + OTHER_WIRE)
    got = list(decoder.frames())
    merged = {
        RxState.WAIT_DLE3: [DleFrame(h("02 10") + REPLY)],
        RxState.DATA_DLE: [DleFrame(h("41 10 02 10") + REPLY)],
    }.get(state, [])
    assert got == merged + [DleFrame(OTHER)]  # the next frame only is lost or merged
    assert decoder.idle


# -- UART errors ---------------------------------------------------------------------------

def test_uart_error_mid_frame() -> None:
    decoder = DleDecoder()
    decoder.feed(REPLY_WIRE[:6])
    decoder.uart_error()           # in place of the 7th byte (0x25)
    decoder.feed(REPLY_WIRE[7:] + OTHER_WIRE)
    assert list(decoder.frames()) == [DleFrame(OTHER)]
    # the rest of the broken frame: 0C 00 00 idle, then 10 03 a header error
    assert decoder.stats.errors == 2 and decoder.error_count == 2
    assert decoder.stats.discarded_bytes == len(REPLY_WIRE) - 1


def test_uart_error_when_idle_costs_nothing_but_the_count() -> None:
    decoder = DleDecoder()
    decoder.uart_error()
    decoder.feed(REPLY_WIRE)
    decoder.uart_error()
    decoder.feed(OTHER_WIRE)
    decoder.uart_error()
    assert list(decoder.frames()) == [DleFrame(REPLY), DleFrame(OTHER)]
    assert decoder.stats == DecoderStats(frames=2, errors=3, discarded_bytes=0)
    assert decoder.error_count == 3
    assert str(decoder.last_error) == "UART error"


def test_uart_error_applies_in_stream_order() -> None:
    decoder = DleDecoder()
    decoder.feed(REPLY_WIRE[:6])
    decoder.uart_error()
    assert decoder.stats.errors == 0  # nothing parsed yet: feed only buffers
    decoder.feed(REPLY_WIRE)
    assert list(decoder.frames()) == [DleFrame(REPLY)]
    assert decoder.stats.errors == 1 and decoder.idle


def test_uart_error_between_idle_bytes_and_a_frame() -> None:
    decoder = DleDecoder()
    decoder.feed(h("41 42"))
    decoder.uart_error()
    decoder.feed(REPLY_WIRE)
    assert list(decoder.frames()) == [DleFrame(REPLY)]
    assert decoder.stats == DecoderStats(frames=1, errors=1, discarded_bytes=2)


# -- overflow ------------------------------------------------------------------------------

def test_buffer_size() -> None:
    assert RBSIZE == 64 and MAX_PAYLOAD == 62
    assert DleDecoder().max_payload == 62
    assert DleDecoder(rbsize=8).max_payload == 6
    with pytest.raises(ValueError):
        DleDecoder(rbsize=1)


def test_largest_payload_fits() -> None:
    payload = bytes(range(0x20, 0x20 + MAX_PAYLOAD))
    assert decode(encode(payload))[0] == [DleFrame(payload)]


def test_overflow_at_the_trailer() -> None:
    # rbsize 8: 7 payload bytes fit, the trailer's 10 is the 8th stored byte
    wire = h("10 02 10 10 01 02 03 04 05 06 07 10 03")
    frames, decoder = decode(wire + OTHER_WIRE, rbsize=8)
    assert frames == [DleFrame(OTHER)]  # the ISR would go on to a count -1 "frame"
    assert decoder.stats.errors == 1 and decoder.error_count == 0
    assert "overflows" in str(decoder.last_error)


def test_overflow_on_a_stuffed_dle() -> None:
    # the 8th stored byte is the first 10 of a stuffed pair: the decoder hunts again, so
    # the pair's second 10 starts a header that the trailer's 10 breaks
    wire = h("10 02 10 10 01 02 03 04 05 06 07 10 10 10 03")
    frames, decoder = decode(wire + OTHER_WIRE, rbsize=8)
    assert frames == [DleFrame(OTHER)]
    assert decoder.stats.errors == 2 and decoder.error_count == 1


def test_six_byte_payload_fits_rbsize_8() -> None:
    assert decode(h("10 02 10 10 01 02 03 04 05 06 10 03"), rbsize=8)[0] == \
        [DleFrame(h("01 02 03 04 05 06"))]


def test_bounded_buffer_mid_frame() -> None:
    decoder = DleDecoder(max_buffer=8)
    decoder.feed(REPLY_WIRE[:6])
    assert decoder.next_frame() is NEED_DATA and decoder.state is RxState.DATA
    decoder.feed(REPLY_WIRE[6:])       # 12 bytes held in 8: the frame's start is dropped
    assert list(decoder.frames()) == []
    assert decoder.stats.discarded_bytes + decoder.buffered == len(REPLY_WIRE)
    decoder.feed(OTHER_WIRE)
    assert list(decoder.frames()) == [DleFrame(OTHER)]


def test_frames_are_frozen_and_slotted() -> None:
    frame = DleFrame(b"x")
    with pytest.raises(dataclasses.FrozenInstanceError):
        frame.payload = b"y"  # type: ignore[misc]
    assert not hasattr(frame, "__dict__")


# -- the reference: int_svc transliterated (L9035-9285) ----------------------------------

UART = None  # a stream item: the UART flagged an error instead of delivering a byte


@dataclasses.dataclass
class Isr:
    """``int_svc`` line by line; the one change is the project's overflow rule (state 0,
    where the thesis also tests the overflowing byte for 0x10)."""

    rbsize: int
    intstatus: int = 0
    recbuf: list[int] = dataclasses.field(default_factory=list)
    error_count: int = 0
    dropped: int = 0
    overflows: int = 0
    frames: list[bytes] = dataclasses.field(default_factory=list)
    taken: int = 0        # bytes from a frame's first 10 to its 03, over all frames
    _start: int = 0
    _index: int = 0

    def receive(self, item: int | None) -> None:
        if item is None:  # serr
            self.intstatus, self.recbuf = 0, []
            self.error_count += 1
            return
        c, self._index = item, self._index + 1
        if self.intstatus == 0:
            if c == 0x10:
                self.intstatus, self._start = 1, self._index - 1
        elif self.intstatus in (1, 2, 3):
            expected = 0x02 if self.intstatus == 1 else 0x10
            if c == expected:
                self.intstatus += 1
            else:
                self.intstatus, self.recbuf = 0, []
                self.error_count += 1
        elif self.intstatus == 4:
            self.recbuf.append(c)
            if len(self.recbuf) >= self.rbsize:
                self.intstatus, self.recbuf = 0, []
                self.overflows += 1
                return
            if c == 0x10:
                self.intstatus = 5
        elif c == 0x10:
            self.intstatus = 4
        elif c == 0x03:
            self.recbuf.append(0x03)
            count = len(self.recbuf) - 2
            self.frames.append(bytes(self.recbuf[:count]))
            self.taken += self._index - self._start
            self.intstatus, self.recbuf = 0, []
        else:
            self.intstatus, self.recbuf = 0, []
            self.dropped += 1


# -- fuzz ----------------------------------------------------------------------------------

# bytes biased towards the framing bytes: a quarter 0x10, one in sixteen 02 and 03 each
BIAS = bytes(range(0x80)) + b"\x10" * 0x40 + b"\x02" * 0x10 + b"\x03" * 0x10 + \
    bytes(range(0xE0, 0x100))
noise = st.binary(max_size=12).map(lambda data: data.translate(BIAS))
payloads = st.binary(max_size=20).map(lambda data: data.translate(BIAS))


@st.composite
def pieces(draw: st.DrawFn) -> list[int | None]:
    """One piece of a stream: a frame (whole, cut, with a stuffing error, unstuffed),
    noise, or a UART error."""
    kind = draw(st.sampled_from(["frame", "frame", "cut", "badstuff", "raw", "noise",
                                 "uart"]))
    if kind == "uart":
        return [UART]
    if kind == "noise":
        return list(draw(noise))
    payload = draw(payloads)
    wire = encode(payload, stuff=kind != "raw")
    if kind == "cut":
        wire = wire[:draw(st.integers(0, len(wire) - 1))]
    elif kind == "badstuff":
        at = draw(st.integers(4, len(wire) - 2))
        wire = wire[:at] + bytes([0x10, draw(st.integers(0x11, 0xFF))]) + wire[at:]
    return list(wire)


def feed_stream(decoder: DleDecoder, stream: list[int | None], sizes: list[int]
                ) -> tuple[list[DleFrame], int]:
    """Feed ``stream`` in chunks of ``sizes`` (cycled), draining as we go."""
    got: list[DleFrame] = []
    fed, i, k = 0, 0, 0
    while i < len(stream):
        if stream[i] is UART:
            decoder.uart_error()
            i += 1
            continue
        size = sizes[k % len(sizes)]
        k += 1
        chunk = []
        while i < len(stream) and stream[i] is not UART and len(chunk) < size:
            chunk.append(stream[i])
            i += 1
        decoder.feed(bytes(chunk))  # type: ignore[arg-type]
        fed += len(chunk)
        got += decoder.frames()
    got += decoder.frames()
    return got, fed


@settings(max_examples=examples(10_000), deadline=None)
@given(st.lists(pieces(), max_size=10).map(lambda ps: [b for p in ps for b in p]),
       st.lists(st.integers(1, 16), min_size=1, max_size=4), st.sampled_from([8, 16, RBSIZE]))
def test_stream_fuzz_matches_the_isr(stream: list[int | None], sizes: list[int],
                                     rbsize: int) -> None:
    decoder = DleDecoder(rbsize=rbsize)
    got, fed = feed_stream(decoder, stream, sizes)
    isr = Isr(rbsize)
    for item in stream:
        isr.receive(item)
    assert [f.payload for f in got] == isr.frames
    assert decoder.error_count == isr.error_count
    assert decoder.stats.errors == isr.error_count + isr.dropped + isr.overflows
    assert decoder.stats.frames == len(got)
    assert decoder.state == isr.intstatus
    assert isr.taken + decoder.stats.discarded_bytes + decoder.buffered == fed


@settings(max_examples=examples(2_000), deadline=None)
@given(st.lists(pieces(), max_size=10).map(lambda ps: [b for p in ps for b in p]),
       st.lists(st.integers(1, 16), min_size=1, max_size=4), st.integers(1, 24))
def test_bounded_buffer_never_crashes(stream: list[int | None], sizes: list[int],
                                      max_buffer: int) -> None:
    decoder = DleDecoder(max_buffer=max_buffer)
    got, fed = feed_stream(decoder, stream, sizes)
    assert decoder.buffered <= max_buffer
    assert all(len(f.payload) <= decoder.max_payload for f in got)
    assert decoder.stats.discarded_bytes + decoder.buffered <= fed


def _odd_trailing_dle(data: bytes) -> bool:
    return (len(data) - len(data.rstrip(b"\x10"))) % 2 == 1


@settings(max_examples=examples(3_000), deadline=None)
@given(noise | st.binary(max_size=30), st.lists(payloads, min_size=1, max_size=3))
def test_garbage_leaving_the_receiver_idle_costs_no_frame(garbage: bytes,
                                                          frames: list[bytes]) -> None:
    decoder = DleDecoder()
    decoder.feed(garbage)
    list(decoder.frames())
    if b"\x10\x02" not in garbage and not _odd_trailing_dle(garbage):
        assert decoder.idle  # the byte-level rule of the class docstring
    assume(decoder.idle)
    decoder.feed(b"".join(encode(p) for p in frames))
    assert [f.payload for f in decoder.frames()] == frames


# a lone 10, a partial header, or an open frame (optionally ending in a 10)
busy_tails = st.sampled_from([h("10"), h("10 02"), h("10 02 10")]) | st.builds(
    lambda data, dle_: h("10 02 10 10") + encode(data)[4:-2] + dle_,
    payloads, st.sampled_from([b"", h("10")]))


@settings(max_examples=examples(3_000), deadline=None)
@given(noise, busy_tails, payloads, payloads)
def test_busy_garbage_costs_at_most_the_next_frame(garbage: bytes, tail: bytes, first: bytes,
                                                   second: bytes) -> None:
    decoder = DleDecoder(rbsize=256)  # room for any merged frame
    decoder.feed(garbage + tail)
    list(decoder.frames())
    assume(not decoder.idle)
    decoder.feed(encode(first))
    merged = [f.payload for f in decoder.frames()]
    assert merged != [first] and len(merged) <= 1
    assert decoder.idle
    decoder.feed(encode(second))
    assert [f.payload for f in decoder.frames()] == [second]


@settings(max_examples=examples(2_000), deadline=None)
@given(payloads)
def test_encode_round_trip(payload: bytes) -> None:
    wire = encode(payload)
    assert wire[:4] == dle.HEADER and wire[-2:] == dle.TRAILER
    assert wire[4:-2].replace(b"\x10\x10", b"").count(b"\x10") == 0
    assert decode(wire)[0] == [DleFrame(payload)]
