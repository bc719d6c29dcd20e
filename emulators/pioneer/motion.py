"""The base's motion controller, as ARCOS runs it on the robot (MobileSim's semantics).

Translation and rotation are controlled separately, each either by velocity (VEL, RVEL /
ROTATE) or by position (MOVE distance, HEAD / DHEAD heading). A position goal is followed
with the fastest trapezoidal profile the limits allow: the speed toward the goal is
``min(v_max, sqrt(2 · decel · remaining))``, so the robot decelerates onto the goal. VEL2
sets both wheels; it is recomposed into translation ``(L + R) / 2`` and rotation
``(R − L) / b``, and the same limits and (de)accelerations apply (Pioneer 3 manual p38,
"VEL2 commands are recomposed at the server into their translation and rotation
components"). Accelerating uses SETA/SETRA's acceleration; slowing down (toward zero or
reversing) uses the deceleration. ESTOP uses :data:`ESTOP_DECEL` until stopped.

Everything here is pure: ``tick(dt, heading)`` takes the robot's own (odometric) heading,
as the real controller only knows its encoders, and returns the translational (mm/s) and
rotational (rad/s) velocities for the next step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

ESTOP_DECEL = 10_000.0  # mm/s² (and the same number in deg/s²): "overrides decel"
POSITION_EPS = 1.0  # mm: a MOVE is done within this
HEADING_EPS = math.radians(0.5)  # a HEAD is done within this


def _approach(current: float, target: float, accel: float, decel: float, dt: float) -> float:
    """Step ``current`` toward ``target``: ``accel`` when speeding up, ``decel`` otherwise."""
    speeding_up = abs(target) > abs(current) and target * current >= 0
    rate = (accel if speeding_up else decel) * dt
    if abs(target - current) <= rate:
        return target
    return current + math.copysign(rate, target - current)


def _profile(remaining: float, v_max: float, decel: float) -> float:
    """Signed speed toward a goal ``remaining`` away, braking at ``decel`` onto it."""
    return math.copysign(min(v_max, math.sqrt(2 * decel * abs(remaining))), remaining)


def wrap_angle(a: float) -> float:
    """An angle in (-π, π]."""
    a = math.fmod(a + math.pi, 2 * math.pi)
    return a - math.pi if a > 0 else a + math.pi


@dataclass
class Limits:
    """Current maxima and (de)accelerations (SETV, SETRV, SETA, SETRA), mm and degrees."""

    trans_vel_max: float = 1500.0
    rot_vel_max: float = 150.0
    trans_accel: float = 300.0
    trans_decel: float = 300.0
    rot_accel: float = 100.0
    rot_decel: float = 100.0


@dataclass
class MotionController:
    """Setpoints in, wheel-level velocities out. ``wheel_base`` in mm."""

    wheel_base: float
    limits: Limits

    def __post_init__(self) -> None:
        self.v = 0.0  # mm/s, current translational velocity
        self.w = 0.0  # rad/s, current rotational velocity
        self.trans_mode = "vel"  # "vel" | "move"
        self.rot_mode = "vel"  # "vel" | "head"
        self.v_target = 0.0
        self.w_target = 0.0
        self.move_left = 0.0  # mm still to go for MOVE
        self.heading_goal = 0.0  # rad, for HEAD
        self.estop = False

    # --- commands (each one a setpoint; the next tick applies it) ---
    def set_vel(self, mm_s: float) -> None:
        self.trans_mode, self.v_target, self.estop = "vel", float(mm_s), False

    def move(self, mm: float) -> None:
        self.trans_mode, self.move_left, self.estop = "move", float(mm), False

    def set_rot_vel(self, deg_s: float) -> None:
        self.rot_mode, self.w_target, self.estop = "vel", math.radians(deg_s), False

    def head(self, heading_rad: float) -> None:
        self.rot_mode, self.heading_goal, self.estop = "head", heading_rad, False

    def set_wheels(self, left: float, right: float) -> None:
        self.set_vel((left + right) / 2)
        self.rot_mode, self.w_target = "vel", (right - left) / self.wheel_base

    def stop(self) -> None:
        self.set_vel(0.0)
        self.rot_mode, self.w_target = "vel", 0.0

    def emergency_stop(self) -> None:
        self.stop()
        self.estop = True

    @property
    def moving(self) -> bool:
        return abs(self.v) > 0.5 or abs(self.w) > math.radians(0.1)

    @property
    def wheels(self) -> tuple[float, float]:
        """(left, right) wheel speeds, mm/s."""
        half = self.w * self.wheel_base / 2
        return self.v - half, self.v + half

    def tick(self, dt: float, heading: float, travelled: float, enabled: bool = True) -> None:
        """Advance one step. ``travelled``: mm the base moved last step (for MOVE)."""
        lim = self.limits
        if self.trans_mode == "move":
            self.move_left -= travelled
            v_goal = (0.0 if abs(self.move_left) < POSITION_EPS
                      else _profile(self.move_left, lim.trans_vel_max, lim.trans_decel))
        else:
            v_goal = max(-lim.trans_vel_max, min(lim.trans_vel_max, self.v_target))
        w_max = math.radians(lim.rot_vel_max)
        if self.rot_mode == "head":
            err = wrap_angle(self.heading_goal - heading)
            w_goal = (0.0 if abs(err) < HEADING_EPS
                      else _profile(err, w_max, math.radians(lim.rot_decel)))
        else:
            w_goal = max(-w_max, min(w_max, self.w_target))
        if not enabled:
            v_goal = w_goal = 0.0
        t_dec = ESTOP_DECEL if self.estop else lim.trans_decel
        r_dec = math.radians(ESTOP_DECEL if self.estop else lim.rot_decel)
        self.v = _approach(self.v, v_goal, lim.trans_accel, t_dec, dt)
        self.w = _approach(self.w, w_goal, math.radians(lim.rot_accel), r_dec, dt)
