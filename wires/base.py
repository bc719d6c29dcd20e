"""The contract every codec in :mod:`wires` follows (sans-I/O, after h11 and pymodbus' framers).

A codec is a pure translation between bytes and frames: no ports, clocks or threads. Its
module provides

* a :class:`Decoder` subclass: ``feed(bytes)`` buffers, ``next_frame()`` returns one frame or
  :data:`NEED_DATA`, ``frames()`` drains every complete frame;
* ``encode(frame) -> bytes``, raising :class:`EncodeError` for a frame it cannot send;
* ``annotate(frame) -> str``, a one-line description for the sniffer;
* frame types as frozen slotted dataclasses.

Bad remote bytes never raise out of a decoder: it counts the error in :class:`DecoderStats`,
drops bytes and carries on with the next good frame (see :class:`Decoder` for the rules).
Exceptions that do reach callers mean local misuse. :mod:`wires` never imports :mod:`bench`:
the bench depends on the codecs, not the reverse.
"""

from __future__ import annotations

import abc
import dataclasses
import enum
from collections.abc import Iterator
from typing import Any, Generic, Literal, TypeAlias, TypeVar

DEFAULT_MAX_BUFFER = 64 * 1024


class WireError(Exception):
    """Base of the codec errors."""


class FrameError(WireError):
    """Remote bytes that do not form a valid frame.

    Raised inside a decoder's ``_parse`` and caught by :meth:`Decoder.next_frame`, which
    counts it; it never escapes a decoder.
    """


class EncodeError(WireError):
    """Local misuse: asked to encode a frame that cannot go on the wire."""


class _Sentinel(enum.Enum):
    NEED_DATA = enum.auto()

    def __repr__(self) -> str:
        return self.name


#: Returned by :meth:`Decoder.next_frame` when no complete frame is buffered.
NEED_DATA = _Sentinel.NEED_DATA
NeedData: TypeAlias = Literal[_Sentinel.NEED_DATA]

F = TypeVar("F")


@dataclasses.dataclass(slots=True)
class DecoderStats:
    """Counters of one decoder.

    frames: frames returned; errors: :class:`FrameError` resyncs; discarded_bytes: bytes
    that never became part of a frame (skipped while resyncing, or dropped because the
    buffer overflowed).
    """

    frames: int = 0
    errors: int = 0
    discarded_bytes: int = 0


class Decoder(abc.ABC, Generic[F]):
    """Bytes in, frames out.

    Subclasses implement :meth:`_parse`, which looks at the front of the buffer and either

    * removes one frame's bytes (``del buf[:n]``) and returns the frame;
    * returns :data:`NEED_DATA`, leaving a partial frame in the buffer; it may remove bytes
      that are never part of a frame (idle fill), which count as discarded, not as errors;
    * removes the bytes it has proven bad and raises :class:`FrameError`.

    Resync contract: on :class:`FrameError` the decoder counts one error, drops what
    ``_parse`` removed (at least one byte, so decoding always progresses) and parses again
    from the next byte. Garbage before, inside or after a frame therefore costs errors and
    discarded bytes, never a later good frame; a codec documents which of its frames can
    be lost to garbage that happens to look like a frame start.

    Bounded buffering: the buffer holds at most ``max_buffer`` bytes; beyond that the
    oldest are dropped and counted in ``stats.discarded_bytes``.
    """

    def __init__(self, max_buffer: int = DEFAULT_MAX_BUFFER) -> None:
        if max_buffer <= 0:
            raise ValueError(f"max_buffer must be positive, not {max_buffer}")
        self.max_buffer = max_buffer
        self.stats = DecoderStats()
        self.last_error: FrameError | None = None
        self._buffer = bytearray()

    @property
    def buffered(self) -> int:
        """Bytes received and not yet returned in a frame or discarded."""
        return len(self._buffer)

    def feed(self, data: bytes) -> None:
        """Buffer bytes received from the wire."""
        self._buffer += data
        excess = len(self._buffer) - self.max_buffer
        if excess > 0:
            del self._buffer[:excess]
            self.stats.discarded_bytes += excess
            self._dropped_oldest(excess)

    def next_frame(self) -> F | NeedData:
        """The next complete frame, or :data:`NEED_DATA` until more bytes are fed."""
        while True:
            before = len(self._buffer)
            try:
                frame = self._parse(self._buffer)
            except FrameError as error:
                if len(self._buffer) == before:
                    del self._buffer[:1]
                self.stats.errors += 1
                self.stats.discarded_bytes += before - len(self._buffer)
                self.last_error = error
                if before == 0:
                    return NEED_DATA  # nothing left to skip: never spin
                continue
            if frame is NEED_DATA:
                self.stats.discarded_bytes += before - len(self._buffer)
                return NEED_DATA
            self.stats.frames += 1
            return frame

    def frames(self) -> Iterator[F]:
        """Every complete frame buffered so far."""
        while (frame := self.next_frame()) is not NEED_DATA:
            yield frame

    def gap(self) -> None:
        """The line has been silent (a burst ended). Nothing for most codecs; those framed
        by silence (MODBUS RTU's t3.5) close the bytes buffered so far."""

    @abc.abstractmethod
    def _parse(self, buf: bytearray) -> F | NeedData:
        """Take one frame off the front of ``buf``; see the class docstring."""

    def _dropped_oldest(self, count: int) -> None:
        """Hook: ``count`` bytes were just dropped from the front of the buffer."""


def annotate(frame: Any) -> str:
    """A generic one-line description: the frame's type and fields, bytes in hex."""
    if not dataclasses.is_dataclass(frame):
        return repr(frame)
    fields = []
    for field in dataclasses.fields(frame):
        value = getattr(frame, field.name)
        shown = value.hex(" ") if isinstance(value, (bytes, bytearray)) else repr(value)
        fields.append(f"{field.name}={shown}")
    return f"{type(frame).__name__} {' '.join(fields)}"
