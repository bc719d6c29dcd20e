"""DLE framing of the radio link, byte-exact to the pheromone server's receive ISR.

One frame on the wire (``send_header``/``send_trailer``, thesis L9313-9337)::

    +----+----+----+----+------------------------------+----+----+
    | 10 | 02 | 10 | 10 | payload, every 10 sent 10 10 | 10 | 03 |
    +----+----+----+----+------------------------------+----+----+
     DLE  STX  fixed marker      (DLE stuffing)          DLE  ETX

The header's trailing ``10 10`` is a fixed marker, not a stuffed payload byte: the ISR's
states 2 and 3 check it and store nothing, so the first payload byte is the one after it.

The receiver (``int_svc``, L9035-9285) is a six-state machine; :class:`DleDecoder` runs it
byte for byte::

    state 0  WAIT_DLE   10 -> 1, anything else ignored (idle fill, not an error)
    state 1  WAIT_STX   02 -> 2, else error -> 0
    state 2  WAIT_DLE2  10 -> 3, else error -> 0
    state 3  WAIT_DLE3  10 -> 4, else error -> 0
    state 4  DATA       store the byte (RBSIZE stored: overflow -> 0); 10 -> 5
    state 5  DATA_DLE   10 -> 4 (the stuffed 10 was stored once, in state 4)
                        03 -> store 03; frame complete, count = stored - 2; -> 0
                        else drop the frame -> 0 (not counted in error_count)

The buffer holds the payload, the trailer's 10 and its 03, hence ``count = stored - 2``
is the payload length. Its size ``RBSIZE`` is not printed in the thesis; the project
takes 64 (:data:`RBSIZE`), so a payload holds at most ``RBSIZE - 2`` = 62 bytes.

The thesis sender ``send_packet`` (L9341-9350) does not stuff its payload; :func:`encode`
stuffs, and ``encode(payload, stuff=False)`` reproduces the thesis sender literally.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from enum import IntEnum

from wires.base import DEFAULT_MAX_BUFFER, NEED_DATA, Decoder, EncodeError, FrameError, NeedData

DLE, STX, ETX = 0x10, 0x02, 0x03
HEADER = bytes([DLE, STX, DLE, DLE])
TRAILER = bytes([DLE, ETX])
RBSIZE = 64                   # the ISR's recbuf size (not printed in the thesis)
MAX_PAYLOAD = RBSIZE - 2      # payload + trailer 10 must stay below RBSIZE (state 4)


class RxState(IntEnum):
    """The ISR's ``intstatus``; the comments are the thesis's own (translated)."""

    WAIT_DLE = 0   # "we wait for 0x10"
    WAIT_STX = 1   # "check whether 0x02 came; if not, back to 0"
    WAIT_DLE2 = 2  # "check whether 0x10 came; if not, back to 0"
    WAIT_DLE3 = 3  # "check whether 0x10 came; if yes, go to 4"
    DATA = 4       # "store the character; on DLE go to 5"
    DATA_DLE = 5   # "DLE stuffing (back to 4) or end of packet (0x03)"


_HEADER_NEXT = {RxState.WAIT_STX: (STX, RxState.WAIT_DLE2),
                RxState.WAIT_DLE2: (DLE, RxState.WAIT_DLE3),
                RxState.WAIT_DLE3: (DLE, RxState.DATA)}


@dataclass(frozen=True, slots=True)
class DleFrame:
    """One received frame: the payload, unstuffed."""

    payload: bytes


def encode(payload: bytes | bytearray | DleFrame, stuff: bool = True) -> bytes:
    """The frame ``10 02 10 10 payload 10 03``, every 0x10 of the payload doubled.

    ``stuff=False`` sends the payload as the thesis's ``send_packet`` does, unstuffed: a
    0x10 in it then ends or breaks the frame at the receiver. A payload longer than
    :data:`MAX_PAYLOAD` would overflow the receiver and raises :class:`EncodeError`.
    """
    data = payload.payload if isinstance(payload, DleFrame) else payload
    if not isinstance(data, (bytes, bytearray)):
        raise EncodeError(f"dle encodes bytes or DleFrame, not {type(data).__name__}")
    if len(data) > MAX_PAYLOAD:
        raise EncodeError(f"payload of {len(data)} bytes exceeds {MAX_PAYLOAD}")
    body = bytes(data).replace(b"\x10", b"\x10\x10") if stuff else bytes(data)
    return HEADER + body + TRAILER


class DleDecoder(Decoder[DleFrame]):
    """Frames from the radio byte stream, exactly as the thesis's receive ISR takes them.

    Every byte goes through :class:`RxState` as in ``int_svc``; the one deliberate
    difference is overflow (below). Errors (``stats.errors``, one :class:`FrameError`
    each, the attempt's bytes counted as discarded):

    * a header byte other than the expected ``02``/``10``/``10`` (states 1-3);
    * ``10`` followed by anything but ``10`` or ``03`` inside a frame (state 5): the frame
      is dropped;
    * a frame that fills the receive buffer (state 4, see :attr:`max_payload`);
    * a UART error reported with :meth:`uart_error`.

    :attr:`error_count` mirrors the thesis variable: it counts only the header errors and
    UART errors, since the ISR does not count dropped frames or overflows.

    Resync: after an error the decoder hunts the next ``10 02`` (state 0), starting
    *after* the byte that caused the error: as in the ISR, that byte is consumed, so in
    ``10 10 02`` the second 10 does not start a frame. Bytes outside frames (no 0x10)
    are idle fill: discarded, not errors.

    Which garbage costs the next frame: exactly the garbage that leaves the receiver
    outside state 0 (:attr:`idle` false), that is, garbage ending inside a frame (after
    ``10 02 10 10``, no ``10 03`` yet), in a partial header (``10 02``, ``10 02 10``), or
    in a 0x10 taken as a frame start (a trailing run of an odd number of 0x10 bytes,
    since state 1 consumes a second 10 as an error). The next frame is then lost (states
    1, 2, 4) or merged with the garbage into one wrong frame (states 3, 5); either way
    the receiver is idle again after its trailer, provided the merged frame fits the
    buffer. Garbage with no ``10 02`` in it and an even trailing run of 0x10 (none
    included) never costs a frame.

    Overflow: the ISR resets when ``RBSIZE`` bytes are stored but then still tests the
    overflowing byte for 0x10 and, if it is one, enters state 5 with an empty buffer
    (L9198-9212); a following ``03`` would complete a frame of count -1. The decoder
    hunts from state 0 instead.

    Frames come out in order as they complete; the thesis's single ``recbuf`` could be
    overwritten by the next frame before its main loop read it. When the bounded buffer
    (``max_buffer``) drops bytes of a frame in progress, that frame is lost (one error)
    and the bytes of it still buffered are hunted again from state 0.
    """

    def __init__(self, max_buffer: int = DEFAULT_MAX_BUFFER, rbsize: int = RBSIZE) -> None:
        super().__init__(max_buffer)
        if rbsize < 2:
            raise ValueError(f"rbsize must be at least 2, not {rbsize}")
        self.rbsize = rbsize
        self.error_count = 0                    # the ISR's error_count
        self._state = RxState.WAIT_DLE
        self._stored = bytearray()              # recbuf[:rbptr]
        self._pos = 0                           # buf[:_pos] is the attempt run so far
        self._offset = 0                        # stream offset of buf[0]
        self._fed = 0                           # stream offset of the next byte fed
        self._uart_errors: deque[int] = deque()  # stream offsets of reported UART errors

    @property
    def max_payload(self) -> int:
        """The longest payload the buffer takes: ``rbsize - 2`` (payload + trailer 10 <
        rbsize in state 4)."""
        return self.rbsize - 2

    @property
    def state(self) -> RxState:
        """The ISR state after the bytes parsed so far (drain :meth:`frames` first)."""
        return self._state

    @property
    def idle(self) -> bool:
        """True in state 0: the next ``10 02 10 10`` starts a frame."""
        return self._state is RxState.WAIT_DLE

    def feed(self, data: bytes) -> None:
        self._fed += len(data)
        super().feed(data)

    def uart_error(self) -> None:
        """The UART flagged a framing, overrun or parity error on its next character.

        Call it in place of feeding that character: the ISR reads it and drops it
        (L9041-9057). In stream order, after the bytes fed so far, the receiver returns
        to state 0, the frame in progress is lost, and one error is counted (also in
        :attr:`error_count`); it takes effect when those bytes are parsed.
        """
        self._uart_errors.append(self._fed)

    def _dropped_oldest(self, count: int) -> None:
        self._offset += count
        if self._pos:  # the frame in progress lost its first bytes: hunt again
            self._pos = 0
            self._reset()
            self._count_error(FrameError("bytes of a frame in progress dropped"))

    def _parse(self, buf: bytearray) -> DleFrame | NeedData:
        skipped = 0
        while True:
            if self._uart_errors and self._uart_errors[0] <= self._offset + self._pos:
                self._uart_errors.popleft()
                self._uart_fault(buf)
                continue
            if self._state is RxState.WAIT_DLE:
                skipped += self._skip_idle(buf)
                if self._uart_errors and self._uart_errors[0] <= self._offset:
                    continue  # stopped at a UART error: apply it first
                if not buf:
                    return NEED_DATA
            if self._pos >= len(buf):
                return NEED_DATA
            byte = buf[self._pos]
            self._pos += 1
            frame = self._step(buf, byte)
            if frame is not None:
                self._take(buf, self._pos)
                self.stats.discarded_bytes += skipped  # the base counts only on NEED_DATA
                return frame

    def _skip_idle(self, buf: bytearray) -> int:
        """Drop bytes state 0 ignores, up to the next 0x10 or pending UART error."""
        limit = len(buf)
        if self._uart_errors:
            limit = max(0, min(limit, self._uart_errors[0] - self._offset))
        at = buf.find(DLE, 0, limit)
        size = limit if at < 0 else at
        self._take(buf, size)
        return size

    def _step(self, buf: bytearray, byte: int) -> DleFrame | None:
        state = self._state
        if state is RxState.WAIT_DLE:
            self._state = RxState.WAIT_STX  # only reached on a 0x10
        elif state in _HEADER_NEXT:
            expected, following = _HEADER_NEXT[state]
            if byte != expected:
                self.error_count += 1
                self._fail(buf, f"header: {expected:02x} expected in state {int(state)}, "
                                f"got {byte:02x}")
            self._state = following
        elif state is RxState.DATA:
            self._stored.append(byte)
            if len(self._stored) >= self.rbsize:
                self._fail(buf, f"frame overflows the {self.rbsize}-byte receive buffer")
            if byte == DLE:
                self._state = RxState.DATA_DLE
        elif byte == DLE:  # DATA_DLE: a stuffed 10, already stored once
            self._state = RxState.DATA
        elif byte == ETX:
            self._stored.append(ETX)
            count = len(self._stored) - 2
            frame = DleFrame(bytes(self._stored[:count]))
            self._reset()
            return frame
        else:
            self._fail(buf, f"10 {byte:02x} inside a frame: frame dropped")
        return None

    def _fail(self, buf: bytearray, why: str) -> None:
        """Abort the attempt: its bytes go, the receiver hunts again."""
        self._take(buf, self._pos)
        self._reset()
        raise FrameError(why)

    def _uart_fault(self, buf: bytearray) -> None:
        self.error_count += 1
        if self._pos:
            self._fail(buf, "UART error")
        self._reset()
        self._count_error(FrameError("UART error"))  # nothing to drop: count it here

    def _count_error(self, error: FrameError) -> None:
        self.stats.errors += 1
        self.last_error = error

    def _take(self, buf: bytearray, size: int) -> None:
        """Remove ``size`` bytes from the front of the buffer."""
        del buf[:size]
        self._offset += size
        self._pos = max(0, self._pos - size)

    def _reset(self) -> None:
        """Back to state 0 with an empty recbuf (the ISR's ``intstatus=0; rbptr=0``)."""
        self._state = RxState.WAIT_DLE
        self._stored.clear()


def annotate(frame: DleFrame) -> str:
    """``DLE 6 bytes: 83 01 25 0c 00 00`` (``DLE 0 bytes`` for an empty payload)."""
    text = f"DLE {len(frame.payload)} bytes"
    return f"{text}: {frame.payload.hex(' ')}" if frame.payload else text
