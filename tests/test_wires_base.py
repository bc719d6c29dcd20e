"""wires.base contract, wires.raw and wires.registry."""

from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import pytest
from hypothesis import given, settings, strategies as st

from tests.codec_helpers import check_resync, tr
from wires import base, raw, registry
from wires.base import NEED_DATA, Decoder, DecoderStats, EncodeError, FrameError, NeedData
from wires.raw import RawChunk, RawDecoder, annotate, hex_ascii

pytestmark = pytest.mark.timeout(60)


def joined(frames: list[RawChunk]) -> bytes:
    return b"".join(f.data for f in frames)


# -- a toy framed codec exercising the base contract -------------------------------------

@dataclasses.dataclass(frozen=True, slots=True)
class Line:
    data: bytes


class LineDecoder(Decoder[Line]):
    """Frames are ASCII lines ending in LF; a line holding a byte >= 0x80 is bad."""

    def __init__(self, max_buffer: int = base.DEFAULT_MAX_BUFFER, consume: bool = True):
        super().__init__(max_buffer)
        self.consume = consume  # False: raise without removing anything

    def _parse(self, buf: bytearray) -> Line | NeedData:
        end = buf.find(b"\n")
        if end < 0:
            return NEED_DATA
        line = bytes(buf[:end])
        if any(b >= 0x80 for b in line):
            if self.consume:
                del buf[:end + 1]
            raise FrameError(f"non-ASCII line of {end} bytes")
        del buf[:end + 1]
        return Line(line)


def test_tr_on_a_framed_codec() -> None:
    tr(LineDecoder, b"hello\n", [Line(b"hello")], trailing=b"\xffpartial")
    tr(LineDecoder, b"a\nbc\n", [Line(b"a"), Line(b"bc")])


def test_resync_skips_a_bad_frame() -> None:
    d = check_resync(LineDecoder, b"b\xe4d\n", b"ok\n", [Line(b"ok")])
    assert d.stats == DecoderStats(frames=1, errors=1, discarded_bytes=4)
    assert isinstance(d.last_error, FrameError)


def test_error_without_consuming_still_progresses() -> None:
    d = LineDecoder(consume=False)
    d.feed(b"\xff\nok\n")
    # the parser removed nothing, so the base drops one byte ("\xff") and parses again
    assert list(d.frames()) == [Line(b""), Line(b"ok")]
    assert d.stats == DecoderStats(frames=2, errors=1, discarded_bytes=1)


def test_error_on_empty_buffer_does_not_spin() -> None:
    class Broken(Decoder[Line]):
        def _parse(self, buf: bytearray) -> Line | NeedData:
            raise FrameError("always")

    d = Broken()
    assert d.next_frame() is NEED_DATA
    assert d.stats.errors == 1


def test_overflow_drops_oldest() -> None:
    d = LineDecoder(max_buffer=4)
    d.feed(b"abcdef")
    assert d.buffered == 4
    assert d.stats.discarded_bytes == 2
    d.feed(b"\n")
    assert list(d.frames()) == [Line(b"def")]


@settings(max_examples=500, deadline=None)
@given(st.lists(st.binary(max_size=20).map(lambda b: b.replace(b"\x01", b"\n")), max_size=20),
       st.integers(1, 32), st.booleans())
def test_base_accounts_for_every_byte(feeds: list[bytes], max_buffer: int,
                                      consume: bool) -> None:
    d = LineDecoder(max_buffer, consume=consume)
    taken = 0
    for data in feeds:
        d.feed(data)
        assert d.buffered <= max_buffer
        for line in d.frames():
            assert all(b < 0x80 for b in line.data)
            taken += len(line.data) + 1
    assert taken + d.stats.discarded_bytes + d.buffered == sum(map(len, feeds))


def test_max_buffer_must_be_positive() -> None:
    with pytest.raises(ValueError, match="max_buffer"):
        LineDecoder(max_buffer=0)


def test_need_data_sentinel() -> None:
    assert repr(NEED_DATA) == "NEED_DATA"
    assert NEED_DATA is base.NEED_DATA
    assert LineDecoder().next_frame() is NEED_DATA


def test_error_family() -> None:
    assert issubclass(FrameError, base.WireError)
    assert issubclass(EncodeError, base.WireError)
    assert not issubclass(FrameError, EncodeError)


def test_generic_annotate() -> None:
    assert base.annotate(Line(b"a\n")) == "Line data=61 0a"
    assert base.annotate(42) == "42"


def test_wires_never_import_bench() -> None:
    for path in Path(base.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            assert not any(n.split(".")[0] == "bench" for n in names), path


# -- raw -----------------------------------------------------------------------------------

def test_tr_on_raw() -> None:
    tr(RawDecoder, b"Hello\r\n", [RawChunk(b"Hello\r\n")], canon=joined)
    check_resync(RawDecoder, b"\x00\xff", b"ok", [RawChunk(b"ok")], canon=joined)


def test_raw_one_chunk_per_burst() -> None:
    d = RawDecoder()
    d.feed(b"ab")
    d.feed(b"")
    d.feed(b"cd")
    assert list(d.frames()) == [RawChunk(b"ab"), RawChunk(b"cd")]
    assert d.next_frame() is NEED_DATA
    assert d.stats == DecoderStats(frames=2, errors=0, discarded_bytes=0)


def test_raw_overflow_trims_the_oldest_bursts() -> None:
    d = RawDecoder(max_buffer=4)
    d.feed(b"abc")
    d.feed(b"defg")
    assert list(d.frames()) == [RawChunk(b"defg")]
    d.feed(b"hijkl")
    assert list(d.frames()) == [RawChunk(b"ijkl")]
    assert d.stats.discarded_bytes == 4


def test_frames_are_frozen_and_slotted() -> None:
    chunk = RawChunk(b"x")
    with pytest.raises(dataclasses.FrozenInstanceError):
        chunk.data = b"y"  # type: ignore[misc]
    assert not hasattr(chunk, "__dict__")


def test_raw_encode() -> None:
    assert raw.encode(RawChunk(b"\x01\x02")) == b"\x01\x02"
    with pytest.raises(EncodeError):
        raw.encode(b"\x01")  # type: ignore[arg-type]


def test_annotate_golden() -> None:
    assert annotate(RawChunk(b"Hello\r\n")) == "48 65 6c 6c 6f 0d 0a  |Hello..|"
    assert annotate(RawChunk(b" ~\x7f\x1f\x80")) == "20 7e 7f 1f 80  | ~...|"


def test_hex_ascii_golden() -> None:
    assert hex_ascii(b"") == []
    assert hex_ascii(b"ABCDEFGHIJKLMNOPQRS\x00") == [
        "41 42 43 44 45 46 47 48 49 4a 4b 4c 4d 4e 4f 50  |ABCDEFGHIJKLMNOP|",
        "51 52 53 00                                      |QRS.|",
    ]
    assert hex_ascii(b"\x01ab", width=2) == [
        "01 61  |.a|",
        "62     |b|",
    ]
    with pytest.raises(ValueError):
        hex_ascii(b"x", width=0)


bursts = st.lists(st.tuples(st.binary(max_size=40), st.booleans()), max_size=30)


def _is_subsequence(small: bytes, big: bytes) -> bool:
    it = iter(big)
    return all(b in it for b in small)


@settings(max_examples=500, deadline=None)
@given(bursts, st.integers(1, 64) | st.none())
def test_raw_never_crashes_and_loses_nothing(feeds: list[tuple[bytes, bool]],
                                             max_buffer: int | None) -> None:
    d = RawDecoder() if max_buffer is None else RawDecoder(max_buffer)
    chunks: list[RawChunk] = []
    for data, drain in feeds:
        d.feed(data)
        assert d.buffered <= d.max_buffer
        if drain:
            chunks += d.frames()
    chunks += d.frames()
    sent = b"".join(data for data, _ in feeds)
    got = joined(chunks)
    assert d.buffered == 0
    assert all(c.data for c in chunks)
    assert len(got) + d.stats.discarded_bytes == len(sent)
    assert d.stats.frames == len(chunks)
    assert d.stats.errors == 0
    if max_buffer is None:
        assert got == sent
        assert [c.data for c in chunks] == [data for data, _ in feeds if data]
    else:
        assert _is_subsequence(got, sent)


# -- registry ------------------------------------------------------------------------------

def test_registry_rows() -> None:
    assert registry.get("raw") is registry.PROTOCOLS["raw"]
    for name, info in registry.PROTOCOLS.items():
        assert info.name == name
        assert info.description
        assert isinstance(info.decoder(), Decoder)
    raw = registry.PROTOCOLS["raw"].decoder()
    raw.feed(b"hi")
    assert registry.PROTOCOLS["raw"].annotate(raw.next_frame()) == "68 69  |hi|"


def test_registry_unknown_lists_known() -> None:
    known = r"\(known: arcos, dtmf, modbus, pn532, radio, raw, strobe\)"
    with pytest.raises(KeyError, match=r"unknown protocol 'nope' " + known):
        registry.get("nope")
