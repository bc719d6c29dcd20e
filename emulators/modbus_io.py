"""MODBUS RTU I/O modules on one multidrop line (ICP DAS M-7000 / ADAM-4000 style).

One device serves every module of a line: option ``modules`` maps a server id (1..247) to
a model (``dio16``: 16 DI / 16 DO; ``ai8``: 8 analog inputs) and optional signal names.
Values come from and go to ``world.signals``; the maps and names are in docs/modbus.md.

Strictness (what a real module does, see docs/modbus.md): silent on other ids, a bad CRC
or a truncated frame; exception 01 for a function the model does not serve, 03 for a bad
quantity / byte count / FC05 value, 02 for an address outside the map; broadcast (id 0)
writes are applied to every module without a reply. A frame ends at t3.5 of silence,
timed here and reported to the decoder. Standalone: ``python -m emulators.modbus_io
--port PATH|URL [-o baud=19200]``. Two fault switches (option ``fault``,
:data:`FAULTS`, off by default) break the line on purpose for the conformance suite.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any

from core.clock import Timer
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
SYSTEM_BASE = 480                 # 40481..40485: firmware lo/hi, name, name, address


def char_time(baud: int) -> float:
    return 11 / baud             # the serial-line spec counts 11 bits per RTU character


def t35(baud: int) -> float:
    """Silence that ends a frame: 3.5 characters, fixed at 1.75 ms above 19200 baud."""
    return 0.00175 if baud > 19200 else 3.5 * char_time(baud)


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


class ModbusIoDevice(Device):
    defaults = {
        "modules": {1: {"model": "dio16"}, 2: {"model": "ai8"}},
        "baud": 9600,          # for t3.5 only (a pty has no baud)
        "silence": None,       # seconds that end a frame; default t3.5 at ``baud``
        "reply_delay": 0.0,    # seconds between the end of a request and the reply
        "fault": [],           # fault switches (FAULTS; docs/modbus.md), none by default
    }

    def __init__(self, options: dict[str, Any] | None = None, world: World | None = None,
                 seed: int = 0) -> None:
        super().__init__(options, world if world is not None else World.default(), seed)
        o = self.options
        self.faults = fault_switches(o["fault"], FAULTS, "modbus_io")
        self.modules = build_modules(o["modules"])
        self.silence = float(o["silence"]) if o["silence"] is not None else t35(int(o["baud"]))
        self.reply_delay = float(o["reply_delay"])
        self.decoder = mb.RtuDecoder("request")
        self.signals: dict[str, Any] = self.world.signals
        self.stats: dict[str, int] = {"requests": 0, "replies": 0, "exceptions": 0,
                                      "foreign": 0, "broadcasts": 0, "bad_frames": 0}
        self._gap_timer: Timer | None = None

    # --- bytes in ---
    def receive(self, data: bytes) -> None:
        self.decoder.feed(data)
        self._drain()
        if self.clock is not None and self.decoder.buffered:
            if self._gap_timer is not None:
                self._gap_timer.cancel()
            self._gap_timer = self.clock.call_later(self.silence, self._gap)

    def _gap(self) -> None:
        self._gap_timer = None
        self.decoder.gap()
        self._drain()

    def detach(self) -> None:
        if self._gap_timer is not None:
            self._gap_timer.cancel()
            self._gap_timer = None
        super().detach()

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
        self.stats["replies"] += 1
        if "bad_crc" in self.faults:
            data = data[:-2] + bytes(b ^ 0xFF for b in data[-2:])
        if self.reply_delay > 0 and self.clock is not None:
            self.clock.call_later(self.reply_delay, self._write, data)
        else:
            self._write(data)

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
