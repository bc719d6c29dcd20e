"""The decision MCU as a program: an RDPL binary on the VM, I/O modules on MODBUS, MOVE
goals on the radio (docs/decision.md).

    python -m mcu.decision --program prog.bin --modbus PORT|URL --radio PORT|URL
        [--rid 1] [--map io-map.yaml] [--baud 9600] [--radio-baud 9600] [--cycle 0.05]
        [--timeout 0.2] [--report 10] [-v]

Each cycle polls the modules as a MODBUS RTU master (pymodbus), latches the mapped points
into I0-I15 / A0-A7 (:mod:`mcu.io_map`), ticks the VM's 10 ms timebase from the clock,
runs one scan, writes O0-O15 to the mapped coils and sends every MOVE as a framed
:class:`~wires.radio.DefineTarget` on the radio. A robot that restarted and asks for its
goal (:class:`~wires.radio.GoalRequest`, docs/radio.md, Goal recovery) gets the last
DefineTarget sent to it again.

Pure parts: :class:`DecisionCore` (VM + map: module values in, coils and moves out) and
:class:`GoalKeeper` (radio bytes in, the goals to send again out); the I/O around them:
:class:`ModbusIo` (polling, fault handling with back-off) and :func:`run`. ``SIGTERM`` or
Ctrl-C ends the loop; a summary line (cycle time, polls, faults, moves) is logged every
``--report`` seconds and on exit. A port that goes away (EIO, end of file) ends the
program with one line and status 1, for the supervisor's on-failure restart
(docs/decision.md, Faults).
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, Protocol

import serial
from pymodbus.exceptions import ModbusException

from core.clock import MonotonicClock
from core.files import find_data
from core.ports import open_port
from core.stop import StopFlag
from core.version import add_version
from mcu.io_map import IoMap, MapError, Point, load_map
from mcu.rdpl.compiler import CompileError, compile_program
from mcu.rdpl.vm import Machine, MoveCommand, ProgramError, TickSource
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


# --- MODBUS polling with fault handling ---------------------------------------------------------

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


_READERS = {"di": "read_discrete_inputs", "coil": "read_coils", "ir": "read_input_registers",
            "hr": "read_holding_registers"}


class CommError(Exception):
    """A module did not answer, or answered with an error."""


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
    """The MODBUS master side: reads the mapped points, writes the coils.

    ``client`` is anything with pymodbus's sync calls (``read_discrete_inputs``,
    ``read_coils``, ``read_input_registers``, ``read_holding_registers``, ``write_coils``,
    each with ``count=`` / ``device_id=``). A module whose request fails is *faulted*: the
    fault is logged once, its points keep their last values, it is skipped until its retry
    time (back-off doubling from one cycle to :data:`BACKOFF_MAX`) and its recovery is
    logged. Coils are written when they change, and again after a module recovers.
    """

    def __init__(self, client: Any, io_map: IoMap, clock: Clock, cycle: float,
                 name: str = "modbus") -> None:
        self.client = client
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

    def _call(self, fn: Callable[..., Any], *args: Any, **kw: Any) -> Any:
        try:
            reply = fn(*args, **kw)
        except (ModbusException, ValueError, *PORT_ERRORS) as e:  # a silent or broken line
            self._check_port(e)
            raise CommError(str(e) or type(e).__name__) from None
        if reply is None or reply.isError():
            raise CommError(f"error reply {reply}")
        return reply

    def _check_port(self, error: BaseException) -> None:
        """:class:`PortGone` if ``error`` left the port closed for good: pymodbus closes
        its port on an I/O error (EIO from a vanished pty or USB adapter) and reopens it
        on the next request; a port it cannot reopen is gone, not a silent module."""
        if getattr(self.client, "connected", True) or self.client.connect():
            return
        raise PortGone(f"{self.name}: the port is gone ({error})")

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

    def read(self) -> dict[Point, int]:
        """The values of the points that could be read this cycle."""
        values: dict[Point, int] = {}
        failed: set[int] = set()
        for module, table, first, count in self.reads:
            now = self.clock.now()
            if module in failed or not self._due(module, now):
                continue
            fn = getattr(self.client, _READERS[table])
            try:
                reply = self._call(fn, first, count=count, device_id=module)
            except CommError as e:
                self._fail(module, str(e), self.clock.now())
                failed.add(module)
                continue
            self._ok(module, self.clock.now())
            data = reply.bits if table in ("di", "coil") else reply.registers
            for k in range(count):
                values[Point(module, table, first + k)] = int(data[k])
        return values

    def write(self, coils: dict[Point, bool]) -> None:
        """Write the coils that changed (or were never written) to answering modules."""
        changed = {p: v for p, v in coils.items() if self.written.get(p) != v}
        if not changed:
            return
        failed: set[int] = set()
        for module, _table, first, count in runs(changed):
            now = self.clock.now()
            if module in failed or not self._due(module, now):
                continue
            values = [changed[Point(module, "coil", first + k)] for k in range(count)]
            try:
                self._call(self.client.write_coils, first, values, device_id=module)
            except CommError as e:
                self._fail(module, str(e), self.clock.now())
                failed.add(module)
                continue
            self._ok(module, self.clock.now())
            for k in range(count):
                self.written[Point(module, "coil", first + k)] = values[k]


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


def run(core: DecisionCore, io: ModbusIo, radio_port: RadioPort, rid: int, clock: Clock,
        stop: StopFlag, cycle: float, report: float = 10.0,
        keeper: GoalKeeper | None = None, radio_name: str = "radio") -> CycleStats:
    """Cycle until ``stop``: hear the radio, poll, scan, write the coils, send the moves
    and the goals asked for again; sleep the rest of ``cycle``. A port gone ends the loop
    with ``port_gone`` set. Returns the measured cycle statistics."""
    stats = CycleStats()
    keeper = keeper if keeper is not None else GoalKeeper()
    line = Radio(radio_port, radio_name)
    next_report = clock.now() + report
    while not stop.requested:
        started = clock.now()
        try:
            _cycle(core, io, line, rid, keeper, stats)
        except PortGone as e:
            log.error("%s; exiting", e)
            stats.port_gone = str(e)
            break
        now = clock.now()
        stats.add(now - started)
        if report > 0 and now >= next_report:
            log.info("%s", summary(stats, io))
            stats.window.clear()
            next_report = now + report
        clock.sleep(cycle - (clock.now() - started))
    return stats


def _cycle(core: DecisionCore, io: ModbusIo, line: Radio, rid: int, keeper: GoalKeeper,
           stats: CycleStats) -> None:
    """One cycle's I/O and scan (docs/decision.md, The cycle)."""
    keeper.hear(line.read())  # GoalRequests, and the reports that end a goal
    coils, moves = core.step(io.read())
    io.write(coils)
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


# --- command line ---------------------------------------------------------------------------------

def parse_args(argv: list[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m mcu.decision",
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
    args = p.parse_args(argv)
    if not 0 <= args.rid <= 255:
        p.error("--rid: expected 0..255")
    if args.cycle <= 0 or args.timeout <= 0 or args.report < 0:
        p.error("--cycle and --timeout must be > 0, --report >= 0")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="decision: %(message)s", stream=sys.stderr)
    logging.getLogger("pymodbus").setLevel(logging.CRITICAL)  # faults are logged here
    from pymodbus.client import ModbusSerialClient

    clock = MonotonicClock()
    try:
        program = load_program(args.program)
        io_map = load_map(args.map)
        core = DecisionCore(program, io_map, clock)
        radio_port = open_port(args.radio, args.radio_baud, timeout=0)
    except MapError as e:
        for line in e.messages:
            log.error("%s", line)
        return 1
    except CompileError as e:
        for line in str(e).splitlines():
            log.error("%s", line)
        return 1
    except ProgramError as e:
        log.error("%s: %s", args.program, e)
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
    io = ModbusIo(client, io_map, clock, args.cycle, name=f"modbus {args.modbus}")
    stop = StopFlag().install()
    log.info("running %s (%d bytes): modbus %s at %d baud, modules %s, radio %s, rid %d, "
             "cycle %g s", args.program, len(program), args.modbus, args.baud,
             ", ".join(map(str, io_map.modules())) or "none", args.radio, args.rid,
             args.cycle)
    try:
        stats = run(core, io, radio_port, args.rid, clock, stop, args.cycle, args.report,
                    radio_name=f"radio {args.radio}")
    finally:
        for port in (client, radio_port):
            try:
                port.close()
            except PORT_ERRORS:
                pass  # a port already gone: nothing to close
    log.info("%s", summary(stats, io, last=True))
    return 1 if stats.port_gone else 0


if __name__ == "__main__":
    sys.exit(main())
