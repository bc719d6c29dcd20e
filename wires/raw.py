"""The codec of a wire with no known protocol: bytes pass through as they arrive.

Each non-empty ``feed`` burst becomes one :class:`RawChunk`; nothing is ever an error, so
every byte fed comes out in a chunk unless the buffer overflowed (then the oldest bytes are
dropped, as for every :class:`~wires.base.Decoder`). :func:`annotate` and :func:`hex_ascii`
render bytes the way ``hexdump -C`` does (hex, then printable ASCII between bars), without
offsets.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from wires.base import DEFAULT_MAX_BUFFER, NEED_DATA, Decoder, EncodeError, NeedData


@dataclass(frozen=True, slots=True)
class RawChunk:
    """One burst of bytes, as the reader received it."""

    data: bytes


class RawDecoder(Decoder[RawChunk]):
    """One :class:`RawChunk` per ``feed`` burst, in order."""

    def __init__(self, max_buffer: int = DEFAULT_MAX_BUFFER) -> None:
        super().__init__(max_buffer)
        self._bursts: deque[int] = deque()  # lengths of the buffered bursts, oldest first

    def feed(self, data: bytes) -> None:
        if data:
            self._bursts.append(len(data))
        super().feed(data)

    def _dropped_oldest(self, count: int) -> None:
        while count:
            if self._bursts[0] <= count:
                count -= self._bursts.popleft()
            else:
                self._bursts[0] -= count
                count = 0

    def _parse(self, buf: bytearray) -> RawChunk | NeedData:
        if not self._bursts:
            return NEED_DATA
        size = self._bursts.popleft()
        chunk = bytes(buf[:size])
        del buf[:size]
        return RawChunk(chunk)


def encode(frame: RawChunk) -> bytes:
    """The chunk's bytes."""
    if not isinstance(frame, RawChunk):
        raise EncodeError(f"raw encodes RawChunk, not {type(frame).__name__}")
    return frame.data


def annotate(frame: RawChunk) -> str:
    """``48 65 6c 6c 6f 0d 0a  |Hello..|``"""
    return _line(frame.data, 0)


def hex_ascii(data: bytes, width: int = 16) -> list[str]:
    """``hexdump -C``-style lines of ``width`` bytes, hex padded so the ASCII bars align."""
    if width <= 0:
        raise ValueError(f"width must be positive, not {width}")
    return [_line(data[i:i + width], 3 * width - 1) for i in range(0, len(data), width)]


def _line(data: bytes, hex_width: int) -> str:
    text = "".join(chr(b) if 0x20 <= b <= 0x7E else "." for b in data)
    return f"{data.hex(' '):<{hex_width}}  |{text}|"
