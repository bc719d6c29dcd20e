"""Pioneer ARCOS ("SIP") framing: the packet both directions share, and its decoder.

Every packet, in both directions (ARIA ``src/ArRobotPacket.cpp:97-143``; P3MAN p43)::

    +------+------+-------+----+----------------+-------+-------+
    | 0xFA | 0xFB | COUNT | ID | payload ...    | CK_HI | CK_LO |
    +------+------+-------+----+----------------+-------+-------+
                    COUNT = len(ID + payload) + 2, from 3 to 249
                    CK    = sum of big-endian 16-bit words over ID..payload, an odd
                            last byte XORed into the low byte; high byte sent first

Data fields are little-endian; only the checksum is big-endian. What a packet carries is
elsewhere: client commands in :mod:`wires.arcos` (which re-exports this module's names),
server packets in :mod:`wires.arcos_server`; both build on this module, and neither is
imported here.
"""

from __future__ import annotations

from dataclasses import dataclass

from wires.base import DEFAULT_MAX_BUFFER, NEED_DATA, Decoder, EncodeError, FrameError, NeedData

__all__ = ["HEADER", "MAX_COUNT", "MAX_PAYLOAD", "MIN_COUNT", "Packet", "PacketDecoder",
           "checksum", "encode_packet"]

HEADER = b"\xfa\xfb"
MIN_COUNT = 3                   # ID + checksum
MAX_COUNT = 249                 # P2MAN Table 4: "Maximum of 249"
MAX_PAYLOAD = MAX_COUNT - 3


def checksum(data: bytes) -> int:
    """The checksum of ID..payload (ARIA ``ArRobotPacket::calcCheckSum``, cpp:120-134)."""
    total = sum(data[i] << 8 | data[i + 1] for i in range(0, len(data) - 1, 2)) & 0xFFFF
    return total ^ data[-1] if len(data) % 2 else total


@dataclass(frozen=True, slots=True)
class Packet:
    """One framed packet: ID (command number or server packet type) and payload."""

    id: int
    payload: bytes

    def encode(self) -> bytes:
        return encode_packet(self.id, self.payload)


def encode_packet(id: int, payload: bytes = b"") -> bytes:  # noqa: A002 (the protocol's word)
    """The full frame ``FA FB COUNT ID payload CK_HI CK_LO``."""
    if not 0 <= id <= 0xFF:
        raise EncodeError(f"packet ID {id} is not a byte")
    if len(payload) > MAX_PAYLOAD:
        raise EncodeError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    body = bytes([id]) + bytes(payload)
    return HEADER + bytes([len(body) + 2]) + body + checksum(body).to_bytes(2, "big")


def _start(buf: bytearray) -> int:
    """Offset of the first possible packet start: FA FB, or a 0xFA as the last byte."""
    at = buf.find(HEADER)
    if at < 0:
        at = len(buf) - 1 if buf.endswith(b"\xfa") else len(buf)
    return at


class PacketDecoder(Decoder[Packet]):
    """Packets from an ARCOS byte stream, hunting headers as ARIA's ArRobotPacketReceiver.

    Resync rules (ARIA ``src/ArRobotPacketReceiver.cpp``, ``receivePacket()``):

    * bytes before ``FA FB`` (ARIA's ``WMS2\\r`` modem string, line noise, an ``FA``
      not followed by ``FB``) are skipped: discarded, not errors; ``FA FA FB`` syncs on
      the second ``FA``;
    * a COUNT outside 3..249, a bad checksum, or a stalled packet (see :meth:`stall`)
      is one error and costs only its two header bytes: hunting resumes at the COUNT
      byte. ARIA skips the whole bad packet; rescanning its body instead recovers a
      good packet that starts inside it (the usual case when a byte was lost, so the
      COUNT of the broken packet reaches into the next one). A broken packet's other
      bytes are then skipped as noise (discarded, no further error).

    A corrupt COUNT makes the decoder wait for that many bytes; packets behind it come
    out once they have arrived, or at :meth:`stall`.

    Stall contract: ARIA drops a packet whose body stalls for more than 100 ms. The
    decoder has no clock, so its owner calls :meth:`stall` when no byte has arrived for
    :attr:`STALL_TIMEOUT` seconds while :attr:`mid_packet` is true (after draining
    :meth:`frames`), then drains :meth:`frames` again.
    """

    STALL_TIMEOUT = 0.1  # seconds (ArRobotPacketReceiver.cpp:267)

    def __init__(self, max_buffer: int = DEFAULT_MAX_BUFFER) -> None:
        super().__init__(max_buffer)
        self._stalled = False  # stall() was called and nothing was fed since

    def feed(self, data: bytes) -> None:
        if data:
            self._stalled = False
        super().feed(data)

    @property
    def mid_packet(self) -> bool:
        """True while the first packet started in the buffer is incomplete."""
        buf = self._buffer
        at = _start(buf)
        rest = len(buf) - at
        if rest < 3:
            return rest > 0
        return MIN_COUNT <= buf[at + 2] <= MAX_COUNT and rest < 3 + buf[at + 2]

    def stall(self) -> None:
        """The line went idle mid-packet: drop that packet (one error).

        Everything buffered is final until the next :meth:`feed`: complete packets in it
        still come out of :meth:`frames`, and each further incomplete one is dropped
        as another error. A no-op unless :attr:`mid_packet`.
        """
        if not self.mid_packet:
            return
        buf = self._buffer
        size = min(len(buf), _start(buf) + 2)
        del buf[:size]
        self.stats.errors += 1
        self.stats.discarded_bytes += size
        self.last_error = FrameError("packet stalled")
        self._stalled = True

    def _parse(self, buf: bytearray) -> Packet | NeedData:
        skipped = _start(buf)
        del buf[:skipped]  # noise before a header: discarded, not an error
        packet = self._packet(buf)
        if packet is not NEED_DATA:  # the base counts what NEED_DATA and errors remove
            self.stats.discarded_bytes += skipped
        return packet

    def _packet(self, buf: bytearray) -> Packet | NeedData:
        if len(buf) >= 3:
            count = buf[2]
            if not MIN_COUNT <= count <= MAX_COUNT:
                del buf[:2]
                raise FrameError(f"COUNT {count} outside {MIN_COUNT}..{MAX_COUNT}")
            if len(buf) >= 3 + count:
                return _take(buf, 3 + count)
        if buf and self._stalled:
            del buf[:2]
            raise FrameError("packet stalled")
        return NEED_DATA


def _take(buf: bytearray, size: int) -> Packet:
    body = bytes(buf[3:size - 2])
    sent = buf[size - 2] << 8 | buf[size - 1]
    if checksum(body) != sent:
        del buf[:2]
        raise FrameError(f"bad checksum {sent:04x}, computed {checksum(body):04x}")
    del buf[:size]
    return Packet(body[0], body[1:])
