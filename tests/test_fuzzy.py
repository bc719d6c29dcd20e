"""The fuzzy controller against hand arithmetic on thesis Annex B2's formulas.

Defaults throughout: L = 150, M = 300, H = 450 mm/s, ME = 40, MED = 90. Rule index
k = 3*i + j, i the e set (N, Z, P), j the ė set (N, Z, P):
SGTAB_L = (M,M,L, H,M,M, H,L,L) = (300,300,150, 450,300,300, 450,150,150)
SGTAB_R = (L,L,M, M,M,H, L,M,H) = (150,150,300, 300,300,450, 150,300,450)
"""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mcu.kin.fuzzy import (
    FuzzyController,
    FuzzyOutput,
    FuzzyParams,
    antecedents,
    crisp,
    memberships,
    memberships5,
    singleton_tables,
)

pytestmark = pytest.mark.timeout(30)

SLOW = settings(max_examples=200, deadline=None)


@pytest.mark.parametrize(
    ("x", "slope", "expected"),
    [
        (-1000, 40, (100, 0, 0)),  # x <= -ME
        (-41, 40, (100, 0, 0)),  # x <= -ME
        (-40, 40, (100, 0, 0)),  # x == -ME
        (-39, 40, (97, 3, 0)),  # N = floor(3900/40) = floor(97.5) = 97, Z = 3
        (-20, 40, (50, 50, 0)),  # N = 2000/40 = 50
        (-1, 40, (2, 98, 0)),  # N = floor(100/40) = floor(2.5) = 2
        (0, 40, (0, 100, 0)),  # 0 <= x < ME: P = 0, Z = 100
        (1, 40, (0, 98, 2)),  # P = floor(100/40) = 2
        (39, 40, (0, 3, 97)),  # P = floor(97.5) = 97
        (40, 40, (0, 0, 100)),  # x >= ME
        (41, 40, (0, 0, 100)),
        (1000, 40, (0, 0, 100)),
        (-30, 90, (33, 67, 0)),  # N = floor(3000/90) = floor(33.3) = 33
        (21, 90, (0, 77, 23)),  # P = floor(2100/90) = floor(23.3) = 23
        (30, 90, (0, 67, 33)),  # P = floor(33.3) = 33
    ],
)
def test_memberships(x: int, slope: int, expected: tuple[int, int, int]) -> None:
    assert memberships(x, slope) == expected


@pytest.mark.parametrize(
    ("dom_e", "dom_ed", "expected"),
    [
        ((0, 100, 0), (0, 100, 0), (0, 0, 0, 0, 100, 0, 0, 0, 0)),  # only min(Z,Z)
        # e=20: (0,50,50); ė=-30: (33,67,0)
        # Z row: min(50,33)=33, min(50,67)=50, min(50,0)=0; P row the same
        ((0, 50, 50), (33, 67, 0), (0, 0, 0, 33, 50, 0, 33, 50, 0)),
        # e set outer, ė set inner: row i is min(i-th, each of 4,5,6)
        ((1, 2, 3), (4, 5, 6), (1, 1, 1, 2, 2, 2, 3, 3, 3)),
        ((10, 20, 70), (100, 0, 0), (10, 0, 0, 20, 0, 0, 70, 0, 0)),
    ],
)
def test_antecedents(dom_e, dom_ed, expected) -> None:
    assert antecedents(dom_e, dom_ed) == expected


def test_antecedents_rejects_mismatched_sets() -> None:
    with pytest.raises(ValueError):
        antecedents((0, 100, 0), (0, 0, 100, 0, 0))
    with pytest.raises(ValueError):
        antecedents((50, 50), (50, 50))


def test_crisp() -> None:
    # (300*1 + 100*3) // 4 = 600 // 4 = 150
    assert crisp((1, 3), (300, 100)) == 150
    # (300*1 + 100*2) // 3 = 500 // 3 = 166 (C long division)
    assert crisp((1, 2), (300, 100)) == 166
    assert crisp((0, 0), (300, 100)) is None
    with pytest.raises(ValueError):
        crisp((1, 2, 3), (300, 100))


def test_singleton_tables_3() -> None:
    left, right = singleton_tables(FuzzyParams())
    assert left == (300, 300, 150, 450, 300, 300, 450, 150, 150)
    assert right == (150, 150, 300, 300, 300, 450, 150, 300, 450)


@pytest.mark.parametrize(
    ("e", "e_dot", "v_left", "v_right", "vl", "vr"),
    [
        # e=0 (Z=100), ė=0 (Z=100): k4 = 100 → M, M; 300 // 20 = 15
        (0, 0, 300, 300, 15, 15),
        # e=+40 (P=100), ė=0: k7 → L, M: turn left; 150//20 = 7 (7.5)
        (40, 0, 150, 300, 7, 15),
        # e=-40 (N=100), ė=0: k1 → M, L
        (-40, 0, 300, 150, 15, 7),
        # e=0, ė=+90 (P=100): k5 → M, H; 450//20 = 22 (22.5)
        (0, 90, 300, 450, 15, 22),
        # e=0, ė=-90 (N=100): k3 → H, M
        (0, -90, 450, 300, 22, 15),
        # e=+40, ė=+90: k8 → L, H
        (40, 90, 150, 450, 7, 22),
        # e=+40, ė=-90: k6 → H, L
        (40, -90, 450, 150, 22, 7),
        # e=-40, ė=-90: k0 → M, L
        (-40, -90, 300, 150, 15, 7),
        # e=-40, ė=+90: k2 → L, M
        (-40, 90, 150, 300, 7, 15),
        # e=20: (0,50,50); ė=-30: (33,67,0); a = (0,0,0, 33,50,0, 33,50,0), sum 166
        # VL: (450*33 + 300*50 + 450*33 + 150*50) // 166 = 52200 // 166 = 314 (r 76); 314//20 = 15
        # VR: (300*33 + 300*50 + 150*33 + 300*50) // 166 = 44850 // 166 = 270 (r 30); 270//20 = 13
        (20, -30, 314, 270, 15, 13),
        # e=-20: (50,50,0); ė=30: (0,67,33); a = (0,50,33, 0,50,33, 0,0,0), sum 166
        # VL: (300*50 + 150*33 + 300*50 + 300*33) // 166 = 44850 // 166 = 270; 13
        # VR: (150*50 + 300*33 + 300*50 + 450*33) // 166 = 47250 // 166 = 284 (r 106); 14
        (-20, 30, 270, 284, 13, 14),
        # e=10: P = floor(1000/40) = 25 → (0,75,25); ė=21: (0,77,23)
        # a = (0,0,0, 0,75,23, 0,25,23), sum 146
        # VL: (300*75 + 300*23 + 150*25 + 150*23) // 146 = 36600 // 146 = 250 (r 100); 12
        # VR: (300*75 + 450*23 + 300*25 + 450*23) // 146 = 50700 // 146 = 347 (r 38); 17
        (10, 21, 250, 347, 12, 17),
    ],
)
def test_crisp_bytes(e: int, e_dot: int, v_left: int, v_right: int, vl: int, vr: int) -> None:
    params = FuzzyParams()
    left, right = singleton_tables(params)
    a = antecedents(memberships(e, params.me), memberships(e_dot, params.med))
    assert crisp(a, left) == v_left
    assert crisp(a, right) == v_right
    assert (v_left // 20 & 0xFF, v_right // 20 & 0xFF) == (vl, vr)


def test_qnil() -> None:
    out = FuzzyController().step(0, 0)
    # the thesis's bytes: VLEFT = VRIGHT = 60, VL = VR = 4
    assert out == FuzzyOutput(0, 0, 60, 60, 4, 4, True, ())


def test_qnil_configurable() -> None:
    out = FuzzyController(FuzzyParams(qnil_speed=80, qnil_units=4)).step(0, 0)
    assert (out.v_left, out.v_right, out.vl, out.vr, out.qnil) == (80, 80, 4, 4, True)


def test_controller_sequence() -> None:
    c = FuzzyController()
    # e = 100-70 = 30, first call: ė = 0. P = floor(3000/40) = 75: (0,25,75) x (0,100,0):
    # k4 = 25, k7 = 75
    # VL = (300*25 + 150*75) // 100 = 18750 // 100 = 187 → 9
    # VR = (300*25 + 300*75) // 100 = 30000 // 100 = 300 → 15
    out = c.step(100, 70)
    assert (out.e, out.e_dot, out.v_left, out.v_right, out.vl, out.vr) == (30, 0, 187, 300, 9, 15)
    assert out.strengths == (0, 0, 0, 0, 25, 0, 0, 75, 0)
    assert not out.qnil
    # e = 90-70 = 20, ė = 20-30 = -10 (the thesis would give 20-0 here).
    # e: P = 2000/40 = 50 → (0,50,50); ė: N = floor(1000/90) = 11 → (11,89,0)
    # a = (0,0,0, 11,50,0, 11,50,0), sum 122
    # VL = (450*11 + 300*50 + 450*11 + 150*50) // 122 = 32400 // 122 = 265 (r 70) → 13
    # VR = (300*11 + 300*50 + 150*11 + 300*50) // 122 = 34950 // 122 = 286 (r 58) → 14
    out = c.step(90, 70)
    assert (out.e, out.e_dot) == (20, -10)
    assert (out.v_left, out.v_right, out.vl, out.vr) == (265, 286, 13, 14)
    # trail lost: qnil, history dropped
    assert c.step(0, 0).qnil
    # e = 70-100 = -30, a first call again: ė = 0. (75,25,0) x (0,100,0): k1 = 75, k4 = 25
    # VL = (300*75 + 300*25) // 100 = 300 → 15; VR = (150*75 + 300*25) // 100 = 187 → 9
    out = c.step(70, 100)
    assert (out.e, out.e_dot, out.v_left, out.v_right, out.vl, out.vr) == (-30, 0, 300, 187, 15, 9)
    # same error again: ė = -30 - (-30) = 0
    assert c.step(70, 100).e_dot == 0
    # e = 0-10 = -10 (one antenna is enough for no qnil): ė = -10 - (-30) = 20
    out = c.step(0, 10)
    assert (out.e, out.e_dot, out.qnil) == (-10, 20, False)


def test_reset() -> None:
    c = FuzzyController()
    c.step_error(50)
    c.reset()
    assert c.step_error(10).e_dot == 0


def test_step_error() -> None:
    c = FuzzyController()
    # e = 0 is never qnil: k4 → M, M
    out = c.step_error(0)
    assert (out.e_dot, out.v_left, out.v_right, out.vl, out.vr) == (0, 300, 300, 15, 15)
    assert not out.qnil
    # e = 90 ≥ ME, ė = 90 - 0 = 90 = MED: (0,0,100) x (0,0,100): k8 → L, H; 7, 22
    out = c.step_error(90)
    assert (out.e_dot, out.v_left, out.v_right, out.vl, out.vr) == (90, 150, 450, 7, 22)
    # e = 90, ė = 0: k7 → L, M
    out = c.step_error(90)
    assert (out.e_dot, out.v_left, out.v_right) == (0, 150, 300)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"low": 0},
        {"low": 350},  # low > mid
        {"mid": 451},  # mid > high
        {"high": 2541},  # beyond 127 * 20
        {"me": 0},
        {"med": -1},
        {"sets": 4},
        {"qnil_units": 128},
        {"qnil_speed": -1},
    ],
)
def test_params_rejected(kwargs: dict[str, int]) -> None:
    with pytest.raises(ValueError):
        FuzzyParams(**kwargs)


def test_params_edges_accepted() -> None:
    FuzzyParams(low=2540, mid=2540, high=2540)
    FuzzyParams(low=1, mid=1, high=1, me=1, med=1, sets=5)


# ---- 5 sets (NB NS Z PS PB) ----

@pytest.mark.parametrize(
    ("x", "expected"),
    [
        (-300, (100, 0, 0, 0, 0)),  # beyond -2s = -180 (s = MED = 90)
        (-180, (100, 0, 0, 0, 0)),
        (-135, (50, 50, 0, 0, 0)),  # NB = 100*(135-90)//90 = 4500//90 = 50
        (-90, (0, 100, 0, 0, 0)),  # NB = 100*0//90 = 0
        (-30, (0, 33, 67, 0, 0)),  # NS = 3000//90 = 33
        (0, (0, 0, 100, 0, 0)),
        (30, (0, 0, 67, 33, 0)),
        (90, (0, 0, 0, 100, 0)),
        (135, (0, 0, 0, 50, 50)),
        (179, (0, 0, 0, 2, 98)),  # PB = 100*89//90 = 8900//90 = 98
        (180, (0, 0, 0, 0, 100)),
        (181, (0, 0, 0, 0, 100)),
    ],
)
def test_memberships5(x: int, expected: tuple[int, ...]) -> None:
    assert memberships5(x, 90) == expected


def test_singleton_tables_5() -> None:
    # levels (L, (L+M)//2, M, (M+H)//2, H) = (150, 225, 300, 375, 450); u = clamp(i+j, -2, 2)
    left, right = singleton_tables(FuzzyParams(sets=5))
    assert len(left) == len(right) == 25
    assert left[12] == right[12] == 300  # Z, Z: u = 0
    assert (left[22], right[22]) == (150, 450)  # PB, Z: u = 2
    assert (left[17], right[17]) == (225, 375)  # PS, Z: u = 1
    assert (left[16], right[16]) == (300, 300)  # PS, NS: u = 0
    assert (left[0], right[0]) == (450, 150)  # NB, NB: u = -4 → -2
    assert (left[4], right[4]) == (300, 300)  # NB, PB: u = 0


@pytest.mark.parametrize(
    ("e", "e_dot", "v_left", "v_right"),
    [
        (0, 0, 300, 300),  # Z, Z
        (80, 0, 150, 450),  # PB (e = 2*ME), Z: u = 2
        (40, 0, 225, 375),  # PS (e = ME), Z: u = 1
        # e = 60: PB = 100*20//40 = 50, PS = 50; ė Z
        # VL = (225*50 + 150*50) // 100 = 18750 // 100 = 187
        # VR = (375*50 + 450*50) // 100 = 41250 // 100 = 412
        (60, 0, 187, 412),
        (40, -90, 300, 300),  # PS, NS (ė = -MED): u = 0
        (-80, -180, 450, 150),  # NB, NB: u clamped to -2
        # e = 20: Z = 50, PS = 50 (2000//40); ė = 30: Z = 67, PS = 33 (3000//90)
        # (Z,Z) 50 u0, (Z,PS) 33 u1, (PS,Z) 50 u1, (PS,PS) 33 u2, sum 166
        # VL = (300*50 + 225*33 + 225*50 + 150*33) // 166 = 38625 // 166 = 232 (r 113)
        # VR = (300*50 + 375*33 + 375*50 + 450*33) // 166 = 60975 // 166 = 367 (r 53)
        (20, 30, 232, 367),
    ],
)
def test_controller_5(e: int, e_dot: int, v_left: int, v_right: int) -> None:
    c = FuzzyController(FuzzyParams(sets=5))
    c.step_error(e - e_dot)  # sets the previous error so that this step's ė is e_dot
    out = c.step_error(e)
    assert (out.e_dot, out.v_left, out.v_right) == (e_dot, v_left, v_right)
    assert (out.vl, out.vr) == (v_left // 20, v_right // 20)
    assert len(out.strengths) == 25


@SLOW
@given(st.integers(-500, 500), st.integers(1, 200))
def test_memberships_sum_and_mirror(x: int, slope: int) -> None:
    three = memberships(x, slope)
    five = memberships5(x, slope)
    assert sum(three) == sum(five) == 100
    assert all(0 <= d <= 100 for d in three + five)
    assert memberships(-x, slope) == three[::-1]
    assert memberships5(-x, slope) == five[::-1]


def _out5(e: int, e_dot: int) -> FuzzyOutput:
    c = FuzzyController(FuzzyParams(sets=5))
    c.step_error(e - e_dot)
    return c.step_error(e)


@SLOW
@given(st.integers(-300, 300), st.integers(-150, 150))
def test_5_mirror(e: int, e_dot: int) -> None:
    a, b = _out5(e, e_dot), _out5(-e, -e_dot)
    assert (a.v_left, a.v_right) == (b.v_right, b.v_left)


@SLOW
@given(st.integers(-300, 300), st.integers(-150, 150), st.integers(1, 40), st.booleans())
def test_5_monotone(e: int, e_dot: int, step: int, on_e: bool) -> None:
    # More e or more ė never speeds the left wheel up nor slows the right one down.
    a = _out5(e, e_dot)
    b = _out5(e + step, e_dot) if on_e else _out5(e, e_dot + step)
    assert b.v_left <= a.v_left
    assert b.v_right >= a.v_right
