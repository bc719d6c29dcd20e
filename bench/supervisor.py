"""Program supervision: launch the wiring's programs, log them, restart them, stop them.

Each program runs in its own session (process group), with stdout and stderr appended to
``<run-dir>/logs/<name>.log``. ``{ports.<wire>.<end>}`` and ``{run_dir}`` in its command
and environment are expanded to the published paths. A leading ``python`` means the
bench's own interpreter, so programs run in the same environment as the bench.

Restart policy ``on-failure`` restarts a program that exited non-zero or died from a
signal, after a back-off that doubles from ``backoff.initial`` up to ``backoff.max`` and
resets once a run has lasted ``backoff.max``. Stopping sends SIGTERM to the whole group,
then SIGKILL to whatever is left after the grace period.
"""

from __future__ import annotations

import asyncio
import os
import signal
import sys
from dataclasses import dataclass, field
from typing import Callable, Mapping

from bench.clock import LoopClock
from bench.config import ProgramSpec
from bench.wiring import expand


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


def resolve_command(spec: ProgramSpec, ports: Mapping[str, str], run_dir: str) -> list[str]:
    argv = [expand(arg, ports, run_dir) for arg in spec.cmd]
    if argv and argv[0] in ("python", "python3"):
        argv[0] = sys.executable
    return argv


class Supervisor:
    def __init__(self, programs: Mapping[str, ProgramSpec], ports: Mapping[str, str],
                 run_dir: str, base_dir: str, clock: LoopClock,
                 report: Callable[[str], None] = print, grace: float = 3.0) -> None:
        self._clock = clock
        self._report = report
        self._grace = grace
        self._base_dir = base_dir
        self._stopping = False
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
        with open(state.log, "ab") as log:
            log.write(f"--- start {state.starts + 1}: {' '.join(state.argv)}\n".encode())
            log.flush()
            state.process = await asyncio.create_subprocess_exec(
                *state.argv, stdin=asyncio.subprocess.DEVNULL, stdout=log,
                stderr=asyncio.subprocess.STDOUT, cwd=cwd, env=state.env,
                start_new_session=True)
        state.starts += 1
        self._report(f"program {state.spec.name}: started (pid {state.process.pid})")

    async def _watch(self, state: ProgramState) -> None:
        spec = state.spec
        backoff = spec.backoff_initial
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


def _signal_group(pid: int, sig: signal.Signals) -> None:
    try:
        os.killpg(pid, sig)
    except (ProcessLookupError, PermissionError):
        pass
