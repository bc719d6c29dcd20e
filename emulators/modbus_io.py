"""MODBUS RTU I/O modules on one multidrop line (ICP DAS M-7000 / ADAM-4000 style).

One device serves every module of a line: option ``modules`` maps a server id (1..247) to
a model (``dio16``: 16 DI / 16 DO; ``ai8``: 8 analog inputs) and optional signal names.
Values come from and go to ``world.signals``; the maps and names are in docs/modbus.md.

Strictness (what a real module does, see docs/modbus.md): silent on other ids, a bad CRC
or a truncated frame; exception 01 for a function the model does not serve, 03 for a bad
quantity / byte count / FC05 value, 02 for an address outside the map; broadcast (id 0)
writes are applied to every module without a reply.

Framing (option ``framing``, docs/modbus.md "Framing and timing"): ``silence`` (default)
frames on the line's silences as the serial-line spec does: a frame is the bytes between
two silences of t3.5, a silence of more than t1.5 inside it breaks it, and the reply leaves
t3.5 (plus ``turnaround`` and ``reply_delay``) after the request's last byte was complete
on the line, the earliest a spec-following module can answer. t1.5 and t3.5 come from the
line the device is attached to (:func:`wires.modbus_rtu.rtu_timing` of ``self.line``), and
the silences are timed from the line times the bench reports (``receive_run``).
``length`` answers as soon as the length table says a request is complete (plus
``reply_delay``), the behaviour before framing on silences. Standalone: ``python -m
emulators.modbus_io --port PATH|URL [--baud 19200]``. Two fault switches (option ``fault``,
:data:`FAULTS`, off by default) break the line on purpose for the conformance suite.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from core.clock import Timer
from core.line import LineSettings
from emulators.base import Device, fault_switches
from emulators.world import World
from wires import modbus_rtu as mb

#: Functions each model serves unless a module's ``functions`` option says otherwise.
MODEL_FUNCTIONS = {
    "dio16": (mb.READ_COILS, mb.READ_DISCRETE_INPUTS, mb.READ_HOLDING, mb.WRITE_COIL,
              mb.WRITE_COILS, mb.REPORT_SERVER_ID),
    "ai8": (mb.READ_HOLDING, mb.READ_INPUT, mb.REPORT_SERVER_ID),
}
MODEL_NAMES = {"dio16": ("PRA-7016D", 0x7016), "ai8": ("PRA-7017", 0x7017)}
FIRMWARE = 0x0100                # 40481 low word; 40482 high word = 0
DO_BASE, DI_COIL_BASE = 0, 32     # coils 00001.. = DO, 00033.. = DI (M-7000 scheme)
#: Fault switches (option ``fault``): deliberate breakage a conformance suite must catch
FAULTS = {
    "answer_foreign_ids": "a unicast request to any id is served, as the first module would",
    "bad_crc": "every reply leaves with its two CRC bytes inverted",
}
FRAMINGS = ("silence", "length")
SYSTEM_BASE = 480                 # 40481..40485: firmware lo/hi, name, name, address
#: How early (s) a reply may leave its due time: asyncio fires a timer up to its clock's
#: resolution early, and the reply queue allows this much so as not to spin on it.
TIMER_GRACE = 1e-6


def char_time(baud: int) -> float:
    """One character of 11 bits (the spec's 8E1 / 8N2) at ``baud``; for callers that have a
    rate but no line (the conformance suite). The device itself uses its line's."""
    return mb.rtu_timing(LineSettings(baud, parity="E")).char


def t35(baud: int) -> float:
    """t3.5 at ``baud`` with 11-bit characters (:func:`wires.modbus_rtu.rtu_timing`)."""
    return mb.rtu_timing(LineSettings(baud, parity="E")).t35


@dataclass
class Module:
    """One server id on the line and its signal names."""

    unit: int
    model: str
    functions: frozenset[int]
    di: list[str] = field(default_factory=list)
    do: list[str] = field(default_factory=list)
    ai: list[str] = field(default_factory=list)

    @property
    def name(self) -> str:
        return MODEL_NAMES[self.model][0]


def _names(spec: Mapping[str, Any], key: str, prefix: str, count: int) -> list[str]:
    given = spec.get(key) or {}
    names = [f"{prefix}.{key}{ch}" for ch in range(count)]
    items = given.items() if isinstance(given, Mapping) else enumerate(given)
    for ch, name in items:
        if not 0 <= int(ch) < count:
            raise ValueError(f"{key} channel {ch} outside 0..{count - 1}")
        names[int(ch)] = str(name)
    return names


def build_modules(spec: Mapping[Any, Any]) -> dict[int, Module]:
    modules = {}
    for unit, m in spec.items():
        unit = int(unit)
        m = dict(m or {})
        if not 1 <= unit <= 247:
            raise ValueError(f"module id {unit} outside 1..247")
        model = m.pop("model", None)
        if model not in MODEL_FUNCTIONS:
            raise ValueError(f"module {unit}: model {model!r} (known: "
                             f"{', '.join(sorted(MODEL_FUNCTIONS))})")
        functions = frozenset(int(f) for f in m.pop("functions", MODEL_FUNCTIONS[model]))
        prefix = f"io{unit}"
        mod = Module(unit, model, functions)
        if model == "dio16":
            mod.di, mod.do = _names(m, "di", prefix, 16), _names(m, "do", prefix, 16)
            m.pop("di", None), m.pop("do", None)
        else:
            mod.ai = _names(m, "ai", prefix, 8)
            m.pop("ai", None)
        if m:
            raise ValueError(f"module {unit}: unknown key(s) {', '.join(sorted(m))}")
        modules[unit] = mod
    return modules


def _seconds(options: Mapping[str, Any], key: str) -> float:
    try:
        value = float(options[key])
    except (TypeError, ValueError):
        raise ValueError(f"modbus_io: option {key}: {options[key]!r} is not a number of "
                         "seconds") from None
    if not value >= 0:
        raise ValueError(f"modbus_io: option {key}: {value:g} s (must be >= 0)")
    return value


class ModbusIoDevice(Device):
    defaults = {
        "modules": {1: {"model": "dio16"}, 2: {"model": "ai8"}},
        "framing": "silence",  # silence: frames end at t3.5 of silence; length: at once
        "silence": None,       # seconds that end a frame; default the line's t3.5
        "turnaround": 0.0,     # seconds the module takes after a request's end to answer
        "reply_delay": 0.0,    # further seconds before each reply (a configured delay)
        "fault": [],           # fault switches (FAULTS; docs/modbus.md), none by default
    }

    def __init__(self, options: dict[str, Any] | None = None, world: World | None = None,
                 seed: int = 0) -> None:
        if options and "baud" in options:
            raise ValueError("modbus_io: option 'baud' is gone: t3.5 follows the line the "
                             "device is on (the wire's baud:, or --baud standalone)")
        super().__init__(options, world if world is not None else World.default(), seed)
        o = self.options
        self.faults = fault_switches(o["fault"], FAULTS, "modbus_io")
        self.modules = build_modules(o["modules"])
        if o["framing"] not in FRAMINGS:
            raise ValueError(f"modbus_io: option framing: {o['framing']!r} (known: "
                             f"{', '.join(FRAMINGS)})")
        self.framing: str = o["framing"]
        self._silence_option = None if o["silence"] is None else _seconds(o, "silence")
        self.turnaround = _seconds(o, "turnaround")
        self.reply_delay = _seconds(o, "reply_delay")
        self._set_timing()
        # silence framing: a frame is only ever a whole segment (no length table)
        self.decoder = mb.RtuDecoder("none" if self.framing == "silence" else "request")
        self.signals: dict[str, Any] = self.world.signals
        self.stats: dict[str, int] = {"requests": 0, "replies": 0, "exceptions": 0,
                                      "foreign": 0, "broadcasts": 0, "bad_frames": 0,
                                      "broken_frames": 0}
        self._gap_timer: Timer | None = None
        self._reply_timer: Timer | None = None
        self._outbox: deque[tuple[float, bytes]] = deque()  # (line time to leave, reply)
        self._last_end = float("-inf")   # line time the last byte heard was complete
        self._broken = False             # the open segment had a silence over t1.5
        self._frame_end = 0.0            # when the frame being served ended (line time)

    def _set_timing(self) -> None:
        """t1.5 and t3.5 of the device's line. ``t15`` is the rule in force (None: off): an
        explicit ``silence`` replaces t3.5 and turns it off (a line that needs a longer
        silence splits frames), and framing by length never had it."""
        timing = mb.rtu_timing(self.line)
        enforced = self._silence_option is None and self.framing == "silence"
        self.t15: float | None = timing.t15 if enforced else None
        self.silence = timing.t35 if self._silence_option is None else self._silence_option

    def attach(self, port: Any, clock: Any) -> None:
        super().attach(port, clock)
        self._set_timing()

    def detach(self) -> None:
        for timer in (self._gap_timer, self._reply_timer):
            if timer is not None:
                timer.cancel()
        self._gap_timer = self._reply_timer = None
        self._outbox.clear()
        super().detach()

    # --- bytes in ---
    def receive(self, data: bytes) -> None:
        """Bytes without line times (a caller outside the bench): taken as complete now.
        Without a clock the device cannot time silences: whatever framing, a frame is
        served when the decoder yields it (the owner calls ``decoder.gap()``)."""
        if self.clock is None:
            self.decoder.feed(data)
            self._frame_end = 0.0
            self._drain()
            return
        now = self.clock.now()
        self.receive_run(data, now, now)

    def receive_run(self, data: bytes, start: float, end: float) -> None:
        """Bytes that were back to back on the line from ``start`` to ``end`` (the bench's
        line times, :meth:`bench.lane.Lane.take_runs`)."""
        if self.clock is None:
            self.receive(data)
            return
        if not data:
            return
        if self.decoder.buffered:
            # The t3.5 timer runs from each byte's completion, as a UART driver restarts it
            # at each character: this run's first byte (complete one character after it
            # began; at once unpaced, where start == end) continues the frame only if it
            # completed before that timer would fire. Deciding on the line times, not on
            # when we were woken, frames the same bytes the same way however busy the host.
            first_done = min(start + self.line.char_time, end)
            if first_done >= self._last_end + self.silence:
                self._close()                # the timer is late: that frame had ended
            elif self.t15 is not None and start - self._last_end > self.t15:
                self._broken = True          # SL §2.5.1.1: the frame is incomplete
        self._last_end = max(self._last_end, end)
        self.decoder.feed(data)
        if self.framing == "length":
            self._frame_end = self.clock.now()
            self._drain()
            if not self.decoder.buffered:
                return
        self._arm_gap()

    def _arm_gap(self) -> None:
        if self._gap_timer is not None:
            self._gap_timer.cancel()
        self._gap_timer = self.clock.call_at(self._last_end + self.silence, self._gap)

    def _gap(self) -> None:
        """t3.5 after the last byte heard. A byte already on its way (``port.next_due``)
        that completed before the t3.5 ran out continues the frame (the relay may hold a
        few bytes back, bench.scheduler): its delivery decides; looked at again every t3.5
        in case it never comes (dropped, unplugged)."""
        self._gap_timer = None
        probe = getattr(self.port, "next_due", None)
        due = probe() if probe is not None else None
        if due is not None and due < self._last_end + self.silence and self.clock is not None:
            self._gap_timer = self.clock.call_at(self.clock.now() + self.silence, self._gap)
            return
        self._close()

    def _close(self) -> None:
        """t3.5 of silence after the last byte: the segment is complete (or broken)."""
        if self._gap_timer is not None:
            self._gap_timer.cancel()
            self._gap_timer = None
        if self._broken:
            self._broken = False
            if self.decoder.discard():
                self.stats["broken_frames"] += 1
        self.decoder.gap()
        if self.framing == "silence":
            self._frame_end = self._last_end + self.silence
        else:
            self._frame_end = self.clock.now() if self.clock is not None else 0.0
        self._drain()

    def _drain(self) -> None:
        for frame in self.decoder.frames():
            self._frame(frame)
        self.stats["bad_frames"] = self.decoder.stats.errors

    def _frame(self, frame: mb.Frame) -> None:
        if frame.unit == mb.BROADCAST:
            self.stats["broadcasts"] += 1
            try:
                req = mb.decode_request(frame.pdu)
            except mb.ModbusException:
                return
            if req.function in (mb.WRITE_COIL, mb.WRITE_REGISTER, mb.WRITE_COILS,
                                mb.WRITE_REGISTERS):
                for module in self.modules.values():
                    self._serve(module, frame.pdu)
            return
        module = self.modules.get(frame.unit)
        if module is None and "answer_foreign_ids" in self.faults and self.modules:
            module = replace(next(iter(self.modules.values())), unit=frame.unit)
        if module is None:
            self.stats["foreign"] += 1
            return
        self.stats["requests"] += 1
        reply = self._serve(module, frame.pdu)
        if isinstance(reply, mb.ExceptionReply):
            self.stats["exceptions"] += 1
        self._send(mb.encode_frame(module.unit, mb.encode_response(reply)))

    def _send(self, data: bytes) -> None:
        """The reply leaves ``turnaround + reply_delay`` after the request's end: t3.5
        after its last byte (framing silence), or when it was complete (framing length)."""
        self.stats["replies"] += 1
        if "bad_crc" in self.faults:
            data = data[:-2] + bytes(b ^ 0xFF for b in data[-2:])
        if self.clock is None:
            self._write(data)
            return
        at = self._frame_end + self.turnaround + self.reply_delay
        if self._outbox:
            at = max(at, self._outbox[-1][0])  # replies leave in order
        elif at <= self.clock.now():
            self._write(data)
            return
        self._outbox.append((at, data))
        if self._reply_timer is None:
            self._reply_timer = self.clock.call_at(at, self._flush)

    def _flush(self) -> None:
        self._reply_timer = None
        now = self.clock.now() + TIMER_GRACE if self.clock is not None else float("inf")
        while self._outbox and self._outbox[0][0] <= now:
            self._write(self._outbox.popleft()[1])
        if self._outbox and self.clock is not None:
            self._reply_timer = self.clock.call_at(self._outbox[0][0], self._flush)

    def _write(self, data: bytes) -> None:
        if self.port is not None:
            self.port.write(data)

    # --- one request against one module ---
    def _serve(self, module: Module, pdu: bytes) -> mb.Response:
        fc = pdu[0]
        if fc not in module.functions:
            return mb.ExceptionReply(fc & 0x7F, mb.ILLEGAL_FUNCTION)
        try:
            req = mb.decode_request(pdu)
        except mb.ModbusException as e:
            return e.reply()
        handler = {"dio16": self._dio16, "ai8": self._ai8}[module.model]
        reply = handler(module, req)
        return reply if reply is not None else \
            mb.ExceptionReply(req.function, mb.ILLEGAL_DATA_ADDRESS)

    def _bit(self, name: str) -> bool:
        return bool(self.signals.get(name, 0))

    def _word(self, name: str) -> int:
        try:
            value = round(float(self.signals.get(name, 0)))
        except (TypeError, ValueError):
            value = 0
        return min(max(value, 0), 0xFFFF)

    def _system(self, module: Module, req: mb.Request) -> mb.Response | None:
        """40481..40485: firmware lo/hi word, model number, 0, address (read only)."""
        regs = [FIRMWARE, 0, MODEL_NAMES[module.model][1], 0, module.unit]
        if isinstance(req, mb.ReadRequest) and req.function == mb.READ_HOLDING:
            window = _window(req.address, req.count, SYSTEM_BASE, len(regs))
            if window is not None:
                return mb.RegistersReply(req.function, tuple(regs[window]))
        return None

    def _server_id(self, module: Module) -> mb.Response:
        name, _ = MODEL_NAMES[module.model]
        text = f"{name} {FIRMWARE >> 8}.{FIRMWARE & 0xFF:02d}".encode("ascii")
        return mb.ServerIdReply(module.unit, True, text)

    def _dio16(self, module: Module, req: mb.Request) -> mb.Response | None:
        if isinstance(req, mb.ReportServerId):
            return self._server_id(module)
        if isinstance(req, mb.ReadRequest):
            if req.function == mb.READ_COILS:
                for base, names in ((DO_BASE, module.do), (DI_COIL_BASE, module.di)):
                    window = _window(req.address, req.count, base, len(names))
                    if window is not None:
                        return mb.BitsReply(req.function,
                                            tuple(self._bit(n) for n in names[window]))
                return None
            if req.function == mb.READ_DISCRETE_INPUTS:
                window = _window(req.address, req.count, 0, len(module.di))
                return None if window is None else mb.BitsReply(
                    req.function, tuple(self._bit(n) for n in module.di[window]))
            return self._system(module, req)
        if isinstance(req, (mb.WriteCoil, mb.WriteCoils)):
            values = (req.on,) if isinstance(req, mb.WriteCoil) else req.values
            window = _window(req.address, len(values), DO_BASE, len(module.do))
            if window is None:
                return None
            for name, value in zip(module.do[window], values):
                self.signals[name] = int(value)
            if isinstance(req, mb.WriteCoil):
                return mb.WriteReply(req.function, req.address, req.value)
            return mb.WriteReply(req.function, req.address, len(values))
        return None

    def _ai8(self, module: Module, req: mb.Request) -> mb.Response | None:
        if isinstance(req, mb.ReportServerId):
            return self._server_id(module)
        if isinstance(req, mb.ReadRequest):
            window = _window(req.address, req.count, 0, len(module.ai))
            if window is not None:
                return mb.RegistersReply(req.function,
                                         tuple(self._word(n) for n in module.ai[window]))
            return self._system(module, req)
        return None


def _window(address: int, count: int, base: int, size: int) -> slice | None:
    """The slice of a block [base, base + size) that the request covers, if inside it."""
    if base <= address and address + count <= base + size:
        return slice(address - base, address - base + count)
    return None


if __name__ == "__main__":
    from bench.standalone import main

    main("modbus_io")
