"""Beacon localization experiments (thesis 3.5.1): static accuracy and odometry drift.

``accuracy`` places the robot at random poses in a room with beacons and runs each burst
through the same models the receiver board uses (:func:`emulators.dtmf_beacons.measure`:
acoustics, the MT8870's StD timing, the ITD timer), then the MCU's localization
(:mod:`mcu.localization`) with a temperature the MCU gets wrong by up to ``temp_error_c``.
It reports the range error, the single-beacon fix error (eq. 3.16, front/back told by the
true position as odometry would) and the trilateration error from three ranges.

``drift`` drives the robot on the panel in virtual time round a square loop with a wheel-diameter error (the 1 %
of thesis Fig 3.2) while the base station strobes the beacons after every frame to the
robot, and compares the MCU's fused pose and odometry alone against the truth.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass

import numpy as np

from emulators import acoustics, mt8870
from emulators.dtmf_beacons import measure
from emulators.physics import Pose
from emulators.world import World
from mcu import localization as loc

ROOM_MM = 6000.0
BEACONS = (("1", -2900.0, -2900.0, 45.0), ("5", 2900.0, -2900.0, 135.0),
           ("9", 0.0, 2900.0, 270.0))


@dataclass(frozen=True)
class Accuracy:
    ranges: int
    range_median_mm: float
    range_p95_mm: float
    fixes: int
    fix_median_mm: float
    fix_p95_mm: float
    trilaterations: int
    tri_median_mm: float
    tri_p95_mm: float


def _stats(errors: list[float]) -> tuple[float, float]:
    if not errors:
        return math.nan, math.nan
    return float(np.median(errors)), float(np.percentile(errors, 95))


def beacon_specs() -> list[acoustics.BeaconSpec]:
    return [acoustics.BeaconSpec(f"b{i + 1}", x, y, key, heading_deg=h, address=i + 1)
            for i, (key, x, y, h) in enumerate(BEACONS)]


def accuracy(poses: int = 20, seed: int = 1, temp_error_c: float = 5.0,
             within_mm: float = 5000.0, true_temp_c: float = 20.0,
             max_azimuth_deg: float = 60.0) -> Accuracy:
    """Errors over ``poses`` random robot poses (beacons within ``within_mm``); fixes from
    azimuths beyond ``max_azimuth_deg`` are not taken (the MCU's gate)."""
    rng = np.random.default_rng(seed)
    specs = beacon_specs()
    settings = acoustics.AcousticSettings(temp_c=true_temp_c)
    timing = mt8870.Mt8870Timing()
    bmap = loc.BeaconMap({b.key: (b.x, b.y) for b in specs}, tuple(b.key for b in specs))
    segments = np.zeros((0, 4))
    range_err: list[float] = []
    fix_err: list[float] = []
    tri_err: list[float] = []
    half = ROOM_MM / 2 - 400
    for _ in range(poses):
        pose = Pose(float(rng.uniform(-half, half)), float(rng.uniform(-half, half)),
                    float(rng.uniform(-math.pi, math.pi)))
        assumed = true_temp_c + float(rng.uniform(-temp_error_c, temp_error_c))
        m = loc.BeaconMap(bmap.beacons, bmap.order, temperature_c=assumed)
        ranges: dict[str, float] = {}
        for k, spec in enumerate(specs):
            true_d = math.dist((pose.x, pose.y), (spec.x, spec.y))
            if true_d > within_mm:
                continue
            t_emit = loc.strobe_time(spec.key, m) + m.fire_latency_s
            got = measure(spec, pose, t_emit, 0.1, segments, settings, timing, rng)
            if got is None or got[0] is None or got[1] is None:
                continue
            event, itd_us = got
            det = loc.Detection(spec.key, event.t_std, itd_us * 1e-6)
            theta = loc.azimuth(det.itd_s, assumed, m.mic_spacing_mm)
            d = (loc.distance_mm(loc.time_of_flight(det.dt_s, spec.key, m), assumed)
                 + m.mic_spacing_mm / 2 * math.sin(theta))
            range_err.append(abs(d - true_d))
            ranges[spec.key] = d
            if abs(theta) > math.radians(max_azimuth_deg):
                continue
            cands = loc.fix_from_beacon((spec.x, spec.y), d, theta, pose.th)
            fix = loc.choose(cands, (pose.x, pose.y))
            fix_err.append(math.dist(fix, (pose.x, pose.y)))
        if len(ranges) >= 3:
            xy = loc.fix_from_ranges([bmap.beacons[k] for k in ranges], list(ranges.values()))
            tri_err.append(math.dist(xy, (pose.x, pose.y)))
    r, f, t = _stats(range_err), _stats(fix_err), _stats(tri_err)
    return Accuracy(len(range_err), *r, len(fix_err), *f, len(tri_err), *t)


@dataclass(frozen=True)
class Drift:
    distance_mm: float
    robot_s: float
    fused_max_mm: float
    fused_final_mm: float
    odometry_max_mm: float
    odometry_final_mm: float
    fixes: int
    laps: int


def loop_world(wheel_error: float = 0.01) -> dict:
    return {"room": {"width": 8000, "height": 8000},
            "beacons": [{"name": "b1", "key": "1", "at": [-3900, -3900], "heading": 45},
                        {"name": "b2", "key": "5", "at": [3900, -3900], "heading": 135},
                        {"name": "b3", "key": "9", "at": [0, 3900], "heading": 270}],
            "robots": {"robot": {"body": "p3dx", "pose": [-2000, -2000, 0],
                                 "odometry": {"wheel_diameter_error": wheel_error}}}}


def drift(laps: int = 2, side_mm: float = 4000.0, wheel_error: float = 0.01,
          localization: str = "beacons", seed: int = 1, run_dir: str | None = None) -> Drift:
    """Drive ``laps`` of a square (goal mode, one corner after the other) and compare; on
    the panel in virtual time (:func:`bench.experiment.virtual.goal_robot`), the captures
    in ``run_dir`` (default: a temporary one)."""
    from bench.experiment.loop import drive_loop
    from bench.experiment.virtual import VirtualBench, goal_robot, temporary_run

    world = World.from_config(loop_world(wheel_error))
    bmap = {"beacons": [{"key": b.key, "x": b.x, "y": b.y} for b in world.beacons.values()]}
    x0, y0 = -side_mm / 2, -side_mm / 2
    with contextlib.ExitStack() as stack:
        folder = run_dir or stack.enter_context(temporary_run("prabench-beacons-"))
        wiring = goal_robot(folder, ["mode=goal", "sync_step=0.2",
                                     f"localization={localization}"], (x0, y0, 0.0),
                            beacon_map=bmap, seed=seed)
        vb = VirtualBench(wiring, folder, world)
        vb.poll_every(0.5)
        try:
            e = drive_loop(vb, side_mm, laps)
        finally:
            vb.stop()
    fixes = vb.core.localizer.fixes if vb.core.localizer else 0
    return Drift(e.distance_mm, e.robot_s, e.fused_max_mm, e.fused_final_mm,
                 e.odometry_max_mm, e.odometry_final_mm, fixes, e.laps)
