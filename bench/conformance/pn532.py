"""PN532 (HSU UART, NTAG21x tags) conformance: ``prabench conformance pn532``.

Host role (:func:`host_suite`): the suite plays a PN532 client; a PN532 (a real board, our
``rfid_reader`` emulator) is on the port. Request/response cases are the tables
``cases/pn532_host*.yaml``; the code cases here cover what a table cannot hold: the ACK's
latency, aborting a pending command, the tag's memory map, writes that restore the page.

Device role (:func:`device_suite`): the suite plays a PN532 with an NTAG213 that enters
its field after a while; a client (nfcpy, the kinematic MCU's driver) is on the port. The
answers come from the emulator's own device logic (:class:`emulators.rfid_reader.Pn532Device`)
run on the suite's clock; every case judges one recorded session of the client's frames.

Sources (docs/conformance_pn532.md has the case-by-case table): NXP UM0701-02 *PN532 User
Manual* (frames 6.2, the host's 15 ms ACK rule 6.2.3, commands 7), the NTAG213/215/216
datasheet (memory map, GET_VERSION), ISO/IEC 14443-3 (CRC_A), and the client code quoted in
docs/pn532.md and the research notes (nfcpy 1.0.4 ``clf/pn53x.py``, Adafruit
``adafruit_pn532.py``, libnfc ``chips/pn53x.c``).
"""

from __future__ import annotations

import statistics
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bench.conformance.core import Case, Context, Suite, rare
from bench.conformance.table import load_table
from emulators.ntag import Ntag, parse_uid
from emulators.rfid_reader import Pn532Device
from wires import pn532 as p
from wires.floortag import FloorTag, ndef_end
from wires.pn532 import Ack, InfoFrame

CASES = Path(__file__).parent / "cases"
SAM_NORMAL = 0x01            # SAMConfiguration mode 1: normal (leaves LowVbat)
RX_CRC_EN = 0x80             # CIU_RxMode (0x6303) bit 7: the chip checks and strips CRC_A
CIU_RX_MODE = b"\x63\x03"
NXP = 0x04                   # UID0 of NXP tags (nfcpy tt2.activate)
CASCADE_TAG = 0x88           # ISO/IEC 14443-3: BCC0 = 88 ^ UID0 ^ UID1 ^ UID2

HOST_OPTIONS: dict[str, Any] = {
    "tag": True,               # an NTAG21x is expected in the field (false: none)
    "uid": None,               # the tag's expected UID (14 hex digits); null: any
    "write_page": None,        # a user page the write cases may change and restore; null: skip
    "ack_timeout": 0.1,        # s to the ACK (UM0701-02 6.2.3: 15 ms; USB adapters add some)
    "response_timeout": 1.0,   # s from the ACK to the response (nfcpy allows 1 s to list)
    "abort_retries": 32,       # MxRtyPassiveActivation of the command the abort cases cancel
    "abort_listen": 0.5,       # s without its response after the abort
}

DEVICE_OPTIONS: dict[str, Any] = {
    "uid": "04A1B2C3D4E5F6",   # the tag the suite's chip finds
    "x": 1200, "y": -350,      # the floor-tag record it holds (wires.floortag)
    "start_timeout": 5.0,      # s to wait for the client's first byte
    "empty": 0.5,              # s of an empty field after the first InListPassiveTarget
    "present": 1.5,            # s with the tag in the field
    "long_preamble": 10,       # zeros that wake the chip like 55 (nfcpy sends ten)
    "min_polls": 2,            # InListPassiveTarget commands expected while the field is empty
    "ack_wait": 0.015,         # s a client gives the ACK before it resends (UM0701-02 6.2.3)
    "start_client": None,      # (from Python) called when the suite starts listening
}


# --- macros for the tables ------------------------------------------------------------------

def _open_body(data: bytes) -> bytes | None:
    """TFI and data of the frame ``data`` ends inside (its header is in, its DCS is not);
    ACK/NACK and complete frames before it are skipped."""
    i = 0
    while True:
        start = data.find(p.START_CODE, i)
        if start < 0 or start + 4 > len(data):
            return None
        if data[start + 2:start + 4] in (b"\x00\xff", b"\xff\x00"):   # ACK, NACK
            i = start + 4
            continue
        if data[start + 2:start + 4] == b"\xff\xff":                  # extended header
            head, length = start + 7, int.from_bytes(data[start + 4:start + 6], "big")
        else:
            head, length = start + 4, data[start + 2]
        if head + length >= len(data):
            return data[head:] if head <= len(data) else None
        i = head + length + 1


def _body_or_empty(data: bytes, what: str) -> bytes | None:
    body = _open_body(data)
    if body is None and data:
        raise ValueError(f"{{{what}}} must follow a frame header (00 FF LEN LCS)")
    return body


def dcs(data: bytes) -> bytes:
    """``{dcs}``: the DCS of the frame open at the end of ``data`` (UM0701-02 6.2:
    TFI + PD0..PDn + DCS = 0 mod 256)."""
    body = _body_or_empty(data, "dcs")
    return bytes([-sum(body or b"") & 0xFF])


def crc_a(data: bytes) -> bytes:
    """``{crc_a}``: CRC_A (ISO/IEC 14443-3) of the tag bytes of the open frame: after TFI
    and command code in a host frame, after TFI, code and status in a chip frame."""
    body = _body_or_empty(data, "crc_a")
    if not body:
        return bytes(2)
    skip = 3 if body[0] == p.TFI_CHIP else 2
    return p.crc_a(body[skip:])


def frame(body: bytes) -> bytes:
    """``{frame(D4 02)}``: the whole information frame around TFI and data."""
    if not body:
        raise ValueError("{frame()} needs at least the TFI and a command code")
    return p.encode(InfoFrame(body[0], bytes(body[1:])))


MACROS: dict[str, Callable[[bytes], bytes]] = {"frame": frame, "dcs": dcs, "crc_a": crc_a}


# --- the host role: exchanges --------------------------------------------------------------

def _seconds(ctx: Context, name: str) -> float:
    return float(ctx.option(name))


def command(ctx: Context, data: bytes, note: bool = False) -> InfoFrame:
    """Send ``D4 data``; the ACK must come within ``ack_timeout`` and then the response
    (``D5 code+1``) within ``response_timeout`` (UM0701-02 6.2.3). ``note``: note
    the ACK's latency."""
    link = ctx.link
    sent = link.send(p.encode(InfoFrame(p.TFI_HOST, data)))
    name = p.COMMAND_NAMES.get(data[0], f"command {data[0]:02X}")
    ack = link.frame(_seconds(ctx, "ack_timeout"))
    ctx.check(isinstance(ack, Ack), f"{name}: {_what(ack)} where the ACK was due within "
                                    f"{_seconds(ctx, 'ack_timeout'):g} s")
    if note:
        ctx.note(f"{name}: ACK after {1000 * (ctx.clock.now() - sent):.1f} ms")
    reply = link.frame(_seconds(ctx, "response_timeout"))
    ctx.check(isinstance(reply, InfoFrame) and reply.tfi == p.TFI_CHIP
              and reply.code == data[0] + 1,
              f"{name}: {_what(reply)} where the response D5 {data[0] + 1:02X} was due")
    return reply


def _what(got: Any) -> str:
    return "nothing" if got is None else p.annotate(got)


def tag_command(ctx: Context, tag_bytes: bytes) -> bytes:
    """A tag command through InDataExchange (Tg 1); status 00 required; the data back."""
    reply = command(ctx, bytes([p.IN_DATA_EXCHANGE, 1]) + tag_bytes)
    ctx.check(reply.params[:1] == b"\x00", f"InDataExchange {tag_bytes.hex(' ')}: status "
                                           f"{reply.params[:1].hex() or 'missing'}, 00 expected")
    return reply.params[1:]


def thru(ctx: Context, raw: bytes) -> bytes:
    """A raw tag command through InCommunicateThru; status 00 required; the data back."""
    reply = command(ctx, bytes([p.IN_COMMUNICATE_THRU]) + raw)
    ctx.check(reply.params[:1] == b"\x00", f"InCommunicateThru {raw.hex(' ')}: status "
                                           f"{reply.params[:1].hex() or 'missing'}, 00 expected")
    return reply.params[1:]


def select_tag(ctx: Context) -> bytes:
    """InListPassiveTarget 1 x 106A; one NTAG21x target (ATQA 00 44, SAK 00): its UID."""
    params = command(ctx, bytes([p.IN_LIST_PASSIVE_TARGET, 1, 0])).params
    ctx.check(len(params) >= 6 and params[0] == 1 and len(params) == 6 + params[5],
              f"InListPassiveTarget: {params.hex(' ')} is not one target")
    ctx.check(params[2:5] == b"\x00\x44\x00",
              f"SENS_RES/SEL_RES {params[2:5].hex(' ')}, 00 44 00 expected (NTAG21x)")
    return bytes(params[6:])


def read_page(ctx: Context, page: int, via_thru: bool = False) -> bytes:
    """READ (30) ``page``: 16 bytes, pages page..page+3 (NTAG21x datasheet)."""
    cmd = bytes([p.NTAG_READ, page])
    data = thru(ctx, cmd) if via_thru else tag_command(ctx, cmd)
    ctx.check(len(data) >= 16, f"READ {page}: {len(data)} bytes, 16 expected")
    return data


def rx_mode(ctx: Context, value: int | None = None) -> int:
    """CIU_RxMode: read it, or write ``value`` (WriteRegister) and return it."""
    if value is None:
        params = command(ctx, bytes([p.READ_REGISTER]) + CIU_RX_MODE).params
        ctx.check(len(params) == 1, f"ReadRegister 6303: {params.hex(' ')}, one byte expected")
        return params[0]
    command(ctx, bytes([p.WRITE_REGISTER]) + CIU_RX_MODE + bytes([value]))
    return value


# --- the host role: code cases ---------------------------------------------------------------

def uid_bytes(value: Any) -> bytes:
    """The ``uid`` option's bytes: 14 hex digits. ``--set`` reads an all-digit uid as a
    YAML 1.1 number, octal when it starts with 0 (``04112233445566``): its digits are
    taken back (an octal one is 0 and 13 digits, a decimal one 14)."""
    text = str(value)
    if isinstance(value, int) and not isinstance(value, bool):
        octal = f"0{value:o}"
        text = octal if len(octal) == 14 else f"{value:014d}"
    try:
        return parse_uid(text)
    except ValueError:
        raise ValueError(f"uid {value!r}: 14 hex digits (7 bytes) expected") from None


def _needs_tag(ctx: Context, wanted: bool = True) -> None:
    if bool(ctx.option("tag")) != wanted:
        ctx.skip("needs a tag in the field (tag: true)" if wanted
                 else "needs an empty field (tag: false)")


def ack_latency(ctx: Context) -> None:
    """Each command's ACK comes first, within ack_timeout, then its response."""
    commands = [bytes([p.GET_FIRMWARE_VERSION]),
                bytes([p.SAM_CONFIGURATION, SAM_NORMAL, 0x14, 0x01])]
    if ctx.option("tag"):
        commands += [bytes([p.IN_LIST_PASSIVE_TARGET, 1, 0]),
                     bytes([p.IN_DATA_EXCHANGE, 1, p.NTAG_READ, 0])]
    for data in commands:
        command(ctx, data, note=True)


def uid_and_memory_map(ctx: Context) -> None:
    """The listed UID is an NXP one (and the expected one); pages 0..2 hold it with its
    check bytes BCC0, BCC1 and page 3 the NDEF CC magic E1 (NTAG21x memory map)."""
    _needs_tag(ctx)
    uid = select_tag(ctx)
    ctx.check(len(uid) == 7 and uid[0] == NXP, f"UID {uid.hex(' ')}: 7 bytes from 04 expected")
    want = ctx.option("uid")
    if want is not None:
        want = uid_bytes(want)
        ctx.check(uid == want, f"UID {uid.hex().upper()}, {want.hex().upper()} expected")
    mem = read_page(ctx, 0)
    ctx.check(mem[0:3] == uid[0:3] and mem[4:8] == uid[3:7],
              f"pages 0-1 {mem[:8].hex(' ')} do not hold the UID {uid.hex(' ')}")
    bcc0 = CASCADE_TAG ^ uid[0] ^ uid[1] ^ uid[2]
    bcc1 = uid[3] ^ uid[4] ^ uid[5] ^ uid[6]
    ctx.check(mem[3] == bcc0 and mem[8] == bcc1,
              f"BCC0 {mem[3]:02x} BCC1 {mem[8]:02x}, {bcc0:02x} {bcc1:02x} expected")
    ctx.check(mem[12] == 0xE1, f"CC {mem[12:16].hex(' ')}: E1 (NDEF) expected")


def _pending_list(ctx: Context) -> None:
    """A search that answers only after many retries: MxRtyPassiveActivation
    ``abort_retries`` and, with a tag in the field, another tag's UID as InitiatorData.
    Sent, and its ACK taken; the response is pending."""
    retries = int(ctx.option("abort_retries"))
    command(ctx, bytes([p.RF_CONFIGURATION, 0x05, 0xFF, 0x01, retries]))
    params = bytes([p.IN_LIST_PASSIVE_TARGET, 1, 0])
    if ctx.option("tag"):
        uid = select_tag(ctx)
        params += bytes([CASCADE_TAG]) + uid[:-1] + bytes([uid[-1] ^ 0xFF])
    ctx.link.send(p.encode(InfoFrame(p.TFI_HOST, params)))
    ack = ctx.link.frame(_seconds(ctx, "ack_timeout"))
    ctx.check(isinstance(ack, Ack), f"InListPassiveTarget: {_what(ack)}, the ACK expected")


def _no_late_response(ctx: Context, after: str) -> None:
    late = ctx.link.frame(_seconds(ctx, "abort_listen"))
    ctx.check(late is None, f"{_what(late)} came after {after}: the search was not aborted")


def host_ack_aborts(ctx: Context) -> None:
    """A host ACK aborts the pending command: its response never comes, and the chip
    takes the next command (UM0701-02 6.2; nfcpy sends it on a timeout)."""
    _pending_list(ctx)
    ctx.link.send(p.ACK)
    _no_late_response(ctx, "the host's ACK")
    command(ctx, bytes([p.GET_FIRMWARE_VERSION]))


def new_command_aborts(ctx: Context) -> None:
    """A new command while one is pending aborts it and is answered (UM0701-02; the
    Adafruit driver's polling relies on it)."""
    _pending_list(ctx)
    reply = command(ctx, bytes([p.GET_FIRMWARE_VERSION]))
    ctx.check(reply.params[:1] == b"\x32", "GetFirmwareVersion: IC 32 expected")
    _no_late_response(ctx, "the new command's response")


def _write_page(ctx: Context) -> int:
    """The page the write cases may change; the tag selected."""
    _needs_tag(ctx)
    page = ctx.option("write_page")
    if page is None:
        ctx.skip("write_page is not set (writing changes the tag)")
    select_tag(ctx)
    return int(page)


def _new_content(old: bytes) -> bytes:
    """Four bytes that differ from ``old`` in every position."""
    return bytes(b ^ 0xA5 for b in old)


def _write_and_restore(ctx: Context, page: int, write: Callable[[int, bytes], None],
                       read: Callable[[int], bytes]) -> None:
    """Write other bytes to ``page``, read them back; write the old ones, read back."""
    old = read(page)[:4]
    for data, what in ((_new_content(old), "writing"), (old, "restoring")):
        write(page, data)
        got = read(page)[:4]
        ctx.check(got == data, f"page {page} reads {got.hex(' ')} after {what} "
                               f"{data.hex(' ')}")


def write_in_data_exchange(ctx: Context) -> None:
    """WRITE (A2) through InDataExchange: status 00, the chip consumes the tag's 4-bit
    ACK; the page reads back changed, then restored."""
    def write(page: int, data: bytes) -> None:
        got = tag_command(ctx, bytes([p.NTAG_WRITE, page]) + data)
        ctx.check(got == b"", f"WRITE {page}: {got.hex(' ')} after the status, nothing expected")
    _write_and_restore(ctx, _write_page(ctx), write, lambda page: read_page(ctx, page))


def write_in_communicate_thru(ctx: Context) -> None:
    """WRITE through InCommunicateThru with RxCRCEn cleared (nfcpy): the 4-bit ACK comes
    as the byte 0A; READs bring their CRC_A, which must be right. RxCRCEn is restored."""
    def write(page: int, data: bytes) -> None:
        got = thru(ctx, bytes([p.NTAG_WRITE, page]) + data)
        ctx.check(got == bytes([p.NTAG_ACK]), f"WRITE {page}: {got.hex(' ')}, 0a (ACK) expected")

    def read(page: int) -> bytes:
        data = read_page(ctx, page, via_thru=True)
        ctx.check(len(data) == 18 and p.crc_a(data[:16]) == data[16:],
                  f"READ {page}: {data.hex(' ')} does not end with the CRC_A of its 16 bytes")
        return data

    page = _write_page(ctx)
    saved = rx_mode(ctx)
    rx_mode(ctx, saved & ~RX_CRC_EN)
    try:
        _write_and_restore(ctx, page, write, read)
    finally:
        rx_mode(ctx, saved)


HOST_CODE = [
    Case("ack_latency", "every command's ACK comes first, within ack_timeout (UM0701-02 "
         "6.2.3: 15 ms), then its response; the latencies are noted", ack_latency),
    Case("uid_and_memory_map", "the listed UID is NXP's 7-byte one (the expected uid) and "
         "pages 0-3 hold it with BCC0, BCC1 and the CC E1", uid_and_memory_map),
    Case("host_ack_aborts", "a host ACK aborts a pending InListPassiveTarget: no response "
         "follows and the next command is answered", host_ack_aborts),
    Case("new_command_aborts", "a new command aborts a pending InListPassiveTarget and is "
         "answered; the aborted one never is", new_command_aborts),
    Case("write_in_data_exchange", "WRITE A2 through InDataExchange answers status 00; the "
         "page reads back written, then restored (write_page)", write_in_data_exchange),
    Case("write_in_communicate_thru", "WRITE A2 through InCommunicateThru with RxCRCEn "
         "off answers 00 0A; READs carry a right CRC_A; page and RxCRCEn restored",
         write_in_communicate_thru),
]


def _requiring(case: Case, tag: bool) -> Case:
    """``case`` skipped unless the option ``tag`` is ``tag``."""
    def run(ctx: Context) -> None:
        _needs_tag(ctx, tag)
        case.run(ctx)
    return Case(case.name, case.doc, run, case.motion, case.source)


def _reset(ctx: Context) -> None:
    """Before each case: a host ACK aborts whatever the last case left pending; then the
    input is drained and the decoder starts afresh."""
    ctx.link.send(p.ACK)
    ctx.link.quiet(0.05)


def host_suite(options: Mapping[str, Any]) -> Suite:
    opts = {**HOST_OPTIONS, **options}
    cases = load_table(CASES / "pn532_host.yaml", opts, MACROS)
    cases += [_requiring(c, True) for c in load_table(CASES / "pn532_host_tag.yaml", opts,
                                                        MACROS)]
    cases += [_requiring(c, False) for c in load_table(CASES / "pn532_host_no_tag.yaml",
                                                         opts, MACROS)]
    return Suite("pn532", "host", "The suite plays a PN532 client (nfcpy's and Adafruit's "
                 "exchanges); a PN532 at 115200 8N1 is on the port.", p.HSU_BAUD,
                 cases + HOST_CODE, p.Pn532Decoder, "pn532", "pn532", HOST_OPTIONS, _reset)


# --- the device role -------------------------------------------------------------------------

class _Timer:
    def __init__(self, when: float, fn: Callable[..., None], args: tuple) -> None:
        self.when, self.fn, self.args, self.cancelled = when, fn, args, False

    def cancel(self) -> None:
        self.cancelled = True


class _Timers:
    """The clock the emulated chip gets: timers run by :meth:`run_due`."""

    def __init__(self, clock: Any) -> None:
        self.clock, self.pending = clock, []

    def now(self) -> float:
        return self.clock.now()

    def call_at(self, when: float, fn: Callable[..., None], *args: Any) -> _Timer:
        timer = _Timer(when, fn, args)
        self.pending.append(timer)
        return timer

    def call_later(self, delay: float, fn: Callable[..., None], *args: Any) -> _Timer:
        return self.call_at(self.clock.now() + delay, fn, *args)

    def run_due(self) -> None:
        while True:
            now = self.clock.now()
            due = sorted((t for t in self.pending if not t.cancelled and t.when <= now),
                         key=lambda t: t.when)
            if not due:
                self.pending = [t for t in self.pending if not t.cancelled]
                return
            timer = due[0]
            self.pending.remove(timer)
            timer.fn(*timer.args)


@dataclass
class Session:
    """What the client sent and the chip answered, in order: ``events`` are (time, who,
    thing): ("host", frame), ("error", message) for a frame that failed to decode,
    ("chip", bytes) for what the chip wrote."""

    events: list[tuple[float, str, Any]] = field(default_factory=list)
    lead: bytes = b""                  # bytes before the client's first start code
    first_list: float | None = None    # time of the first InListPassiveTarget
    tag_at: float | None = None        # when the tag entered the field
    needed: range = range(0)           # the pages holding the tag's NDEF TLV

    def host(self) -> list[tuple[float, Any]]:
        return [(t, f) for t, who, f in self.events if who == "host"]

    def commands(self, code: int | None = None) -> list[tuple[float, InfoFrame]]:
        return [(t, f) for t, f in self.host() if isinstance(f, InfoFrame)
                and f.tfi == p.TFI_HOST and (code is None or f.code == code)]


class _ChipPort:
    """The emulated chip's port: what it writes goes out on the link and into the session."""

    name = "conformance"

    def __init__(self, ctx: Context, session: Session) -> None:
        self.ctx, self.session = ctx, session

    def write(self, data: bytes) -> None:
        t = self.ctx.link.send(data)
        self.session.events.append((t, "chip", bytes(data)))


def _tag(options: Mapping[str, Any]) -> Ntag:
    return Ntag.from_floor_tag(FloorTag(int(options["x"]), int(options["y"])),
                               uid_bytes(options["uid"]))


def _record(ctx: Context, session: Session, seen: list[int], buffered: bytes) -> None:
    """The link decoder's new frames and errors into the session; ``buffered``: what came
    before the first frame was decoded."""
    now, decoder = ctx.clock.now(), ctx.link.decoder
    for f in decoder.frames():
        if not session.host():  # the first frame: keep what came before its preamble
            session.lead = buffered[:max(0, buffered.find(p.START_CODE) - 1)]
        session.events.append((now, "host", f))
        if isinstance(f, InfoFrame) and f.code == p.IN_LIST_PASSIVE_TARGET \
                and session.first_list is None:
            session.first_list = now
    if decoder.stats.errors != seen[0]:
        seen[0] = decoder.stats.errors
        session.events.append((now, "error", decoder.last_error))


def record_session(ctx: Context) -> Session:
    """Play the chip: an empty field until ``empty`` s after the first InListPassiveTarget,
    then the tag for ``present`` s; every host frame and chip write is recorded."""
    session, link, clock = Session(), ctx.link, ctx.clock
    timers = _Timers(clock)
    # the ACK goes out in the loop pass that decoded the command: a late ACK of the suite's
    # must not look like a client that did not wait for it
    chip = Pn532Device({"save": False, "ack_delay": 0.0})
    chip.attach(_ChipPort(ctx, session), timers)  # type: ignore[arg-type]
    tag = _tag(ctx.options)
    end = ndef_end(tag.user_memory) or 16
    session.needed = range(4, 4 + (end + 3) // 4)
    link.quiet(0.0)
    seen, buffered = [link.decoder.stats.errors], bytearray()
    if callable(ctx.option("start_client")):
        ctx.option("start_client")()
    start = clock.now()
    deadline = start + float(ctx.option("start_timeout"))
    first = None
    while clock.now() < deadline:
        data = link.read_some()
        if data:
            if first is None:
                first = clock.now()
                deadline = first + float(ctx.option("start_timeout"))
            if not session.host():
                buffered += data
        _record(ctx, session, seen, bytes(buffered))  # before the chip's answers to them
        if data:
            chip.receive(data)
        timers.run_due()
        if session.tag_at is None and session.first_list is not None and \
                clock.now() >= session.first_list + float(ctx.option("empty")):
            chip.fixed, session.tag_at = tag, clock.now()
            deadline = session.tag_at + float(ctx.option("present"))
    chip.detach()
    return session


def _session_case(name: str, doc: str, judge: Callable[[Context, Session], None],
                  store: dict[str, Session]) -> Case:
    """A case judging the one session all device cases share (recorded by the first)."""
    def run(ctx: Context) -> None:
        if "s" not in store:
            store["s"] = record_session(ctx)
        session = store["s"]
        if not session.events:
            ctx.fail(f"the client sent nothing within {ctx.option('start_timeout')} s")
        judge(ctx, session)
    return Case(name, doc, run)


def frames_valid(ctx: Context, s: Session) -> None:
    """Every frame the client sent decodes: start code, LEN/LCS, DCS, TFI D4 (UM0701-02
    6.2); ACK and NACK count as frames."""
    bad = [(t, e) for t, who, e in s.events if who == "error"]
    chip_tfi = [f for _, f in s.host() if isinstance(f, InfoFrame) and f.tfi != p.TFI_HOST]
    ctx.note(f"{len(s.host())} frame(s) from the client")
    ctx.check(not bad, f"{len(bad)} bad frame(s), the first: {bad[0][1] if bad else ''}")
    ctx.check(not chip_tfi, f"{len(chip_tfi)} frame(s) with TFI {chip_tfi[0].tfi:02X}"
                            if chip_tfi else "")


def wakes_the_chip(ctx: Context, s: Session) -> None:
    """Before its first frame the client wakes the HSU: a 55 (libnfc, Adafruit, the MCU)
    or a long preamble of zeros (nfcpy's ten), UM0701-02 HSU wake-up."""
    lead = s.lead
    ctx.note(f"{len(lead)} byte(s) before the first frame: {lead[:20].hex(' ')}")
    zeros = int(ctx.option("long_preamble"))
    ctx.check(0x55 in lead or (len(lead) >= zeros and not any(lead)),
              f"no wake-up (55, or {zeros} zeros) before the first frame")


def sam_before_listing(ctx: Context, s: Session) -> None:
    """A SAMConfiguration in normal mode (01) comes before the first InListPassiveTarget:
    the chip starts in LowVbat (AN10609 C106 appendix, libnfc pn532_uart.c)."""
    lists = s.commands(p.IN_LIST_PASSIVE_TARGET)
    ctx.check(bool(lists), "the client never sent InListPassiveTarget")
    sams = [t for t, f in s.commands(p.SAM_CONFIGURATION) if f.params[:1] == bytes([SAM_NORMAL])]
    ctx.check(bool(sams) and sams[0] < lists[0][0],
              "no SAMConfiguration 01 before the first InListPassiveTarget")


def acks_handled(ctx: Context, s: Session) -> None:
    """The client gives each command's ACK ``ack_wait`` s before it sends another command
    (UM0701-02 6.2.3: the host resends only when no ACK came within 15 ms). It fails when
    at least two commands, and a tenth of them, came early: a client that does not wait
    does it all the time, while one isolated early command can be the suite's doing (a
    suite starved by its host sees a resend arrive with the command it repeats); that one
    is noted. Noted too: host ACKs (aborts) and SetSerialBaudrate responses the host did
    not confirm with its ACK (the switch); a client that reopens its port at the new rate
    (nfcpy) can flush that ACK on a pty, so it is reported, not judged."""
    unacked: tuple[float, str] | None = None
    wait = float(ctx.option("ack_wait"))
    baud_pending = False
    aborts = unconfirmed = commands = 0
    early: list[str] = []
    for t, who, thing in s.events:
        if who == "chip":
            if thing == p.ACK:
                unacked = None
            elif _decoded(thing) == InfoFrame(p.TFI_CHIP, bytes([p.SET_SERIAL_BAUDRATE + 1])):
                baud_pending = True
        elif who == "host" and isinstance(thing, Ack):
            aborts += 1
            baud_pending = False
        elif who == "host" and isinstance(thing, InfoFrame) and thing.tfi == p.TFI_HOST:
            name = p.COMMAND_NAMES.get(thing.code, f"command {thing.code:02X}")
            commands += 1
            if unacked is not None and t - unacked[0] < wait:
                early.append(f"{name} {1000 * (t - unacked[0]):.1f} ms after {unacked[1]}, "
                             f"before its ACK")
            unconfirmed += baud_pending
            baud_pending, unacked = False, (t, name)
    ctx.note(f"{aborts} host ACK(s) (aborts, baud switches)")
    if unconfirmed:
        ctx.note(f"{unconfirmed} SetSerialBaudrate response(s) not followed by the host's ACK")
    if early:
        ctx.note(f"{len(early)} of {commands} command(s) early, the first: {early[0]}")
    ctx.check(rare(len(early), commands),
              f"{len(early)} of {commands} commands came before the previous one's ACK, "
              f"the first: {early[0] if early else ''}")


def _decoded(data: bytes) -> Any:
    """The one frame ``data`` holds (what the chip wrote), or None."""
    decoder = p.Pn532Decoder()
    decoder.feed(data)
    frames = list(decoder.frames())
    return frames[0] if len(frames) == 1 else None


def polling_rate(ctx: Context, s: Session) -> None:
    """While the field is empty the client keeps polling (InListPassiveTarget); its rate
    is noted."""
    if s.first_list is None:
        ctx.fail("the client never sent InListPassiveTarget")
    end = s.tag_at if s.tag_at is not None else s.events[-1][0]
    times = [t for t, _ in s.commands(p.IN_LIST_PASSIVE_TARGET) if t < end]
    gaps = [b - a for a, b in zip(times, times[1:])]
    rate = f", median interval {1000 * statistics.median(gaps):.0f} ms" if gaps else ""
    ctx.note(f"{len(times)} poll(s) in {end - s.first_list:.2f} s of empty field{rate}")
    ctx.check(len(times) >= int(ctx.option("min_polls")),
              f"{len(times)} poll(s) while the field was empty, "
              f"at least {ctx.option('min_polls')} expected")


def _read_pages(frame: InfoFrame) -> range | None:
    """The pages a READ covers, for InDataExchange (Tg 30 page) or InCommunicateThru."""
    params = frame.params
    if frame.code == p.IN_DATA_EXCHANGE and params[1:2] == bytes([p.NTAG_READ]):
        return range(params[2], params[2] + 4) if len(params) >= 3 else None
    if frame.code == p.IN_COMMUNICATE_THRU and params[:1] == bytes([p.NTAG_READ]):
        return range(params[1], params[1] + 4) if len(params) >= 2 else None
    return None


def reads_the_tag(ctx: Context, s: Session) -> None:
    """Once the tag is found the client reads (READ 30, 16 bytes a time) every page that
    holds the tag's NDEF TLV (pages 4 on, NFC Forum Type 2 Tag; wires.floortag)."""
    if s.tag_at is None:
        ctx.fail("the tag never entered the field (the client did not poll)")
    found = [t for t, who, b in s.events if who == "chip" and t >= s.tag_at
             and b[5:8] == b"\xd5\x4b\x01"]
    ctx.check(bool(found), "the client did not list the tag once it was in the field")
    covered: set[int] = set()
    last = found[0]
    for t, f in s.commands():
        pages = _read_pages(f) if t >= found[0] else None
        if pages is not None:
            covered |= set(pages)
            last = t
    missing = [pg for pg in s.needed if pg not in covered]
    ctx.note(f"pages read {sorted(covered)}; {1000 * (last - found[0]):.0f} ms after the "
             f"tag was listed")
    ctx.check(not missing, f"pages {missing} of the NDEF TLV (pages {s.needed.start}.."
                           f"{s.needed.stop - 1}) were never read")


def device_suite(options: Mapping[str, Any]) -> Suite:
    store: dict[str, Session] = {}
    judges = [
        ("frames_valid", "every frame the client sends is well formed: start code, "
         "LEN/LCS, DCS, TFI D4", frames_valid),
        ("wakes_the_chip", "a wake-up (55, or a long preamble of zeros) comes before the "
         "client's first frame", wakes_the_chip),
        ("sam_before_listing", "SAMConfiguration normal mode comes before the first "
         "InListPassiveTarget", sam_before_listing),
        ("acks_handled", "each command waits ack_wait s for the previous one's ACK before "
         "the next; host ACKs and baud-switch ACKs are noted", acks_handled),
        ("polling_rate", "the client polls an empty field (at least min_polls times); the "
         "rate is noted", polling_rate),
        ("reads_the_tag", "after listing the tag the client READs every page of its NDEF "
         "TLV", reads_the_tag),
    ]
    cases = [_session_case(n, d, j, store) for n, d, j in judges]
    return Suite("pn532", "device", "The suite plays a PN532 (the emulator's logic) whose "
                 "field is empty, then holds an NTAG213 floor tag; a PN532 client is on "
                 "the port.", p.HSU_BAUD, cases, p.Pn532Decoder, "pn532", "pn532",
                 DEVICE_OPTIONS)


__all__ = ["MACROS", "host_suite", "device_suite", "record_session"]
