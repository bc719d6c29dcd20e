"""The decision MCU as a program: an RDPL binary on the VM, I/O modules on MODBUS, MOVE
goals on the radio (docs/decision.md).

    python -m mcu.decision --program prog.bin --modbus PORT|URL --radio PORT|URL
        [--rid 1] [--map io-map.yaml] [--baud 9600] [--radio-baud 9600] [--cycle 0.05]
        [--timeout 0.2] [--report 10] [-v]

Each cycle polls the modules as a MODBUS RTU master, latches the mapped points into
I0-I15 / A0-A7 (:mod:`mcu.io_map`), ticks the VM's 10 ms timebase from the clock, runs one
scan, writes O0-O15 to the mapped coils and sends every MOVE as a framed
:class:`~wires.radio.DefineTarget` on the radio. A robot that restarted and asks for its
goal (:class:`~wires.radio.GoalRequest`, docs/radio.md, Goal recovery) gets the last
DefineTarget sent to it again.

Pure parts: :class:`DecisionCore` (VM + map: module values in, coils and moves out),
:class:`GoalKeeper` (radio bytes in, the goals to send again out), and the cycle as a
sans-I/O script (:func:`cycle_script`, with :class:`ModbusIo`'s ``reading``/``writing``:
polling, fault handling with back-off) that yields each MODBUS :class:`Transaction` and
is sent its :class:`Answer` or :class:`Failure`. Two drivers execute that one script:

* standalone (:func:`main`, :func:`run`): pymodbus's blocking serial client
  (:class:`PymodbusMaster`) on a real port, a blocking loop on the monotonic clock;
  ``SIGTERM`` or Ctrl-C ends it;
* hosted by the bench (:func:`hosted`, :mod:`core.hosting`): the same argv, parser and
  core; an :class:`RtuMaster` (:mod:`wires.modbus_rtu`, t3.5 between transactions, the
  reply timeout on the bench's clock) on the bench's port, the cycles as timers
  (:class:`HostedDecision`).

A summary line (cycle time, polls, faults, moves) is logged every ``--report`` seconds
and at the end. A port that goes away (EIO, end of file) ends the program with one line
(standalone: status 1, for the supervisor's on-failure restart; docs/decision.md, Faults).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import math
import sys
from collections.abc import Callable, Generator, Iterable
from dataclasses import dataclass, field
from typing import Any, Protocol, TypeAlias, TypeVar

import serial
from pymodbus.exceptions import ModbusException

from core.clock import MonotonicClock, Timer
from core.files import find_data
from core.hosting import Host, HostClock, HostError, HostPort, parse_hosted
from core.line import LineSettings
from core.ports import open_port
from core.stop import StopFlag
from core.version import add_version
from mcu.io_map import IoMap, MapError, Point, load_map
from mcu.rdpl.compiler import CompileError, compile_program
from mcu.rdpl.vm import Machine, MoveCommand, ProgramError, TickSource
from wires import modbus_rtu as mb
from wires import radio
from wires.base import FrameError
from wires.dle import DleDecoder

try:
    from termios import error as TermiosError
except ImportError:  # not a POSIX host: pyserial raises no termios errors there
    TermiosError = OSError  # type: ignore[misc,assignment]

log = logging.getLogger("decision")

CYCLE_BUDGET = 0.200  # s: the thesis's cycle-time budget
BACKOFF_MAX = 2.0  # s: longest wait between two polls of a faulty module
READ_CHUNK = 4096  # radio bytes taken per cycle at most
#: What a serial port raises when its device or pty is gone: pyserial's SerialException
#: (an OSError) on read and write, and termios.error from its tcflush/tcsetattr calls.
PORT_ERRORS: tuple[type[BaseException], ...] = (OSError, serial.SerialException, TermiosError)
_IDLE, _AIM = radio.ROBOT_STATES.index("idle"), radio.ROBOT_STATES.index("aim")


class PortGone(Exception):
    """A port that cannot be used any more (its device or pty vanished, docs/decision.md,
    Faults): the program ends with status 1."""


class Clock(Protocol):
    def now(self) -> float: ...

    def sleep(self, delay: float) -> None: ...


# --- the core: VM + map, no I/O --------------------------------------------------------------

class DecisionCore:
    """An RDPL machine behind an I/O map.

    :meth:`step` takes the module values (``{Point: value}``: 0/1 for bits, 0-65535 for
    registers; a missing point keeps the value it had), advances the VM's timebase on the
    clock, runs one scan and returns the coil values (``{Point: bool}``) and the cycle's
    MOVE goals.
    """

    def __init__(self, program: bytes, io_map: IoMap, clock: Clock, **machine: Any) -> None:
        self.machine = Machine(program, **machine)
        self.program = bytes(program)
        self.map = io_map
        self.ticks = TickSource(clock)
        self.values: dict[Point, int] = {}

    def step(self, inputs: dict[Point, int]) -> tuple[dict[Point, bool], tuple[MoveCommand, ...]]:
        self.values.update(inputs)
        self.machine.tick(self.ticks.poll())
        m = self.machine
        for n, point in self.map.inputs.items():
            m.set_input(n, bool(self.values.get(point, 0)))
        for n, point in self.map.analog.items():
            m.set_analog(n, int(self.values.get(point, 0)))
        result = m.scan()
        coils = {point: bool(result.outputs >> n & 1) for n, point in self.map.outputs.items()}
        return coils, result.moves


def targets(moves: Iterable[MoveCommand], rid: int) -> list[radio.DefineTarget]:
    """A cycle's MOVE goals (RDPL MOVE, thesis 4.2.3.2) as the robot's DefineTargets."""
    return [radio.DefineTarget(rid, mv.x, mv.y, mv.heading) for mv in moves]


def target_frames(moves: Iterable[MoveCommand], rid: int) -> bytes:
    """The radio bytes for a cycle's MOVE goals: one DefineTarget frame each."""
    return b"".join(radio.frame(t) for t in targets(moves, rid))


class GoalKeeper:
    """Goal recovery, the sender's side (docs/radio.md, Goal recovery): the last
    DefineTarget sent to each robot id, and the answer to that robot's GoalRequest.

    :meth:`sent` records each goal this MCU sends; :meth:`hear` takes every byte heard on
    the radio; :meth:`answers` gives the goals to send again, one per robot that asked
    since the last call. A goal is forgotten once it is no longer the robot's: the robot
    reports idle (StateReport 0: arrived, stopped or restarted by the ground) after it
    took the goal (StateReport 1, so a report of the previous goal's end still on the air
    when a new goal goes out does not drop it), or another member sends that robot a Stop
    or a different DefineTarget (a goal that sender answers for). Pure: no port, no clock.
    """

    def __init__(self) -> None:
        self.decoder = DleDecoder()
        self.goals: dict[int, radio.DefineTarget] = {}
        self.requests = 0      # GoalRequests heard
        self.resent = 0        # goals sent again
        self._taken: set[int] = set()   # robots that reported aiming at their goal
        self._asked: set[int] = set()   # robots asking, not answered yet

    def sent(self, target: radio.DefineTarget) -> None:
        """This MCU sent ``target``: the robot's goal now (and the answer to its asking)."""
        self.goals[target.rid] = target
        self._taken.discard(target.rid)
        self._asked.discard(target.rid)

    def hear(self, data: bytes) -> None:
        """Bytes heard on the radio: the other members' frames (malformed ones skipped)."""
        self.decoder.feed(data)
        for frame in self.decoder.frames():
            try:
                self._heard(radio.decode_message(frame.payload))
            except FrameError:
                continue

    def _heard(self, msg: radio.Message) -> None:
        rid = getattr(msg, "rid", None)
        if isinstance(msg, radio.GoalRequest):
            self.requests += 1
            self._asked.add(msg.rid)
        elif rid is None or rid not in self.goals:
            return
        elif isinstance(msg, radio.StateReport):
            if msg.state == _AIM:
                self._taken.add(rid)
            elif msg.state == _IDLE and rid in self._taken:
                self._forget(rid)
        elif isinstance(msg, radio.Stop) or (isinstance(msg, radio.DefineTarget)
                                             and msg != self.goals[rid]):
            self._forget(rid)

    def _forget(self, rid: int) -> None:
        del self.goals[rid]
        self._taken.discard(rid)

    def answers(self) -> list[radio.DefineTarget]:
        """The goals to send again: one for each robot that asked and has one here (a
        robot this MCU holds no goal for gets no answer: whoever sent its goal does)."""
        due = [self.goals[rid] for rid in sorted(self._asked) if rid in self.goals]
        for rid in sorted(self._asked - self.goals.keys()):
            log.debug("goal request: rid %d: no goal of ours to send again", rid)
        self._asked.clear()
        self.resent += len(due)
        return due


# --- MODBUS polling with fault handling: scripts of transactions, no I/O -------------------------

def runs(points: Iterable[Point]) -> list[tuple[int, str, int, int]]:
    """Contiguous requests covering ``points``: (module, table, first address, count)."""
    out: list[tuple[int, str, int, int]] = []
    for p in sorted(set(points)):
        if out and out[-1][:2] == (p.module, p.table) and out[-1][2] + out[-1][3] == p.address:
            module, table, first, count = out[-1]
            out[-1] = (module, table, first, count + 1)
        else:
            out.append((p.module, p.table, p.address, 1))
    return out


#: The read function of each map table (MODBUS Application Protocol V1.1b3, §6.1-6.4).
READ_FUNCTIONS = {"coil": mb.READ_COILS, "di": mb.READ_DISCRETE_INPUTS,
                  "hr": mb.READ_HOLDING, "ir": mb.READ_INPUT}
_BIT_FUNCTIONS = (mb.READ_COILS, mb.READ_DISCRETE_INPUTS)


@dataclass(frozen=True, slots=True)
class Transaction:
    """One MODBUS request of a cycle, for a driver to execute: read ``count`` items with
    ``function`` (FC 01/02/03/04) from ``address`` of server ``module``, or write ``values``
    to its coils from ``address`` (FC 0F; ``count`` is their number)."""

    module: int
    function: int
    address: int
    count: int
    values: tuple[bool, ...] = ()

    @classmethod
    def read(cls, module: int, table: str, address: int, count: int) -> Transaction:
        return cls(module, READ_FUNCTIONS[table], address, count)

    @classmethod
    def write_coils(cls, module: int, address: int, values: Iterable[bool]) -> Transaction:
        values = tuple(bool(v) for v in values)
        return cls(module, mb.WRITE_COILS, address, len(values), values)

    @property
    def bits(self) -> bool:
        """A read of bits (FC 01/02), whose reply data are 0/1."""
        return self.function in _BIT_FUNCTIONS

    def request(self) -> mb.Request:
        """The request PDU as :mod:`wires.modbus_rtu` encodes it."""
        if self.function == mb.WRITE_COILS:
            return mb.WriteCoils(self.address, self.values)
        return mb.ReadRequest(self.function, self.address, self.count)

    def adu(self) -> bytes:
        """The RTU frame on the wire: address, PDU, CRC (serial line V1.02, §2.5.1)."""
        return mb.encode_frame(self.module, mb.encode_request(self.request()))

    def __str__(self) -> str:
        return mb.annotate(mb.Frame(self.module, mb.encode_request(self.request())))


@dataclass(frozen=True, slots=True)
class Answer:
    """A transaction's good reply: the bits (0/1, possibly padded to whole bytes) or the
    registers read, nothing for a write."""

    data: tuple[int, ...] = ()


@dataclass(frozen=True, slots=True)
class Failure:
    """A transaction that got no good reply (a timeout, an exception response, a line
    error); ``reason`` goes in the comm-fault line."""

    reason: str


Outcome: TypeAlias = Answer | Failure
T = TypeVar("T")
#: A sans-I/O script: yields each :class:`Transaction`, is sent its :class:`Outcome`, and
#: returns its result. Both drivers execute the same scripts (docs/decision.md).
Script: TypeAlias = Generator[Transaction, Outcome, T]


def run_script(script: Script[T], execute: Callable[[Transaction], Outcome]) -> T:
    """Drive ``script`` to its end, each transaction executed by the blocking ``execute``
    (the standalone driver); what ``execute`` raises (:class:`PortGone`) ends the script."""
    with contextlib.closing(script):
        outcome: Outcome | None = None
        try:
            while True:
                transaction = script.send(outcome)  # type: ignore[arg-type]
                outcome = execute(transaction)
        except StopIteration as done:
            return done.value


@dataclass
class ModuleState:
    """One module's link: fault flag, back-off, counters."""

    faulted: bool = False
    since: float = 0.0
    retry_at: float = 0.0
    backoff: float = 0.0
    episodes: int = 0


@dataclass
class IoStats:
    polls: int = 0          # requests that got a good answer
    failures: int = 0       # requests that did not
    faults: int = 0         # fault episodes (a module going silent or refusing)


class ModbusIo:
    """The MODBUS master's logic: reads the mapped points, writes the coils.

    :meth:`reading` and :meth:`writing` are scripts (:data:`Script`): they yield the
    cycle's transactions and take their outcomes, so one logic serves both drivers. A
    module whose request fails is *faulted*: the fault is logged once, its points keep
    their last values, it is skipped until its retry time (back-off doubling from one
    cycle to :data:`BACKOFF_MAX`) and its recovery is logged. Coils are written when they
    change, and again after a module recovers.

    ``client`` (standalone) is anything with pymodbus's sync calls, executed by a
    :class:`PymodbusMaster`: :meth:`read` and :meth:`write` run the scripts on it. Hosted,
    ``client`` is None and an :class:`RtuMaster` executes the scripts on the bench's clock.
    """

    def __init__(self, client: Any, io_map: IoMap, clock: Clock | HostClock, cycle: float,
                 name: str = "modbus") -> None:
        self.client = client
        self.master = PymodbusMaster(client, name) if client is not None else None
        self.name = name
        self.map = io_map
        self.clock = clock
        self.cycle = cycle
        self.reads = runs(io_map.read_points())
        self.modules = {m: ModuleState() for m in io_map.modules()}
        self.written: dict[Point, bool] = {}
        self.stats = IoStats()

    @property
    def comm_fault(self) -> bool:
        """The comm-fault flag: some module is not answering."""
        return any(s.faulted for s in self.modules.values())

    def _due(self, module: int, now: float) -> bool:
        s = self.modules[module]
        return not s.faulted or now >= s.retry_at

    def _fail(self, module: int, reason: str, now: float) -> None:
        s = self.modules[module]
        self.stats.failures += 1
        if not s.faulted:
            s.faulted, s.since, s.backoff = True, now, self.cycle
            s.episodes += 1
            self.stats.faults += 1
            log.warning("comm fault: module %d: %s (inputs held, retrying)", module, reason)
        else:
            s.backoff = min(BACKOFF_MAX, s.backoff * 2)
        s.retry_at = now + s.backoff

    def _ok(self, module: int, now: float) -> None:
        s = self.modules[module]
        self.stats.polls += 1
        if s.faulted:
            s.faulted = False
            log.info("comm restored: module %d after %.1f s", module, now - s.since)
            for point in [p for p in self.written if p.module == module]:
                del self.written[point]  # rewrite its coils

    def _transact(self, transaction: Transaction) -> Generator[Transaction, Outcome,
                                                                Answer | None]:
        """Script: one transaction and its bookkeeping (fault, back-off, recovery); the
        answer, or None if it failed (a reply with fewer items than asked is a failure)."""
        outcome = yield transaction
        if isinstance(outcome, Answer) and transaction.function != mb.WRITE_COILS \
                and len(outcome.data) < transaction.count:
            outcome = Failure(f"reply with {len(outcome.data)} of {transaction.count} items")
        if isinstance(outcome, Failure):
            self._fail(transaction.module, outcome.reason, self.clock.now())
            return None
        self._ok(transaction.module, self.clock.now())
        return outcome

    def reading(self) -> Script[dict[Point, int]]:
        """Script: the values of the points that could be read this cycle, one request per
        run of consecutive addresses of one table of one module."""
        values: dict[Point, int] = {}
        failed: set[int] = set()
        for module, table, first, count in self.reads:
            if module in failed or not self._due(module, self.clock.now()):
                continue
            answer = yield from self._transact(Transaction.read(module, table, first, count))
            if answer is None:
                failed.add(module)
                continue
            for k in range(count):
                values[Point(module, table, first + k)] = int(answer.data[k])
        return values

    def writing(self, coils: dict[Point, bool]) -> Script[None]:
        """Script: write the coils that changed (or were never written) to answering
        modules, one FC 0F request per run of consecutive coils."""
        changed = {p: v for p, v in coils.items() if self.written.get(p) != v}
        if not changed:
            return
        failed: set[int] = set()
        for module, _table, first, count in runs(changed):
            if module in failed or not self._due(module, self.clock.now()):
                continue
            values = [changed[Point(module, "coil", first + k)] for k in range(count)]
            answer = yield from self._transact(Transaction.write_coils(module, first, values))
            if answer is None:
                failed.add(module)
                continue
            for k in range(count):
                self.written[Point(module, "coil", first + k)] = values[k]

    def read(self) -> dict[Point, int]:
        """:meth:`reading`, executed by the pymodbus client (blocking)."""
        return run_script(self.reading(), self.sync_master())

    def write(self, coils: dict[Point, bool]) -> None:
        """:meth:`writing`, executed by the pymodbus client (blocking)."""
        run_script(self.writing(coils), self.sync_master())

    def sync_master(self) -> PymodbusMaster:
        """The pymodbus executor (standalone); RuntimeError on a hosted line."""
        if self.master is None:
            raise RuntimeError(f"{self.name}: no client: a hosted line runs its scripts on "
                               "an RtuMaster")
        return self.master


# --- the executors: pymodbus (standalone), an RTU master on the bench's clock (hosted) ----------

_CLIENT_CALLS = {mb.READ_COILS: "read_coils", mb.READ_DISCRETE_INPUTS: "read_discrete_inputs",
                 mb.READ_HOLDING: "read_holding_registers",
                 mb.READ_INPUT: "read_input_registers"}


class PymodbusMaster:
    """Executes each :class:`Transaction` with pymodbus's synchronous client (the real,
    third-party master of the standalone program), blocking until its reply or timeout.

    A client error (a timeout, a broken line) or an error reply is a :class:`Failure`; an
    error that left the port closed for good is :class:`PortGone`.
    """

    def __init__(self, client: Any, name: str = "modbus") -> None:
        self.client = client
        self.name = name

    def __call__(self, transaction: Transaction) -> Outcome:
        t = transaction
        try:
            if t.function == mb.WRITE_COILS:
                reply = self.client.write_coils(t.address, list(t.values), device_id=t.module)
            else:
                call = getattr(self.client, _CLIENT_CALLS[t.function])
                reply = call(t.address, count=t.count, device_id=t.module)
        except (ModbusException, ValueError, *PORT_ERRORS) as e:  # a silent or broken line
            self._check_port(e)
            return Failure(str(e) or type(e).__name__)
        if reply is None or reply.isError():
            return Failure(f"error reply {reply}")
        if t.function == mb.WRITE_COILS:
            return Answer()
        return Answer(tuple(int(v) for v in (reply.bits if t.bits else reply.registers)))

    def _check_port(self, error: BaseException) -> None:
        """:class:`PortGone` if ``error`` left the port closed for good: pymodbus closes
        its port on an I/O error (EIO from a vanished pty or USB adapter) and reopens it
        on the next request; a port it cannot reopen is gone, not a silent module."""
        if getattr(self.client, "connected", True) or self.client.connect():
            return
        raise PortGone(f"{self.name}: the port is gone ({error})")


EXCEPTION_NAMES = {mb.ILLEGAL_FUNCTION: "illegal function",
                   mb.ILLEGAL_DATA_ADDRESS: "illegal data address",
                   mb.ILLEGAL_DATA_VALUE: "illegal data value",
                   mb.SERVER_DEVICE_FAILURE: "server device failure"}


class RtuMaster:
    """Executes each :class:`Transaction` on a bench port without blocking: the MODBUS RTU
    master of the hosted program, on the bench's clock.

    :meth:`begin` sends the request (:mod:`wires.modbus_rtu`) once the line has been
    silent for t3.5 (:func:`wires.modbus_rtu.rtu_timing` of the port's baud, 8N1: 3.5
    characters, 1.75 ms above 19200 baud; MODBUS over Serial Line V1.02, §2.5.1.1): after
    the previous reply's last byte, and after the end of our own previous request,
    then feeds the bytes that arrive (``port.on_data``) to an :class:`~wires.modbus_rtu.
    RtuDecoder` until the reply to that request is complete, or ``timeout`` expires on the
    clock (the reply timeout of §2.4.1, counted from the request's write, as pymodbus
    counts it; no retries). ``done`` is then called, on the clock, with the
    :class:`Answer` or :class:`Failure` (or :class:`PortGone` if the port failed).

    Frames that are not the reply (another server's address or function) are ignored;
    bytes heard with no request out, and any left over before a request, are dropped,
    as pymodbus drops them. A t3.5 silence inside a reply closes the decoder's segment
    (its resync rule), so a garbled reply costs its timeout, not the next one.
    """

    def __init__(self, port: HostPort, clock: HostClock, timeout: float,
                 name: str = "modbus") -> None:
        self.port, self.clock, self.timeout, self.name = port, clock, timeout, name
        timing = mb.rtu_timing(LineSettings(port.baudrate))
        self.char_time = timing.char
        self.silence = timing.t35  # t3.5: the silence a master leaves between frames
        self.decoder = mb.RtuDecoder("response")
        self.quiet_at = -math.inf  # the earliest time of the next request (t3.5 of silence)
        self.requests = 0          # requests written
        self._transaction: Transaction | None = None
        self._done: Callable[[Outcome | PortGone], None] | None = None
        self._sent = False         # the request is out: what arrives may be its reply
        self._epoch = 0            # counts finished transactions
        self._send_timer: Timer | None = None
        self._reply_timer: Timer | None = None
        self._gap_timer: Timer | None = None
        port.on_data = self._on_data

    @property
    def busy(self) -> bool:
        """A transaction is under way."""
        return self._transaction is not None

    def begin(self, transaction: Transaction, done: Callable[[Outcome | PortGone], None]
              ) -> None:
        """Start ``transaction``; ``done(outcome)`` is called once it is over."""
        if self._transaction is not None:
            raise RuntimeError(f"{self.name}: one transaction at a time")
        self._transaction, self._done, self._sent = transaction, done, False
        self._send_timer = self.clock.call_at(max(self.clock.now(), self.quiet_at), self._send)

    def cancel(self) -> None:
        """Abandon the transaction under way (the program stops): no ``done`` call."""
        self._cancel_timers()
        self._transaction = self._done = None
        self._sent = False
        self._epoch += 1

    def _send(self) -> None:
        self._send_timer = None
        transaction = self._transaction
        assert transaction is not None
        frame = transaction.adu()
        epoch = self._epoch
        try:
            stale = self._take()
            if stale:
                log.debug("%s: %d stale bytes dropped before a request", self.name,
                          len(stale))
            # ready for the reply before writing: a port may deliver it within write()
            self.decoder = mb.RtuDecoder("response")  # the hunt for this reply starts afresh
            self._sent = True
            self.requests += 1
            self.quiet_at = self.clock.now() + len(frame) * self.char_time + self.silence
            self.port.write(frame)
        except PORT_ERRORS as e:
            self._finish(PortGone(f"{self.name}: the port is gone ({e})"))
            return
        if self._epoch == epoch:  # not over yet (a reply within write() ends it)
            self._reply_timer = self.clock.call_later(self.timeout, self._expired)

    def _take(self) -> bytes:
        """Everything the port has buffered."""
        data = b""
        while chunk := self.port.read(READ_CHUNK):
            data += chunk
        return data

    def _on_data(self) -> None:
        try:
            data = self._take()
        except PORT_ERRORS as e:
            if self._transaction is not None:
                self._finish(PortGone(f"{self.name}: the port is gone ({e})"))
            return
        if not data:
            return
        self.quiet_at = max(self.quiet_at, self.clock.now() + self.silence)
        if not self._sent:
            log.debug("%s: %d bytes with no request out, dropped", self.name, len(data))
            return
        self.decoder.feed(data)
        if self._drain():
            return
        if self._gap_timer is not None:
            self._gap_timer.cancel()
        self._gap_timer = self.clock.call_later(self.silence, self._gap) \
            if self.decoder.buffered else None

    def _gap(self) -> None:
        """t3.5 without a byte: whatever is buffered is one finished segment."""
        self._gap_timer = None
        self.decoder.gap()
        self._drain()

    def _drain(self) -> bool:
        """Finish the transaction if its reply has been decoded; True if it has."""
        for frame in self.decoder.frames():
            outcome = self._reply(frame)
            if outcome is not None:
                self._finish(outcome)
                return True
        return False

    def _reply(self, frame: mb.Frame) -> Outcome | None:
        """The outcome ``frame`` gives the transaction under way (None: not its reply)."""
        t = self._transaction
        assert t is not None
        if frame.unit != t.module or frame.function & 0x7F != t.function:
            log.debug("%s: not the reply to %s: %s", self.name, t, mb.annotate(frame))
            return None
        try:
            reply = mb.decode_response(frame.pdu)
        except FrameError as e:
            return Failure(f"malformed reply ({e})")
        if isinstance(reply, mb.ExceptionReply):
            name = EXCEPTION_NAMES.get(reply.code, "exception")
            return Failure(f"exception response {reply.code:02X} ({name}) to "
                           f"FC{reply.function:02X}")
        if isinstance(reply, mb.BitsReply):
            return Answer(tuple(map(int, reply.bits)))
        if isinstance(reply, mb.RegistersReply):
            return Answer(reply.values)
        if isinstance(reply, mb.WriteReply) and (reply.address, reply.value) == \
                (t.address, t.count):
            return Answer()
        return Failure(f"reply that does not match the request: {mb.annotate(frame)}")

    def _expired(self) -> None:
        self._reply_timer = None
        self._finish(Failure(f"no response within {self.timeout:g} s"))

    def _cancel_timers(self) -> None:
        for timer in (self._send_timer, self._reply_timer, self._gap_timer):
            if timer is not None:
                timer.cancel()
        self._send_timer = self._reply_timer = self._gap_timer = None

    def _finish(self, outcome: Outcome | PortGone) -> None:
        done = self._done
        self.cancel()
        if done is not None:
            done(outcome)


# --- the cycle ------------------------------------------------------------------------------------

@dataclass
class CycleStats:
    """Measured cycle times (seconds) and counters since start / since the last report."""

    cycles: int = 0
    total: float = 0.0
    worst: float = 0.0
    over_budget: int = 0
    moves: int = 0
    resent: int = 0            # goals sent again on a robot's GoalRequest
    window: list[float] = field(default_factory=list)
    port_gone: str | None = None  # why the loop ended on a vanished port

    def add(self, seconds: float) -> None:
        self.cycles += 1
        self.total += seconds
        self.worst = max(self.worst, seconds)
        self.over_budget += seconds > CYCLE_BUDGET
        self.window.append(seconds)


def summary(stats: CycleStats, io: ModbusIo, last: bool = False) -> str:
    """The report line: the last window's cycle time, or (``last``) the whole run's."""
    if last or not stats.window:
        n, mean, worst = stats.cycles, stats.total / max(1, stats.cycles), stats.worst
    else:
        n, mean, worst = len(stats.window), sum(stats.window) / len(stats.window), \
            max(stats.window)
    s = io.stats
    return (f"{'total: ' if last else ''}{n} cycles, mean {mean * 1e3:.1f} ms, "
            f"max {worst * 1e3:.1f} ms (budget {CYCLE_BUDGET * 1e3:.0f} ms, "
            f"{stats.over_budget} over), {s.polls} polls, {s.failures} failed, "
            f"{s.faults} faults{' (comm fault)' if io.comm_fault else ''}, "
            f"{stats.moves} moves sent, {stats.resent} sent again")


class RadioPort(Protocol):
    def write(self, data: bytes) -> int | None: ...

    def read(self, size: int) -> bytes: ...


class Radio:
    """The radio port, its failures turned into :class:`PortGone` (named by ``name``)."""

    def __init__(self, port: RadioPort, name: str = "radio") -> None:
        self.port, self.name = port, name

    def read(self) -> bytes:
        """What has arrived (the port is non-blocking)."""
        return self._guarded(self.port.read, READ_CHUNK)

    def send(self, messages: Iterable[radio.Message]) -> None:
        data = b"".join(radio.frame(m) for m in messages)
        if data:
            self._guarded(self.port.write, data)

    def _guarded(self, op: Callable[[Any], Any], arg: Any) -> Any:
        try:
            return op(arg)
        except PORT_ERRORS as e:
            raise PortGone(f"{self.name}: the port is gone ({e})") from None


def cycle_script(core: DecisionCore, io: ModbusIo, line: Radio, rid: int, keeper: GoalKeeper,
                 stats: CycleStats) -> Script[None]:
    """One cycle's I/O and scan as a script (docs/decision.md, The cycle): hear the radio,
    poll, scan, write the coils, send the moves and the goals asked for again. Its MODBUS
    traffic is yielded; the radio port is non-blocking and used directly."""
    keeper.hear(line.read())  # GoalRequests, and the reports that end a goal
    coils, moves = core.step((yield from io.reading()))
    yield from io.writing(coils)
    sent = targets(moves, rid)
    for target in sent:
        keeper.sent(target)
        log.info("move: target x=%d y=%d heading=%d", target.x, target.y, target.heading)
    again = keeper.answers()
    for target in again:
        log.info("goal request: rid %d: target x=%d y=%d heading=%d sent again",
                 target.rid, target.x, target.y, target.heading)
    line.send([*sent, *again])
    stats.moves += len(sent)
    stats.resent += len(again)


class Pacer:
    """The loop's timing, for both drivers: each cycle starts ``cycle`` s after the
    previous one started (at once if that one overran), its time is measured, and a
    summary line is logged every ``report`` s (0: none)."""

    def __init__(self, stats: CycleStats, io: ModbusIo, cycle: float, report: float,
                 now: float) -> None:
        self.stats, self.io, self.cycle, self.report = stats, io, cycle, report
        self.next_report = now + report

    def finished(self, started: float, now: float) -> float:
        """A cycle that started at ``started`` ended at ``now``: when the next one starts."""
        self.stats.add(now - started)
        if self.report > 0 and now >= self.next_report:
            log.info("%s", summary(self.stats, self.io))
            self.stats.window.clear()
            self.next_report = now + self.report
        return max(now, started + self.cycle)

    def gone(self, error: PortGone) -> None:
        """The loop ends on a vanished port: one line (docs/decision.md, Faults)."""
        log.error("%s; exiting", error)
        self.stats.port_gone = str(error)


def run(core: DecisionCore, io: ModbusIo, radio_port: RadioPort, rid: int, clock: Clock,
        stop: StopFlag, cycle: float, report: float = 10.0,
        keeper: GoalKeeper | None = None, radio_name: str = "radio") -> CycleStats:
    """The standalone driver: cycle until ``stop``, each :func:`cycle_script` executed by
    ``io``'s pymodbus client, sleeping the rest of ``cycle``. A port gone ends the loop
    with ``port_gone`` set. Returns the measured cycle statistics."""
    stats = CycleStats()
    keeper = keeper if keeper is not None else GoalKeeper()
    line = Radio(radio_port, radio_name)
    pacer = Pacer(stats, io, cycle, report, clock.now())
    while not stop.requested:
        started = clock.now()
        try:
            run_script(cycle_script(core, io, line, rid, keeper, stats), io.sync_master())
        except PortGone as e:
            pacer.gone(e)
            break
        clock.sleep(pacer.finished(started, clock.now()) - clock.now())
    return stats


def load_program(path: str) -> bytes:
    """The binary to run: an RDPL binary, or an ``.src`` file compiled on the spot (its
    errors are :class:`CompileError`, ``file:line: message``). A shipped example's name
    (``mcu/rdpl/examples/doorbell.src``) is found from any folder (:func:`find_data`).

    Read as ``rdplc`` reads them (:func:`mcu.rdpl.compiler.read_source`, ``read_image``): a
    source that is not UTF-8 is a :class:`CompileError` at its bad byte, a binary larger
    than the EEPROM a :class:`ProgramError`; a file that cannot be read is an
    :class:`OSError` naming it."""
    from core.files import UnreadableFile
    from mcu.rdpl.compiler import read_image, read_source

    path = find_data(path)
    try:
        if path.endswith(".src"):
            return compile_program(read_source(path), path)
        return read_image(path)
    except UnreadableFile as e:
        raise OSError(f"{path}: {e.message}") from None



class SetupError(Exception):
    """The program, the map or the binary cannot be loaded: ``lines`` are the messages
    (``file:line: message`` for a map or a source), logged one each by :func:`main`."""

    def __init__(self, lines: list[str]) -> None:
        super().__init__("; ".join(lines))
        self.lines = lines


def build_core(args: argparse.Namespace, clock: Clock | HostClock) -> DecisionCore:
    """The core that ``args`` configure (``--program``, ``--map``) on ``clock``, for both
    drivers; :class:`SetupError` with the messages the program exits with."""
    try:
        program = load_program(args.program)
        io_map = load_map(args.map)
        return DecisionCore(program, io_map, clock)
    except MapError as e:
        raise SetupError(list(e.messages)) from None
    except CompileError as e:
        raise SetupError(str(e).splitlines()) from None
    except ProgramError as e:
        raise SetupError([f"{args.program}: {e}"]) from None
    except OSError as e:  # a file that cannot be read (load_program names it)
        raise SetupError([str(e)]) from None


def banner(args: argparse.Namespace, core: DecisionCore) -> str:
    """The line the program starts with."""
    return (f"running {args.program} ({len(core.program)} bytes): modbus "
            f"{args.modbus} at {args.baud} baud, modules "
            f"{', '.join(map(str, core.map.modules())) or 'none'}, radio {args.radio}, "
            f"rid {args.rid}, cycle {args.cycle:g} s")


# --- command line ---------------------------------------------------------------------------------

class _Parser(argparse.ArgumentParser):
    """The parser, with the checks argparse cannot express (so a hosted parse has them)."""

    def parse_args(self, args: Any = None, namespace: Any = None) -> argparse.Namespace:
        ns = super().parse_args(args, namespace)
        if not 0 <= ns.rid <= 255:
            self.error("--rid: expected 0..255")
        if ns.cycle <= 0 or ns.timeout <= 0 or ns.report < 0:
            self.error("--cycle and --timeout must be > 0, --report >= 0")
        return ns


def build_parser() -> argparse.ArgumentParser:
    """The command line of both the standalone and the hosted program."""
    p = _Parser(prog="python -m mcu.decision",
                description="Run an RDPL program against MODBUS I/O modules.")
    add_version(p)
    p.add_argument("--program", required=True,
                   help="RDPL binary (rdplc), or an .src file compiled at start")
    p.add_argument("--modbus", required=True, help="MODBUS RTU line: device path or URL")
    p.add_argument("--radio", required=True, help="radio port: device path or URL")
    p.add_argument("--rid", type=int, default=1, help="robot id of the targets (default 1)")
    p.add_argument("--map", help="I/O map file (default: docs/decision.md, Mapping)")
    p.add_argument("--baud", type=int, default=9600, help="MODBUS line baud (default 9600)")
    p.add_argument("--radio-baud", type=int, default=radio.BAUD,
                   help="line speed of --radio, bit/s (default %(default)s)")
    p.add_argument("--cycle", type=float, default=0.05,
                   help="target cycle time, s (default %(default)g)")
    p.add_argument("--timeout", type=float, default=0.2,
                   help="MODBUS reply timeout, s (default %(default)g)")
    p.add_argument("--report", type=float, default=10.0,
                   help="seconds between summary lines; 0: only on exit (default 10)")
    p.add_argument("-v", "--verbose", action="store_true", help="log at debug level")
    return p


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    return build_parser().parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="decision: %(message)s", stream=sys.stderr)
    logging.getLogger("pymodbus").setLevel(logging.CRITICAL)  # faults are logged here
    from pymodbus.client import ModbusSerialClient

    clock = MonotonicClock()
    try:
        core = build_core(args, clock)
        radio_port = open_port(args.radio, args.radio_baud, timeout=0)
    except SetupError as e:
        for line in e.lines:
            log.error("%s", line)
        return 1
    except PORT_ERRORS as e:
        log.error("%s", e)
        return 1
    client = ModbusSerialClient(args.modbus, baudrate=args.baud, timeout=args.timeout,
                                retries=0)
    if not client.connect():
        log.error("%s: cannot open the MODBUS line", args.modbus)
        radio_port.close()
        return 1
    io = ModbusIo(client, core.map, clock, args.cycle, name=f"modbus {args.modbus}")
    stop = StopFlag().install()
    log.info("%s", banner(args, core))
    try:
        stats = run(core, io, radio_port, args.rid, clock, stop, args.cycle, args.report,
                    radio_name=f"radio {args.radio}")
    finally:
        _close(client, radio_port)
    log.info("%s", summary(stats, io, last=True))
    return 1 if stats.port_gone else 0


def _close(*ports: Any) -> None:
    for port in ports:
        try:
            port.close()
        except PORT_ERRORS:
            pass  # a port already gone: nothing to close


# --- hosted by the bench (core.hosting) -----------------------------------------------------------

class HostedDecision:
    """The decision MCU hosted by the bench (:mod:`core.hosting`): the standalone
    program's core, logic and timing, driven by timers on ``clock``.

    Each cycle is the same :func:`cycle_script` as :func:`run`'s; its transactions are
    executed one after the other by an :class:`RtuMaster` on the MODBUS port, the script
    resumed with each outcome; the next cycle starts ``cycle`` s after this one started
    (:class:`Pacer`). A port gone ends the program with its line, as it ends the
    standalone one; :meth:`stop` (SIGTERM) logs the final summary.
    """

    def __init__(self, core: DecisionCore, io: ModbusIo, master: RtuMaster,
                 radio_port: HostPort, rid: int, clock: HostClock, cycle: float,
                 report: float, *, radio_name: str = "radio", banner: str = "") -> None:
        self.core, self.io, self.master, self.clock = core, io, master, clock
        self.radio_port, self.rid, self.cycle, self.report = radio_port, rid, cycle, report
        self.banner = banner
        self.line = Radio(radio_port, radio_name)
        self.keeper = GoalKeeper()
        self.stats = CycleStats()
        self.pacer = Pacer(self.stats, io, cycle, report, clock.now())
        self.running = False
        self.ended = False
        self._timer: Timer | None = None
        self._script: Script[None] | None = None
        self._started = 0.0

    def start(self) -> None:
        if self.running or self.ended:
            return
        log.info("%s", self.banner)
        now = self.clock.now()
        # the VM's timebase and the reports count from the first cycle, as in the
        # standalone program (whose core is built just before its loop)
        self.core.ticks = TickSource(self.clock)
        self.pacer = Pacer(self.stats, self.io, self.cycle, self.report, now)
        self.running = True
        self._timer = self.clock.call_at(now, self._cycle)

    def _cycle(self) -> None:
        self._timer = None
        if not self.running:
            return
        self._started = self.clock.now()
        self._script = cycle_script(self.core, self.io, self.line, self.rid, self.keeper,
                                    self.stats)
        self._resume(None)

    def _resume(self, outcome: Outcome | PortGone | None) -> None:
        """Take the script to its next transaction (or its end) with ``outcome``."""
        script = self._script
        if not self.running or script is None:
            return
        try:
            if isinstance(outcome, PortGone):
                script.throw(outcome)  # ends the script: caught just below
            transaction = script.send(outcome)  # type: ignore[arg-type]
        except StopIteration:
            self._script = None
            when = self.pacer.finished(self._started, self.clock.now())
            self._timer = self.clock.call_at(when, self._cycle)
            return
        except PortGone as e:
            self._script = None
            self.pacer.gone(e)
            self.stop()
            return
        self.master.begin(transaction, self._resume)

    def stop(self) -> None:
        """End the program: no further cycle or transaction, ports closed, the final
        summary logged (once)."""
        if self.ended:
            return
        self.running, self.ended = False, True
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None
        self.master.cancel()
        if self._script is not None:
            self._script.close()
            self._script = None
        _close(self.master.port, self.radio_port)
        log.info("%s", summary(self.stats, self.io, last=True))

    def status(self) -> dict[str, Any]:
        s = self.io.stats
        return {"cycles": self.stats.cycles, "polls": s.polls, "failures": s.failures,
                "faults": s.faults, "moves": self.stats.moves,
                "comm_fault": self.io.comm_fault}


def hosted(argv: list[str], host: Host) -> HostedDecision:
    """The program hosted by the bench (:mod:`core.hosting`): ``argv`` as :func:`main`
    takes it, parsed by the same parser; a usage or file error is a :class:`HostError`
    with the line the standalone program prints. Not started yet."""
    args = parse_hosted(build_parser(), argv)
    if args.verbose:
        log.setLevel(logging.DEBUG)
    try:
        core = build_core(args, host.clock)
    except SetupError as e:
        raise HostError(str(e)) from None
    modbus_port = host.open(args.modbus, args.baud)
    try:
        radio_port = host.open(args.radio, args.radio_baud)
    except BaseException:
        _close(modbus_port)
        raise
    name = f"modbus {args.modbus}"
    io = ModbusIo(None, core.map, host.clock, args.cycle, name=name)
    master = RtuMaster(modbus_port, host.clock, args.timeout, name=name)
    return HostedDecision(core, io, master, radio_port, args.rid, host.clock, args.cycle,
                          args.report, radio_name=f"radio {args.radio}",
                          banner=banner(args, core))


if __name__ == "__main__":
    sys.exit(main())
