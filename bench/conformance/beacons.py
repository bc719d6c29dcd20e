"""Beacon strobe bus conformance, both roles (docs/conformance_beacons.md).

Host role: the suite plays the base station on the RS-485 strobe bus (19200 8N1) and the
beacons are on the port. The table ``cases/beacons_host.yaml`` holds the request/reply
cases (PING answered, bad CRC, foreign and broadcast addresses, unknown commands, wrong
lengths, a truncated frame, FIRE without reply); the code cases here SET a beacon to what
it already is, and, with the option ``receiver`` (the receiver board's 9600-baud line, a
second port), fire a beacon and wait for the board's detection frame.

Device role: the suite plays the beacons (it answers PING and SET) and the base station is
on the port. With the option ``radio`` (the radio line the base station listens to, a
second port) the suite sends frames to the robot and times the FIREs that follow against
the schedule of docs/beacons.md: FIRE k's last byte ``guard + k·spacing`` after the radio
frame's end, one cycle at a time, none for traffic that is not for the robot.

Sources: docs/dtmf.md (Strobe wire: the frame layout, the commands, "broadcast only for
SET", CRC-8/MAXIM over addr..payload; Receiver wire: the 11-byte D7 frame; the MT8870
code table), docs/beacons.md (the burst starts ``latency`` after FIRE's last byte; StD
rises t_rec ≈ 30 ms after the burst reaches microphone A).
"""

from __future__ import annotations

import os
import statistics
from collections.abc import Callable, Iterator, Mapping
from contextlib import AbstractContextManager, contextmanager
from dataclasses import dataclass
from typing import Any

from bench.conformance.core import READ_TICK, RX, Case, Context, Link, Suite, describe
from bench.conformance.table import load_table
from core.line import LineSettings
from core.ports import open_port
from wires import dtmf, radio
from wires.base import NEED_DATA, Decoder, FrameError, NeedData

CASES_DIR = os.path.join(os.path.dirname(__file__), "cases")
HOST_TABLE = os.path.join(CASES_DIR, "beacons_host.yaml")
MACROS: dict[str, Callable[[bytes], bytes]] = {
    # CRC-8/MAXIM over what follows the sync byte (docs/dtmf.md, Strobe wire)
    "crc": lambda data: bytes([dtmf.crc8(data[1:])]),
    "badcrc": lambda data: bytes([dtmf.crc8(data[1:]) ^ 0xFF]),
}
#: The detection frame's wire time at 9600 8N1 (11 bytes: 11.46 ms, docs/dtmf.md)
DETECTION_SECONDS = dtmf.DETECTION_BYTES * LineSettings(dtmf.RX_BAUD).char_time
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


def _as_list(value: Any) -> list[int]:
    """An address option as a list (``--set beacon=3`` gives one address)."""
    return [int(a) for a in (value if isinstance(value, list) else [value])]


def _addresses(ctx: Context) -> list[int]:
    """The option ``beacon`` as a list."""
    return _as_list(ctx.option("beacon"))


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


@contextmanager
def _second_link(ctx: Context, option: str, baud: int,
                 decoder: Callable[[], Decoder[Any]] | None, protocol: str) -> Iterator[Link]:
    """A link on the port the option ``option`` names (a path or URL), with its input
    discarded (earlier cases may have left bytes in it), closed when the case is done;
    the case SKIPs without it."""
    where = ctx.option(option)
    if not where:
        ctx.skip(f"no {option} line (--set {option}=PORT)")
    port = open_port(str(where), baud, timeout=READ_TICK)
    try:
        link = Link(port, ctx.clock, decoder, protocol, protocol)
        link.quiet(0.2)
        yield link
    finally:
        port.close()


def _receiver(ctx: Context) -> AbstractContextManager[Link]:
    """The receiver board's line (option ``receiver``), its detections decoded."""
    return _second_link(ctx, "receiver", dtmf.RX_BAUD, dtmf.DetectionDecoder, "dtmf")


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
    with _receiver(ctx) as rx:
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


def fire_bad_crc_not_fired(ctx: Context) -> None:
    """A FIRE whose CRC byte is wrong fires nothing: no detection within
    ``detect_within`` (docs/dtmf.md: a bad CRC is an error; the frame is dropped)."""
    with _receiver(ctx) as rx:
        addr = _fired(ctx)
        fired = _fire(ctx, addr, crc_ok=False)
        got = rx.listen(float(ctx.option("detect_within")) + fired - ctx.clock.now())
        ctx.check(not got, f"a FIRE with a bad CRC to beacon {addr} was fired: the "
                           f"receiver sent {_heard(rx)}")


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


# --- device role: the suite is the beacons, the base station is on the port --------------

DEVICE_OPTIONS: dict[str, Any] = {
    "beacon": None,           # addresses the base station may fire (None: any, noted)
    "order": None,            # the firing order expected (addresses; None: as first seen)
    "keys": "1234567890*#ABCD",  # PING answers: address n has key keys[(n - 1) % len]
    "level": 100,             # dB, in PING answers
    "firmware": 1,            # in PING answers
    "radio": None,            # the radio line the base station listens to (path or URL)
    "rid": 1,                 # the robot whose frames start a cycle (docs/beacons.md)
    "guard": 0.005,           # s from the radio frame's end to FIRE 0's last byte
    "spacing": 0.150,         # s between FIREs (docs/beacons.md; the emulator's defaults)
    "radio_latency": 0.0,     # s a radio modem adds before the base station hears the end
    "guard_tolerance": 0.02,  # s: FIRE 0's allowed error (the suite's port latency is in it)
    "spacing_tolerance": 0.005,  # s: the allowed error of each FIRE against FIRE 0
    "cycles": 5,              # radio frames fire_schedule sends, trials of
                              # one_cycle_at_a_time (both judged on the median)
    "period": 1.0,            # s between them (must exceed a cycle, guard + n·spacing)
    "overlap": 0.05,          # s after the first frame's end that the second one ends
    "window": 1.0,            # s each case watches the bus (frames_valid, fires_addressed)
}
DEVICE_TICK = 0.001     # s: the device role's read resolution (FIREs are timed)
RADIO_REPLY = (100, 100)  # PL, PR of the radio frames the suite sends to the robot


@dataclass(frozen=True)
class Heard:
    """A request from the base station and the time its last byte was read."""

    t: float
    request: dtmf.StrobeRequest


class Beacons:
    """The beacons the suite plays: answer PING and SET for the addresses of option
    ``beacon`` (all, without it), record every request with its time."""

    def __init__(self, ctx: Context) -> None:
        self.ctx = ctx
        self.heard: list[Heard] = []
        self.foreign: list[dtmf.StrobeFrame] = []   # replies on the bus: not a base station's
        addresses = ctx.option("beacon")
        self.addresses = None if addresses is None else set(_as_list(addresses))
        keys = str(ctx.option("keys"))
        self.state = {a: (keys[(a - 1) % len(keys)], int(ctx.option("level")))
                      for a in range(1, dtmf.MAX_ADDR + 1)}

    def answer(self, frame: dtmf.StrobeFrame, now: float) -> bytes | None:
        if not isinstance(frame, dtmf.StrobeRequest):
            self.foreign.append(frame)
            return None
        self.heard.append(Heard(now, frame))
        mine = [frame.addr] if frame.addr else sorted(self.addresses or ())
        if self.addresses is not None and not set(mine) & self.addresses:
            return None  # no such beacon on the bus
        if frame.cmd == dtmf.SET:
            for a in mine:
                self.state[a] = (chr(frame.payload[0]), frame.payload[1])
            return None if frame.addr == dtmf.BROADCAST else dtmf.encode(dtmf.ack(frame.addr))
        if frame.cmd == dtmf.PING:
            key, level = self.state[frame.addr]
            return dtmf.encode(dtmf.pong(frame.addr, key, level,
                                         int(self.ctx.option("firmware"))))
        return None  # FIRE has no reply

    def serve(self, seconds: float) -> list[Heard]:
        """Play the beacons for ``seconds``; the requests heard meanwhile."""
        start = len(self.heard)
        self.ctx.link.serve(seconds, self.answer)
        return self.heard[start:]


def _fires(heard: list[Heard]) -> list[Heard]:
    return [h for h in heard if h.request.cmd == dtmf.FIRE]


def _radio(ctx: Context) -> AbstractContextManager[Link]:
    """The radio line the base station listens to (option ``radio``)."""
    return _second_link(ctx, "radio", radio.BAUD, None, "radio")


def _to_robot(ctx: Context, link: Link, rid: int | None = None) -> float:
    """Send the robot (``rid``, the option by default) a pheromone reply, as the server
    does; the time its last byte is on the air."""
    wire = radio.frame(radio.PheromoneReply(int(ctx.option("rid")) if rid is None else rid,
                                            *RADIO_REPLY))
    return link.send(wire) + len(wire) * LineSettings(radio.BAUD).char_time


def _watch(ctx: Context, beacons: Beacons) -> list[Heard]:
    """Serve for option ``window`` s; with a radio line, one frame to the robot first (a
    base station on a live radio needs none)."""
    window = float(ctx.option("window"))
    if not ctx.option("radio"):
        return beacons.serve(window)
    with _radio(ctx) as link:
        _to_robot(ctx, link)
        return beacons.serve(window)


def frames_valid(ctx: Context) -> None:
    """Every byte the base station sends forms valid requests: sync A5, CRC-8/MAXIM, a known
    command with its length, broadcast only for SET (docs/dtmf.md, Strobe wire); replies
    (5A) are a beacon's, never the base station's. The commands seen are noted."""
    beacons = Beacons(ctx)
    heard = _watch(ctx, beacons)
    link = ctx.link
    ctx.check(link.decode_errors == 0, f"{link.decode_errors} bad frame(s), the last: "
                                       f"{link.decoder.last_error if link.decoder else ''}")
    if beacons.foreign:
        ctx.fail(f"the base station sent a reply: {dtmf.annotate(beacons.foreign[0])}")
    ctx.check(bool(heard), f"no request within {ctx.option('window')} s"
                           + ("" if ctx.option("radio") else " (--set radio=PORT lets the "
                              "suite start a cycle)"))
    counts: dict[str, int] = {}
    for h in heard:
        name = dtmf.COMMAND_NAMES[h.request.cmd]
        counts[name] = counts.get(name, 0) + 1
    ctx.note(", ".join(f"{n} {name}" for name, n in sorted(counts.items())))


def fires_addressed(ctx: Context) -> None:
    """FIRE goes to one beacon of option ``beacon`` at a time (docs/dtmf.md: FIRE cannot be
    broadcast); the addresses, bursts and seq bytes are noted."""
    heard = _fires(_watch(ctx, Beacons(ctx)))
    ctx.check(bool(heard), f"no FIRE within {ctx.option('window')} s")
    addresses = [h.request.addr for h in heard]
    known = ctx.option("beacon")
    if known is not None:
        stray = sorted(set(addresses) - set(_as_list(known)))
        ctx.check(not stray, f"FIRE to address(es) {stray}, not beacons of {_as_list(known)}")
    ctx.note(f"FIRE to {addresses}, bursts {sorted({h.request.payload[0] for h in heard})} "
             f"ms, seq {[h.request.payload[1] for h in heard]}")


def _cycle(ctx: Context, beacons: Beacons, link: Link) -> tuple[float, list[Heard]]:
    """One frame to the robot, then the FIREs within option ``period``: (its end, them)."""
    end = _to_robot(ctx, link)
    return end, _fires(beacons.serve(end + float(ctx.option("period")) - ctx.clock.now()))


def _order(ctx: Context, first: list[Heard]) -> list[int]:
    order = ctx.option("order")
    return _as_list(order) if order is not None else [h.request.addr for h in first]


def _late_by(ctx: Context, end: float, fires: list[Heard]) -> list[float]:
    """Each FIRE's error against the schedule: t_k - (end + latency + guard + k·spacing)."""
    start = end + float(ctx.option("radio_latency")) + float(ctx.option("guard"))
    spacing = float(ctx.option("spacing"))
    return [h.t - (start + k * spacing) for k, h in enumerate(fires)]


def _off_spacing(ctx: Context, fires: list[Heard]) -> list[float]:
    """FIRE k's error against ``k·spacing`` after FIRE 0, for k ≥ 1: whatever delayed
    the whole cycle (the suite's port latency, a late hearing of the frame) cancels."""
    spacing = float(ctx.option("spacing"))
    return [h.t - fires[0].t - k * spacing for k, h in enumerate(fires)][1:]


def fire_schedule(ctx: Context) -> None:
    """(radio) After each of ``cycles`` frames to the robot, the base station fires the
    beacons in ``order``, FIRE k's last byte ``guard + k·spacing`` after the frame's end
    (docs/beacons.md, The base station's schedule). Every cycle must keep the order; the
    timing is judged on the median over the cycles, so that a stall of the suite's own host
    is not taken for the device's: FIRE 0 within ``guard_tolerance`` of the guard, each
    later FIRE within ``spacing_tolerance`` of k × spacing after FIRE 0 (the suite's port
    latency cancels). The medians and the worst cycle are noted."""
    with _radio(ctx) as link:
        beacons = Beacons(ctx)
        cycles = [_cycle(ctx, beacons, link) for _ in range(int(ctx.option("cycles")))]
    order = _order(ctx, cycles[0][1])
    ctx.check(bool(order), f"no FIRE within {ctx.option('period')} s of a frame to the robot")
    errors: list[list[float]] = []   # per cycle: FIRE 0 off the guard, FIRE k off k·spacing
    for i, (end, fires) in enumerate(cycles):
        got = [h.request.addr for h in fires]
        ctx.check(got == order, f"cycle {i}: FIRE to {got}, expected {order}")
        errors.append([_late_by(ctx, end, fires)[0], *_off_spacing(ctx, fires)])
    guard_tol, spacing_tol = (float(ctx.option(n)) for n in ("guard_tolerance",
                                                             "spacing_tolerance"))
    medians = [statistics.median(column) for column in zip(*errors)]
    worst = [max(column, key=abs) for column in zip(*errors)]
    ctx.note(f"{len(cycles)} cycles of FIRE to {order}: FIRE 0 off the guard by "
             f"{medians[0] * 1e3:+.1f} ms (median; worst {worst[0] * 1e3:+.1f}), later "
             f"FIREs off k × spacing by {_ms_list(medians[1:])} ms (worst "
             f"{_ms_list(worst[1:])})")
    ctx.check(abs(medians[0]) <= guard_tol,
              f"FIRE 0 {medians[0] * 1e3:+.1f} ms (median) off guard "
              f"{float(ctx.option('guard')) * 1e3:g} ms (tolerance {guard_tol * 1e3:g})")
    for k, error in enumerate(medians[1:], 1):
        ctx.check(abs(error) <= spacing_tol,
                  f"FIRE {k} {error * 1e3:+.1f} ms (median) off {k} × spacing after FIRE 0 "
                  f"(tolerance {spacing_tol * 1e3:g} ms)")


def _ms_list(values: list[float]) -> str:
    return ", ".join(f"{v * 1e3:+.1f}" for v in values)


def one_cycle_at_a_time(ctx: Context) -> None:
    """(radio) A second frame to the robot, ending ``overlap`` s after the first one (inside
    the cycle, after FIRE 0), starts no new cycle: the FIREs are one cycle's, in order (a
    cycle started over, or a second one interleaved, adds FIREs), and the FIREs after the
    second frame keep the first frame's schedule (docs/beacons.md: cycles never overlap).
    They are timed against the trial's FIRE 0, which the second frame came too late to
    move, so that a stall before the base station heard the first frame cancels; the
    verdict is on the median over ``cycles`` trials, so that a stall of the suite's own
    host is not taken for a moved schedule."""
    trials: list[tuple[float, float, list[Heard]]] = []   # (first end, second end, FIREs)
    with _radio(ctx) as link:
        beacons = Beacons(ctx)
        _, reference = _cycle(ctx, beacons, link)
        for _ in range(int(ctx.option("cycles"))):
            end = _to_robot(ctx, link)
            heard = beacons.serve(end + float(ctx.option("overlap")) - ctx.clock.now())
            second = _to_robot(ctx, link)
            heard += beacons.serve(end + float(ctx.option("period")) - ctx.clock.now())
            trials.append((end, second, _fires(heard)))
    order = _order(ctx, reference)
    ctx.check(bool(order), f"no FIRE within {ctx.option('period')} s of a frame to the robot")
    moved: list[float] = []   # FIRE k after the second frame: off k·spacing after FIRE 0
    for i, (end, second, fires) in enumerate(trials):
        got = [h.request.addr for h in fires]
        ctx.check(got == order, f"trial {i}: a second frame ending "
                                f"{(second - end) * 1e3:.0f} ms after the first: FIRE to "
                                f"{got}, one cycle is {order}")
        ctx.check(fires[0].t < second, f"trial {i}: FIRE 0 came after the second frame "
                                       f"(overlap {ctx.option('overlap')} s must exceed the "
                                       f"guard)")
        moved += [e for e, h in zip(_off_spacing(ctx, fires), fires[1:]) if h.t > second]
    apart = statistics.median(second - end for end, second, _ in trials)
    ctx.check(bool(moved), f"no FIRE after a second frame {apart * 1e3:.0f} ms into the "
                           f"cycle (overlap must leave FIREs to come)")
    shift = statistics.median(moved)
    ctx.check(shift < apart / 2,
              f"the FIREs after the second frame are {shift * 1e3:.0f} ms (median) off the "
              f"first frame's schedule: the second frame, ending {apart * 1e3:.0f} ms later "
              f"(median), moved it")
    ctx.note(f"{len(trials)} trials, a second frame {apart * 1e3:.0f} ms (median) into the "
             f"cycle: FIRE to {order}, those after it {shift * 1e3:+.1f} ms (median) off the "
             f"first frame's schedule")


def other_traffic_ignored(ctx: Context) -> None:
    """(radio) Frames that are not for the robot start no cycle: the robot's own query
    (robot → server) and a reply to robot ``rid + 1``; no FIRE within ``period`` of each
    (docs/beacons.md: a frame addressed to the robot starts a cycle)."""
    rid = int(ctx.option("rid"))
    others = {"the robot's query": radio.frame(radio.PheromoneQuery(rid, 0, 0, 0)),
              f"a reply to robot {(rid + 1) & 0xFF}": radio.frame(
                  radio.PheromoneReply((rid + 1) & 0xFF, *RADIO_REPLY))}
    with _radio(ctx) as link:
        beacons = Beacons(ctx)
        for what, wire in others.items():
            link.send(wire)
            fires = _fires(beacons.serve(float(ctx.option("period"))))
            ctx.check(not fires, f"{what} started a cycle: FIRE to "
                                 f"{[h.request.addr for h in fires]}")
    ctx.note(f"no FIRE after {' or '.join(others)}")


DEVICE_CASES = (
    Case("frames_valid", "every frame of the base station is a valid strobe request",
         frames_valid),
    Case("fires_addressed", "FIRE goes to one beacon of the option beacon at a time",
         fires_addressed),
    Case("fire_schedule", "(radio) FIRE k ends guard + k·spacing after a frame to the "
         "robot, in order", fire_schedule),
    Case("one_cycle_at_a_time", "(radio) a frame to the robot during a cycle starts none",
         one_cycle_at_a_time),
    Case("other_traffic_ignored", "(radio) frames not for the robot start no cycle",
         other_traffic_ignored),
)


def device_suite(options: Mapping[str, Any]) -> Suite:
    """The base station on the port; the suite plays the beacons."""
    return Suite("beacons", "device", "The suite plays the beacons on the strobe bus "
                 "(RS-485, 19200 8N1); the base station is on the port, its radio on the "
                 "option radio.", dtmf.STROBE_BAUD, DEVICE_CASES, CheckedStrobeDecoder,
                 "strobe", "strobe", DEVICE_OPTIONS, lambda ctx: ctx.link.quiet(),
                 DEVICE_TICK)
