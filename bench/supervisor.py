"""Program supervision: launch the wiring's programs, log them, restart them, stop them.

Each program runs in its own session (process group), with stdout and stderr appended to
``<run-dir>/logs/<name>.log``. ``{ports.<wire>.<end>}`` and ``{run_dir}`` in its command
and environment are expanded to the published paths. A leading ``python`` means the
bench's own interpreter, so programs run in the same environment as the bench.

Restart policy ``on-failure`` restarts a program that exited non-zero or died from a
signal, after a back-off that doubles from ``backoff.initial`` up to ``backoff.max`` and
resets once a run has lasted ``backoff.max``. Stopping sends SIGTERM to the whole group,
then SIGKILL to whatever is left after the grace period.

Programs die with their bench: each gets ``PR_SET_PDEATHSIG`` SIGKILL before it runs, so a
bench that is killed (``kill -9``, a crash) takes them along; nobody would be left to send
the SIGKILL after a grace period. What they started themselves does not get it, so the
bench records every program's group in ``bench.json`` (:meth:`Supervisor.records`), and
the next bench in the run directory kills a group left running (:func:`kill_stale_groups`).
"""

from __future__ import annotations

import asyncio
import ctypes
import os
import signal
import sys
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from core.clock import LoopClock
from bench.config import ProgramSpec
from bench.safefiles import SafeDir
from bench.wiring import expand

PR_SET_PDEATHSIG = 1  # linux/prctl.h
#: How long the bench waits for a stale program group to be gone after its SIGKILL.
STALE_WAIT = 2.0


def _load_prctl() -> Callable[..., int] | None:
    """libc's ``prctl``, looked up once here: the child of a fork must not load anything
    (another thread may hold a lock it would need)."""
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):  # not Linux
        return None
    prctl.argtypes = [ctypes.c_int] + [ctypes.c_ulong] * 4
    prctl.restype = ctypes.c_int
    return prctl


_PRCTL = _load_prctl()


def die_with(parent: int) -> Callable[[], None]:
    """A ``preexec_fn``: the child gets SIGKILL when ``parent`` dies, and ends at once if
    ``parent`` is gone already. (The kernel ties the signal to the thread that forked:
    the event loop's, which lives as long as the bench.)"""
    def preexec() -> None:
        if _PRCTL is not None:
            _PRCTL(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        if os.getppid() != parent:  # the bench died before prctl: nobody will signal us
            os._exit(1)
    return preexec


@dataclass
class ProgramState:
    spec: ProgramSpec
    argv: list[str]
    env: dict[str, str]
    log: str
    process: asyncio.subprocess.Process | None = None
    starts: int = 0
    last_rc: int | None = None
    watcher: asyncio.Task | None = field(default=None, repr=False)

    @property
    def pid(self) -> int | None:
        return self.process.pid if self.process and self.process.returncode is None else None


def is_python(arg: str) -> bool:
    """Whether a command's first word means the bench's own interpreter."""
    return arg in ("python", "python3")


def resolve_command(spec: ProgramSpec, ports: Mapping[str, str], run_dir: str) -> list[str]:
    argv = [expand(arg, ports, run_dir) for arg in spec.cmd]
    if argv and is_python(argv[0]):
        argv[0] = sys.executable
    return argv


class Supervisor:
    def __init__(self, programs: Mapping[str, ProgramSpec], ports: Mapping[str, str],
                 run_dir: str, base_dir: str, clock: LoopClock,
                 report: Callable[[str], None] = print, grace: float = 3.0,
                 logs: SafeDir | None = None) -> None:
        """``logs``: the run directory's ``logs`` folder held open (else opened here)."""
        self._clock = clock
        self._report = report
        self._grace = grace
        self._base_dir = base_dir
        self._stopping = False
        self._own_logs = logs is None
        self._logs = logs if logs is not None else SafeDir.open(os.path.join(run_dir, "logs"))
        #: called after each start, once the program's pid is known (the runner records
        #: the groups in bench.json)
        self.on_start: Callable[[], None] | None = None
        self.programs: dict[str, ProgramState] = {}
        for name, spec in programs.items():
            env = {**os.environ, "PRABENCH_RUN_DIR": run_dir,
                   **{k: expand(v, ports, run_dir) for k, v in spec.env.items()}}
            self.programs[name] = ProgramState(
                spec, resolve_command(spec, ports, run_dir), env,
                os.path.join(run_dir, "logs", f"{name}.log"))

    async def start(self) -> None:
        for state in self.programs.values():
            state.watcher = asyncio.create_task(self._watch(state), name=state.spec.name)

    async def _spawn(self, state: ProgramState) -> None:
        cwd = os.path.join(self._base_dir, state.spec.cwd or "")
        with self._logs.append(os.path.basename(state.log)) as log:
            log.write(f"--- start {state.starts + 1}: {' '.join(state.argv)}\n".encode())
            log.flush()
            # a session of its own: stopping signals the whole group
            state.process = await asyncio.create_subprocess_exec(
                *state.argv, stdin=asyncio.subprocess.DEVNULL, stdout=log,
                stderr=asyncio.subprocess.STDOUT, cwd=cwd, env=state.env,
                start_new_session=True, preexec_fn=die_with(os.getpid()))
        state.starts += 1
        self._report(f"program {state.spec.name}: started (pid {state.process.pid})")
        if self.on_start is not None:
            self.on_start()

    async def _watch(self, state: ProgramState) -> None:
        spec = state.spec
        backoff = spec.backoff_initial
        if spec.start_after > 0:
            await self._clock.sleep(spec.start_after)
        while not self._stopping:
            try:
                await self._spawn(state)
            except OSError as e:
                self._report(f"program {spec.name}: cannot start: {e}")
                rc, ran = 127, 0.0
            else:
                started = self._clock.now()
                rc = await state.process.wait()  # type: ignore[union-attr]
                ran = self._clock.now() - started
            state.last_rc = rc
            if self._stopping:
                break
            how = f"exited with status {rc}" if rc >= 0 else f"killed by signal {-rc}"
            if spec.restart != "on-failure" or rc == 0:
                self._report(f"program {spec.name}: {how}")
                break
            if ran >= spec.backoff_max:
                backoff = spec.backoff_initial
            self._report(f"program {spec.name}: {how}; restarting in {backoff:g} s")
            await self._clock.sleep(backoff)
            backoff = min(backoff * 2, spec.backoff_max)

    def status(self) -> dict[str, dict]:
        return {name: {"pid": s.pid, "starts": s.starts, "last_rc": s.last_rc}
                for name, s in self.programs.items()}

    def records(self) -> dict[str, dict[str, Any]]:
        """The running programs' groups, for ``bench.json``: ``{name: {"pid", "pgid",
        "start"}}`` (``start``: the leader's start time, which tells a reused pid)."""
        return {name: {"pid": s.pid, "pgid": s.pid, "start": start_time(s.pid)}
                for name, s in self.programs.items() if s.pid is not None}

    async def stop(self) -> None:
        """SIGTERM every program group, SIGKILL after the grace period, reap all."""
        self._stopping = True
        running = [s for s in self.programs.values() if s.pid is not None]
        for state in running:
            _signal_group(state.process.pid, signal.SIGTERM)  # type: ignore[union-attr]
        waits = [asyncio.ensure_future(s.process.wait()) for s in running]  # type: ignore
        if waits:
            _, pending = await asyncio.wait(waits, timeout=self._grace)
            for state in running:
                if state.process.returncode is None:  # type: ignore[union-attr]
                    self._report(f"program {state.spec.name}: no exit after SIGTERM, killing")
            for state in running:
                _signal_group(state.process.pid, signal.SIGKILL)  # type: ignore[union-attr]
            if pending:
                await asyncio.wait(pending)
        for state in self.programs.values():
            if state.watcher is not None:
                state.watcher.cancel()
        await asyncio.gather(*(s.watcher for s in self.programs.values() if s.watcher),
                             return_exceptions=True)
        if self._own_logs:
            self._logs.close()


def _signal_group(pid: int, sig: signal.Signals) -> None:
    try:
        os.killpg(pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


# --- the groups a killed bench left behind ---

def _stat_fields(pid: int) -> list[str] | None:
    """``/proc/PID/stat`` from field 3 (state) on; None if there is no such process."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            text = f.read().decode("ascii", "replace")
    except OSError:
        return None
    return text[text.rfind(")") + 2:].split()  # the name in (...) may hold anything


def start_time(pid: int) -> int | None:
    """When process ``pid`` started (clock ticks since boot), to tell it from a later
    process given the same pid; None if it is gone."""
    fields = _stat_fields(pid)
    return int(fields[19]) if fields and len(fields) > 19 else None


def group_members(pgid: int) -> list[int]:
    """The live processes (zombies left out) of process group ``pgid``."""
    members = []
    for entry in os.listdir("/proc"):
        if entry.isdigit() and (fields := _stat_fields(int(entry))) and len(fields) > 2:
            if int(fields[2]) == pgid and fields[0] not in ("Z", "X"):
                members.append(int(entry))
    return members


async def kill_stale_groups(records: Any) -> list[str]:
    """SIGKILL the program groups of ``records`` (``bench.json``'s ``programs`` of a
    bench that is gone) that still have live processes, and wait until they are gone
    (:data:`STALE_WAIT`); ``name (pgid N)`` for each one signalled. A group whose leader
    started at another time than the recorded one is someone else's, reusing the pid,
    and is left alone; so are this process's own group and pid 1."""
    if not isinstance(records, dict):
        return []
    killed: list[int] = []
    said: list[str] = []
    for name, rec in records.items():
        try:
            pgid, start = int(rec["pgid"]), rec.get("start")
        except (KeyError, TypeError, ValueError, AttributeError):
            continue
        if pgid <= 1 or pgid == os.getpgrp():
            continue
        leader = start_time(pgid)
        if leader is not None and start is not None and leader != start:
            continue
        if not group_members(pgid):
            continue
        try:
            os.killpg(pgid, signal.SIGKILL)
        except ProcessLookupError:
            continue
        except PermissionError:
            said.append(f"{name} (pgid {pgid}: not permitted to kill it)")
            continue
        killed.append(pgid)
        said.append(f"{name} (pgid {pgid})")
    loop = asyncio.get_running_loop()
    deadline = loop.time() + STALE_WAIT
    while any(map(group_members, killed)) and loop.time() < deadline:
        await asyncio.sleep(0.02)
    return said
