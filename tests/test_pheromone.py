"""The pheromone computation: hand-derived values, the thesis's quirks, fast == reference,
byte fitting, evaporation and deposit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ground.pheromap import PheroMap
from ground.pheromone import Intensities, fast, implementation, reference
from ground.pheromone.field import (PheromoneField, auto_scale, fit_scale, fit_thesis,
                                    make_fit, trail_grid)

IMPLS = [reference.compute, fast.compute]


def grid(cells: dict[tuple[int, int], int], size: int = 3, cell: int = 200) -> PheroMap:
    values = np.zeros((size, size), dtype=np.uint8)
    for (row, col), value in cells.items():
        values[row, col] = value
    return PheroMap(size, cell, values)


class FakeClock:
    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def now(self) -> float:
        return self.t

    def wall(self) -> float:
        return 1.7e9 + self.t


# --- hand-derived values (3x3 map, cell 200: x, y of the centres in {-200, 0, 200}) ------
#
# Robot at (0, 0), φ = 0, b = 380: locate() gives R = (0, -190), L = (0, 190) and the line
# A = LAY - RAY = 380, B = RAX - LAX = 0, C = LAX·RAY - RAX·LAY = 0, so a cell is in front
# when 380·cx ≥ 0, i.e. cx ≥ 0 (φ = 0 looks along +x).

@pytest.mark.parametrize("compute", IMPLS)
def test_one_cell_in_front(compute):
    # Cell (row 1, col 2) = (200, 0), value 1. Right antenna (0, -190):
    #   d = sqrt(200² + 190²) = sqrt(76100) = 275.862
    #   p = floor(100·1·(1 - 275.862/680)) = floor(59.432) = 59
    #   Φ = asin(200/275.862): the sum is 59·(sinΦ, cosΦ), of length 59.
    # Left antenna (0, 190): dy = -190, the same d, p = 59, length 59.
    assert compute(grid({(1, 2): 1}), 0, 0, 0) == pytest.approx((59.0, 59.0), abs=1e-9)


@pytest.mark.parametrize("compute", IMPLS)
def test_two_cells_and_the_asin_quirk(compute):
    # Cells (200, 200) and (200, -200), value 1. Right antenna (0, -190):
    #   first:  dx = 200, dy = 390, d = sqrt(192100) = 438.292, p = floor(35.545) = 35
    #   second: dx = 200, dy = -10, d = sqrt(40100) = 200.250, p = floor(70.551) = 70
    # Φ = asin(dx/d) makes cosΦ = |dy|/d ≥ 0 for both, so
    #   sum1 = 35·200/438.292 + 70·200/200.250 = 15.971 + 69.913 = 85.884
    #   sum2 = 35·390/438.292 + 70·10/200.250  = 31.144 +  3.496 = 34.639
    #   PR = sqrt(85.884² + 34.639²) = 92.606 (with the sign of dy kept it would be 90.22)
    # The left antenna sees the mirror image: PL = PR.
    d1, d2 = math.sqrt(192100), math.sqrt(40100)
    expected = math.hypot(35 * 200 / d1 + 70 * 200 / d2, 35 * 390 / d1 + 70 * 10 / d2)
    left, right = compute(grid({(0, 2): 1, (2, 2): 1}), 0, 0, 0)
    assert left == pytest.approx(expected, rel=1e-12) and right == left
    assert round(expected, 3) == 92.606


@pytest.mark.parametrize("compute", IMPLS)
def test_a_cell_on_the_antenna_line_counts(compute):
    # Cell (0, 200) lies on the line through the antennas: A·0 + B·200 + C = 0 ≥ 0 counts.
    #   left (0, 190):  d = 10,  p = floor(100·(1 - 10/680))  = floor(98.53) = 98, Φ = 0
    #   right (0, -190): d = 390, p = floor(100·(1 - 390/680)) = floor(42.65) = 42
    assert compute(grid({(0, 1): 1}), 0, 0, 0) == (98.0, 42.0)


@pytest.mark.parametrize("compute", IMPLS)
def test_cells_behind_and_reserved_values_are_ignored(compute):
    assert compute(grid({(1, 0): 1}), 0, 0, 0) == (0.0, 0.0)  # (-200, 0): behind
    for value in (0x80, 0xC0, 0xFF):
        assert compute(grid({(1, 2): value}), 0, 0, 0) == (0.0, 0.0)
    # 127: p = floor(100·127·(1 - 275.862/680)) = floor(7547.87) = 7547 (not 127·59)
    assert compute(grid({(1, 2): 0x7F}), 0, 0, 0) == pytest.approx((7547.0, 7547.0))
    assert compute(grid({(1, 2): 1}), 0, 0, 0).qnil is False
    assert compute(grid({(1, 0): 1}), 0, 0, 0).qnil is True


@pytest.mark.parametrize("compute", IMPLS)
def test_cells_closer_than_cellsize_over_100_are_skipped(compute):
    # CELLSIZE/100 = 2 (int division). Cell (0, 200); the robot at (0, 10 - k) puts the
    # left antenna at d = k from it; the right antenna is 380 + k away.
    m = grid({(0, 1): 1})
    assert compute(m, 0, 10, 0) == (0.0, 44.0)  # d = 0: skipped; right p = floor(44.12)
    assert compute(m, 0, 9, 0) == (0.0, 43.0)  # d = 1 < 2: skipped
    assert compute(m, 0, 8, 0) == (99.0, 43.0)  # d = 2: p = floor(100·(1 - 2/680)) = 99
    big = grid({(0, 1): 1}, cell=299)  # 299/100 = 2 as well; the cell is at (0, 299)
    assert compute(big, 0, 107, 0).left == 99.0  # d = 2


@pytest.mark.parametrize("compute", IMPLS)
def test_nothing_at_or_beyond_sigma(compute):
    m = grid({(1, 2): 1})  # right antenna at d = 275.862
    assert compute(m, 0, 0, 0, sigma=275.8)[1] == 0.0
    assert compute(m, 0, 0, 0, sigma=276)[1] == 0.0  # p = floor(0.05) = 0
    assert compute(m, 0, 0, 0, sigma=280)[1] == 1.0  # p = floor(1.48) = 1


def test_heading_uses_3_14_and_floored_antennas():
    # φ = 90°: (90·3.14)/180 = 1.57 rad, sin = 0.99999968, cos = 0.00079633;
    # RAX = 190·0.99999968 = 189.99994 → 189, RAY = -0.1513 → -1,
    # LAX = -189.99994 → -190, LAY = 0.1513 → 0.
    a = fast.antennas(0, 0, 90, 380)
    assert (a.right, a.left) == ((189, -1), (-190, 0))
    server = reference.ThesisServer(PheroMap(1))
    server.parse_buffer(0, 0, 90)
    server.locate()
    assert server.current_phi_radians == 1.57
    assert (server.rax, server.ray, server.lax, server.lay) == (189, -1, -190, 0)
    assert (server.a, server.b, server.c) == (a.a, a.b, a.c)


def test_odd_aperture_is_halved_as_a_c_int():
    assert fast.antennas(0, 0, 0, 381).right == (0, -190)  # 381/2 = 190
    assert fast.antennas(0, 0, 0, 380.5).right == (0, -191)  # a double: -190.25 → -191


@pytest.mark.parametrize("bad, message", [
    ({"cell": 150.5}, "whole number of mm"), ({"cell": 50}, "at least 100"),
    ({"sigma": 0}, "sigma"), ({"sigma": math.nan}, "sigma"),
    ({"aperture": -1}, "aperture"),
])
def test_parameters_the_c_code_could_not_run(bad, message):
    m = PheroMap(3, bad.pop("cell", 200))
    for compute in IMPLS:
        with pytest.raises(ValueError, match=message):
            compute(m, 0, 0, 0, **bad)


def test_implementation_table():
    assert implementation("fast") is fast.compute
    assert implementation("reference") is reference.compute
    with pytest.raises(ValueError, match="expected one of: fast, reference"):
        implementation("slow")


# --- fast == reference -----------------------------------------------------------------

def random_map(rng: np.random.Generator, size: int, cell: int, density: float,
               floats: bool = False) -> PheroMap:
    values = rng.integers(1, 0x80, (size, size))
    values[rng.random((size, size)) > density] = 0
    reserved = rng.random((size, size)) < 0.1
    values[reserved] = rng.integers(0x80, 0x100, int(reserved.sum()))
    m = PheroMap(size, cell, values)
    if floats:  # an evaporating field: float intensities
        m = _FloatGrid(size, cell, values * rng.random((size, size)))
    return m


class _FloatGrid:
    def __init__(self, size: int, cell: float, values: np.ndarray) -> None:
        self.size, self.cell, self.values = size, cell, values


def random_pose(rng: np.random.Generator, m) -> tuple[int, int, int]:
    reach = (m.size // 2 + 3) * m.cell  # the map and a margin around it
    near_edge = rng.random() < 0.3
    if near_edge:  # along an edge, inside or out
        x = int(rng.choice([-1, 1]) * (m.size // 2) * m.cell + rng.integers(-300, 300))
        y = int(rng.integers(-reach, reach + 1))
    else:
        x, y = (int(v) for v in rng.integers(-reach, reach + 1, 2))
    if rng.random() < 0.5:
        x, y = y, x
    phi = int(rng.choice([0, 90, 180, 270, -90, 45])) if rng.random() < 0.2 else \
        int(rng.integers(-720, 721))
    return x, y, phi


def assert_same(m, pose, sigma, aperture):
    ref = reference.compute(m, *pose, sigma=sigma, aperture=aperture)
    got = fast.compute(m, *pose, sigma=sigma, aperture=aperture)
    assert got == ref, (pose, sigma, aperture, got, ref)  # the same doubles
    return ref


def test_fast_equals_reference_on_10000_random_poses():
    rng = np.random.default_rng(20240501)
    count = nonzero = 0
    for map_no in range(100):
        size = int(rng.integers(1, 13))
        cell = int(rng.choice([100, 200, 200, 250, 333]))
        m = random_map(rng, size, cell, float(rng.choice([0.05, 0.3, 0.8, 1.0])),
                       floats=map_no % 10 == 9)
        sigma = float(rng.choice([680, 600, 150, 1000, 2000, rng.uniform(100, 1500)]))
        aperture = float(rng.choice([380, 380, 381, 0, 500.5, 1200]))
        for _ in range(100):
            left, right = assert_same(m, random_pose(rng, m), sigma, aperture)
            count += 1
            nonzero += left > 0 or right > 0
    assert count == 10_000
    assert nonzero > 3000  # the poses are not mostly off the map


def test_fast_equals_reference_on_big_maps():
    rng = np.random.default_rng(7)
    m = random_map(rng, 200, 200, 0.5)
    for _ in range(6):
        assert_same(m, random_pose(rng, m), 680, 380)
    wide = random_map(rng, 40, 200, 1.0)
    for _ in range(6):
        assert_same(wide, random_pose(rng, wide), 5000, 380)  # σ wider than the map


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 6), st.sampled_from([100, 200, 317]),
       st.integers(-2000, 2000), st.integers(-2000, 2000), st.integers(-32768, 32767),
       st.floats(1, 3000), st.integers(0, 800), st.integers(0, 2**32 - 1))
def test_fast_equals_reference_hypothesis(size, cell, x, y, phi, sigma, aperture, seed):
    m = random_map(np.random.default_rng(seed), size, cell, 0.7)
    assert_same(m, (x, y, phi), sigma, aperture)


def test_bytes_agree_as_the_floats_do():
    rng = np.random.default_rng(3)
    m = random_map(rng, 9, 200, 0.8)
    fits = [make_fit("thesis", 1), make_fit("scale", 0.76), make_fit("scale", 50)]
    for _ in range(300):
        pose = random_pose(rng, m)
        ref, got = reference.compute(m, *pose), fast.compute(m, *pose)
        for fit in fits:
            assert [fit(v) for v in got] == [fit(v) for v in ref]


# --- byte fitting ----------------------------------------------------------------------

def test_fit_scale_rounds_halves_up_and_saturates():
    assert [fit_scale(v, 1) for v in (0, 0.49, 0.5, 1.5, 2.5, 254.49, 254.5, 9999)] == \
        [0, 0, 1, 2, 3, 254, 255, 255]
    assert fit_scale(100, 0.5) == 200
    assert fit_scale(74.9, 0.5) == 150


def test_fit_thesis_truncates_and_wraps_like_unsigned_char():
    assert [fit_thesis(v) for v in (0, 0.99, 255.99, 256, 300.7, 7493.0)] == \
        [0, 0, 255, 0, 44, 7493 % 256]


def test_make_fit():
    assert make_fit("thesis", 123)(300.7) == 44
    assert make_fit("scale", 2)(300.7) == 150
    with pytest.raises(ValueError, match="scale must be a positive number"):
        make_fit("scale", 0)
    with pytest.raises(ValueError, match="expected one of: scale, thesis"):
        make_fit("mod", 1)


def test_auto_scale_puts_a_trail_centre_at_200():
    for value, sigma in ((1, 680), (1, 600), (40, 680), (127, 1500)):
        m = grid({(0, 0): value, (1, 1): 0x90})  # its strongest pheromone is `value`
        scale = auto_scale(m, sigma)
        trail = trail_grid(value, sigma, 200)
        levels = fast.compute(trail, 0, 0, 0, sigma)
        assert levels.left == levels.right
        assert fit_scale(levels.left, scale) == 200
    # unit sources, σ = 680: the trail centre reads 152.16, hence scale 0.7608
    assert auto_scale(PheroMap(5)) == pytest.approx(152.1636 / 200, rel=1e-5)


# --- evaporation and deposit -------------------------------------------------------------

def test_evaporation_is_linear_and_stops_at_zero():
    clock = FakeClock(100.0)
    m = grid({(0, 0): 100, (1, 1): 40, (2, 2): 0xFF})
    f = PheromoneField(m, clock, tau=10)
    assert f.snapshot().values.tolist() == [[100, 0, 0], [0, 40, 0], [0, 0, 255]]
    clock.t = 105.0
    assert f.snapshot().values.tolist() == [[50, 0, 0], [0, 20, 0], [0, 0, 255]]
    clock.t = 107.5
    assert f.snapshot().values[0, 0] == 25.0
    clock.t = 110.0
    assert f.snapshot().values.tolist() == [[0, 0, 0], [0, 0, 0], [0, 0, 255]]
    clock.t = 1000.0
    assert f.snapshot().values.max() == 255  # the wall stays, no negative intensity
    assert f.snapshot().values.min() == 0


def test_without_tau_nothing_evaporates():
    clock = FakeClock()
    f = PheromoneField(grid({(0, 0): 100}), clock)
    clock.t = 1e9
    assert f.snapshot().values[0, 0] == 100


def test_the_computation_reads_the_evaporating_field():
    clock = FakeClock()
    m = grid({(1, 2): 100, (0, 2): 60}, size=5)
    f = PheromoneField(m, clock, tau=8)
    clock.t = 4.0
    half = grid({(1, 2): 50, (0, 2): 30}, size=5)
    for compute in IMPLS:
        assert compute(f.snapshot(), 0, 0, 0) == compute(half, 0, 0, 0)
    assert f.snapshot().block(0, 2, 1, 3).tolist() == [[0, 30], [0, 50]]


def test_deposit_reinforces_the_robots_cell_and_restarts_its_clock():
    clock = FakeClock()
    f = PheromoneField(grid({(1, 1): 10, (0, 0): 0xFF}), clock, tau=10, deposit=5)
    clock.t = 5.0
    assert f.deposit(20, -30)  # the centre cell: 10·(1 - 5/10) = 5, plus 5
    assert f.snapshot().values[1, 1] == 10.0
    clock.t = 7.5
    assert f.snapshot().values[1, 1] == 7.5  # a new source: 10·(1 - 2.5/10)
    assert not f.deposit(-200, 200)  # the wall
    assert not f.deposit(5000, 0)  # off the map
    assert f.deposit(200, 200)  # an empty cell starts a source
    assert f.snapshot().values[0, 2] == 5.0
    assert f.deposits == 2


def test_deposit_never_reaches_the_reserved_values():
    clock = FakeClock()
    f = PheromoneField(grid({(1, 1): 120}), clock, deposit=20)
    assert f.deposit(0, 0) and f.deposit(0, 0)
    assert f.snapshot().values[1, 1] == 127.0
    assert f.to_map().values[1, 1] == 127


def test_field_parameters_are_checked():
    with pytest.raises(ValueError, match="time constant"):
        PheromoneField(PheroMap(1), FakeClock(), tau=0)
    with pytest.raises(ValueError, match="deposit"):
        PheromoneField(PheroMap(1), FakeClock(), deposit=-1)


def test_intensities_are_a_named_pair():
    levels = Intensities(1.5, 2.5)
    assert levels == (1.5, 2.5) and levels.left == 1.5 and levels.right == 2.5
