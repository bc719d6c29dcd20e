"""The conformance framework: cases, the suite's end of the port, verdicts.

A :class:`Suite` is the set of :class:`Case` s of one wire in one role: the suite plays the
``host`` (the thing on the port is a device: a robot base, a MODBUS module, a PN532, the
pheromone server) or the ``device`` (the thing on the port is a program: an MCU firmware,
a MODBUS master, a PN532 client). Each case gets a :class:`Context` and raises
:class:`CaseFailed` or :class:`CaseSkipped`, or returns (a pass).

Every byte through the port is recorded with its time in the :class:`Link`'s transcript,
so a failure shows what was exchanged, each burst annotated by the wire's decoder
(``wires.registry``). Time comes from the injected clock (``now``/``sleep``), and every
wait is a read with a deadline: nothing blocks past a case's own bounds.
"""

from __future__ import annotations

import enum
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from wires.base import Decoder
from wires.registry import PROTOCOLS

TX, RX = "tx", "rx"   # the suite's view: tx = sent by the suite, rx = received from the port
READ_TICK = 0.005     # s: how long one port read may block (the resolution of every wait)


class Clock(Protocol):
    def now(self) -> float: ...
    def sleep(self, delay: float) -> None: ...


class Port(Protocol):
    """What the link needs of a pyserial port (``serial_for_url`` gives one for paths,
    ``socket://``, ``rfc2217://`` …)."""

    timeout: float | None

    def read(self, size: int = 1) -> bytes: ...
    def write(self, data: bytes) -> int | None: ...
    def reset_input_buffer(self) -> None: ...


class Verdict(enum.Enum):
    PASS = "PASS"
    FAIL = "FAIL"
    SKIP = "SKIP"


class CaseFailed(Exception):
    """The device or program did not conform; the message says how."""


class CaseSkipped(Exception):
    """The case cannot run here (no motion allowed, an option not given, …)."""


@dataclass(frozen=True)
class Exchange:
    t: float          # clock time of the write, or of the read that returned the bytes
    direction: str    # TX or RX
    data: bytes


class Link:
    """The suite's end of the port: writes, reads with deadlines, and a transcript.

    ``decoder`` (a factory) decodes what the port sends for :meth:`frames`; ``tx_protocol``
    and ``rx_protocol`` name the ``wires.registry`` codecs that annotate each direction in
    failure reports; ``tick`` is how long one read may block (the resolution of every
    wait)."""

    def __init__(self, port: Port, clock: Clock,
                 decoder: Callable[[], Decoder[Any]] | None = None,
                 tx_protocol: str = "raw", rx_protocol: str = "raw",
                 tick: float = READ_TICK) -> None:
        self.port, self.clock = port, clock
        self._new_decoder = decoder
        self.decoder = decoder() if decoder else None
        self.tx_protocol, self.rx_protocol = tx_protocol, rx_protocol
        self.transcript: list[Exchange] = []
        self.port.timeout = tick

    # --- raw bytes ---
    def send(self, data: bytes) -> float:
        """Write ``data``; returns the time it was handed to the port."""
        t = self.clock.now()
        self.port.write(bytes(data))
        self.transcript.append(Exchange(t, TX, bytes(data)))
        return t

    def read_some(self) -> bytes:
        """What arrives within one read tick (recorded; fed to the decoder)."""
        data = self.port.read(4096)
        if data:
            self.transcript.append(Exchange(self.clock.now(), RX, bytes(data)))
            if self.decoder is not None:
                self.decoder.feed(data)
        return data

    def receive(self, count: int, timeout: float) -> bytes:
        """Up to ``count`` bytes, or what came before ``timeout`` s passed."""
        deadline = self.clock.now() + timeout
        got = bytearray()
        while len(got) < count and self.clock.now() < deadline:
            got += self.read_some()
        return bytes(got)

    def listen(self, duration: float) -> bytes:
        """Everything that arrives in the next ``duration`` s."""
        deadline = self.clock.now() + duration
        got = bytearray()
        while self.clock.now() < deadline:
            got += self.read_some()
        return bytes(got)

    def quiet(self, duration: float = 0.05) -> bytes:
        """Discard input: what is buffered now and what comes within ``duration`` s; the
        decoder starts afresh."""
        got = self.listen(duration)
        if self._new_decoder is not None:
            self.decoder = self._new_decoder()
        return got

    # --- frames ---
    def frames(self, timeout: float, count: int = 1,
               match: Callable[[Any], bool] | None = None) -> list[Any]:
        """Decoded frames from the port (those ``match`` accepts) until ``count`` came or
        ``timeout`` s passed; frames ``match`` rejects are dropped."""
        if self.decoder is None:
            raise RuntimeError("this link has no decoder")
        deadline = self.clock.now() + timeout
        out: list[Any] = []
        while True:
            for frame in self.decoder.frames():
                if match is None or match(frame):
                    out.append(frame)
                    if len(out) >= count:
                        return out
            if self.clock.now() >= deadline:
                return out
            self.read_some()

    def frame(self, timeout: float, match: Callable[[Any], bool] | None = None) -> Any:
        """The next frame ``match`` accepts, or None after ``timeout`` s."""
        got = self.frames(timeout, 1, match)
        return got[0] if got else None

    def serve(self, duration: float, answer: Callable[[Any, float], bytes | None],
              until: Callable[[], bool] | None = None) -> None:
        """Play a device for ``duration`` s (or until ``until()``): every decoded frame
        goes to ``answer(frame, now)``; bytes it returns are sent at once."""
        if self.decoder is None:
            raise RuntimeError("this link has no decoder")
        deadline = self.clock.now() + duration
        while self.clock.now() < deadline and not (until and until()):
            self.read_some()
            for frame in self.decoder.frames():
                reply = answer(frame, self.clock.now())
                if reply:
                    self.send(reply)

    @property
    def decode_errors(self) -> int:
        return self.decoder.stats.errors if self.decoder is not None else 0

    def mark(self) -> int:
        """A position in the transcript (for :meth:`since`)."""
        return len(self.transcript)

    def since(self, mark: int) -> list[Exchange]:
        return self.transcript[mark:]


def bursts(exchanges: Iterable[Exchange]) -> list[Exchange]:
    """Consecutive exchanges of one direction joined (a frame read in pieces is one)."""
    out: list[Exchange] = []
    for e in exchanges:
        if out and out[-1].direction == e.direction:
            out[-1] = Exchange(out[-1].t, e.direction, out[-1].data + e.data)
        else:
            out.append(e)
    return out


def rare(count: int, total: int) -> bool:
    """Whether ``count`` strays among ``total`` events are few enough to be the suite's own
    host (a timer stall shifts one reading): at most one, or under one in ten."""
    return count < max(2, total / 10)


def describe(protocol: str, data: bytes) -> list[str]:
    """``data`` decoded by ``protocol`` (a ``wires.registry`` name): one line per frame,
    then the decoding errors and any bytes of an incomplete frame."""
    info = PROTOCOLS.get(protocol, PROTOCOLS["raw"])
    decoder = info.decoder()
    decoder.feed(data)
    decoder.gap()   # a burst ends in silence: a gap-framed codec closes its segment
    lines = [info.annotate(frame) for frame in decoder.frames()]
    if decoder.stats.errors:
        lines.append(f"{decoder.stats.errors} decoding error(s), the last: "
                     f"{decoder.last_error}")
    if decoder.buffered:
        lines.append(f"{decoder.buffered} byte(s) of an incomplete frame")
    return lines


@dataclass
class Context:
    """What a case works with: the link, the clock, the suite's options (with the
    user's), and its notes (printed with the verdict)."""

    link: Link
    clock: Clock
    options: Mapping[str, Any]
    notes: list[str] = field(default_factory=list)

    def check(self, condition: bool, message: str) -> None:
        if not condition:
            raise CaseFailed(message)

    def fail(self, message: str) -> None:
        raise CaseFailed(message)

    def skip(self, message: str) -> None:
        raise CaseSkipped(message)

    def note(self, message: str) -> None:
        self.notes.append(message)

    def option(self, name: str) -> Any:
        return self.options.get(name)


@dataclass(frozen=True)
class Case:
    """One conformance case. ``run(ctx)`` returns on a pass; ``motion`` cases make a robot
    move: they ask first (``confirm`` option) and are skipped with ``no_motion``."""

    name: str
    doc: str
    run: Callable[[Context], None]
    motion: bool = False
    source: str = ""      # where it is defined (a table's file:line), for the docs


@dataclass(frozen=True)
class Suite:
    """The cases of one wire in one role, and how to open its port.

    ``role`` is the role the suite plays (``host`` or ``device``); ``baud`` the line's rate;
    ``decoder`` decodes what the port sends; ``tx_protocol``/``rx_protocol`` annotate each
    direction; ``options`` are the defaults of the suite's options (the CLI's ``--set``);
    ``before_each`` runs before every case (typically :meth:`Link.quiet`); ``read_tick`` is
    the link's read resolution (finer for a wire timed by silences: MODBUS RTU's t3.5)."""

    wire: str
    role: str
    doc: str
    baud: int
    cases: Sequence[Case]
    decoder: Callable[[], Decoder[Any]] | None = None
    tx_protocol: str = "raw"
    rx_protocol: str = "raw"
    options: Mapping[str, Any] = field(default_factory=dict)
    before_each: Callable[[Context], None] | None = None
    read_tick: float = READ_TICK

    def case(self, name: str) -> Case:
        for c in self.cases:
            if c.name == name:
                return c
        raise KeyError(f"no case {name!r} in the {self.wire} {self.role} suite "
                       f"(cases: {', '.join(c.name for c in self.cases)})")


@dataclass(frozen=True)
class Outcome:
    case: str
    doc: str
    verdict: Verdict
    message: str
    seconds: float
    exchanges: tuple[Exchange, ...]
    notes: tuple[str, ...] = ()


def run_case(suite: Suite, case: Case, link: Link, clock: Clock,
             options: Mapping[str, Any]) -> Outcome:
    """One case, its verdict and its part of the transcript. An exception other than
    CaseFailed/CaseSkipped is a FAIL that names it (a broken peer must not stop the run)."""
    ctx = Context(link, clock, options)
    start, mark = clock.now(), link.mark()
    verdict, message = Verdict.PASS, ""
    try:
        if case.motion:
            if options.get("no_motion"):
                raise CaseSkipped("moves the robot (--no-motion)")
            confirm = options.get("confirm")
            if confirm is not None and not confirm(f"{case.name}: {case.doc} The robot "
                                                   f"will move. Go on?"):
                raise CaseSkipped("motion declined")
        if suite.before_each is not None:
            suite.before_each(ctx)
        case.run(ctx)
    except CaseFailed as e:
        verdict, message = Verdict.FAIL, str(e)
    except CaseSkipped as e:
        verdict, message = Verdict.SKIP, str(e)
    except Exception as e:  # noqa: BLE001 (reported as the case's failure)
        verdict, message = Verdict.FAIL, f"{type(e).__name__}: {e}"
    return Outcome(case.name, case.doc, verdict, message, clock.now() - start,
                   tuple(link.since(mark)), tuple(ctx.notes))


def run_suite(suite: Suite, link: Link, clock: Clock, options: Mapping[str, Any] | None = None,
              names: Sequence[str] | None = None) -> list[Outcome]:
    """The suite's cases (or those named, in the order given) against ``link``."""
    opts = {**suite.options, **(options or {})}
    cases = [suite.case(n) for n in names] if names else list(suite.cases)
    return [run_case(suite, c, link, clock, opts) for c in cases]


def passed(outcomes: Iterable[Outcome]) -> bool:
    """True when no case failed (skips do not count)."""
    return all(o.verdict is not Verdict.FAIL for o in outcomes)
