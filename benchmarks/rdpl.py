"""RDPL virtual machine benchmark: time per function against the thesis's AVR.

1. Scan time of a 500-function program with a realistic mix (logic 40 %, timers 12 %,
   counters 10 %, comparators 13 %, flip-flops 8 %, stores 10 %, arithmetic 5 %, EVENT and
   MOVE 1 % each) over changing inputs, one 10 ms tick per scan: mean, median and p99 µs
   per scan and mean µs per function, for the compiled engine (both compat modes) and
   the plain interpreter; the ratio of each to the 0.4 ms per function measured on the
   decision MCU (thesis L5134-5158), and compiled / interpreted.
2. Load time: ``compile_source`` of an 800-function source (the thesis's EEPROM limit,
   L5136-5138) and ``Machine(...)`` on the binary (``decode_program`` + code generation).

    python benchmarks/rdpl.py [--scans 3000] [--functions 500] [--seed 1]
"""

from __future__ import annotations

import argparse
import random

import numpy as np

from common import cpu_seconds  # noqa: E402  (puts the project on sys.path)

from core.clock import MonotonicClock  # noqa: E402
from mcu.rdpl import isa  # noqa: E402
from mcu.rdpl.compiler import compile_source  # noqa: E402
from mcu.rdpl.vm import Machine  # noqa: E402

CLOCK = MonotonicClock()
THESIS_US_PER_FUNCTION = 400.0   # "timpul mediu (măsurat) ... 0.4ms" (L5150-5152)
THESIS_CYCLE_MS = 200.0          # cycle limit of 7.3 (L5148)

BOOLS = ([f"I{n}" for n in range(16)] + [f"NI{n}" for n in range(8)]
         + [f"YTMR{n}" for n in range(32)] + [f"S{n}" for n in range(8)])
INTS = [f"A{n}" for n in range(8)] + [f"M{n}" for n in range(8)]
MIX = [("logic", 40), ("FF", 8), ("TIMER", 12), ("COUNTER", 10), ("DCOMP", 5),
       ("ACOMP", 8), ("STC", 5), ("STIC", 5), ("OPER", 3), ("MUL", 2), ("EVENT", 1),
       ("MOVE", 1)]
SHORT_MIX = [("logic", 10), ("FF", 12), ("COUNTER", 12), ("DCOMP", 10), ("ACOMP", 25),
             ("STC", 10), ("STIC", 8), ("MUL", 5), ("EVENT", 8)]
"""For the 800-function source: 4- and 5-byte functions, so 800 fit in 4 KB."""


def source_line(kind: str, n: int, rng: random.Random) -> str:
    """One function of the mix; the ``n``-th function writes Y(n % 96) or M(n % 8)."""
    y = f"Y{n % 96}"
    flags = BOOLS + [f"Y{rng.randrange(96)}" for _ in range(8)]

    def b() -> str:
        return rng.choice(flags)

    def i() -> str:
        return rng.choice(INTS)

    edge = rng.choice(["RISE", "FALL"])
    if kind == "logic":
        ops = [b() for _ in range(rng.randint(2, 4))]
        tie = "1L" if rng.random() < 0.5 else "0L"
        fn = {"1L": rng.choice(["AND", "NAND"]), "0L": rng.choice(["OR", "NOR", "XOR"])}[tie]
        return f"{fn} {y},{','.join(ops + [tie] * (4 - len(ops)))}"
    if kind == "FF":
        return f"FF {y},{b()},{b()},{rng.randint(0, 1)}"
    if kind == "TIMER":
        if rng.random() < 0.2:
            mode, edge = "OSC", rng.choice(["LOW", "HIGH"])
        else:
            mode, edge = "MONO", rng.choice(["RISE", "FALL", "LOW", "HIGH"])
        return f"TIMER {rng.randrange(32)},{mode},{b()},{edge},{rng.randint(1, 50)}"
    if kind == "COUNTER":
        return f"COUNTER M{n % 8},{rng.choice(['UP', 'DOWN', b()])},{b()},{edge}"
    if kind == "DCOMP":
        return f"DCOMP {y},{i()},{i()},${rng.randrange(256):02X}"
    if kind == "ACOMP":
        return f"ACOMP {y},{i()},{i()}"
    if kind == "STC":
        return f"STC M{n % 8},{i()},{b()},{edge}"
    if kind == "STIC":
        return f"STIC {rng.choice(['M' + str(n % 8), 'STATUS'])},{rng.randrange(256)},{b()},{edge}"
    if kind == "OPER":
        return f"OPER M{n % 8},M{(n + 1) % 8},{i()},{i()},{rng.choice(['ADD', 'SUB'])}"
    if kind == "MUL":
        return f"MUL M{n % 8},M{(n + 1) % 8},{i()},{i()}"
    if kind == "EVENT":
        return f"EVENT {rng.randrange(16)},{b()},{edge}"
    if kind == "MOVE":
        return f"MOVE {b()},{rng.randint(-5000, 5000)},{rng.randint(-5000, 5000)}," \
               f"{rng.randint(-180, 180)},RISE"
    raise ValueError(kind)


def make_source(functions: int, mix: list[tuple[str, int]], seed: int) -> str:
    rng = random.Random(seed)
    kinds = rng.choices([k for k, _ in mix], [w for _, w in mix], k=functions)
    kinds.sort(key=lambda kind: kind == "MOVE")   # MOVEs last, as in Fig 4.5
    return "\n".join(source_line(kind, n, rng) for n, kind in enumerate(kinds)) + "\n"


def build(source: str) -> bytes:
    result = compile_source(source)
    if not result.ok:
        raise SystemExit("\n".join(e.format("<benchmark>") for e in result.errors[:5]))
    return result.code


def time_scans(code: bytes, scans: int, compat: str, engine: str, seed: int) -> np.ndarray:
    """Seconds per scan; each scan gets new inputs (a few bits flip) and one tick."""
    rng = random.Random(seed)
    m = Machine(code, compat=compat, engine=engine)
    times = np.empty(scans)
    mask = 0
    for k in range(scans):
        mask ^= 1 << rng.randrange(16)
        m.set_inputs(mask)
        m.set_analog(k % 8, rng.randrange(256))
        t0 = CLOCK.now()
        m.scan()
        times[k] = CLOCK.now() - t0
        m.tick()
    return times


def executed(code: bytes, compat: str) -> int:
    """Functions one scan runs: all of them, or in thesis mode up to the first MOVE
    (``next()`` goes back to offset 0 after it, L7414)."""
    body = isa.decode_program(code)[1:-1]
    if compat == "thesis":
        moves = [k for k, ins in enumerate(body) if ins.spec.mnemonic == "MOVE"]
        if moves:
            return moves[0] + 1
    return len(body)


def scan_speed(functions: int, scans: int, seed: int) -> None:
    code = build(make_source(functions, MIX, seed))
    n = len(isa.decode_program(code)) - 2
    print(f"{n}-function program, {len(code)} bytes ({len(code) / n:.2f} bytes per function)")
    print(f"{'engine':>22} {'scans':>6} {'run':>4} {'mean us':>9} {'p50 us':>9} "
          f"{'p99 us':>9} {'us/function':>12} {'AVR/this':>9}")
    means = {}
    for compat, engine, count in (("intended", "compiled", scans), ("thesis", "compiled", scans),
                                  ("intended", "interpreted", max(50, scans // 10)),
                                  ("thesis", "interpreted", max(50, scans // 10))):
        run = executed(code, compat)
        cpu0 = cpu_seconds()
        t = time_scans(code, count, compat, engine, seed)
        cpu = cpu_seconds() - cpu0
        per_function = t.mean() * 1e6 / run
        means[(compat, engine)] = per_function
        print(f"{engine + ' ' + compat:>22} {count:>6} {run:>4} {t.mean() * 1e6:>9.1f} "
              f"{np.median(t) * 1e6:>9.1f} {np.percentile(t, 99) * 1e6:>9.1f} "
              f"{per_function:>12.3f} {THESIS_US_PER_FUNCTION / per_function:>8.0f}x"
              f"   (cpu {cpu:.2f} s)")
    fast = means[("intended", "compiled")]
    slow = means[("intended", "interpreted")]
    print(f"compiled vs interpreted: {slow / fast:.1f}x faster (intended), "
          f"{means[('thesis', 'interpreted')] / means[('thesis', 'compiled')]:.1f}x (thesis)")
    print(f"functions per "
          f"{THESIS_CYCLE_MS:.0f} ms cycle: compiled {THESIS_CYCLE_MS * 1e3 / fast:,.0f}, "
          f"interpreted {THESIS_CYCLE_MS * 1e3 / slow:,.0f}, AVR "
          f"{THESIS_CYCLE_MS * 1e3 / THESIS_US_PER_FUNCTION:.0f}")


def load_time(seed: int, repeats: int = 5) -> None:
    source = make_source(800, SHORT_MIX, seed)
    compile_times, load_times = [], []
    for _ in range(repeats):
        t0 = CLOCK.now()
        code = build(source)
        t1 = CLOCK.now()
        Machine(code)
        t2 = CLOCK.now()
        compile_times.append(t1 - t0)
        load_times.append(t2 - t1)
    print(f"\n800-function source ({len(source.splitlines())} lines, {len(code)}-byte image):")
    print(f"  compile_source          {np.median(compile_times) * 1e3:8.1f} ms median "
          f"of {repeats}")
    print(f"  Machine() (decode+gen)  {np.median(load_times) * 1e3:8.1f} ms median "
          f"of {repeats}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scans", type=int, default=3000, help="scans of the compiled engine")
    p.add_argument("--functions", type=int, default=500)
    p.add_argument("--seed", type=int, default=1)
    args = p.parse_args()
    scan_speed(args.functions, args.scans, args.seed)
    load_time(args.seed)


if __name__ == "__main__":
    main()
