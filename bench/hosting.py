"""Programs hosted in the bench: the project's own programs run in-process, on the bench's
clock, at the wire ends their commands name (:mod:`core.hosting` is the contract).

A wiring's program is hosted when it says ``in_process: true``, and always in virtual time.
Only the project's programs can be (:data:`HOSTABLE`: a command ``python -m MODULE ...``
naming one of them); each gets the very argv its process would get, with every
``{ports.<wire>.<end>}`` expanded to ``end:<wire>.<end>`` instead of a pty's path, and
those ends become :class:`~bench.endpoints.program.ProgramEndpoint` s. Files its argv
names are read from the wiring's folder (the supervisor's working directory for a
program's process). Its log records go to ``<run-dir>/logs/<name>.log``, each stamped with
the bench clock's time.

:func:`virtual_problems` says, ``file:line`` each, what a wiring names that needs real
time: a real device, a URL, a TCP listener, an external program.
"""

from __future__ import annotations

import contextlib
import importlib
import logging
import os
from collections.abc import Callable, Iterable, Mapping
from typing import IO, Any

from bench.config import REAL_TIME_KINDS, ProgramSpec, Wiring
from bench.endpoints.program import ProgramEndpoint
from bench.safefiles import SafeDir
from bench.supervisor import is_python
from bench.wiring import PLACEHOLDER_RE, expand
from core.errors import BenchError, Problem
from core.hosting import HostedProgram, HostError

#: Modules whose programs the bench can host (each has ``hosted(argv, host)``).
HOSTABLE = ("mcu.kinematic", "mcu.decision", "ground.pheromone_server")
END_SCHEME = "end:"


def hosted_module(spec: ProgramSpec) -> tuple[str, list[str]] | None:
    """``(module, argv)`` when ``spec`` runs a hostable program, else None."""
    cmd = list(spec.cmd)
    if len(cmd) >= 3 and is_python(cmd[0]) and cmd[1] == "-m" and cmd[2] in HOSTABLE:
        return cmd[2], cmd[3:]
    return None


def end_refs(spec: ProgramSpec) -> list[str]:
    """The wire ends (``wire.end``) the program's command names."""
    return [f"{m['wire']}.{m['end']}" for arg in spec.cmd
            for m in PLACEHOLDER_RE.finditer(arg) if m["wire"]]


def hosted_names(wiring: Wiring, virtual: bool) -> list[str]:
    """The programs to host: all of them in virtual time, else those ``in_process``."""
    return [name for name, spec in wiring.programs.items() if virtual or spec.in_process]


def hosting_problems(wiring: Wiring, names: Iterable[str]) -> list[Problem]:
    """Why the programs ``names`` cannot be hosted (each at its wiring line)."""
    problems, users = [], {}
    for name in names:
        spec = wiring.programs[name]
        where = f"programs.{name}"
        if hosted_module(spec) is None:
            problems.append(Problem(wiring.source, spec.line, where,
                                    "only the project's programs run in-process "
                                    f"(python -m {' | '.join(HOSTABLE)}); this one needs "
                                    "real time and its own process"))
            continue
        for ref in end_refs(spec):
            wire, end = ref.split(".")
            kind = wiring.wires[wire].end(end).kind
            if kind != "pty":
                problems.append(Problem(wiring.source, spec.line, where,
                                        f"{ref} is a {kind!r} end; an in-process program "
                                        "uses pty ends"))
            elif ref in users and users[ref] != name:
                problems.append(Problem(wiring.source, spec.line, where,
                                        f"{ref} is already program {users[ref]!r}'s port"))
            users[ref] = name
    return problems


def virtual_problems(wiring: Wiring) -> list[Problem]:
    """What ``wiring`` names that cannot run in virtual time, ``file:line`` each."""
    problems = [Problem(wiring.source, end.line, f"wires.{wire.name}.ends.{end.name}",
                        f"a {end.kind!r} end needs real time (virtual time runs emulators, "
                        "the project's programs and pty ends only)")
                for wire in wiring.wires.values() for end in wire.ends
                if end.kind in REAL_TIME_KINDS]
    return problems + hosting_problems(wiring, wiring.programs)


def check_runnable(wiring: Wiring, virtual: bool, hosted: Iterable[str]) -> None:
    """:class:`BenchError` listing, all at once, what keeps ``wiring`` from running on the
    clock chosen: :func:`virtual_problems` in virtual time, else :func:`hosting_problems`
    of the ``hosted`` programs."""
    problems = virtual_problems(wiring) if virtual else hosting_problems(wiring, hosted)
    if problems:
        raise BenchError("\n".join(map(str, problems)))


class _ClockStamp(logging.Formatter):
    def __init__(self, clock: Any, t0: float) -> None:
        super().__init__("[%(bench_time)10.3f] %(message)s")
        self._clock, self._t0 = clock, t0

    def format(self, record: logging.LogRecord) -> str:
        record.bench_time = self._clock.now() - self._t0
        return super().format(record)


class ProgramHost:
    """What one hosted program gets (:class:`core.hosting.Host`): the clock and its ends."""

    def __init__(self, name: str, clock: Any, ends: Mapping[str, ProgramEndpoint]) -> None:
        self.name, self.clock, self._ends = name, clock, ends

    def open(self, url: str, baud: int) -> Any:
        ref = url[len(END_SCHEME):] if url.startswith(END_SCHEME) else None
        if ref not in self._ends:
            raise HostError(f"{url}: an in-process program reaches only the bench's wire "
                            "ends ({ports.<wire>.<end>})")
        return self._ends[ref].connect(baud)  # type: ignore[index]


class HostedPrograms:
    """The hosted programs of a panel: built, started and stopped together."""

    def __init__(self, wiring: Wiring, names: Iterable[str], clock: Any, run_dir: str,
                 logs: SafeDir | None, report: Callable[[str], None]) -> None:
        self.wiring, self.names, self.clock = wiring, list(names), clock
        self.run_dir, self.logs, self.report = run_dir, logs, report
        self.programs: dict[str, HostedProgram] = {}
        self._started: set[str] = set()
        self._timers: list[Any] = []
        self._handlers: list[tuple[logging.Logger, logging.Handler, bool, IO[Any]]] = []

    def ends(self) -> dict[str, str]:
        """Every hosted program's end (``wire.end``) -> the program's name."""
        return {ref: name for name in self.names for ref in end_refs(self.wiring.programs[name])}

    def build(self, endpoints: Mapping[str, ProgramEndpoint]) -> None:
        """Build every program at its ends (``endpoints``: ``wire.end`` -> endpoint);
        :class:`BenchError` ``file:line: programs.NAME: message`` for one that refuses."""
        base = os.path.dirname(os.path.abspath(self.wiring.source))
        t0 = self.clock.now()
        for name in self.names:
            spec = self.wiring.programs[name]
            module, argv = hosted_module(spec)  # type: ignore[misc]  # checked before
            ports = {ref: f"{END_SCHEME}{ref}" for ref in end_refs(spec)}
            argv = [expand(arg, ports, self.run_dir) for arg in argv]
            mod = importlib.import_module(module)
            self._log_to_file(name, getattr(mod, "log", logging.getLogger(module)), t0)
            ends = {ref: endpoints[ref] for ref in ports}
            try:
                with contextlib.chdir(os.path.join(base, spec.cwd or "")):
                    self.programs[name] = mod.hosted(argv, ProgramHost(name, self.clock, ends))
            except (HostError, OSError, ValueError) as e:
                raise BenchError(str(Problem(self.wiring.source, spec.line,
                                             f"programs.{name}", str(e)))) from None

    def _log_to_file(self, name: str, logger: logging.Logger, t0: float) -> None:
        if self.logs is None:
            return
        stream = self.logs.append(f"{name}.log", "a", encoding="utf-8")
        handler = logging.StreamHandler(stream)
        handler.setFormatter(_ClockStamp(self.clock, t0))
        self._handlers.append((logger, handler, logger.propagate, stream))
        logger.addHandler(handler)
        logger.propagate = False  # the program's lines go to its log, not the bench's
        if logger.level == logging.NOTSET or logger.level > logging.INFO:
            logger.setLevel(logging.INFO)

    def start(self) -> None:
        """Start each program now, or ``start_after`` s from now."""
        for name, program in self.programs.items():
            delay = self.wiring.programs[name].start_after
            if delay > 0:
                self._timers.append(self.clock.call_later(delay, self._start, name, program))
            else:
                self._start(name, program)

    def _start(self, name: str, program: HostedProgram) -> None:
        program.start()
        self._started.add(name)
        self.report(f"program {name}: started in-process")

    def stop(self) -> None:
        for timer in self._timers:
            timer.cancel()
        self._timers.clear()
        for name, program in reversed(self.programs.items()):
            if name not in self._started:
                continue
            try:
                program.stop()
            except Exception as e:  # one program's failing stop must not keep the others
                self.report(f"program {name}: stop failed: {type(e).__name__}: {e}")
        self.programs.clear()
        self._started.clear()
        for logger, handler, propagate, stream in self._handlers:
            logger.removeHandler(handler)
            logger.propagate = propagate
            stream.close()
        self._handlers.clear()

    def status(self) -> dict[str, Any]:
        return {name: {"in_process": True, **program.status()}
                for name, program in self.programs.items()}
