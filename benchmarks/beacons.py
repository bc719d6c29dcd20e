"""Beacon benchmark (thesis 3.5.1): accuracy, odometry drift and receiver CPU per strobe cycle.

Three tables, each figure with a ratio to a baseline run in the same process:

1. Accuracy (:func:`bench.experiment.beacons.accuracy`): range and single-beacon fix errors
   over random poses with the MCU's temperature wrong by up to 5 °C and the 60° azimuth
   gate. Baselines: the exact temperature (0 °C error), and no gate (90°) to show what the
   gate buys. Beside it, the published figures of comparable systems and the goal
   "fix <= 10 cm at 95 % within 5 m of a beacon". The default 20 poses are run, plus 400
   poses for a firmer p95 (the verdict is taken on the 400).
2. Odometry drift (:func:`bench.experiment.beacons.drift`): two laps of a 4 m square with a
   1 % wheel-diameter error (thesis Fig 3.2), beacon-fused estimate against odometry alone
   (baseline: the same wiring with ``localization: odometry``).
3. CPU per strobe cycle: the receiver board's model of three bursts
   (:func:`emulators.dtmf_beacons.measure`, baseline) against the same with waveform mode
   (each burst synthesized at its SNR and decoded by
   :class:`emulators.dtmf_waveform.Mt8870Model`).

    .venv/bin/python benchmarks/beacons.py [--poses 20] [--seed 1] [--cycles 200]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from common import cpu_seconds  # noqa: F401,E402  (puts the project on sys.path)

from bench.experiment import beacons as exp  # noqa: E402
from emulators import acoustics, dtmf_waveform, mt8870  # noqa: E402
from emulators.dtmf_beacons import measure  # noqa: E402
from emulators.physics import Pose  # noqa: E402
from mcu import localization as loc  # noqa: E402

GOAL_MM = 100.0      # fix error at 95 % ...
GOAL_WITHIN = 5000.0  # ... within this distance of a beacon
FIRM_POSES = 400

PEERS = (
    ("Cricket (Priyantha et al., MobiCom 2000)", "range ~1 cm up to 3.5 m, 2 cm to 10.5 m"),
    ("Active Bat (Ward, Hopper et al.)", "position 9 cm at 95 % (5 cm at 50 %)"),
    ("Marvelmind Indoor GPS (manual)", "range +/-2 cm with the right speed of sound"),
)


def render(rows: list[tuple[str, ...]], left: int = 1) -> list[str]:
    """Columns padded to their widest cell; the first ``left`` left-aligned, the rest right."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    return ["  ".join(v.rjust(w) if i >= left else v.ljust(w) for i, (v, w) in
                      enumerate(zip(r, widths))).rstrip() for r in rows]


def ratio(a: float, b: float) -> str:
    return f"{a / b:.2f}x" if b > 0 and math.isfinite(a) and math.isfinite(b) else "-"


# --- 1. accuracy --------------------------------------------------------------------------

def accuracy_table(poses: int, seed: int) -> tuple[list[str], exp.Accuracy]:
    runs: list[tuple[str, int, exp.Accuracy]] = []
    for n in (poses, FIRM_POSES) if poses != FIRM_POSES else (poses,):
        runs.append(("±5 °C, gate 60°", n, exp.accuracy(n, seed, temp_error_c=5.0,
                                                          max_azimuth_deg=60)))
        runs.append(("exact T, gate 60° (baseline)", n,
                     exp.accuracy(n, seed, temp_error_c=0.0, max_azimuth_deg=60)))
        runs.append(("±5 °C, no gate (90°)", n, exp.accuracy(n, seed, temp_error_c=5.0,
                                                               max_azimuth_deg=90)))
    head = ("run", "poses", "ranges", "range med mm", "range p95 mm", "fixes",
            "fix med mm", "fix p95 mm", "fix p95 / baseline")
    rows = [head]
    for i, (name, n, a) in enumerate(runs):
        base = runs[i - i % 3 + 1][2]
        rows.append((name, str(n), str(a.ranges), f"{a.range_median_mm:.0f}",
                     f"{a.range_p95_mm:.0f}", str(a.fixes), f"{a.fix_median_mm:.0f}",
                     f"{a.fix_p95_mm:.0f}", ratio(a.fix_p95_mm, base.fix_p95_mm)))
    firm = runs[-3][2]
    return render(rows), firm


def peers_table(firm: exp.Accuracy, poses: int) -> list[str]:
    rows = [("system", "published accuracy")] + [p for p in PEERS]
    rows.append(("this bench (±5 °C, gate 60°)",
                 f"range {firm.range_median_mm / 10:.0f} cm median / "
                 f"{firm.range_p95_mm / 10:.0f} cm p95; fix {firm.fix_median_mm / 10:.0f} cm "
                 f"median / {firm.fix_p95_mm / 10:.0f} cm p95 ({poses} poses)"))
    ok = firm.fix_p95_mm <= GOAL_MM
    lines = render(rows, left=2)
    lines.append(f"goal: fix <= {GOAL_MM / 10:.0f} cm at 95 % within {GOAL_WITHIN / 1000:.0f} m "
                 f"of a beacon: {firm.fix_p95_mm / 10:.1f} cm -> {'PASS' if ok else 'FAIL'}")
    return lines


# --- 2. drift -----------------------------------------------------------------------------

def drift_table(seed: int) -> list[str]:
    fused = exp.drift(laps=2, localization="beacons", seed=seed)
    odo = exp.drift(laps=2, localization="odometry", seed=seed)
    head = ("run", "laps", "robot s", "driven m", "est max mm", "est final mm",
            "odo max mm", "odo final mm", "fixes", "final / baseline")
    rows = [head]
    for name, d in (("localization: beacons", fused), ("localization: odometry (baseline)",
                                                       odo)):
        rows.append((name, str(d.laps), f"{d.robot_s:.0f}", f"{d.distance_mm / 1000:.1f}",
                     f"{d.fused_max_mm:.0f}", f"{d.fused_final_mm:.0f}",
                     f"{d.odometry_max_mm:.0f}", f"{d.odometry_final_mm:.0f}", str(d.fixes),
                     ratio(d.fused_final_mm, odo.fused_final_mm)))
    return render(rows)


# --- 3. CPU per strobe cycle --------------------------------------------------------------

def strobe_cycles(cycles: int, seed: int, waveform: bool) -> tuple[float, int]:
    """CPU µs per strobe cycle (three bursts through the receiver model), and detections."""
    rng = np.random.default_rng(seed)
    specs = exp.beacon_specs()
    settings = acoustics.AcousticSettings()
    timing = mt8870.Mt8870Timing()
    bmap = loc.BeaconMap({b.key: (b.x, b.y) for b in specs}, tuple(b.key for b in specs))
    segments = np.zeros((0, 4))
    model = dtmf_waveform.Mt8870Model()
    half = exp.ROOM_MM / 2 - 400
    poses = [Pose(float(rng.uniform(-half, half)), float(rng.uniform(-half, half)),
                  float(rng.uniform(-math.pi, math.pi))) for _ in range(cycles)]
    emits = [loc.strobe_time(b.key, bmap) + bmap.fire_latency_s for b in specs]
    found = 0
    cpu0 = time.process_time()
    for pose in poses:
        for spec, t_emit in zip(specs, emits):
            got = measure(spec, pose, t_emit, 0.1, segments, settings, timing, rng)
            if got is None or got[0] is None:
                continue
            event = got[0]
            if waveform:
                signal = dtmf_waveform.synthesize(spec.key, 0.1, snr_db=event.snr_db, rng=rng)
                if [d.key for d in model.decode(signal)] != [spec.key]:
                    continue
            found += 1
    return (time.process_time() - cpu0) / cycles * 1e6, found


def cpu_table(cycles: int, seed: int) -> list[str]:
    base_us, base_n = strobe_cycles(cycles, seed, waveform=False)
    wave_us, wave_n = strobe_cycles(cycles, seed, waveform=True)
    rows = [("receiver model", "cycles", "detections", "CPU µs / cycle", "ratio to baseline"),
            ("timing model (baseline)", str(cycles), str(base_n), f"{base_us:.0f}", "1.00x"),
            ("+ waveform decode", str(cycles), str(wave_n), f"{wave_us:.0f}",
             ratio(wave_us, base_us))]
    lines = render(rows)
    lines.append("a strobe cycle is 3 beacons x 150 ms = 450 ms of robot time: waveform mode "
                 f"costs {wave_us / 4500:.2f} % of one CPU at real time")
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=20, help="random poses (default 20)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--cycles", type=int, default=200, help="strobe cycles timed (default 200)")
    args = ap.parse_args()

    print(f"1. Accuracy: 3 beacons in a 6 x 6 m room, beacons within "
          f"{GOAL_WITHIN / 1000:.0f} m, seed {args.seed}")
    lines, firm = accuracy_table(args.poses, args.seed)
    print("\n".join(lines))
    print()
    print("\n".join(peers_table(firm, max(args.poses, FIRM_POSES))))
    print()
    print("2. Odometry drift: 2 laps of a 4 m square, 1 % wheel-diameter error "
          "(thesis Fig 3.2)", flush=True)
    print("\n".join(drift_table(args.seed)))
    print()
    print(f"3. CPU per strobe cycle (3 bursts), {args.cycles} cycles", flush=True)
    print("\n".join(cpu_table(args.cycles, args.seed)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
