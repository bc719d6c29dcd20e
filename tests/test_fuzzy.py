"""The fuzzy controller against hand arithmetic on thesis Annex B2's formulas.

Defaults throughout: L = 200, M = 300, H = 400 mm/s, ME = 60, MED = 30. Rule index
k = 3*i + j, i the e set (N, Z, P), j the ė set (N, Z, P):
SGTAB_L = (M,M,L, H,M,M, H,L,L) = (300,300,200, 400,300,300, 400,200,200)
SGTAB_R = (L,L,M, M,M,H, L,M,H) = (200,200,300, 300,300,400, 200,300,400)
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
        (-1000, 60, (100, 0, 0)),  # x <= -ME
        (-61, 60, (100, 0, 0)),  # x <= -ME
        (-60, 60, (100, 0, 0)),  # x == -ME
        (-59, 60, (98, 2, 0)),  # N = floor(5900/60) = floor(98.33) = 98, Z = 2
        (-30, 60, (50, 50, 0)),  # N = 3000/60 = 50
        (-1, 60, (1, 99, 0)),  # N = floor(100/60) = 1
        (0, 60, (0, 100, 0)),  # 0 <= x < ME: P = 0, Z = 100
        (1, 60, (0, 99, 1)),  # P = floor(100/60) = 1
        (59, 60, (0, 2, 98)),  # P = floor(98.33) = 98
        (60, 60, (0, 0, 100)),  # x >= ME
        (61, 60, (0, 0, 100)),
        (1000, 60, (0, 0, 100)),
        (-10, 30, (33, 67, 0)),  # N = floor(1000/30) = floor(33.3) = 33
        (7, 30, (0, 77, 23)),  # P = floor(700/30) = floor(23.3) = 23
        (10, 30, (0, 67, 33)),  # P = floor(33.3) = 33
    ],
)
def test_memberships(x: int, slope: int, expected: tuple[int, int, int]) -> None:
    assert memberships(x, slope) == expected


@pytest.mark.parametrize(
    ("dom_e", "dom_ed", "expected"),
    [
        ((0, 100, 0), (0, 100, 0), (0, 0, 0, 0, 100, 0, 0, 0, 0)),  # only min(Z,Z)
        # e=30: (0,50,50); ė=-10: (33,67,0)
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
    assert left == (300, 300, 200, 400, 300, 300, 400, 200, 200)
    assert right == (200, 200, 300, 300, 300, 400, 200, 300, 400)


@pytest.mark.parametrize(
    ("e", "e_dot", "v_left", "v_right", "vl", "vr"),
    [
        # e=0 (Z=100), ė=0 (Z=100): k4 = 100 → M, M; 300 // 20 = 15
        (0, 0, 300, 300, 15, 15),
        # e=+60 (P=100), ė=0: k7 → L, M: turn left; 200//20 = 10
        (60, 0, 200, 300, 10, 15),
        # e=-60 (N=100), ė=0: k1 → M, L
        (-60, 0, 300, 200, 15, 10),
        # e=0, ė=+30 (P=100): k5 → M, H; 400//20 = 20
        (0, 30, 300, 400, 15, 20),
        # e=0, ė=-30 (N=100): k3 → H, M
        (0, -30, 400, 300, 20, 15),
        # e=+60, ė=+30: k8 → L, H
        (60, 30, 200, 400, 10, 20),
        # e=+60, ė=-30: k6 → H, L
        (60, -30, 400, 200, 20, 10),
        # e=-60, ė=-30: k0 → M, L
        (-60, -30, 300, 200, 15, 10),
        # e=-60, ė=+30: k2 → L, M
        (-60, 30, 200, 300, 10, 15),
        # e=30: (0,50,50); ė=-10: (33,67,0); a = (0,0,0, 33,50,0, 33,50,0), sum 166
        # VL: (400*33 + 300*50 + 400*33 + 200*50) // 166 = 51400 // 166 = 309 (r 106); 309//20 = 15
        # VR: (300*33 + 300*50 + 200*33 + 300*50) // 166 = 46500 // 166 = 280 (r 20); 280//20 = 14
        (30, -10, 309, 280, 15, 14),
        # e=-30: (50,50,0); ė=10: (0,67,33); a = (0,50,33, 0,50,33, 0,0,0), sum 166
        # VL: (300*50 + 200*33 + 300*50 + 300*33) // 166 = 46500 // 166 = 280; 14
        # VR: (200*50 + 300*33 + 300*50 + 400*33) // 166 = 48100 // 166 = 289 (r 126); 14
        (-30, 10, 280, 289, 14, 14),
        # e=15: P = floor(1500/60) = 25 → (0,75,25); ė=7: (0,77,23)
        # a = (0,0,0, 0,75,23, 0,25,23), sum 146
        # VL: (300*75 + 300*23 + 200*25 + 200*23) // 146 = 39000 // 146 = 267 (r 18); 13
        # VR: (300*75 + 400*23 + 300*25 + 400*23) // 146 = 48400 // 146 = 331 (r 74); 16
        (15, 7, 267, 331, 13, 16),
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
    # e = 100-70 = 30, first call: ė = 0. (0,50,50) x (0,100,0): k4 = 50, k7 = 50
    # VL = (300*50 + 200*50) // 100 = 250 → 12; VR = (300*50 + 300*50) // 100 = 300 → 15
    out = c.step(100, 70)
    assert (out.e, out.e_dot, out.v_left, out.v_right, out.vl, out.vr) == (30, 0, 250, 300, 12, 15)
    assert out.strengths == (0, 0, 0, 0, 50, 0, 0, 50, 0)
    assert not out.qnil
    # e = 90-70 = 20, ė = 20-30 = -10 (the thesis would give 20-0 here).
    # e: P = floor(2000/60) = 33 → (0,67,33); ė: (33,67,0)
    # a = (0,0,0, 33,67,0, 33,33,0), sum 166
    # VL = (400*33 + 300*67 + 400*33 + 200*33) // 166 = 53100 // 166 = 319 (r 146) → 15
    # VR = (300*33 + 300*67 + 200*33 + 300*33) // 166 = 46500 // 166 = 280 → 14
    out = c.step(90, 70)
    assert (out.e, out.e_dot) == (20, -10)
    assert (out.v_left, out.v_right, out.vl, out.vr) == (319, 280, 15, 14)
    # trail lost: qnil, history dropped
    assert c.step(0, 0).qnil
    # e = 70-100 = -30, a first call again: ė = 0. (50,50,0) x (0,100,0): k1 = 50, k4 = 50
    # VL = (300*50 + 300*50) // 100 = 300 → 15; VR = (200*50 + 300*50) // 100 = 250 → 12
    out = c.step(70, 100)
    assert (out.e, out.e_dot, out.v_left, out.v_right, out.vl, out.vr) == (-30, 0, 300, 250, 15, 12)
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
    # e = 60, ė = 60 - 0 = 60 ≥ MED: (0,0,100) x (0,0,100): k8 → L, H
    out = c.step_error(60)
    assert (out.e_dot, out.v_left, out.v_right, out.vl, out.vr) == (60, 200, 400, 10, 20)
    # e = 60, ė = 0: k7 → L, M
    out = c.step_error(60)
    assert (out.e_dot, out.v_left, out.v_right) == (0, 200, 300)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"low": 0},
        {"low": 350},  # low > mid
        {"mid": 450},  # mid > high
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
        (-100, (100, 0, 0, 0, 0)),  # beyond -2s = -60
        (-60, (100, 0, 0, 0, 0)),
        (-45, (50, 50, 0, 0, 0)),  # NB = 100*(45-30)//30 = 50
        (-30, (0, 100, 0, 0, 0)),  # NB = 100*0//30 = 0
        (-10, (0, 33, 67, 0, 0)),  # NS = 1000//30 = 33
        (0, (0, 0, 100, 0, 0)),
        (10, (0, 0, 67, 33, 0)),
        (30, (0, 0, 0, 100, 0)),
        (45, (0, 0, 0, 50, 50)),
        (59, (0, 0, 0, 4, 96)),  # PB = 100*29//30 = 2900//30 = 96
        (60, (0, 0, 0, 0, 100)),
        (61, (0, 0, 0, 0, 100)),
    ],
)
def test_memberships5(x: int, expected: tuple[int, ...]) -> None:
    assert memberships5(x, 30) == expected


def test_singleton_tables_5() -> None:
    # levels (L, (L+M)//2, M, (M+H)//2, H) = (200, 250, 300, 350, 400); u = clamp(i+j, -2, 2)
    left, right = singleton_tables(FuzzyParams(sets=5))
    assert len(left) == len(right) == 25
    assert left[12] == right[12] == 300  # Z, Z: u = 0
    assert (left[22], right[22]) == (200, 400)  # PB, Z: u = 2
    assert (left[17], right[17]) == (250, 350)  # PS, Z: u = 1
    assert (left[16], right[16]) == (300, 300)  # PS, NS: u = 0
    assert (left[0], right[0]) == (400, 200)  # NB, NB: u = -4 → -2
    assert (left[4], right[4]) == (300, 300)  # NB, PB: u = 0


@pytest.mark.parametrize(
    ("e", "e_dot", "v_left", "v_right"),
    [
        (0, 0, 300, 300),  # Z, Z
        (120, 0, 200, 400),  # PB (e = 2*ME), Z: u = 2
        (60, 0, 250, 350),  # PS, Z: u = 1
        # e = 90: PB = 100*30//60 = 50, PS = 50; ė Z
        # VL = (250*50 + 200*50) // 100 = 225; VR = (350*50 + 400*50) // 100 = 375
        (90, 0, 225, 375),
        (60, -30, 300, 300),  # PS, NS: u = 0
        (-120, -60, 400, 200),  # NB, NB: u clamped to -2
        # e = 30: Z = 50, PS = 50 (3000//60); ė = 10: Z = 67, PS = 33 (1000//30)
        # (Z,Z) 50 u0, (Z,PS) 33 u1, (PS,Z) 50 u1, (PS,PS) 33 u2, sum 166
        # VL = (300*50 + 250*33 + 250*50 + 200*33) // 166 = 42350 // 166 = 255 (r 20)
        # VR = (300*50 + 350*33 + 350*50 + 400*33) // 166 = 57250 // 166 = 344 (r 146)
        (30, 10, 255, 344),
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
