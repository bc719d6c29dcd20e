"""Beacon strobe bus conformance, host role (docs/conformance_beacons.md).

The suite plays the base station on the RS-485 strobe bus (19200 8N1) and the beacons are
on the port. The table ``cases/beacons_host.yaml`` holds the request/reply cases (PING
answered, bad CRC, foreign and broadcast addresses, unknown commands, wrong lengths, a
truncated frame, FIRE without reply); the code cases here SET a beacon to what it already
is, and, with the option ``receiver`` (the receiver board's 9600-baud line, a second
port), fire a beacon and wait for the board's detection frame.

Sources: docs/dtmf.md (Strobe wire: the frame layout, the commands, "broadcast only for
SET", CRC-8/MAXIM over addr..payload; Receiver wire: the 11-byte D7 frame; the MT8870
code table), docs/beacons.md (the burst starts ``latency`` after FIRE's last byte; StD
rises t_rec ≈ 30 ms after the burst reaches microphone A).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from typing import Any

import serial

from bench.conformance.core import READ_TICK, RX, Case, Context, Link, Suite, describe
from bench.conformance.table import load_table
from wires import dtmf
from wires.base import BITS_PER_BYTE, NEED_DATA, FrameError, NeedData

CASES_DIR = os.path.join(os.path.dirname(__file__), "cases")
HOST_TABLE = os.path.join(CASES_DIR, "beacons_host.yaml")
MACROS: dict[str, Callable[[bytes], bytes]] = {
    # CRC-8/MAXIM over what follows the sync byte (docs/dtmf.md, Strobe wire)
    "crc": lambda data: bytes([dtmf.crc8(data[1:])]),
    "badcrc": lambda data: bytes([dtmf.crc8(data[1:]) ^ 0xFF]),
}
#: The detection frame's wire time at 9600 8N1 (11 bytes: 11.46 ms, docs/dtmf.md)
DETECTION_SECONDS = dtmf.DETECTION_BYTES * BITS_PER_BYTE / dtmf.RX_BAUD
FIRE_SEQ = 7        # the seq byte of the suite's FIRE frames (docs/dtmf.md's example)

HOST_OPTIONS: dict[str, Any] = {
    "beacon": [1],            # addresses of the beacons under test (table cases: each)
    "foreign": 30,            # an address no beacon on the bus has
    "burst_ms": 100,          # the burst FIRE asks for (the base station's default)
    "reply_timeout": 0.25,    # s: the wait for a PING/SET reply (the emulator: 2 ms + 4 ms)
    "receiver": None,         # the receiver board's line (path or URL): the receiver cases
    "fire": None,             # the address the receiver cases fire (default: the first beacon)
    "detect_within": 0.25,    # s from FIRE's last byte to the detection frame's last byte
}


class CheckedStrobeDecoder(dtmf.StrobeDecoder):
    """The strobe decoder with :func:`wires.dtmf.validate` applied: a frame whose CRC is
    right but whose meaning is not (a pong with a key that is no DTMF key, a reply to
    FIRE, …) counts as a decoding error, so a table's ``valid`` check catches it."""

    def _parse(self, buf: bytearray) -> dtmf.StrobeFrame | NeedData:
        frame = super()._parse(buf)
        if frame is not NEED_DATA:
            dtmf.validate(frame)  # FrameError: the frame's bytes are already consumed
        return frame


def _reply(ctx: Context, request: dtmf.StrobeRequest) -> dtmf.StrobeReply:
    """Send ``request``; its reply, which must be valid and from the same address with the
    request's command | 0x80 (docs/dtmf.md, Strobe wire)."""
    link = ctx.link
    errors = link.decode_errors
    link.send(dtmf.encode(request))
    frame = link.frame(float(ctx.option("reply_timeout")))
    if link.decode_errors != errors:
        ctx.fail(f"the reply to {dtmf.annotate(request)} does not decode: "
                 f"{link.decoder.last_error if link.decoder else ''}")
    if frame is None:
        ctx.fail(f"no reply to {dtmf.annotate(request)} within "
                 f"{ctx.option('reply_timeout')} s")
    ctx.check(isinstance(frame, dtmf.StrobeReply) and frame.addr == request.addr
              and frame.cmd == request.cmd | dtmf.REPLY_BIT,
              f"{dtmf.annotate(request)} answered by {dtmf.annotate(frame)}")
    return frame


def _addresses(ctx: Context) -> list[int]:
    """The option ``beacon`` as a list (``--set beacon=3`` gives one address)."""
    value = ctx.option("beacon")
    return [int(a) for a in (value if isinstance(value, list) else [value])]


def _pong(ctx: Context, addr: int) -> tuple[str, int]:
    """The key and level beacon ``addr`` reports to PING."""
    p = _reply(ctx, dtmf.ping(addr)).payload
    return chr(p[0]), p[1]


def set_acknowledged(ctx: Context) -> None:
    """Each beacon acknowledges a SET of the key and level it already has with an empty
    reply (5A addr 83 00 crc), and PING reports the same afterwards (docs/dtmf.md: SET ->
    [] ack). The beacon is left as it was found."""
    for addr in _addresses(ctx):
        key, level = _pong(ctx, addr)
        ack = _reply(ctx, dtmf.set_level(addr, key, level))
        ctx.check(ack.payload == b"", f"beacon {addr}: ack with payload {ack.payload.hex()}")
        ctx.check(_pong(ctx, addr) == (key, level),
                  f"beacon {addr}: PING after SET key {key} level {level} differs")
        ctx.note(f"beacon {addr}: key {key} level {level} dB")


def _receiver(ctx: Context) -> Link:
    """A second link, on the receiver board's line (option ``receiver``), with its input
    discarded: the bursts of earlier cases may have left detections in it."""
    where = ctx.option("receiver")
    if not where:
        ctx.skip("no receiver line (--set receiver=PORT)")
    port = serial.serial_for_url(str(where), baudrate=dtmf.RX_BAUD, timeout=READ_TICK)
    link = Link(port, ctx.clock, dtmf.DetectionDecoder, "raw", "dtmf")
    link.quiet(0.2)
    return link


def _fired(ctx: Context) -> int:
    fire = ctx.option("fire")
    return int(fire) if fire is not None else _addresses(ctx)[0]


def _fire(ctx: Context, addr: int, crc_ok: bool = True) -> float:
    """Send FIRE to ``addr`` (with its CRC inverted unless ``crc_ok``); the time its last
    byte is on the wire."""
    wire = dtmf.encode(dtmf.fire(addr, int(ctx.option("burst_ms")), FIRE_SEQ))
    if not crc_ok:
        wire = wire[:-1] + bytes([wire[-1] ^ 0xFF])
    return ctx.link.send(wire) + dtmf.FIRE_FRAME_SECONDS


def _heard(link: Link) -> str:
    data = b"".join(e.data for e in link.transcript if e.direction == RX)
    return f"{data.hex(' ')} ({'; '.join(describe('dtmf', data))})" if data else "nothing"


def fire_detected(ctx: Context) -> None:
    """After FIRE, the receiver board sends one D7 detection frame with a valid CRC-8 and
    the fired beacon's MT8870 code (as PING reports its key) within ``detect_within``
    (docs/beacons.md: burst latency + flight + t_rec ≈ 30 ms; docs/dtmf.md: 11.46 ms of
    frame)."""
    rx = _receiver(ctx)
    try:
        addr = _fired(ctx)
        key, _ = _pong(ctx, addr)
        fired = _fire(ctx, addr)
        det = rx.frame(float(ctx.option("detect_within")) + fired - ctx.clock.now())
        ctx.check(rx.decode_errors == 0, f"receiver: bad frame(s): {_heard(rx)}")
        if det is None:
            ctx.fail(f"no detection within {ctx.option('detect_within')} s of FIRE to "
                     f"beacon {addr} (key {key}); the receiver sent {_heard(rx)}")
        after = ctx.clock.now() - fired
        try:
            dtmf.validate(det)
        except FrameError as e:
            ctx.fail(f"invalid detection {dtmf.annotate(det)}: {e}")
        ctx.check(det.code == dtmf.MT8870_CODE[key],
                  f"detection code {det.code} ({dtmf.annotate(det)}), beacon {addr}'s key "
                  f"{key} is code {dtmf.MT8870_CODE[key]}")
        ctx.note(f"beacon {addr} key {key}: {dtmf.annotate(det)}, {after * 1e3:.0f} ms "
                 f"after FIRE (wire time of the frame {DETECTION_SECONDS * 1e3:.1f} ms)")
    finally:
        rx.port.close()


def fire_bad_crc_not_fired(ctx: Context) -> None:
    """A FIRE whose CRC byte is wrong fires nothing: no detection within
    ``detect_within`` (docs/dtmf.md: a bad CRC is an error; the frame is dropped)."""
    rx = _receiver(ctx)
    try:
        addr = _fired(ctx)
        fired = _fire(ctx, addr, crc_ok=False)
        got = rx.listen(float(ctx.option("detect_within")) + fired - ctx.clock.now())
        ctx.check(not got, f"a FIRE with a bad CRC to beacon {addr} was fired: the "
                           f"receiver sent {_heard(rx)}")
    finally:
        rx.port.close()


CODE_CASES = (
    Case("set_acknowledged", "SET of a beacon's own key and level is acknowledged; PING "
         "reports the same after", set_acknowledged),
    Case("fire_detected", "(receiver) after FIRE, a D7 detection with the beacon's code "
         "arrives in time", fire_detected),
    Case("fire_bad_crc_not_fired", "(receiver) a FIRE with a bad CRC fires nothing",
         fire_bad_crc_not_fired),
)


def host_suite(options: Mapping[str, Any]) -> Suite:
    """The beacons on the port; the suite plays the base station."""
    merged = {**HOST_OPTIONS, **options}
    if not isinstance(merged["beacon"], list):
        merged["beacon"] = [merged["beacon"]]  # --set beacon=3: one address
    table = load_table(HOST_TABLE, merged, MACROS)
    return Suite("beacons", "host", "The suite plays the base station on the strobe bus "
                 "(RS-485, 19200 8N1); the beacons are on the port, the receiver board on "
                 "the option receiver.", dtmf.STROBE_BAUD, [*table, *CODE_CASES],
                 CheckedStrobeDecoder, "strobe", "strobe", HOST_OPTIONS,
                 lambda ctx: ctx.link.quiet())
