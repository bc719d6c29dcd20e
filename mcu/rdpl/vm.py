"""The RDPL virtual machine: the decision MCU's macro-instruction decoder (Annex A2).

An engine with a narrow interface and no I/O inside: the caller latches the digital and
analog inputs (:meth:`Machine.set_input`, :meth:`Machine.set_analog`), runs one cycle
with :meth:`Machine.scan` (opcode 0x00 samples the inputs, 0x0F writes the outputs) and
advances the 10 ms timebase with :meth:`Machine.tick`, from an injected clock: the machine
never reads the time. What the decoder would send on its serial links comes back as
values: :class:`ScanResult` carries the outputs, the MOVE goals and the EVENT records of
the cycle.

Two engines run the same semantics:

* ``engine="compiled"`` (default): :mod:`mcu.rdpl.vm_compile` turns the decoded program
  into one generated Python function per program, once, at load time.
* ``engine="interpreted"``: :class:`Interpreter`, a plain loop over the decoded
  instructions that follows the C functions one by one. It is the executable
  specification; the tests check that both engines agree on random programs.

Two behaviours (``compat``):

* ``"intended"`` (default) corrects the printed decoder's evident bugs,
* ``"thesis"`` keeps them, literally.

The differences (see docs/rdpl_vm.md, "Deviations"):

=============  =========================================  ===================================
where          thesis (``compat="thesis"``)               intended (default)
=============  =========================================  ===================================
FF hold        SET=RESET=0 leaves DEST as is, its edge    the held level is shifted in, so
(L7880)        bits persist                               an edge lasts one cycle
OPER / MUL     ``temp&0xff00 >> 8`` is ``temp & 0xff``:   ``temp >> 8``
(L8042, 8092)  DESTH gets the low byte
OPER SUB       ``if(temp>=0)`` after the negation also    DESTH = 0x80 for a negative
(L8054-8074)   runs: DESTH is always 0x00                 difference
S0-S15         ``dcdstatus()`` runs in ``next()``, after  decoded once per cycle, at 0x0F,
(L7474)        every instruction: an edge of S lasts one  so an edge of S lasts one cycle
               instruction
MOVE (L7414)   ``next()`` jumps back to offset 0: the     the scan goes on to the next
               rest of the cycle, 0x0F included, never    instruction
               runs
STC (L7646)    EDGE is read at ``xprg+5``, the next       EDGE is the instruction's own
               instruction's opcode (``& 3``)             byte 4 (:mod:`mcu.rdpl.isa`)
calendar       even months have 30 days, odd months 31    the Gregorian month lengths
(L7236-7276)   (wrong from August on)
=============  =========================================  ===================================

Timebase (``timer()``, L7067-7127): a tick is one 10 ms interrupt (TIM1_COMPA, L7047).
Each tick advances the real-time clock and decrements the 10 ms timers; a prescaler chain
(``CNT1``-``CNT3`` reloaded with ``KTMR1``-``KTMR3``, values not printed: 9, 9, 59 here)
decrements the 100 ms timers every 10th tick, the 1 s timers every 100th and the 1 min
timers every 6000th. The prescalers run free, so a timer of quantum Q triggered at an
arbitrary moment stays high between (K-1)·Q and K·Q (exactly K·Q when triggered just after
a quantum boundary, always exactly K ticks for the 10 ms timers).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

from mcu.rdpl import isa, vm_compile
from mcu.rdpl.isa import Decoded, ProgramError

if TYPE_CHECKING:
    from mcu.rdpl.vm_compile import CompiledScan

__all__ = [
    "COMPAT_MODES", "ENGINES", "EVENT_BUFFER_SIZE", "LAYOUT", "PRESCALER_RELOADS",
    "QUANTUM_TICKS", "TICK_SECONDS", "EventRecord", "Interpreter", "Layout", "Machine",
    "MachineState", "MoveCommand", "ProgramError", "RtcTime", "ScanResult", "TickSource",
    "advance_rtc", "initial_memory", "month_length",
]

COMPAT_MODES = ("intended", "thesis")
ENGINES = ("compiled", "interpreted")

TICK_SECONDS = 0.01
"""One timebase tick: the 10 ms output-compare interrupt (``OCR1 += 20000``, L7047-7060)."""

PRESCALER_RELOADS = (9, 9, 59)
"""``KTMR1``, ``KTMR2``, ``KTMR3`` (L7089-7109; not printed): 10 ticks per 100 ms event,
10 of those per second, 60 seconds per minute."""

QUANTUM_TICKS = (1, 10, 100, 6000)
"""Ticks per quantum of timers 0-7, 8-15, 16-23, 24-31 (table 4.3, L2370-2385)."""

EVENT_BUFFER_SIZE = 64
"""Records kept by the event buffer (``clear_event_buffer()``, L6764; its size is not
printed). The oldest record is dropped when it is full."""

class _Clock(Protocol):
    def now(self) -> float: ...


N_INPUTS, N_OUTPUTS, N_ANALOG, N_TIMERS, N_STATES = 16, 16, 8, 32, 16
_ZEROS_16 = [0] * N_STATES


@dataclass(frozen=True, slots=True)
class Layout:
    """Indices of the resource groups in ``rt[]`` that the decoder addresses directly."""

    i0: int
    ni0: int
    o0: int
    a0: int
    ytmr0: int
    status: int
    s0: int
    zero: int
    one: int
    qrun: int

    @classmethod
    def from_isa(cls) -> Layout:
        """Look the groups up in :data:`mcu.rdpl.isa.RESOURCES`, checking contiguity."""
        by_name = isa.RESOURCE_BY_NAME

        def group(prefix: str, count: int) -> int:
            first = by_name[f"{prefix}0"].index
            for n in range(count):
                if by_name[f"{prefix}{n}"].index != first + n:
                    raise RuntimeError(f"resource group {prefix} is not contiguous")
            return first

        return cls(i0=group("I", N_INPUTS), ni0=group("NI", N_INPUTS),
                   o0=group("O", N_OUTPUTS), a0=group("A", N_ANALOG),
                   ytmr0=group("YTMR", N_TIMERS), status=by_name["STATUS"].index,
                   s0=group("S", N_STATES), zero=by_name["0L"].index,
                   one=by_name["1L"].index, qrun=by_name["QRUN"].index)


LAYOUT = Layout.from_isa()


def initial_memory() -> list[int]:
    """``rt[]`` after reset (tables 4.1, 4.2): NI0-NI15 = 1 (complements of inputs at 0),
    S0 = 1 (STATUS = 0), ``1L`` = 0xFF (steady high: ``1L & 3`` is the HIGH level), QRUN
    running; everything else 0 (the analog inputs are "undefined": 0 here)."""
    mem = [0] * len(isa.RESOURCES)
    for n in range(N_INPUTS):
        mem[LAYOUT.ni0 + n] = 0xFF
    mem[LAYOUT.s0] = 0xFF
    mem[LAYOUT.one] = 0xFF
    mem[LAYOUT.qrun] = 0xFF
    return mem


# --- values handed back to the caller ---------------------------------------------------

@dataclass(frozen=True, slots=True)
class MoveCommand:
    """A MOVE goal for the kinematic control MCU: mm, mm, degrees (4.2.3.2, L2154-2165)."""

    x: int
    y: int
    heading: int


@dataclass(frozen=True, slots=True)
class RtcTime:
    """The decoder's real-time clock (``rtc()``, L7200-7311): two-digit year."""

    year: int = 0
    month: int = 1
    day: int = 1
    hour: int = 0
    minute: int = 0
    second: int = 0
    hundredths: int = 0

    def __post_init__(self) -> None:
        for name, low, high in (("year", 0, 99), ("month", 1, 12), ("day", 1, 31),
                                ("hour", 0, 23), ("minute", 0, 59), ("second", 0, 59),
                                ("hundredths", 0, 99)):
            value = getattr(self, name)
            if not low <= value <= high:
                raise ValueError(f"RTC {name} {value} out of range {low}..{high}")


@dataclass(frozen=True, slots=True)
class EventRecord:
    """One EVENT firing: its CODE (0-15), the real-time clock and the machine's tick count
    (``fevent()`` is not printed; the decoder keeps an event buffer and a real-time clock,
    L6764-6766)."""

    code: int
    time: RtcTime
    tick: int


@dataclass(frozen=True, slots=True)
class ScanResult:
    """What one cycle produced: the output latch O0-O15 (bit n = On), the MOVE goals and
    EVENT records in program order, and whether the cycle ran through to 0x0F (False when
    QRUN is 0, or in thesis mode when a MOVE sent the decoder back to offset 0)."""

    outputs: int
    moves: tuple[MoveCommand, ...]
    events: tuple[EventRecord, ...]
    complete: bool = True


@dataclass(frozen=True, slots=True)
class MachineState:
    """A full snapshot of the machine (for comparisons and debugging)."""

    memory: bytes
    timers: tuple[int, ...]
    oscillators: tuple[int, ...]
    outputs: int
    inputs: int
    analog: tuple[int, ...]
    prescalers: tuple[int, ...]
    ticks: int
    rtc: RtcTime
    events: tuple[EventRecord, ...]


# --- real-time clock --------------------------------------------------------------------

_MONTH_DAYS = (31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31)


def month_length(month: int, year: int, compat: str = "intended") -> int:
    """Days in ``month`` of two-digit ``year``.

    Thesis (L7236-7276): February has 29 days when ``year % 4 == 0``, else 28; any other
    even month 30, odd months 31 (so August has 30 days and September 31). Intended: the
    Gregorian lengths, with the same leap rule (two-digit years: 2000 is a leap year).
    """
    if month == 2:
        return 29 if year % 4 == 0 else 28
    if compat == "thesis":
        return 30 if month % 2 == 0 else 31
    return _MONTH_DAYS[month - 1]


def advance_rtc(t: RtcTime, ticks: int, compat: str = "intended") -> RtcTime:
    """``t`` after ``ticks`` calls of ``rtc()`` (one per 10 ms, L7200-7311)."""
    carry, hundredths = divmod(t.hundredths + ticks, 100)
    if not carry:
        return RtcTime(t.year, t.month, t.day, t.hour, t.minute, t.second, hundredths)
    carry, second = divmod(t.second + carry, 60)
    carry, minute = divmod(t.minute + carry, 60)
    days, hour = divmod(t.hour + carry, 24)
    year, month, day = t.year, t.month, t.day
    for _ in range(days):
        day += 1
        if day > month_length(month, year, compat):
            day = 1
            month += 1
            if month == 13:
                month = 1
                year = (year + 1) % 100
    return RtcTime(year, month, day, hour, minute, second, hundredths)


def _prescale(events: int, count: int, reload: int) -> tuple[int, int]:
    """``events`` calls of ``if(CNT!=0) CNT--; else {CNT=KTMR; <next level>}`` (L7083-7111)
    on a counter at ``count``: returns (calls of the next level, new count)."""
    if events <= count:
        return 0, count - events
    rest = events - count - 1
    period = reload + 1
    return 1 + rest // period, reload - rest % period


class TickSource:
    """Whole 10 ms ticks elapsed on an injected clock (anything with ``now()``, e.g.
    :class:`core.clock.MonotonicClock`): ``machine.tick(source.poll())`` before each
    scan keeps the timebase on the clock's time without drift (the remainder carries)."""

    def __init__(self, clock: _Clock, tick_seconds: float = TICK_SECONDS) -> None:
        self._clock = clock
        self._period = tick_seconds
        self._start = clock.now()
        self._done = 0

    def poll(self) -> int:
        """Ticks due since the previous call (0 if less than one period has passed)."""
        elapsed = (self._clock.now() - self._start) / self._period
        due = int(elapsed + 1e-9) - self._done      # 1e-9: 0.03 / 0.01 is 2.999...
        if due <= 0:
            return 0
        self._done += due
        return due


# --- the machine ------------------------------------------------------------------------

class Machine:
    """One decision MCU running an RDPL binary (Annex A2, main loop L6752-7045).

    ``program`` is the EEPROM image; loading validates it with
    :func:`mcu.rdpl.isa.decode_program`, which raises :class:`ProgramError` (``offset``,
    ``reason``) for a malformed image: it is never executed. ``compat`` is
    ``"intended"`` or ``"thesis"`` (module docstring), ``engine`` ``"compiled"`` or
    ``"interpreted"``.
    """

    def __init__(self, program: bytes, *, compat: str = "intended",
                 engine: str = "compiled") -> None:
        if compat not in COMPAT_MODES:
            raise ValueError(f"compat must be one of {COMPAT_MODES}, not {compat!r}")
        if engine not in ENGINES:
            raise ValueError(f"engine must be one of {ENGINES}, not {engine!r}")
        self.program: bytes = bytes(program)
        self.instructions: tuple[Decoded, ...] = isa.decode_program(self.program)
        self.compat = compat
        self.engine = engine
        self._mem: list[int] = initial_memory()
        self._ttab: list[int] = [0] * N_TIMERS      # TTAB[]: remaining quanta
        self._osc: list[int] = [0] * N_TIMERS       # OSCVAL[]: 0x00 / 0xFF
        self._analog: list[int] = [0] * N_ANALOG
        self._events: deque[EventRecord] = deque(maxlen=EVENT_BUFFER_SIZE)
        self._scan_moves: list[MoveCommand] = []
        self._scan_events: list[EventRecord] = []
        self.reset()
        self._run: Callable[[], bool]
        self.compiled: CompiledScan | None = None
        """The generated scan function and its source (compiled engine only)."""
        if engine == "compiled":
            self.compiled = vm_compile.compile_scan(self.instructions, self.program, compat,
                                                    LAYOUT)
            fn = self.compiled.function
            args = (self._mem, self._ttab, self._osc, self._read_inputs,
                    self._write_outputs, self._decode_status, self._move, self._event)
            self._run = lambda: fn(*args)
        else:
            self._run = Interpreter(self).run

    # -- state -------------------------------------------------------------------------

    def reset(self, rtc: RtcTime | None = None) -> None:
        """Power-on state: ``init()``/``initr()``/``clear_event_buffer()``/``init_rtc()``
        (L6756-6766, not printed): memory as :func:`initial_memory`, timers stopped,
        prescalers at their reload values, inputs and outputs 0, RTC at ``rtc`` (default
        00-01-01 00:00:00.00)."""
        self._mem[:] = initial_memory()
        self._ttab[:] = [0] * N_TIMERS
        self._osc[:] = [0] * N_TIMERS
        self._analog[:] = [0] * N_ANALOG
        self._inputs = 0
        self._outputs = 0
        self._prescalers = list(PRESCALER_RELOADS)
        self._ticks = 0
        self._rtc = rtc or RtcTime()
        self._events.clear()

    def set_input(self, n: int, level: bool) -> None:
        """Latch digital input ``n`` (0-15); opcode 0x00 samples it into In / NIn."""
        if not 0 <= n < N_INPUTS:
            raise ValueError(f"digital input {n} out of range 0..{N_INPUTS - 1}")
        if level:
            self._inputs |= 1 << n
        else:
            self._inputs &= ~(1 << n)

    def set_inputs(self, mask: int) -> None:
        """Latch all 16 digital inputs at once (bit n = In)."""
        if not 0 <= mask <= 0xFFFF:
            raise ValueError(f"input mask {mask:#x} out of range 0..0xFFFF")
        self._inputs = mask

    def set_analog(self, n: int, value: int) -> None:
        """Latch analog input ``n`` (0-7) at ``value`` (0-255); opcode 0x00 copies it to An."""
        if not 0 <= n < N_ANALOG:
            raise ValueError(f"analog input {n} out of range 0..{N_ANALOG - 1}")
        if not 0 <= value <= 255:
            raise ValueError(f"analog value {value} out of range 0..255")
        self._analog[n] = value

    @property
    def inputs(self) -> int:
        """The latched digital inputs (bit n = In), as the next 0x00 will sample them."""
        return self._inputs

    @property
    def outputs(self) -> int:
        """The output latch O0-O15 as the last 0x0F wrote it (bit n = On)."""
        return self._outputs

    @property
    def running(self) -> bool:
        """QRUN (L6788): when False, :meth:`scan` executes nothing; timers still tick."""
        return self._mem[LAYOUT.qrun] != 0

    @running.setter
    def running(self, value: bool) -> None:
        self._mem[LAYOUT.qrun] = 0xFF if value else 0x00

    @property
    def memory(self) -> bytes:
        """A copy of ``rt[]``: byte ``i`` is the resource of index ``i``."""
        return bytes(self._mem)

    def value(self, name: str) -> int:
        """The byte of resource ``name`` (an integer, or a boolean's history byte)."""
        return self._mem[self._index(name)]

    def level(self, name: str) -> bool:
        """The current level of a boolean resource: bit 0 of its history byte."""
        return bool(self._mem[self._index(name)] & 1)

    def edge(self, name: str) -> int:
        """``value & 3`` (Fig 4.3): 0 steady low, 1 rising, 2 falling, 3 steady high."""
        return self._mem[self._index(name)] & 3

    def history(self, name: str) -> str:
        """The history byte as 8 binary digits, oldest first, the latest update last."""
        return f"{self._mem[self._index(name)]:08b}"

    def timer(self, n: int) -> int:
        """``TTAB[n]``: quanta left on timer ``n``."""
        return self._ttab[n]

    @property
    def ticks(self) -> int:
        """10 ms ticks since reset."""
        return self._ticks

    @property
    def rtc(self) -> RtcTime:
        """The real-time clock."""
        return self._rtc

    def set_rtc(self, t: RtcTime) -> None:
        """Set the real-time clock (``init_rtc()``, L6766)."""
        self._rtc = t

    @property
    def events(self) -> tuple[EventRecord, ...]:
        """The event buffer, oldest first (at most :data:`EVENT_BUFFER_SIZE`)."""
        return tuple(self._events)

    def clear_events(self) -> None:
        """Empty the event buffer (``clear_event_buffer()``, L6764)."""
        self._events.clear()

    def snapshot(self) -> MachineState:
        """Everything that determines the machine's future behaviour."""
        return MachineState(bytes(self._mem), tuple(self._ttab), tuple(self._osc),
                            self._outputs, self._inputs, tuple(self._analog),
                            tuple(self._prescalers), self._ticks, self._rtc,
                            tuple(self._events))

    @staticmethod
    def _index(name: str) -> int:
        try:
            return isa.RESOURCE_BY_NAME[name.upper()].index
        except KeyError:
            raise KeyError(f"no resource named {name!r}") from None

    # -- running -----------------------------------------------------------------------

    def scan(self) -> ScanResult:
        """Run one cycle, offset 0 (0x00: sample the inputs) to 0x0F (write the outputs).

        The decoder checks QRUN before every fetch (L6788); only the machine's owner
        changes it, between scans, so one check per scan is the same.
        """
        moves: list[MoveCommand] = []
        events: list[EventRecord] = []
        self._scan_moves = moves
        self._scan_events = events
        complete = self._run() if self._mem[LAYOUT.qrun] != 0 else False
        return ScanResult(self._outputs, tuple(moves), tuple(events), complete)

    def tick(self, n: int = 1) -> None:
        """Advance the timebase by ``n`` 10 ms ticks (``timer()``, L7067-7127): the RTC,
        the 10 ms timers every tick, the 100 ms / 1 s / 1 min timers through the prescaler
        chain. ``tick(n)`` is exactly ``n`` calls of ``tick(1)``."""
        if n < 0:
            raise ValueError(f"cannot tick {n} times")
        if n == 0:
            return
        self._ticks += n
        self._rtc = advance_rtc(self._rtc, n, self.compat)
        ttab = self._ttab
        pre = self._prescalers
        calls = n
        for level in range(4):
            if calls:
                base = 8 * level
                for i in range(base, base + 8):
                    left = ttab[i]
                    if left:
                        ttab[i] = left - calls if left > calls else 0
            if level < 3:
                calls, pre[level] = _prescale(calls, pre[level], PRESCALER_RELOADS[level])

    # -- the primitives the engines call ------------------------------------------------

    def _read_inputs(self) -> None:
        """Opcode 0x00: ``read_analog_input(); read_di();`` (L6800-6807, not printed):
        shift each latched input into In and its complement into NIn, copy A0-A7."""
        mem, mask = self._mem, self._inputs
        i0, ni0 = LAYOUT.i0, LAYOUT.ni0
        for n in range(N_INPUTS):
            bit = mask >> n & 1
            mem[i0 + n] = (mem[i0 + n] << 1 | bit) & 0xFF
            mem[ni0 + n] = (mem[ni0 + n] << 1 | bit ^ 1) & 0xFF
        mem[LAYOUT.a0:LAYOUT.a0 + N_ANALOG] = self._analog

    def _write_outputs(self) -> None:
        """Opcode 0x0F: ``write_do()`` (not printed): bit 0 of On drives output n."""
        mem, o0 = self._mem, LAYOUT.o0
        mask = 0
        for n in range(N_OUTPUTS):
            mask |= (mem[o0 + n] & 1) << n
        self._outputs = mask

    def _decode_status(self, times: int = 1) -> None:
        """``dcdstatus()`` (L8408-8440) ``times`` times in a row with STATUS unchanged:
        shift ``i == STATUS & 0x0F`` into each Si."""
        mem, s0 = self._mem, LAYOUT.s0
        state = mem[LAYOUT.status] & 0x0F
        if times >= 8:            # every bit shifted out: one-hot 0xFF / 0x00
            mem[s0:s0 + N_STATES] = _ZEROS_16
        else:
            mem[s0:s0 + N_STATES] = [v << times & 0xFF for v in mem[s0:s0 + N_STATES]]
        mem[s0 + state] |= (1 << times) - 1 & 0xFF

    def _move(self, x: int, y: int, heading: int) -> None:
        self._scan_moves.append(MoveCommand(x, y, heading))

    def _event(self, code: int) -> None:
        record = EventRecord(code, self._rtc, self._ticks)
        self._scan_events.append(record)
        self._events.append(record)


# --- the executable specification -------------------------------------------------------

class Interpreter:
    """A plain interpreter over the decoded program, one method per decoder function.

    Each method reads its operands as the ``getop*()`` functions do (resource slots
    through ``rt[]``, immediates raw) and then does what the ``f*()`` function does, in
    the C order; ``run`` is the ``fetch()``/``switch``/``next()`` loop of one cycle.
    """

    def __init__(self, machine: Machine) -> None:
        self.m = machine
        self.rt = machine._mem
        self.thesis = machine.compat == "thesis"
        self.program = machine.program
        self._ops: dict[str, Callable[[Decoded], None]] = {
            "AND": self.fand, "NAND": self.fnand, "OR": self.forl, "NOR": self.fnor,
            "XOR": self.fxor, "FF": self.fff, "TIMER": self.ftimer,
            "COUNTER": self.fcounter, "DCOMP": self.fdcomp, "ACOMP": self.facomp,
            "MOVE": self.fmove, "STC": self.fstc, "STIC": self.fstic, "OPER": self.foper,
            "MUL": self.fmul, "EVENT": self.fevent,
        }

    def run(self) -> bool:
        """One cycle; True if it reached 0x0F."""
        for ins in self.m.instructions:
            opcode = ins.spec.opcode
            if opcode == isa.OP_READ_INPUTS:
                self.m._read_inputs()
            elif opcode == isa.OP_END:
                self.m._write_outputs()
                self.m._decode_status()    # next() after 0x0F; the intended once-per-cycle
                return True
            else:
                self._ops[ins.spec.mnemonic](ins)
                if opcode == 0x0E and self.thesis:
                    self.m._decode_status()
                    return False           # next(): case 0x0e ... xprg=0 (L7414)
            if self.thesis:
                self.m._decode_status()    # next() ends with dcdstatus() (L7474)
        raise AssertionError("decode_program guarantees a final 0x0F")

    def _shift(self, index: int, bit: int) -> None:
        """``result=rt[dest]; result=(result<<1)|bit; rt[dest]=result`` (unsigned char)."""
        self.rt[index] = (self.rt[index] << 1 | bit) & 0xFF

    def _getopl(self, ins: Decoded) -> tuple[int, int, int, int, int]:
        """L7480-7494: DEST raw, OP1-OP4 through ``rt[]``."""
        dest, a, b, c, d = ins.operands
        rt = self.rt
        return dest, rt[a], rt[b], rt[c], rt[d]

    def fand(self, ins: Decoded) -> None:
        """L7729-7749."""
        dest, op1, op2, op3, op4 = self._getopl(ins)
        self._shift(dest, 1 if (op1 & op2 & op3 & op4) & 1 else 0)

    def fnand(self, ins: Decoded) -> None:
        """L7751-7770."""
        dest, op1, op2, op3, op4 = self._getopl(ins)
        self._shift(dest, 0 if (op1 & op2 & op3 & op4) & 1 else 1)

    def forl(self, ins: Decoded) -> None:
        """L7772-7794."""
        dest, op1, op2, op3, op4 = self._getopl(ins)
        self._shift(dest, 1 if (op1 | op2 | op3 | op4) & 1 else 0)

    def fnor(self, ins: Decoded) -> None:
        """L7796-7818."""
        dest, op1, op2, op3, op4 = self._getopl(ins)
        self._shift(dest, 0 if (op1 | op2 | op3 | op4) & 1 else 1)

    def fxor(self, ins: Decoded) -> None:
        """L7820-7840."""
        dest, op1, op2, op3, op4 = self._getopl(ins)
        self._shift(dest, 1 if (op1 ^ op2 ^ op3 ^ op4) & 1 else 0)

    def fff(self, ins: Decoded) -> None:
        """getopf (L7606-7632), fff (L7860-7910): SET=RESET=0 holds."""
        dest, s, r, priority = ins.operands
        op1, op2, op3 = self.rt[s] & 1, self.rt[r] & 1, priority & 1
        temp = op1 << 1 | op2
        if temp == 0:
            if not self.thesis:   # intended: hold the level, shift it in (edges last 1 cycle)
                self._shift(dest, self.rt[dest] & 1)
        elif temp == 1:
            self._shift(dest, 0)
        elif temp == 2:
            self._shift(dest, 1)
        else:
            self._shift(dest, op3)

    def facomp(self, ins: Decoded) -> None:
        """getopa (L7578-7590), facomp (L7913-7935)."""
        dest, a, b = ins.operands
        self._shift(dest, 1 if self.rt[a] >= self.rt[b] else 0)

    def fdcomp(self, ins: Decoded) -> None:
        """getopd (L7554-7566), fdcomp (L7955-7975)."""
        dest, a, b, mask = ins.operands
        self._shift(dest, 1 if (self.rt[a] & mask) == (self.rt[b] & mask) else 0)

    def _stc_edge(self, ins: Decoded) -> int:
        if self.thesis:   # getops: op3=(prgbuf[xprg+5])&0x03, one past the 5-byte STC
            return self.program[ins.offset + 5] & 0x03
        return ins.operands[3] & 0x03

    def fstc(self, ins: Decoded) -> None:
        """getops (L7636-7650), fstc (L7989-8003)."""
        dest, src, cond, _ = ins.operands
        op1, op2, op3 = self.rt[src], self.rt[cond], self._stc_edge(ins)
        if (op2 & 0x03) == op3:
            self.rt[dest] = op1

    def fstic(self, ins: Decoded) -> None:
        """getopsi (L7653-7665), fstic (L8007-8021)."""
        dest, k, cond, edge = ins.operands
        if (self.rt[cond] & 0x03) == edge & 0x03:
            self.rt[dest] = k

    def foper(self, ins: Decoded) -> None:
        """getopar1 (L7675-7691), foper (L8028-8082)."""
        desth, destl, a, b, sel = ins.operands
        op1, op2, op3 = self.rt[a], self.rt[b], self.rt[sel]
        if (op3 & 0x01) == 0:                      # addition
            temp = op1 + op2
            self.rt[desth] = temp & 0xFF if self.thesis else temp >> 8
            self.rt[destl] = temp & 0xFF
        else:                                      # subtraction
            temp = op1 - op2
            if temp < 0:
                temp = -temp
                self.rt[desth] = 0x80
                self.rt[destl] = temp & 0xFF
                if not self.thesis:
                    return
            if temp >= 0:                          # thesis: also after the negation
                self.rt[desth] = 0x00
                self.rt[destl] = temp & 0xFF

    def fmul(self, ins: Decoded) -> None:
        """getopar2 (L7695-7707), fmul (L8084-8096)."""
        desth, destl, a, b = ins.operands
        temp = self.rt[a] * self.rt[b]
        self.rt[desth] = temp & 0xFF if self.thesis else temp >> 8
        self.rt[destl] = temp & 0xFF

    def fcounter(self, ins: Decoded) -> None:
        """getopc (L7510-7520), fcounter (L8106-8195)."""
        dest, direction, clock, edge = ins.operands
        op1, op2, op3 = self.rt[direction], self.rt[clock], edge
        a = op2 & 0x03
        if a in (0, 3):
            return
        b = op3 & 0x03
        if b in (0, 3):
            return
        if a != b:
            return
        result = self.rt[dest]
        if (op1 & 0x01) == 0x01:
            if result == 0xFF:
                return
            self.rt[dest] = result + 1
        else:
            if result == 0x00:
                return
            self.rt[dest] = result - 1

    def ftimer(self, ins: Decoded) -> None:
        """getopt (L7536-7550), ftimer (L8198-8405)."""
        tmr, kind, clock, edge, k = ins.operands
        dest, op1 = tmr & 0x1F, kind & 0x01
        op2, op3, op4 = self.rt[clock] & 0x03, edge & 0x03, k
        ttab, oscval = self.m._ttab, self.m._osc
        if op1 == 0:                               # monostable, all four EDGE cases
            if op2 == op3:
                ttab[dest] = op4
                result = 1
            else:
                result = 1 if ttab[dest] != 0 else 0
        elif (op2 == 0 and op3 == 0) or (op2 == 3 and op3 == 3):
            if ttab[dest] != 0:
                result = oscval[dest]
            else:
                ttab[dest] = op4
                oscval[dest] = ~oscval[dest] & 0xFF
                result = oscval[dest]
        else:
            result = 0
        self._shift(LAYOUT.ytmr0 + dest, 0 if result == 0 else 1)

    def fmove(self, ins: Decoded) -> None:
        """MOVE TRIGGER,X,Y,HEADING,EDGE (4.2.3.2; ``getopm``/``fmove`` not printed):
        send the goal when ``TRIGGER & 3 == EDGE``."""
        trigger, x, y, heading, edge = ins.operands
        if (self.rt[trigger] & 0x03) == edge:
            self.m._move(x, y, heading)

    def fevent(self, ins: Decoded) -> None:
        """getope (L7715-7725; ``fevent`` not printed): record CODE when
        ``INPUT & 3 == EDGE``."""
        code, inp, edge = ins.operands
        if (self.rt[inp] & 0x03) == edge & 0x03:
            self.m._event(code & 0x0F)

