"""Pure pursuit (thesis 5.2.2.2, 5.3.2 Fig 5.17; Coulter 1992) against hand arithmetic."""

from __future__ import annotations

import math

import pytest

from mcu.kin.pursuit import curvature, pure_pursuit, target_in_robot_frame

pytestmark = pytest.mark.timeout(30)

V = 300.0   # mm/s
B = 400.0   # mm wheel base


def test_straight_ahead_equal_speeds() -> None:
    assert curvature((0, 0, 0), (1000, 0)) == 0.0
    assert pure_pursuit((0, 0, 0), (1000, 0), V, B) == (V, V)
    # heading 90°: a target straight "up" is straight ahead
    vl, vr = pure_pursuit((100, 200, math.pi / 2), (100, 1200), V, B)
    assert vl == pytest.approx(V) and vr == pytest.approx(V)


def test_target_left_right_wheel_faster() -> None:
    # (1000, 500) ahead-left: L² = 1000² + 500² = 1 250 000, κ = 2·500 / L² = 0.0008 /mm
    assert curvature((0, 0, 0), (1000, 500)) == pytest.approx(0.0008)
    # κ·b/2 = 0.0008 · 200 = 0.16 → v_l = 300 · 0.84 = 252, v_r = 300 · 1.16 = 348
    vl, vr = pure_pursuit((0, 0, 0), (1000, 500), V, B)
    assert (vl, vr) == (pytest.approx(252.0), pytest.approx(348.0))
    assert vr > vl
    # the mean speed is v, the difference v·κ·b (eq. 5.13, 5.18)
    assert (vl + vr) / 2 == pytest.approx(V)
    assert vr - vl == pytest.approx(V * 0.0008 * B)


def test_target_right_mirrors() -> None:
    vl, vr = pure_pursuit((0, 0, 0), (1000, -500), V, B)
    assert (vl, vr) == (pytest.approx(348.0), pytest.approx(252.0))


def test_arc_passes_through_target() -> None:
    # r = 1/κ = 1250 mm; the centre (0, 1250) is 1250 from (1000, 500): √(1000² + 750²)
    r = 1 / curvature((0, 0, 0), (1000, 500))
    assert r == pytest.approx(1250.0)
    assert math.dist((0, r), (1000, 500)) == pytest.approx(r)


def test_robot_frame_rotation() -> None:
    # pose (100, 200, 90°), target (−400, 1200): d = (−500, 1000)
    # x_r = cos90·(−500) + sin90·1000 = 1000, y_r = −sin90·(−500) + cos90·1000 = 500
    xr, yr = target_in_robot_frame((100, 200, math.pi / 2), (-400, 1200))
    assert (xr, yr) == (pytest.approx(1000.0), pytest.approx(500.0))
    vl, vr = pure_pursuit((100, 200, math.pi / 2), (-400, 1200), V, B)
    assert (vl, vr) == (pytest.approx(252.0), pytest.approx(348.0))


def test_clipping_keeps_the_arc() -> None:
    # (0, 500) abeam left: L² = 250 000, κ = 1000 / 250 000 = 0.004; κ·b/2 = 0.8
    # → v_l = 300 · 0.2 = 60, v_r = 300 · 1.8 = 540
    assert pure_pursuit((0, 0, 0), (0, 500), V, B) == (pytest.approx(60.0), pytest.approx(540.0))
    # max 450: both scaled by 450/540 → 50, 450 (v_r/v_l = 9 kept)
    vl, vr = pure_pursuit((0, 0, 0), (0, 500), V, B, max_speed_mm_s=450.0)
    assert (vl, vr) == (pytest.approx(50.0), pytest.approx(450.0))
    # within the limit: unchanged
    assert pure_pursuit((0, 0, 0), (1000, 500), V, B, max_speed_mm_s=450.0) == (
        pytest.approx(252.0), pytest.approx(348.0))
    # a spin-like arc: (0, 100): κ = 200/10 000 = 0.02, κb/2 = 4 → v_l = −900, v_r = 1500
    # max 300: scale 300/1500 = 0.2 → −180, 300
    vl, vr = pure_pursuit((0, 0, 0), (0, 100), V, B, max_speed_mm_s=300.0)
    assert (vl, vr) == (pytest.approx(-180.0), pytest.approx(300.0))


def test_degenerate_targets() -> None:
    # at the robot: straight on
    assert pure_pursuit((5, 5, 1.0), (5, 5), V, B) == (V, V)
    # exactly behind at 1000: κ = 2/L = 0.002, κb/2 = 0.4 → 180, 420 (turn left)
    vl, vr = pure_pursuit((0, 0, 0), (-1000, 0), V, B)
    assert (vl, vr) == (pytest.approx(180.0), pytest.approx(420.0))


def test_bad_arguments() -> None:
    with pytest.raises(ValueError):
        pure_pursuit((0, 0, 0), (1000, 0), V, 0.0)
    with pytest.raises(ValueError):
        pure_pursuit((0, 0, 0), (1000, 0), V, B, max_speed_mm_s=-1.0)
