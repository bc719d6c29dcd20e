"""Robot body parameter sets: the Pioneer 3-DX and the PeopleBot as ARIA describes them.

Pure data, no behaviour. Lengths in mm, speeds in mm/s, angles in radians, except the
sonar headings, which keep the degrees of the ARIA tables (``SonarUnit.th_deg``) so they can
be compared with ``params/p3dx-sh.p`` line by line; ``SonarUnit.th`` gives radians.

Sources: sonar tables from ARIA ``params/p3dx-sh.p:93-108`` and ``params/peoplebot-sh.p``;
dimensions, conversion factors and limits from the same files and MobileSim's models.

Wheel base: ARIA turns wheel speeds into a rotation rate with ``DiffConvFactor``,
``rot = (R - L) / 2 · DiffConvFactor`` (rad/s), so with thesis eq. 2.6 (``ω = (vR - vL)/b``)
the wheel base it assumes is ``b = 2 / DiffConvFactor``: 2 / 0.0056 = 357.14 mm for the
P3-DX, 2 / 0.006 = 333.33 mm for the PeopleBot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class SonarUnit:
    """One transducer: ``SonarUnit <number> <x mm> <y mm> <heading deg>`` in the robot frame
    (x forward, y left, heading 0 = forward, counter-clockwise positive)."""

    number: int
    x: float
    y: float
    th_deg: float

    @property
    def th(self) -> float:
        """Heading in radians."""
        return math.radians(self.th_deg)


@dataclass(frozen=True, slots=True)
class RobotBody:
    """The physical parameters of one robot type, as the emulators and the world use them."""

    name: str  # ARIA subclass, reported in the SYNC2 reply
    radius: float  # collision circle, mm
    width: float
    length: float
    wheel_base: float  # b of thesis eq. 2.6, mm (2 / DiffConvFactor)
    wheel_diameter: float
    max_vel: float  # mm/s, ARIA absolute maximum
    max_rot_vel: float  # rad/s
    trans_accel: float  # mm/s², default acceleration and deceleration
    rot_accel: float  # rad/s²
    sonar: tuple[SonarUnit, ...]
    front_bumpers: int
    rear_bumpers: int

    def sonar_unit(self, number: int) -> SonarUnit:
        """The transducer with SIP number ``number``."""
        for unit in self.sonar:
            if unit.number == number:
                return unit
        raise KeyError(f"{self.name} has no sonar {number}")


def _units(rows: tuple[tuple[int, int, int, int], ...]) -> tuple[SonarUnit, ...]:
    return tuple(SonarUnit(n, float(x), float(y), float(th)) for n, x, y, th in rows)


# ARIA params/p3dx-sh.p:93-108: 0-7 front array, 8-15 rear array.
P3DX_SONAR = _units((
    (0, 69, 136, 90), (1, 114, 119, 50), (2, 148, 78, 30), (3, 166, 27, 10),
    (4, 166, -27, -10), (5, 148, -78, -30), (6, 114, -119, -50), (7, 69, -136, -90),
    (8, -157, -136, -90), (9, -203, -119, -130), (10, -237, -78, -150), (11, -255, -27, -170),
    (12, -255, 27, 170), (13, -237, 78, 150), (14, -203, 119, 130), (15, -157, 136, 90),
))

# ARIA params/peoplebot-sh.p: 0-15 as the P3-DX, 16-31 the upper ring.
PEOPLEBOT_SONAR = P3DX_SONAR + _units((
    (16, -20, 136, 90), (17, 24, 119, 50), (18, 58, 78, 30), (19, 77, 27, 10),
    (20, 77, -27, -10), (21, 58, -78, -30), (22, 24, -119, -50), (23, -20, -136, -90),
    (24, -191, -136, -90), (25, -237, -119, -130), (26, -271, -78, -150), (27, -290, -27, -170),
    (28, -290, 27, 170), (29, -271, 78, 150), (30, -237, 119, 130), (31, -191, 136, 90),
))

# Accelerations: MobileSim's session defaults reported in CONFIG (TransAccel 300 mm/s²,
# RotAccel 100 °/s², MobileSim EmulatePioneer.hh:78-100). Wheel diameter 195 mm: the P3-DX
# drive wheel; the PeopleBot
# shares the P3-DX drive (no separate figure is published).
P3DX = RobotBody(
    name="p3dx-sh", radius=250.0, width=425.0, length=511.0,
    wheel_base=2 / 0.0056, wheel_diameter=195.0,
    max_vel=2200.0, max_rot_vel=math.radians(500.0),
    trans_accel=300.0, rot_accel=math.radians(100.0),
    sonar=P3DX_SONAR, front_bumpers=5, rear_bumpers=5,
)

PEOPLEBOT = RobotBody(
    name="peoplebot-sh", radius=340.0, width=425.0, length=513.0,
    wheel_base=2 / 0.006, wheel_diameter=195.0,
    max_vel=2200.0, max_rot_vel=math.radians(500.0),
    trans_accel=300.0, rot_accel=math.radians(100.0),
    sonar=PEOPLEBOT_SONAR, front_bumpers=5, rear_bumpers=5,
)

#: Body names a world file may use (``body: p3dx``), ARIA subclass names included.
BODIES: dict[str, RobotBody] = {
    "p3dx": P3DX, "p3dx-sh": P3DX, "peoplebot": PEOPLEBOT, "peoplebot-sh": PEOPLEBOT,
}
