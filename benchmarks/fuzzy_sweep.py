"""Fuzzy-constant sweep: the tuning of the trail controller's ME, MED, L and H.

For every combination of me ∈ {40, 80, 120}, med ∈ {30, 90, 200} and (low, high) ∈
{(200, 400), (150, 450)} (mid 300 mm/s), the four trail scenarios (straight, right_angle,
s_curve, arbitrary) run on the panel in virtual time with the scenario's kinematic configuration's
fuzzy parameters replaced. One row per combination: the constants, per scenario whether
the last goal was reached (Y/n) and the rms cross-track error (mm), the worst rms, and the
row's total CPU. The row equal to the defaults (``FuzzyParams()``) is marked ``*``; it is
the baseline, run in the same process: "ratio to default" = the row's CPU / the default
row's CPU. ``--quick`` runs only the default row and two neighbours (a smoke run).

    .venv/bin/python benchmarks/fuzzy_sweep.py [--quick] [--scenarios straight,s_curve]
"""

from __future__ import annotations

import argparse
import itertools
from dataclasses import fields, replace

from common import cpu_seconds  # noqa: F401,E402  (puts the project on sys.path)

from bench.experiment.run import find, run  # noqa: E402
from bench.experiment.spec import Scenario, load_scenario  # noqa: E402
from mcu.kin.fuzzy import FuzzyParams  # noqa: E402

TRAILS = ("straight", "right_angle", "s_curve", "arbitrary")
ME = (40, 80, 120)
MED = (30, 90, 200)
LOW_HIGH = ((200, 400), (150, 450))
MID = 300


def grid() -> list[FuzzyParams]:
    return [FuzzyParams(low=low, mid=MID, high=high, me=me, med=med)
            for me, med, (low, high) in itertools.product(ME, MED, LOW_HIGH)]


def quick_grid() -> list[FuzzyParams]:
    """The default row and two neighbours (the next ME, the next MED)."""
    d = FuzzyParams()
    return [d, replace(d, me=ME[(ME.index(d.me) + 1) % len(ME)]),
            replace(d, med=MED[(MED.index(d.med) + 1) % len(MED)])]


def run_row(scenarios: list[Scenario], params: FuzzyParams) -> tuple[list[tuple], float]:
    """(reached, rms xte) per scenario and the CPU s of all the runs."""
    cells, cpu = [], 0.0
    for sc in scenarios:
        # run() builds a fresh world per run, so the Scenario can be reused
        swept = sc.with_settings(*(f"fuzzy.{f.name}={getattr(params, f.name)}"
                                   for f in fields(FuzzyParams)))
        outcome = run(swept)
        cells.append((bool(outcome.metrics.get("reached")), outcome.metrics.get("rms_xte_mm")))
        cpu += outcome.cpu_s
    return cells, cpu


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true",
                    help="only the default row and two neighbours")
    ap.add_argument("--scenarios", default=",".join(TRAILS),
                    help=f"comma-separated trail scenarios (default: {','.join(TRAILS)})")
    args = ap.parse_args()
    scenarios = [load_scenario(find(n)) for n in args.scenarios.split(",") if n]
    default = FuzzyParams()
    rows = quick_grid() if args.quick else grid()
    if default in rows:  # the baseline first, so every row can be compared with it
        rows.remove(default)
    rows.insert(0, default)

    head = f"  {'me':>4} {'med':>4} {'low':>4} {'mid':>4} {'high':>4}"
    for sc in scenarios:
        head += f"  {sc.name[:11]:>11} {'rms':>6}"
    head += f"  {'worst rms':>9} {'CPU s':>6}  ratio to default"
    print(f"fuzzy sweep over {', '.join(sc.name for sc in scenarios)}; '*' = FuzzyParams() "
          "defaults; rms = rms cross-track error, mm")
    print(head, flush=True)
    base_cpu = None
    results = []
    for params in rows:
        cells, cpu = run_row(scenarios, params)
        if base_cpu is None:
            base_cpu = cpu
        rms = [r for _, r in cells if r is not None]
        worst = max(rms) if rms else None
        results.append((params, cells, worst, cpu))
        line = ("* " if params == default else "  ") + (
            f"{params.me:>4} {params.med:>4} {params.low:>4} {params.mid:>4} {params.high:>4}")
        for reached, r in cells:
            line += f"  {'Y' if reached else 'n':>11} {'-' if r is None else f'{r:.1f}':>6}"
        line += f"  {'-' if worst is None else f'{worst:.1f}':>9} {cpu:>6.2f}"
        line += f"  {cpu / base_cpu:.2f}x" if base_cpu > 0 else "  -"
        print(line, flush=True)
    ok = [(w, p) for p, cells, w, _ in results if w is not None and all(c[0] for c in cells)]
    if ok:
        w, p = min(ok, key=lambda t: t[0])
        print(f"best worst-rms with every goal reached: me={p.me} med={p.med} low={p.low} "
              f"high={p.high}: {w:.1f} mm" + (" (the defaults)" if p == default else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
