"""Pure pursuit for the differential-drive robot (thesis 5.2.2.2, eq. 5.7-5.19; 5.3.2, Fig 5.17).

A pure function: a pose and a target point in, two wheel speeds out. With floor tags that
store a pre-computed look-ahead point (thesis 5.3.2, Fig 5.17), the target is the look-ahead
point of the last tag read, and one reader is enough.

The formula is R. Craig Coulter's, "Implementation of the Pure Pursuit Path Tracking
Algorithm", Carnegie Mellon University, Robotics Institute, CMU-RI-TR-92-01 (1992): the arc
tangent to the robot's heading through the target point at distance L has the curvature

    κ = 2·y_r / L²

where (x_r, y_r) is the target in the robot's frame (x_r forward, y_r to the left) and
L² = x_r² + y_r². (The thesis writes it as γ_ref = −2·x_g / L², eq. 5.12, x_g being the
target's lateral offset in the vehicle frame of its Fig 5.5.) κ > 0 turns left
(counter-clockwise), as the thesis's sign of γ. A differential drive with wheel base b
follows the arc with

    v_l = v·(1 − κ·b/2),   v_r = v·(1 + κ·b/2)

(eq. 5.13-5.18: the wheels' speeds average v and differ by v·κ·b).

Units: mm, mm/s, radians; map frame x right, y up, heading 0 = +x, counter-clockwise
positive (as the rest of the bench).
"""

from __future__ import annotations

import math

__all__ = ["target_in_robot_frame", "curvature", "pure_pursuit"]


def target_in_robot_frame(pose: tuple[float, float, float],
                          target: tuple[float, float]) -> tuple[float, float]:
    """``(x_r, y_r)``: ``target`` (map frame) seen from ``pose`` — x_r ahead, y_r to the
    left."""
    x, y, heading = pose
    dx, dy = target[0] - x, target[1] - y
    c, s = math.cos(heading), math.sin(heading)
    return c * dx + s * dy, -s * dx + c * dy


def curvature(pose: tuple[float, float, float], target: tuple[float, float]) -> float:
    """κ = 2·y_r / L² (1/mm) of the arc from ``pose`` through ``target`` (Coulter 1992).

    Two degenerate targets: at the robot (L = 0) → 0 (go straight); exactly behind
    (y_r = 0, x_r < 0), where no such arc exists → 2/L, a left turn on the circle of
    diameter L (the limit of the formula as the target moves behind on the left)."""
    x_r, y_r = target_in_robot_frame(pose, target)
    l2 = x_r * x_r + y_r * y_r
    if l2 == 0.0:
        return 0.0
    if y_r == 0.0 and x_r < 0.0:
        return 2.0 / math.sqrt(l2)
    return 2.0 * y_r / l2


def pure_pursuit(pose: tuple[float, float, float], target: tuple[float, float],
                 speed_mm_s: float, wheel_base_mm: float,
                 max_speed_mm_s: float | None = None) -> tuple[float, float]:
    """``(v_left, v_right)`` mm/s that drive from ``pose`` ``(x, y, heading_rad)`` along the
    pure-pursuit arc to ``target`` ``(x, y)`` at the mean speed ``speed_mm_s``.

    ``v_l = v·(1 − κ·b/2)``, ``v_r = v·(1 + κ·b/2)`` with κ from :func:`curvature` and
    b = ``wheel_base_mm``. With ``max_speed_mm_s`` set, a wheel faster than that (in either
    direction) makes both speeds scale down by the same factor: the arc (v_r/v_l, hence κ)
    is kept and only the pace drops, so the robot still goes through the target."""
    if wheel_base_mm <= 0.0:
        raise ValueError("wheel_base_mm must be > 0")
    if max_speed_mm_s is not None and max_speed_mm_s < 0.0:
        raise ValueError("max_speed_mm_s must be >= 0")
    k = curvature(pose, target)
    half = k * wheel_base_mm / 2.0
    v_l = speed_mm_s * (1.0 - half)
    v_r = speed_mm_s * (1.0 + half)
    if max_speed_mm_s is not None:
        top = max(abs(v_l), abs(v_r))
        if top > max_speed_mm_s:
            scale = max_speed_mm_s / top
            v_l, v_r = v_l * scale, v_r * scale
    return v_l, v_r
