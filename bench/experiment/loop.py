"""The square-loop drive both localization experiments use (beacons, floor tags).

The ground station sends the corners of a square one after the other (goal mode), the
robot drives them ``laps`` times on the panel in virtual time, and the run is judged by how far the
MCU's pose and odometry alone are from the truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wires import radio

SETTLE = 2.0  # s for the MCU's start-up before the first corner


def corners(side_mm: float) -> list[tuple[float, float]]:
    """A square of ``side_mm`` centred on the origin, from its lower-left corner."""
    x0 = y0 = -side_mm / 2
    return [(x0 + side_mm, y0), (x0 + side_mm, y0 + side_mm), (x0, y0 + side_mm), (x0, y0)]


@dataclass(frozen=True)
class LoopErrors:
    distance_mm: float
    robot_s: float
    fused_max_mm: float       # the pose the MCU navigates by, against the truth
    fused_final_mm: float
    odometry_max_mm: float    # odometry alone, against the truth
    odometry_final_mm: float
    laps: int


def drive_loop(rig, side_mm: float, laps: int, timeout: float = 120.0) -> LoopErrors:
    """Drive ``laps`` of the square on ``rig`` (a :class:`bench.experiment.virtual.
    VirtualBench`, the robot started at the square's lower-left corner)."""
    rig.run_until(SETTLE)
    nav = rig.core.nav
    for k, (x, y) in enumerate(corners(side_mm) * laps):
        rig.send_ground(radio.DefineTarget(rig.config.rid, round(x), round(y), 0))
        if not rig.run_while(lambda k=k: nav.stats.arrivals <= k, timeout):
            break
    samples = rig.samples[int(SETTLE / rig.sample_every):]
    fused = [math.dist((s.x, s.y), (s.est_x, s.est_y)) for s in samples]
    odo = [math.dist((s.x, s.y), (s.odo_x, s.odo_y)) for s in samples]
    xy = np.array([(s.x, s.y) for s in samples])
    dist = float(np.sum(np.hypot(*np.diff(xy, axis=0).T))) if len(xy) > 1 else 0.0
    return LoopErrors(dist, rig.clock.now(), max(fused), fused[-1], max(odo), odo[-1],
                      nav.stats.arrivals // 4)
