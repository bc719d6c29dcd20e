"""Bubble rebound against hand arithmetic on thesis 6.3 and Annex C's check_for_free_area.

SPTAB = (4, 3, 2, 1, -1, -2, -3, -4); 180/8 = 22.5, so temp1 = sigma1 * 22.5 / sigma2.
LIM is bubble_limits(DEFAULT_K, 300 mm/s, 0.1 s): V*dt = 30 mm, K*30/10 = 3K cm.
"""

from __future__ import annotations

import pytest

from mcu.kin.rebound import (
    DEFAULT_K,
    DEFAULT_SPTAB,
    Obstacles,
    Rebound,
    bubble_limits,
    check_obstacles,
    new_heading,
    rebound_angle,
)

pytestmark = pytest.mark.timeout(30)

# 3 * (0, 7, 8, 12, 12, 8, 7, 0)
LIM = (0, 21, 24, 36, 36, 24, 21, 0)


def test_defaults() -> None:
    assert DEFAULT_SPTAB == (4, 3, 2, 1, -1, -2, -3, -4)
    assert sum(DEFAULT_SPTAB) == 0


@pytest.mark.parametrize(
    ("k", "speed", "dt", "expected"),
    [
        (DEFAULT_K, 300, 0.1, LIM),
        # V*dt = 500*0.25 = 125 mm; 7*125 = 875 mm = 87.5 → 88; 8*125 = 100; 12*125 = 150
        (DEFAULT_K, 500, 0.25, (0, 88, 100, 150, 150, 100, 88, 0)),
        # 865 mm = 86.5 cm → 87 (half up); 0.5*865 = 432.5 mm = 43.25 → 43; 2*865 = 173
        ((1.0, 0.5, 2.0, 0, 0, 0, 0, 0), 865, 1.0, (87, 43, 173, 0, 0, 0, 0, 0)),
        (DEFAULT_K, 0, 0.1, (0,) * 8),
    ],
)
def test_bubble_limits(k, speed, dt, expected) -> None:
    assert bubble_limits(k, speed, dt) == expected


def test_bubble_limits_rejected() -> None:
    with pytest.raises(ValueError):
        bubble_limits(DEFAULT_K[:7], 300, 0.1)
    with pytest.raises(ValueError):
        bubble_limits(DEFAULT_K, -1, 0.1)
    with pytest.raises(ValueError):
        bubble_limits(DEFAULT_K, 300, -0.1)
    with pytest.raises(ValueError):
        bubble_limits((-1.0,) + DEFAULT_K[1:], 300, 0.1)


@pytest.mark.parametrize(
    ("sonar", "expected"),
    [
        ((500,) * 8, Obstacles(False, False)),
        # sonars 0 and 7 are not tested: 0 <= 0 on both, still clear
        ((0, 500, 500, 500, 500, 500, 500, 0), Obstacles(False, False)),
        ((500, 21, 500, 500, 500, 500, 500, 500), Obstacles(True, False)),  # 21 <= 21
        ((500, 22, 500, 500, 500, 500, 500, 500), Obstacles(False, False)),  # 22 > 21
        ((500, 500, 500, 36, 500, 500, 500, 500), Obstacles(True, True)),  # sonar 3 at 36
        ((500, 500, 500, 500, 30, 500, 500, 500), Obstacles(True, True)),  # sonar 4
        ((500, 500, 500, 500, 500, 24, 500, 500), Obstacles(True, False)),  # sonar 5 only
    ],
)
def test_check_obstacles(sonar, expected) -> None:
    assert check_obstacles(sonar, LIM) == expected


@pytest.mark.parametrize(
    ("sonar", "expected"),
    [
        # all 500: sigma1 = 500*(4+3+2+1-1-2-3-4) = 0; sigma2 = 8*501 = 4008; raw 0; clear
        ((500,) * 8, Rebound(0, 4008, 0, 0)),
        # sigma1 = 2000+1500+1000+100-30-120-600-1200 = 2650; sigma2 = 8+2190 = 2198
        # temp1 = 2650*22.5/2198 = 59625/2198 = 27.13 → 27; |27| < 30, ahead (30 <= 36): +45
        ((500, 500, 500, 100, 30, 60, 200, 300), Rebound(2650, 2198, 27, 72)),
        # the mirror: sigma1 = 1200+600+120+30-100-1000-1500-2000 = -2650; sigma2 = 2198
        # temp1 = -27.13 → floor -28; ahead (sonar 3 = 30): -28-50 = -78
        ((300, 200, 60, 30, 100, 500, 500, 500), Rebound(-2650, 2198, -28, -78)),
        # sigma1 = 2000+1500+1000+500-30-60-90-120 = 4700; sigma2 = 8+2120 = 2128
        # temp1 = 105750/2128 = 49.69 → 49; |49| >= 30: no kick although ahead
        ((500, 500, 500, 500, 30, 30, 30, 30), Rebound(4700, 2128, 49, 49)),
        # sigma1 = 2000+1500+1000+100-100-120-600-1200 = 2580; sigma2 = 8+2260 = 2268
        # temp1 = 58050/2268 = 25.60 → 25; sonars 3, 4 = 100 > 36: not ahead, no kick
        ((500, 500, 500, 100, 100, 60, 200, 300), Rebound(2580, 2268, 25, 25)),
        # sigma1 = 2000+1500+180+30-30-700-300-400 = 2280; sigma2 = 8+1700 = 1708
        # temp1 = 51300/1708 = 30.04 → 30; |30| is not < 30: no kick
        ((500, 500, 90, 30, 30, 350, 100, 100), Rebound(2280, 1708, 30, 30)),
        # sigma1 = 400+300+700+30-30-160-1500-2000 = -2260; sigma2 = 8+1690 = 1698
        # temp1 = -50850/1698 = -29.95 → floor -30: no kick
        ((100, 100, 350, 30, 30, 80, 500, 500), Rebound(-2260, 1698, -30, -30)),
        # all zero: sigma1 = 0, sigma2 = 8; ahead (0 <= 36): 0 + 45
        ((0,) * 8, Rebound(0, 8, 0, 45)),
    ],
)
def test_rebound_angle(sonar, expected) -> None:
    assert rebound_angle(sonar, LIM) == expected


def test_rebound_all_500_kicks_only_if_ahead() -> None:
    # sigma1 = 0 → raw 0; with every limit at 500 sonars 3, 4 are "ahead": 0 >= 0 → +45
    assert rebound_angle((500,) * 8, (500,) * 8) == Rebound(0, 4008, 0, 45)
    assert rebound_angle((500,) * 8, (499,) * 8).angle == 0


def test_rebound_configurable() -> None:
    sonar = (500, 500, 500, 500, 30, 30, 30, 30)  # raw 49, ahead (above)
    assert rebound_angle(sonar, LIM, kick=(10, -20), straight=50).angle == 59  # 49 + 10
    # SPTAB reversed: sigma1 = -4700, temp1 = -49.69 → -50; |-50| < 60: -50 - 20 = -70
    rb = rebound_angle(sonar, LIM, sptab=DEFAULT_SPTAB[::-1], kick=(10, -20), straight=60)
    assert rb == Rebound(-4700, 2128, -50, -70)


def test_rebound_rejected() -> None:
    with pytest.raises(ValueError):
        rebound_angle((500,) * 7, LIM)
    with pytest.raises(ValueError):
        rebound_angle((500,) * 8, LIM[:7])
    with pytest.raises(ValueError):
        rebound_angle((500,) * 8, LIM, sptab=(1,) * 9)
    with pytest.raises(ValueError):
        rebound_angle((-1,) + (500,) * 7, LIM)
    with pytest.raises(ValueError):
        check_obstacles((500,) * 9, LIM)


@pytest.mark.parametrize(
    ("current", "swing", "expected"),
    [
        (90, 45, 135),
        (10, -50, 320),  # -40 + 360
        (350, 45, 35),  # 395 - 360
        (300, 60, 0),  # 360: the thesis keeps 360, normalised to 0
        (0, 0, 0),
        (180, -180, 0),
        (0, -78, 282),  # -78 + 360
        (359, 1, 0),
        (270, 89, 359),
    ],
)
def test_new_heading(current: int, swing: int, expected: int) -> None:
    assert new_heading(current, swing) == expected
