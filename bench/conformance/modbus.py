"""MODBUS RTU conformance, both roles (docs/conformance_modbus.md).

Host role (:func:`host_suite`): the suite is the master and I/O modules are on the port.
Most cases are the table ``cases/modbus_host.yaml``; the code cases here time a request
split by a gap (t1.5/t3.5) and read the variable-length FC 11 identity.

Device role (:func:`device_suite`): the suite plays the modules (the ``modbus_io``
emulator's models, answering through its own code) and judges the master on the port:
CRCs, function codes and lengths, the silence before each frame, waiting for the reply, and
retrying after a reply that never came.

Sources: MODBUS over Serial Line V1.02 (SL; §2.5.1.1 t1.5/t3.5 and 11-bit characters,
§2.4.1 the master's states), MODBUS Application Protocol V1.1b3 (AP; §6 function codes
and quantity limits, §7 exceptions), docs/modbus.md (the emulator's register maps).
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from bench.conformance.core import Case, Context, Suite
from bench.conformance.table import load_table
from emulators.base import CollectingPort
from emulators.modbus_io import ModbusIoDevice, t35
from wires import modbus_rtu as mb

CASES_DIR = os.path.join(os.path.dirname(__file__), "cases")
HOST_TABLE = os.path.join(CASES_DIR, "modbus_host.yaml")
MACROS = {"crc": mb.crc_bytes}
FINE_TICK = 0.001   # s: read tick of the device role (t3.5 is 4 ms at 9600 baud)

#: Addresses and identity of the emulator's models (docs/modbus.md, Register maps);
#: ``model: none`` leaves every address to be set.
MODELS: dict[str, dict[str, Any]] = {
    "dio16": {"coil": 0, "di": 0, "hr": 480, "ir": None, "reg": None, "system_block": 480,
              "model_code": 0x7016, "identity": "PRA-7016D 1.00"},
    "ai8": {"coil": None, "di": None, "hr": 0, "ir": 0, "reg": None, "system_block": 480,
            "model_code": 0x7017, "identity": "PRA-7017 1.00"},
    "none": {"coil": None, "di": None, "hr": None, "ir": None, "reg": None,
             "system_block": None, "model_code": None, "identity": None},
}

HOST_OPTIONS: dict[str, Any] = {
    "id": [1],              # the module ids under test
    "foreign_id": 99,       # an id no module on the line has
    "model": "dio16",       # address defaults (dio16, ai8, none); per module: 2.model=ai8
    **MODELS["dio16"],      # per module: 2.ir=0, 1.coil=null, ...
    "bad_hr": 0x1000,       # a holding register outside the map (exception 02)
    "baud": 9600,           # the line's rate: t1.5 and t3.5 (SL §2.5.1.1)
    "reply_timeout": 0.2,   # s: the longest a module may take to answer
    "silence_wait": 0.1,    # s: how long "no reply" is listened for
    "split_gap": 0.05,      # s: the long gap inside a split request (must exceed t3.5)
    "short_gap": 0.0,       # s: the short gap (below t1.5; 0: the second write at once)
}

DEVICE_OPTIONS: dict[str, Any] = {
    "dio16": [1],           # ids answered as dio16 modules
    "ai8": [2],             # ids answered as ai8 modules
    "baud": 9600,           # the line's rate: t3.5 (SL §2.5.1.1)
    "char_bits": 10,        # bits of one character on the line (8N1: 10); times our replies
    "gap_tolerance": 0.001,  # s: the read resolution allowed when timing silences
    "silence": None,        # s: silence that ends a broken frame (default t3.5; raise it
                            # where bytes of one frame arrive late, as behind USB adapters)
    "observe": 1.0,         # s: how long each case watches the master
    "reply_delay": 0.05,    # s: waits_for_reply answers this late (below the master's timeout)
    "retry_within": 2.0,    # s: the withheld request must come again within this
}


def t15(baud: int) -> float:
    """1.5 characters of 11 bits, fixed at 0.75 ms above 19200 baud (SL §2.5.1.1)."""
    return 0.00075 if baud > 19200 else 1.5 * 11 / baud


def module_options(user: Mapping[str, Any], unit: int) -> dict[str, Any]:
    """The options module ``unit`` is tested with: the suite's defaults, its model's
    addresses (``<unit>.model`` or ``model``), the user's options for every module, then
    the user's ``<unit>.<key>`` ones."""
    prefix = f"{unit}."
    own = {k[len(prefix):]: v for k, v in user.items() if k.startswith(prefix)}
    common = {k: v for k, v in user.items() if not re.match(r"\d+\.", k)}
    model = own.get("model", common.get("model", HOST_OPTIONS["model"]))
    if model not in MODELS:
        raise ValueError(f"module {unit}: model {model!r} (known: {', '.join(MODELS)})")
    return {**HOST_OPTIONS, **MODELS[model], **common, **own, "id": [unit]}


def _bind(case: Case, options: Mapping[str, Any]) -> Case:
    """``case`` run with one module's options over the run's."""
    def run(ctx: Context) -> None:
        case.run(Context(ctx.link, ctx.clock, {**ctx.options, **options}, ctx.notes))
    return Case(case.name, case.doc, run, case.motion, case.source)


def _unit(ctx: Context) -> int:
    return _ids(ctx.option("id"))[0]


def _ids(value: Any) -> list[int]:
    return [int(v) for v in (value if isinstance(value, (list, tuple)) else [value])]


# --- host role: code cases ----------------------------------------------------------------

def _request(unit: int, pdu_hex: str) -> bytes:
    return mb.encode_frame(unit, bytes.fromhex(pdu_hex))


def split_request(ctx: Context, gap: float, answered: bool) -> None:
    """A FC 03 request in two writes ``gap`` s apart, the CRC last: answered when the gap
    is below t1.5, ignored when it exceeds t3.5 (SL §2.5.1.1: the two parts are two broken
    frames). The first part is the body, six characters, so "at once" holds while the
    second write comes within their line time plus t1.5 (8 ms at 9600 baud), however
    busy the host."""
    unit, hr = _unit(ctx), ctx.option("hr")
    if hr is None:
        ctx.skip("option 'hr' is not set")
    frame = _request(unit, f"03 {hr:04X} 0001")
    ctx.link.send(frame[:-2])
    if gap > 0:
        ctx.clock.sleep(gap)
    ctx.link.send(frame[-2:])
    if not answered:
        got = ctx.link.listen(ctx.option("silence_wait"))
        ctx.check(not got, f"a request split by {gap * 1e3:g} ms (t3.5 = "
                           f"{t35(ctx.option('baud')) * 1e3:.2f} ms) was answered: {got.hex(' ')}")
        return
    reply = ctx.link.frame(ctx.option("reply_timeout"))
    ctx.check(reply is not None, f"no reply to a request split by {gap * 1e3:g} ms "
                                 f"(t1.5 = {t15(ctx.option('baud')) * 1e3:.2f} ms)")
    ctx.check(reply.unit == unit and reply.pdu[:2] == b"\x03\x02",
              f"reply {reply.encode().hex(' ')} is not FC 03 with 2 bytes from id {unit}")


def report_server_id(ctx: Context) -> None:
    """FC 11: byte count, server id, run indicator FF, then the device text (AP §6.17;
    docs/modbus.md: ``id FF`` and the ASCII model and firmware)."""
    unit = _unit(ctx)
    ctx.link.send(_request(unit, "11"))
    reply = ctx.link.frame(ctx.option("reply_timeout"))
    ctx.check(reply is not None, f"no FC 11 reply within {ctx.option('reply_timeout')} s")
    ctx.check(reply.unit == unit, f"reply from id {reply.unit}, not {unit}")
    if reply.function == mb.REPORT_SERVER_ID | 0x80:
        ctx.skip(f"FC 11 refused with exception {reply.pdu[1:].hex()} (not served)")
    try:
        info = mb.decode_response(reply.pdu)
    except mb.FrameError as e:
        ctx.fail(f"malformed FC 11 reply {reply.encode().hex(' ')}: {e}")
    ctx.check(isinstance(info, mb.ServerIdReply), f"not a FC 11 reply: {info}")
    assert isinstance(info, mb.ServerIdReply)
    ctx.check(info.running, f"run indicator {reply.pdu[3]:02x}, not ff (running)")
    want = ctx.option("identity")
    if want is not None:
        ctx.check(info.data == str(want).encode("ascii"),
                  f"device text {info.data!r}, expected {want!r}")
    ctx.note(f"server id {info.server_id:02x}, text {info.data!r}")


def _code_cases(unit: int, baud: int) -> list[Case]:
    def case(name: str, doc: str, run: Callable[[Context], None]) -> Case:
        return Case(f"{name}[id={unit}]", doc, run, source="modbus.py")
    return [
        case("report_server_id", "FC 11 names the module: server id, run indicator FF, "
             "the device text of option 'identity' (AP §6.17)", report_server_id),
        case("split_within_t15", "a request written in two parts at once (a gap below "
             f"t1.5 = {t15(baud) * 1e3:.2f} ms) is answered (SL §2.5.1.1)",
             lambda ctx: split_request(ctx, float(ctx.option("short_gap")), True)),
        case("split_beyond_t35", "a request split by option 'split_gap' (beyond t3.5 = "
             f"{t35(baud) * 1e3:.2f} ms) is not answered (SL §2.5.1.1)",
             lambda ctx: split_request(ctx, float(ctx.option("split_gap")), False)),
    ]


def _quiet(ctx: Context) -> None:
    ctx.link.quiet(0.02)


def host_suite(options: Mapping[str, Any]) -> Suite:
    """The master's side: the table's cases and the code cases, once per module id."""
    opts = {**HOST_OPTIONS, **options}
    cases: list[Case] = []
    seen: set[str] = set()
    for unit in _ids(opts["id"]):
        per = module_options(options, unit)
        table = load_table(HOST_TABLE, per, MACROS)
        for case in [*table, *_code_cases(unit, int(per["baud"]))]:
            if case.name not in seen:   # a case without for_each is there once
                seen.add(case.name)
                cases.append(_bind(case, per))
    return Suite("modbus", "host", "The suite is the MODBUS RTU master; the I/O modules on "
                 "the port must answer, refuse and stay silent as the specification says.",
                 int(opts["baud"]), cases, decoder=lambda: mb.RtuDecoder("response"),
                 tx_protocol="modbus", rx_protocol="modbus", options=HOST_OPTIONS,
                 before_each=_quiet)


# --- device role: the suite plays the modules ---------------------------------------------

class Modules:
    """The module ids the suite answers for, served by the ``modbus_io`` emulator's own
    code (so the answers are those docs/modbus.md documents)."""

    def __init__(self, dio16: Sequence[int], ai8: Sequence[int]) -> None:
        spec = {**{u: {"model": "dio16"} for u in dio16}, **{u: {"model": "ai8"} for u in ai8}}
        self.device = ModbusIoDevice({"modules": spec})
        self.port = CollectingPort("conformance")
        self.device.port = self.port
        self.ids = frozenset(spec)

    def answer(self, frame: mb.Frame) -> bytes:
        """The reply to ``frame`` (b"" for a broadcast or another id)."""
        self.port.out.clear()
        self.device.receive(frame.encode())
        self.device.decoder.gap()       # a function the length table does not know
        self.device.receive(b"")
        return bytes(self.port.out)


@dataclass
class Segment:
    """Bytes the master sent between two silences (or one frame of a back-to-back run)."""

    start: float            # when the read holding its first byte returned
    end: float              # when the read holding its last byte returned
    data: bytes
    gap: float | None       # silence on the line before it (None: not known)
    pending: bool           # it began while a reply of ours was due

    @property
    def frame(self) -> mb.Frame | None:
        ok = len(self.data) >= mb.MIN_ADU and mb.crc16(self.data) == 0
        return mb.Frame(self.data[0], self.data[1:-2]) if ok else None


def _complete(buf: bytearray) -> int:
    """The length of a CRC-good request at the front of ``buf``, or 0."""
    for size in mb.frame_lengths(buf, "request"):
        if mb.MIN_ADU <= size <= len(buf) and mb.crc16(bytes(buf[:size])) == 0:
            return size
    return 0


Withhold = Callable[["Segment"], bool]


class Bus:
    """The suite's side of a line with a master on it: cuts what arrives into segments
    (at a complete frame, or at t3.5 of silence), times the silence before each, and
    answers as :class:`Modules` (at once, late, or not at all)."""

    def __init__(self, ctx: Context, modules: Modules) -> None:
        self.link, self.clock, self.modules = ctx.link, ctx.clock, modules
        baud = int(ctx.option("baud"))
        silence = ctx.option("silence")
        self.silence = t35(baud) if silence is None else float(silence)
        self.char = int(ctx.option("char_bits")) / baud
        self.buf = bytearray()
        self.first = self.last = 0.0
        self.line_free = self.clock.now()  # the line has been seen silent from here on
        self.known = False                 # ... and busy until then (a frame, a reply)
        self.synced = False                # broken bytes before the first silence are
                                           # the tail of a frame sent before we listened
        self.due: list[tuple[float, bytes]] = []
        self.sent = float("-inf")          # when our last reply was written
        self.segments: list[Segment] = []

    def run(self, duration: float, delay: float = 0.0, withhold: Withhold | None = None,
            until: Callable[[], bool] | None = None) -> list[Segment]:
        """Serve for ``duration`` s (or until ``until()``); replies go ``delay`` s after
        the request, none for a segment ``withhold`` picks. Returns the segments seen."""
        deadline = self.clock.now() + duration
        while self.clock.now() < deadline and not (until and until()):
            self._send_due()
            data = self.link.read_some()
            now = self.clock.now()
            if data:
                if not self.buf:
                    self.first = now
                self.buf += data
                self.last = now
            while size := _complete(self.buf):  # a whole frame, even before the sync
                self._segment(bytes(self.buf[:size]), delay, withhold)
                del self.buf[:size]
                self.first = self.last     # what follows came in the same read
            if self.buf and now - self.last >= self.silence:
                if self.synced:
                    self._segment(bytes(self.buf), delay, withhold)
                self.buf.clear()
                self._busy_until(self.last)
            if not self.buf and now - self.line_free >= self.silence:
                self.synced = True
        return self.segments

    def _busy_until(self, t: float) -> None:
        self.line_free, self.known = max(self.line_free, t), True

    def _send_due(self) -> None:
        now = self.clock.now()
        for item in [d for d in self.due if d[0] <= now]:
            self.due.remove(item)
            t = self.sent = self.link.send(item[1])
            self._busy_until(t + len(item[1]) * self.char)  # on the line at the baud rate

    def _segment(self, data: bytes, delay: float, withhold: Withhold | None) -> None:
        # the first byte was on the line one character before it could be read
        gap = self.first - self.char - self.line_free if self.known else None
        # a reply was due: one is still to go, or ours went after this had come
        pending = self.first <= self.sent or any(when > self.first for when, _ in self.due)
        seg = Segment(self.first, self.last, data, gap, pending)
        self.segments.append(seg)
        self._busy_until(self.last)
        frame = seg.frame
        if frame is None or (withhold is not None and withhold(seg)):
            return
        reply = self.modules.answer(frame)
        if reply:
            self.due.append((self.clock.now() + delay, reply))
            self._send_due()


def _modules(ctx: Context) -> Modules:
    return Modules(_ids(ctx.option("dio16") or []), _ids(ctx.option("ai8") or []))


def _watch(ctx: Context, **kw: Any) -> list[Segment]:
    """Serve the master for option ``observe`` s; at least one frame must come."""
    segments = Bus(ctx, _modules(ctx)).run(float(ctx.option("observe")), **kw)
    ctx.check(bool(segments), f"no request within {ctx.option('observe')} s")
    ctx.note(f"{len(segments)} request(s) seen")
    return segments


def _first(ctx: Context, bad: list[str], what: str) -> None:
    """Fail with the first of ``bad`` (and how many more), if any."""
    if bad:
        more = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
        ctx.fail(f"{what}: {bad[0]}{more}")


def check_crc(ctx: Context) -> None:
    """Every frame's CRC-16 is good (SL §2.5.1.2)."""
    bad = [s.data.hex(" ") for s in _watch(ctx) if s.frame is None]
    _first(ctx, bad, "not a frame (CRC or length)")


#: Public function codes (AP §5.1) besides those :func:`mb.decode_request` checks.
OTHER_PUBLIC = frozenset({0x07, 0x08, 0x0B, 0x0C, 0x14, 0x15, 0x16, 0x17, 0x18, 0x2B})
WRITES = frozenset({mb.WRITE_COIL, mb.WRITE_REGISTER, mb.WRITE_COILS, mb.WRITE_REGISTERS})


def request_problem(frame: mb.Frame) -> str | None:
    """Why ``frame`` is not a legal request, or None (AP §6: lengths and quantity
    limits; SL §2.2: addresses 0-247, broadcast for writes only)."""
    if frame.unit > 247:
        return f"address {frame.unit} (248-255 are reserved)"
    if frame.function in OTHER_PUBLIC:
        return None
    try:
        req = mb.decode_request(frame.pdu)
    except mb.ModbusException as e:
        return str(e)
    if frame.unit == mb.BROADCAST and req.function not in WRITES:
        return f"broadcast of FC {frame.function:02X} (only writes may be broadcast)"
    return None


def check_legal(ctx: Context) -> None:
    """Every frame is a legal request: function code, length, quantities, address."""
    bad = [f"{s.data.hex(' ')}: {why}" for s in _watch(ctx)
           if s.frame is not None and (why := request_problem(s.frame))]
    _first(ctx, bad, "illegal request")


def check_gaps(ctx: Context) -> None:
    """At least t3.5 of silence before every frame (SL §2.5.1.1), less the read tolerance.
    A frame that began while a reply was due is for :func:`check_waits` to judge."""
    need = t35(int(ctx.option("baud")))
    timed = [s for s in _watch(ctx) if s.gap is not None and not s.pending]
    if timed:
        ctx.note(f"shortest silence {min(s.gap for s in timed) * 1e3:.2f} ms")
    bad = [f"{s.gap * 1e3:.2f} ms before {s.data.hex(' ')}" for s in timed
           if s.gap < need - float(ctx.option("gap_tolerance"))]
    _first(ctx, bad, f"silence below t3.5 = {need * 1e3:.2f} ms")


def check_waits(ctx: Context) -> None:
    """With replies option 'reply_delay' s late, no request comes while one is due
    (SL §2.4.1: the master waits for the reply or its time-out)."""
    segments = _watch(ctx, delay=float(ctx.option("reply_delay")))
    bad = [s.data.hex(" ") for s in segments if s.pending]
    _first(ctx, bad, f"a request while a reply was due ({ctx.option('reply_delay')} s late)")


def check_retry(ctx: Context) -> None:
    """The first request to one of our modules gets no reply; the master must ask again
    within option 'retry_within' s (after its time-out; SL §2.4.1)."""
    modules = _modules(ctx)
    held: list[Segment] = []
    bus = Bus(ctx, modules)

    def withhold(seg: Segment) -> bool:
        frame = seg.frame
        if held or frame is None or frame.unit not in modules.ids:
            return False
        held.append(seg)
        return True

    within = float(ctx.option("retry_within"))
    bus.run(float(ctx.option("observe")) + within,
            until=lambda: bool(held) and _again(held[0], bus.segments) is not None,
            withhold=withhold)
    ctx.check(bool(held), f"no request to ids {sorted(modules.ids)} within "
                          f"{float(ctx.option('observe')) + within:g} s")
    again = _again(held[0], bus.segments)
    ctx.check(again is not None, f"{held[0].data.hex(' ')} got no reply and did not come "
                                 f"again")
    assert again is not None
    late = again.start - held[0].end
    ctx.check(late <= within, f"asked again after {late:.3f} s, later than {within:g} s")
    ctx.note(f"asked again after {late:.3f} s")


def _again(held: Segment, segments: list[Segment]) -> Segment | None:
    """The first later segment repeating ``held`` byte for byte."""
    later = segments[segments.index(held) + 1:]
    return next((s for s in later if s.data == held.data), None)


def device_suite(options: Mapping[str, Any]) -> Suite:
    """The modules' side: a master on the port is watched while the suite answers."""
    opts = {**DEVICE_OPTIONS, **options}
    cases = [
        Case("requests_crc", "every frame the master sends has a good CRC (SL §2.5.1.2)",
             check_crc),
        Case("requests_legal", "every frame is a legal request: a public function code, "
             "the PDU length and quantities of AP §6, address 0-247, broadcast for writes "
             "only (SL §2.2)", check_legal),
        Case("inter_frame_gap", "at least t3.5 of silence precedes every frame, counted "
             "from the end of the last frame on the line (SL §2.5.1.1)", check_gaps),
        Case("waits_for_reply", "with the replies made late (option reply_delay), no "
             "request comes while a reply is due (SL §2.4.1)", check_waits),
        Case("retries_after_no_reply", "one request gets no reply; the master sends it "
             "again within option retry_within (SL §2.4.1)", check_retry),
    ]
    return Suite("modbus", "device", "The suite plays MODBUS RTU I/O modules (dio16 and ai8 "
                 "ids, answering as the emulator does) and judges the master on the port.",
                 int(opts["baud"]), cases, tx_protocol="modbus", rx_protocol="modbus",
                 options=DEVICE_OPTIONS, read_tick=FINE_TICK)
