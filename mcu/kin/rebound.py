"""Bubble rebound obstacle avoidance of the kinematic MCU (docs/rebound.md).

Thesis 6.3, L4770-4935, and Annex C, L10440-10541:

* the sensitivity bubble: an obstacle is in it when ``sonar[i] <= K_i·V·Δt`` (6.3.1,
  L4772-4810, Fig 6.7); Annex C's ``check_for_obstacles`` (L10440-10476) tests sonars 1..6
  and flags an obstacle straight ahead on sonars 3 or 4;
* the rebound angle is the mean of the sonar angles α_i = i·π/N weighted by their ranges
  (6.3.3, L4854-4900, relations 6.1-6.3); ``check_for_free_area`` (L10493-10541) computes it
  in degrees as (Σ SPTAB[i]·sonar[i] / Σ (1 + sonar[i]))·180/8 and kicks a near-straight
  rebound (|angle| < 30) away from an obstacle ahead by +45 or -50 degrees;
* ``compute_new_heading`` (L10478-10491) adds the swing to the current heading and wraps.

Ranges are the MCU's ``sonar[0..7]`` in cm (SIP mm / 10, clipped at 500); sonar 0 is the
leftmost (+90 degrees) and 7 the rightmost (-90 degrees) of a P3-DX front ring. Angles are
degrees, positive to the left (counter-clockwise). LIMIT, SPTAB and K_i are not given by the
thesis: the defaults here are configuration.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

SONARS = 8
# The thesis's evenly spaced model α_i = i·π/N, N = 8 (6.3.3): sonar 0 at +4·22.5 = +90
# degrees ... sonar 7 at -90; positive = left.
DEFAULT_SPTAB = (4, 3, 2, 1, -1, -2, -3, -4)
# Bubble coefficients K_i; sonars 0 and 7 (the side ones) are not tested by
# check_for_obstacles, so their K is 0.
DEFAULT_K = (0.0, 7.0, 8.0, 12.0, 12.0, 8.0, 7.0, 0.0)


def _check8(name: str, values: Sequence[object]) -> None:
    if len(values) != SONARS:
        raise ValueError(f"{name} needs {SONARS} values (one per sonar), got {len(values)}")


def bubble_limits(k: Sequence[float], speed_mm_s: float, dt_s: float) -> tuple[int, ...]:
    """LIMIT[i] in cm = K_i·V·Δt (Fig 6.7), V in mm/s and Δt in s, rounded half up."""
    _check8("k", k)
    if any(ki < 0 for ki in k):
        raise ValueError(f"bubble coefficients must be >= 0, got {tuple(k)}")
    if speed_mm_s < 0 or dt_s < 0:
        raise ValueError(f"speed and period must be >= 0, got {speed_mm_s} and {dt_s}")
    # mm -> cm; half up rather than Python's half-to-even so a limit never depends on parity.
    return tuple(math.floor(ki * speed_mm_s * dt_s / 10 + 0.5) for ki in k)


@dataclass(frozen=True)
class Obstacles:
    """``check_for_obstacles``: its return value and its ``obstacle_ahead`` flag."""

    in_bubble: bool  # any of sonars 1..6 within its limit
    ahead: bool  # sonar 3 or 4 within its limit


def _check_ranges(sonar: Sequence[int], limit: Sequence[int]) -> None:
    _check8("sonar", sonar)
    _check8("limit", limit)
    if any(s < 0 for s in sonar):
        raise ValueError(f"sonar ranges must be >= 0 cm, got {tuple(sonar)}")


def check_obstacles(sonar: Sequence[int], limit: Sequence[int]) -> Obstacles:
    """Annex C ``check_for_obstacles`` (L10440-10476)."""
    _check_ranges(sonar, limit)
    in_bubble = any(sonar[i] <= limit[i] for i in range(1, 7))
    ahead = sonar[3] <= limit[3] or sonar[4] <= limit[4]
    return Obstacles(in_bubble, ahead)


@dataclass(frozen=True)
class Rebound:
    """``check_for_free_area``'s intermediate values and result, degrees."""

    sigma1: int  # Σ SPTAB[i]·sonar[i]
    sigma2: int  # Σ (1 + sonar[i])
    raw: int  # temp2 = floor(temp1), before the kick
    angle: int  # the swing angle returned, after the kick


def rebound_angle(
    sonar: Sequence[int],
    limit: Sequence[int],
    sptab: Sequence[int] = DEFAULT_SPTAB,
    kick: tuple[int, int] = (45, -50),
    straight: int = 30,
) -> Rebound:
    """Annex C ``check_for_free_area`` (L10493-10541): the swing angle to rebound by.

    ``kick`` is (added when raw >= 0, added when raw < 0) and applies when |raw| < ``straight``
    and an obstacle is ahead; the defaults are the thesis's (+45, -50, 30).
    """
    _check_ranges(sonar, limit)
    _check8("sptab", sptab)
    ahead = check_obstacles(sonar, limit).ahead
    sigma1 = sum(w * s for w, s in zip(sptab, sonar))
    # sigma2 = 1 + sigma2 + sonar[i]: the +1 per sonar keeps it non-zero.
    sigma2 = sum(1 + s for s in sonar)
    # Same double operations in the same order as the C.
    temp1 = (sigma1 / sigma2) * 180.0 / 8.0
    raw = math.floor(temp1)
    angle = raw
    if abs(raw) < straight and ahead:
        # A rebound close to straight would drive into the obstacle ahead: swing off it.
        angle = raw + kick[0] if raw >= 0 else raw + kick[1]
    return Rebound(sigma1, sigma2, raw, angle)


def new_heading(current_deg: int, swing_deg: int) -> int:
    """``compute_new_heading`` (L10478-10491): current + swing wrapped to 0..359 degrees.

    The thesis adds 360 when negative and subtracts 360 when above 360, which leaves 360 as
    is; here 360 becomes 0. For sums in -360..720 that is exactly ``% 360``.
    """
    return (current_deg + swing_deg) % 360
