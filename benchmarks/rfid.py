"""Floor-tag benchmark (thesis 3.5.2, 5.3.2): reads/s and CPU per PN532 reader, tag figures.

Three tables, each figure with a ratio to a baseline run in the same process:

1. Reads/s per reader at 115200 baud, in simulated time (:class:`core.clock.VirtualClock`):
   a :class:`emulators.rfid_reader.Pn532Device` over a world holding one robot and one tag,
   joined to the MCU's :class:`mcu.kin.rfid.TagReader` (default settings, polled every main
   loop tick as :class:`mcu.kin.core.KinematicCore` does) by two :class:`Pipe`s (a minimal serial line, below)
   (host -> reader, reader -> host). Each time a :class:`~mcu.kin.rfid.TagRead` is reported
   the robot is put away from the tag, and back over it when the reader ends the passage
   (``gone_after`` "no tag" answers), so every cycle is one full tag read
   (InListPassiveTarget + READ 4 + READ 8, parsed) plus the empty polls that end it. The
   bytes of a cycle are counted on the pipes (steady state, between the first and the last
   read); the lower bound of a cycle is max(host bytes, chip bytes) x 10 / 115200 s (full
   duplex), then plus the chip delays the emulator is configured with (ACK per command,
   activation, exchange per READ, and the failed activation attempts of the empty polls).
   Baseline: the same with every emulator delay 0.
2. CPU per reader: ``time.process_time`` of the run over its simulated seconds (and per read
   cycle), against an idle pair (no tag anywhere: every poll is answered ``D5 4B 00``).
3. Tags against odometry (:func:`bench.experiment.rfid.localization`, 3 laps of a 4.2 m
   square, 1 % wheel-diameter error; baseline odometry alone), and the tag trails
   (:func:`bench.experiment.rfid.trail`: right_angle and s_curve, tags-gradient and
   tags-pursuit) against the pheromone-server figures of ``docs/experiments.md``.

    .venv/bin/python benchmarks/rfid.py [--seconds 20]
"""

from __future__ import annotations

import argparse
import math
import os
import time
from dataclasses import dataclass

from common import cpu_seconds  # noqa: F401,E402  (puts the project on sys.path)

from core.clock import VirtualClock  # noqa: E402
from bench.experiment import rfid as exp  # noqa: E402
from core.line import LineSettings  # noqa: E402
from emulators.physics import Pose  # noqa: E402
from emulators.rfid_reader import Pn532Device  # noqa: E402
from emulators.world import World  # noqa: E402
from mcu.kin.config import KinConfig  # noqa: E402
from mcu.kin.rfid import TagReader  # noqa: E402
from wires.pn532 import HSU_BAUD  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
UID = "04A1B2C3D4E5F6"
OFFSET = (0.0, 150.0)          # the left reader's antenna (robot frame, mm)
OVER = (0.0, -OFFSET[1])       # robot position with the antenna over the tag at (0, 0)
AWAY = (0.0, -OFFSET[1] + 500.0)
DELAYS = ("ack_delay", "activation_delay", "retry_cost", "exchange_delay")
ZERO_DELAYS = {k: 0.0 for k in DELAYS}

# docs/experiments.md, "Results": the trails followed with the pheromone server
SERVER = {"right_angle": (60.4, 214.9), "s_curve": (32.4, 58.6)}



class Pipe:
    """One direction of a serial line: bytes arrive after their wire time, in order (the
    retired virtual rig's line, kept here as this benchmark's reference)."""

    def __init__(self, clock: VirtualClock, baud: int, deliver) -> None:
        self.clock, self.baud, self.deliver = clock, baud, deliver
        self.bytes = 0
        self._free = 0.0  # when the line is idle again

    def write(self, data: bytes) -> None:
        if not data:
            return
        self.bytes += len(data)
        start = max(self.clock.now(), self._free)
        self._free = start + len(data) * LineSettings(self.baud).char_time
        self.clock.call_at(self._free, self.deliver, bytes(data))

def render(rows: list[tuple[str, ...]], left: int = 1) -> list[str]:
    """Columns padded to their widest cell; the first ``left`` left-aligned, the rest right."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return ["  ".join(v.rjust(w) if i >= left else v.ljust(w) for i, (v, w) in
                      enumerate(zip(r, widths))).rstrip() for r in rows]


def ratio(a: float, b: float) -> str:
    if not (b > 0 and math.isfinite(a) and math.isfinite(b)):
        return "-"
    r = a / b
    return f"{r:.2g}x" if 0 < r < 0.1 else f"{r:.2f}x"


# --- 1./2. one reader on its two pipes -----------------------------------------------------

@dataclass(frozen=True)
class ReaderRun:
    seconds: float
    cpu_s: float
    reads: int            # TagReads reported
    polls: int            # InListPassiveTarget sent
    steady_reads: int     # read cycles between the first and the last read
    steady_s: float       # simulated time between them
    host_bytes: float     # per read cycle, host -> reader
    chip_bytes: float     # per read cycle, reader -> host
    chip_delay_s: float   # per read cycle: the emulator's configured delays

    @property
    def reads_per_s(self) -> float:
        return self.steady_reads / self.steady_s if self.steady_s > 0 else math.nan

    @property
    def wire_s(self) -> float:
        return max(self.host_bytes, self.chip_bytes) * LineSettings(HSU_BAUD).char_time

    @property
    def cpu_per_s(self) -> float:
        return self.cpu_s / self.seconds

    @property
    def cpu_us_per_cycle(self) -> float:
        """CPU µs per read cycle (per poll when nothing was read)."""
        n = self.reads if self.reads else self.polls
        return self.cpu_s / n * 1e6 if n else math.nan


def reader_run(seconds: float, options: dict, tag: bool = True) -> ReaderRun:
    """One PN532 emulator and one TagReader on two 115200-baud pipes for ``seconds``."""
    clock = VirtualClock()
    tick = KinConfig().tick
    world = World.from_config({
        "room": {"width": 4000, "height": 4000},
        "tags": [{"uid": UID, "at": [0, 0]}] if tag else [],
        "robots": {"robot": {"body": "p3dx", "pose": [*OVER, 0]}}})
    state = world.robots["robot"]
    device = Pn532Device({"robot": "robot", "offset": list(OFFSET), "save": False, **options},
                         world)
    to_chip = Pipe(clock, HSU_BAUD, device.receive)
    reader = TagReader(to_chip.write, "left")
    marks: list[tuple[float, int, int, dict, int, int]] = []

    def heard(data: bytes) -> None:
        reader.feed(data, clock.now())
        if reader.reads:
            marks.append((clock.now(), to_chip.bytes, to_host.bytes, dict(device.stats),
                          reader.stats.polls, reader.stats.detections))
            reader.reads.clear()
            state.pose = Pose(*AWAY, 0.0)       # the tag leaves the field ...
        elif reader.present is None and state.pose.y != OVER[1]:
            state.pose = Pose(*OVER, 0.0)       # ... and comes back once the passage ends

    to_host = Pipe(clock, HSU_BAUD, heard)
    device.attach(to_host, clock)  # type: ignore[arg-type]

    def loop() -> None:
        reader.poll(clock.now())
        clock.call_later(tick, loop)

    clock.call_at(0.0, loop)
    cpu0 = time.process_time()
    clock.run_until(seconds)
    cpu = time.process_time() - cpu0
    device.detach()

    steady, span, host, chip, delay = 0, 0.0, math.nan, math.nan, math.nan
    if len(marks) >= 2:
        (t0, h0, c0, s0, p0, d0), (t1, h1, c1, s1, p1, d1) = marks[0], marks[-1]
        steady, span = len(marks) - 1, t1 - t0
        host, chip = (h1 - h0) / steady, (c1 - c0) / steady
        o = device.options
        empty = ((p1 - p0) - (d1 - d0)) / steady   # polls answered "no tag"
        retries = device.max_retries
        delay = ((s1["acks"] - s0["acks"]) / steady * o["ack_delay"]
                 + (s1["activations"] - s0["activations"]) / steady * o["activation_delay"]
                 + (s1["reads"] - s0["reads"]) / steady * o["exchange_delay"]
                 + empty * (retries * max(o["retry_cost"], 1e-3) + o["retry_cost"]))
    return ReaderRun(seconds, cpu, len(marks), reader.stats.polls, steady, span, host, chip,
                     delay)


def reads_table(seconds: float) -> tuple[list[str], ReaderRun]:
    runs = (("emulator delays as configured", reader_run(seconds, {})),
            ("all emulator delays 0 (baseline)", reader_run(seconds, ZERO_DELAYS)))
    base = runs[1][1]
    head = ("run", "reads", "host B/cycle", "chip B/cycle", "reads/s",
            "wire-time min reads/s (no chip delays)", "with the chip's delays",
            "measured / minimum", "reads/s / baseline")
    rows = [head]
    for name, r in runs:
        bound = r.wire_s + r.chip_delay_s
        rows.append((name, str(r.reads), f"{r.host_bytes:.0f}", f"{r.chip_bytes:.0f}",
                     f"{r.reads_per_s:.1f}", f"{1 / r.wire_s:.1f}", f"{1 / bound:.1f}",
                     ratio(r.reads_per_s, 1 / bound), ratio(r.reads_per_s, base.reads_per_s)))
    lines = render(rows)
    d = Pn532Device.defaults
    s = TagReader(lambda b: None, "x").settings
    lines.append(f"configured delays: ack {d['ack_delay'] * 1e3:g} ms per command, activation "
                 f"{d['activation_delay'] * 1e3:g} ms, exchange {d['exchange_delay'] * 1e3:g} ms "
                 f"per READ, retry {d['retry_cost'] * 1e3:g} ms per failed attempt "
                 f"(max_retries {s.max_retries}); reader poll_every {s.poll_every * 1e3:g} ms, "
                 f"gone_after {s.gone_after}, main-loop tick {KinConfig().tick * 1e3:g} ms")
    lines.append(f"a cycle: 1 poll with the tag + READ 4 + READ 8, then {s.gone_after} "
                 f"empty poll(s) to end the passage; poll pacing alone allows at most "
                 f"{1 / ((1 + s.gone_after) * s.poll_every):.1f} reads/s")
    return lines, runs[0][1]


def cpu_table(seconds: float, busy: ReaderRun) -> list[str]:
    idle = reader_run(seconds, {}, tag=False)
    rows = [("run", "sim s", "CPU s", "CPU s / s per reader", "CPU µs / cycle",
             "CPU / s to baseline"),
            ("a full tag read every cycle", f"{busy.seconds:.0f}", f"{busy.cpu_s:.3f}",
             f"{busy.cpu_per_s:.5f}", f"{busy.cpu_us_per_cycle:.0f} (per read)",
             ratio(busy.cpu_per_s, idle.cpu_per_s)),
            ("idle pair, no tag (baseline)", f"{idle.seconds:.0f}", f"{idle.cpu_s:.3f}",
             f"{idle.cpu_per_s:.5f}", f"{idle.cpu_us_per_cycle:.0f} (per poll)", "1.00x")]
    lines = render(rows)
    lines.append(f"CPU per reader includes both emulators' sides (the PN532 and the MCU "
                 f"driver) and the virtual clock; idle polls: {idle.polls}")
    return lines


# --- 3. localization and trails -------------------------------------------------------------

def localization_table() -> list[str]:
    d = exp.localization(laps=3)
    onto = exp.localization(laps=3, rfid_field=0.0)
    rows = [("pose", "laps", "robot s", "driven m", "max error mm", "final error mm",
             "resets", "final / baseline")]
    for name, r in (("localization: tags (rfid_field 30)", d),
                    ("tags, reset onto the tag (rfid_field 0)", onto)):
        rows.append((name, "3", f"{r.robot_s:.0f}", f"{r.distance_mm / 1000:.1f}",
                     f"{r.tags_max_mm:.0f}", f"{r.tags_final_mm:.0f}", str(r.resets),
                     ratio(r.tags_final_mm, r.odometry_final_mm)))
    rows += [("odometry alone (baseline)", "3", f"{d.robot_s:.0f}",
             f"{d.distance_mm / 1000:.1f}", f"{d.odometry_max_mm:.0f}",
             f"{d.odometry_final_mm:.0f}", "-", "1.00x")]
    lines = render(rows)
    lines.append(f"max error to baseline: {ratio(d.tags_max_mm, d.odometry_max_mm)}")
    return lines


def _mm(v: float | None) -> str:
    return "-" if v is None else f"{v:.1f}"


def trail_table() -> list[str]:
    head = ("trail", "mode", "reached", "robot s", "tags read", "rms xte mm", "max xte mm",
            "rms / server", "max / server")
    rows = [head]
    for name in ("right_angle", "s_curve"):
        rms0, max0 = SERVER[name]
        for mode in ("tags-gradient", "tags-pursuit"):
            t = exp.trail(name, mode, root=ROOT)
            rms = math.nan if t.rms_xte_mm is None else t.rms_xte_mm
            mx = math.nan if t.max_xte_mm is None else t.max_xte_mm
            rows.append((name, mode, "yes" if t.reached else "no", f"{t.robot_s:.1f}",
                         str(t.tags_read), _mm(t.rms_xte_mm), _mm(t.max_xte_mm),
                         ratio(rms, rms0), ratio(mx, max0)))
        rows.append((name, "pheromone server (baseline)", "yes", "-", "-", f"{rms0:.1f}",
                     f"{max0:.1f}", "1.00x", "1.00x"))
    lines = render(rows, left=2)
    lines.append("baseline: docs/experiments.md, Results (benchmarks/scenarios.py), a fixed "
                 "note, not rerun here")
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0,
                    help="simulated seconds per reader run (default 20)")
    args = ap.parse_args()
    print(f"1. Reads/s per reader at {HSU_BAUD} baud, {args.seconds:g} s simulated", flush=True)
    lines, busy = reads_table(args.seconds)
    print("\n".join(lines))
    print()
    print("2. CPU per reader", flush=True)
    print("\n".join(cpu_table(args.seconds, busy)))
    print()
    print("3. Tags against odometry: 3 laps of a 4.2 m square over a 300 mm tag grid, "
          "1 % wheel-diameter error", flush=True)
    print("\n".join(localization_table()))
    print()
    print("   Tag trails (100 mm tag grid), against the pheromone server", flush=True)
    print("\n".join(trail_table()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
