"""The pheromone-following fuzzy controller of the kinematic MCU (docs/fuzzy.md).

A faithful translation of thesis Annex B2, L9356-9670 (``compute_dom``, ``antecedent``,
``crisp``, ``compute_error``, ``compute_error_dot``) with the ``qnil`` flag of Annex B1,
L9017-9023, and the rule base of 5.2.3, L3650-3888:

* e = PL - PR (pheromone on the left antenna minus the right one), ė = e - e_prev;
* three sets N, Z, P with symmetric linear memberships of slope ME (for e) and MED (for ė),
  integer degrees 0..100 (the outer set floored, Z its complement);
* rule strength = min(μe_i, μė_j) on the 3x3 grid, e set outer, ė set inner;
* singleton speeds per wheel (SGTAB_L, SGTAB_R), crisp = integer weighted mean in mm/s,
  the VEL2 byte = (v // 20) & 0xFF;
* no pheromone on either antenna (qnil): VLEFT = VRIGHT = 60 mm/s and VL = VR = 4 units, the
  thesis's bytes as printed (4 units is 80 mm/s on the VEL2 divisor of 20); both are
  :class:`FuzzyParams` fields.

Sign convention: e > 0 is more pheromone on the left, so the robot turns left (right wheel
faster): row P, column Z of the tables gives VL = L, VR = M.

Deviation: the thesis's ``compute_error_dot`` returns 0 on its first call without storing
``prev_error``, so its second ė would be e2 - 0. :class:`FuzzyController` does what the code
evidently means: the first step gives ė = 0 and remembers e. A qnil cycle resets the history,
so the next step with pheromone is a first step again.

The 5-set variant (NB NS Z PS PB, thesis Fig 5.11, L3870-3888) is this module's design,
described in docs/fuzzy.md. L, M, H, ME and MED are not given by the thesis: they are
configuration with working defaults.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

# VEL2 takes a signed byte of 20 mm/s units (thesis Annex B2: VL = (VLEFT / 20) & 0xFF).
VEL2_DIVISOR = 20
VEL2_MAX_MM_S = 127 * VEL2_DIVISOR  # 2540


@dataclass(frozen=True)
class FuzzyParams:
    """The controller's constants; the thesis leaves L, M, H, ME and MED open."""

    low: int = 150  # L, mm/s
    mid: int = 300  # M, mm/s: the thesis's v = 300 mm/s (7.4)
    high: int = 450  # H, mm/s
    me: int = 40  # slope of e's memberships (pheromone byte units)
    med: int = 90  # slope of ė's memberships
    qnil_speed: int = 60  # VLEFT = VRIGHT without pheromone, mm/s
    qnil_units: int = 4  # VL = VR without pheromone, VEL2 units (as printed)
    sets: int = 3  # 3 (Annex B2) or 5 (NB NS Z PS PB, Fig 5.11)

    def __post_init__(self) -> None:
        if not 0 < self.low <= self.mid <= self.high <= VEL2_MAX_MM_S:
            raise ValueError(
                f"need 0 < low <= mid <= high <= {VEL2_MAX_MM_S} mm/s (a signed VEL2 byte), "
                f"got low={self.low} mid={self.mid} high={self.high}"
            )
        if self.me <= 0 or self.med <= 0:
            raise ValueError(f"slopes must be positive, got me={self.me} med={self.med}")
        if not 0 <= self.qnil_speed <= VEL2_MAX_MM_S:
            raise ValueError(f"qnil_speed must be 0..{VEL2_MAX_MM_S} mm/s, got {self.qnil_speed}")
        if not 0 <= self.qnil_units <= 127:
            raise ValueError(f"qnil_units must be 0..127 VEL2 units, got {self.qnil_units}")
        if self.sets not in (3, 5):
            raise ValueError(f"sets must be 3 or 5, got {self.sets}")


def _check_slope(slope: int) -> None:
    if slope <= 0:
        raise ValueError(f"slope must be positive, got {slope}")


def memberships(x: int, slope: int) -> tuple[int, int, int]:
    """``compute_dom``: degrees (N, Z, P) of x, 0..100 each, summing to 100."""
    _check_slope(slope)
    if x <= -slope:
        return (100, 0, 0)
    if x < 0:
        # floor(100*|x|/M) in integers: |x| and M are non-negative, so // is floor.
        n = 100 * -x // slope
        return (n, 100 - n, 0)
    if x < slope:
        p = 100 * x // slope
        return (0, 100 - p, p)
    return (0, 0, 100)


def memberships5(x: int, slope: int) -> tuple[int, int, int, int, int]:
    """Degrees (NB, NS, Z, PS, PB) of x: triangles peaking at -2s, -s, 0, s, 2s.

    The outer sets saturate beyond ±2s. As in ``compute_dom`` the set farther from zero is
    floored and the nearer one is its complement, so the degrees sum to 100 and the result
    is mirror-symmetric: ``memberships5(-x) == memberships5(x)[::-1]``.
    """
    _check_slope(slope)
    a = abs(x)
    if a >= 2 * slope:
        pos = (0, 0, 0, 0, 100)
    elif a >= slope:
        big = 100 * (a - slope) // slope
        pos = (0, 0, 0, 100 - big, big)
    else:
        small = 100 * a // slope
        pos = (0, 0, 100 - small, small, 0)
    return pos if x >= 0 else pos[::-1]


def antecedents(dom_e: Sequence[int], dom_ed: Sequence[int]) -> tuple[int, ...]:
    """``antecedent``: min(μe_i, μė_j), e set outer, ė set inner (row-major)."""
    if len(dom_e) != len(dom_ed) or len(dom_e) not in (3, 5):
        raise ValueError(
            f"need two membership vectors of 3 or 5 sets, got {len(dom_e)} and {len(dom_ed)}"
        )
    return tuple(min(de, dd) for de in dom_e for dd in dom_ed)


def crisp(strengths: Sequence[int], table: Sequence[int]) -> int | None:
    """``crisp``: integer weighted mean of the singletons, None when no rule fires."""
    if len(strengths) != len(table):
        raise ValueError(f"{len(strengths)} strengths for {len(table)} singletons")
    total = sum(strengths)
    if total == 0:
        return None
    # C long division; everything is non-negative, so // truncates like C.
    return sum(v * a for v, a in zip(table, strengths)) // total


def singleton_tables(p: FuzzyParams) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """(left, right) singleton speeds, row = e set, column = ė set, for ``p.sets``."""
    lo, mi, hi = p.low, p.mid, p.high
    if p.sets == 3:
        # SGTAB_L / SGTAB_R of Annex B2, L9368-9380, as printed.
        left = (mi, mi, lo, hi, mi, mi, hi, lo, lo)
        right = (lo, lo, mi, mi, mi, hi, lo, mi, hi)
        return left, right
    # 5 levels from L to H; steering u = clamp(i + j, -2, 2) with set indices -2..2 for
    # NB..PB: u > 0 turns left (left wheel slower, right faster), monotone in e and ė and
    # mirror-symmetric (u -> -u swaps the wheels).
    levels = (lo, (lo + mi) // 2, mi, (mi + hi) // 2, hi)
    left5: list[int] = []
    right5: list[int] = []
    for i in range(-2, 3):
        for j in range(-2, 3):
            u = max(-2, min(2, i + j))
            left5.append(levels[2 - u])
            right5.append(levels[2 + u])
    return tuple(left5), tuple(right5)


def vel2_units(v_mm_s: int) -> int:
    """The VEL2 byte of a wheel speed: (v / 20) & 0xFF as the thesis."""
    return (v_mm_s // VEL2_DIVISOR) & 0xFF


@dataclass(frozen=True)
class FuzzyOutput:
    """One controller step: inputs, wheel speeds in mm/s and as VEL2 units."""

    e: int
    e_dot: int
    v_left: int  # mm/s
    v_right: int  # mm/s
    vl: int  # VEL2 units, (v_left // 20) & 0xFF
    vr: int  # VEL2 units, (v_right // 20) & 0xFF
    qnil: bool
    strengths: tuple[int, ...]  # rule strengths, row-major; () on a qnil step


class FuzzyController:
    """The controller with its one piece of state, the previous error."""

    def __init__(self, params: FuzzyParams | None = None) -> None:
        self.params = params if params is not None else FuzzyParams()
        self._left, self._right = singleton_tables(self.params)
        self._prev_e: int | None = None

    def reset(self) -> None:
        """Forget the previous error: the next step is a first call (ė = 0)."""
        self._prev_e = None

    def step(self, pl: int, pr: int) -> FuzzyOutput:
        """One cycle from the two antenna readings (qnil when both are 0)."""
        if pl == 0 and pr == 0:
            # No trail: slow straight, and no ė across the gap.
            self.reset()
            return self._qnil_output()
        return self.step_error(pl - pr)

    def step_error(self, e: int) -> FuzzyOutput:
        """One cycle from an error directly (go-to-goal feeds a heading error); never qnil."""
        e_dot = 0 if self._prev_e is None else e - self._prev_e
        self._prev_e = e
        p = self.params
        member = memberships if p.sets == 3 else memberships5
        strengths = antecedents(member(e, p.me), member(e_dot, p.med))
        v_left = crisp(strengths, self._left)
        v_right = crisp(strengths, self._right)
        if v_left is None or v_right is None:  # not reachable: degrees always sum to 100
            out = self._qnil_output()
            return FuzzyOutput(e, e_dot, out.v_left, out.v_right, out.vl, out.vr, True,
                               strengths)
        return FuzzyOutput(e, e_dot, v_left, v_right, vel2_units(v_left),
                           vel2_units(v_right), False, strengths)

    def _qnil_output(self) -> FuzzyOutput:
        p = self.params
        return FuzzyOutput(0, 0, p.qnil_speed, p.qnil_speed, p.qnil_units, p.qnil_units,
                           True, ())
