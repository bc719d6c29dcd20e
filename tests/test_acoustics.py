"""Ultrasonic beacon acoustics: speed of sound, levels, patterns, occlusion, ITD, jitter."""

import math

import numpy as np
import pytest

from emulators.acoustics import (
    AcousticSettings, Arrival, BeaconSpec, burst_arrivals, itd, jitter_sigma, mic_positions,
    path_blocked, propagate, speed_mm_s, speed_of_sound,
)
from emulators.physics import Pose

pytestmark = pytest.mark.timeout(60)

NO_WALLS = np.empty((0, 4))
S = AcousticSettings()
OMNI = BeaconSpec("b1", 0.0, 0.0, "1")


def test_speed_of_sound():
    # 331.3 + 0.606 * 20 = 331.3 + 12.12 = 343.42 m/s
    assert speed_of_sound(20.0) == pytest.approx(343.42)
    assert speed_mm_s(20.0) == pytest.approx(343420.0)
    assert speed_of_sound(0.0) == pytest.approx(331.3)
    # 331.3 + 0.606 * 30 = 349.48
    assert speed_of_sound(30.0) == pytest.approx(349.48)


def test_delay_3430_mm():
    # mic at 3430 mm facing the beacon: 343420 * 0.01 = 3434.2 mm, 4.2 mm too far, so
    # 3430 / 343420 = 0.01 - 4.2 / 343420 = 0.01 - 0.0000122299 = 0.0099877701 s
    a = propagate(OMNI, (3430.0, 0.0), NO_WALLS, S, math.pi)
    assert a is not None and a.direct
    assert a.delay_s == pytest.approx(0.0099877701, rel=1e-8)
    assert a.delay_s == pytest.approx(9.988e-3, abs=1e-6)


def test_delay_uses_the_true_temperature():
    # 3000 mm at 0 degC: 3000 / 331300 = 0.0090552369 s
    a = propagate(OMNI, (3000.0, 0.0), NO_WALLS, AcousticSettings(temp_c=0.0), math.pi)
    assert a.delay_s == pytest.approx(0.0090552369, rel=1e-8)


def test_level_at_1_and_2_m_on_axis():
    # 1 m: 100 - 20 log10(1) - 1.3 * 1 = 98.7 dB; SNR 98.7 - 40 = 58.7 dB
    a = propagate(OMNI, (1000.0, 0.0), NO_WALLS, S, math.pi)
    assert a.level_db == pytest.approx(98.7)
    assert a.snr_db == pytest.approx(58.7)
    # 2 m: 100 - 20 log10(2) - 1.3 * 2 = 100 - 6.0206 - 2.6 = 91.3794 dB
    b = propagate(OMNI, (2000.0, 0.0), NO_WALLS, S, math.pi)
    assert b.level_db == pytest.approx(91.3794, abs=1e-4)
    assert a.level_db - b.level_db == pytest.approx(6.0206 + 1.3, abs=1e-4)


def test_beacon_beam_minus_6_db_at_half_angle():
    aimed = BeaconSpec("b", 0.0, 0.0, "1", heading_deg=0.0)  # 85 deg total beam
    for deg in (42.5, -42.5):
        t = math.radians(deg)
        mic = (1000.0 * math.cos(t), 1000.0 * math.sin(t))
        # facing back at the beacon: no microphone loss; 98.7 - 6 = 92.7 dB
        a = propagate(aimed, mic, NO_WALLS, S, t + math.pi)
        assert a.level_db == pytest.approx(92.7)
    # on axis the pattern adds nothing: 98.7
    assert propagate(aimed, (1000.0, 0.0), NO_WALLS, S, math.pi).level_db == pytest.approx(98.7)
    # quadratic in dB: at 85 deg (twice the half angle) -6 * 2**2 = -24 -> 74.7
    t = math.radians(85.0)
    a = propagate(aimed, (1000.0 * math.cos(t), 1000.0 * math.sin(t)), NO_WALLS, S,
                  t + math.pi)
    assert a.level_db == pytest.approx(74.7)


def test_microphone_pattern_and_nothing_from_behind():
    # beacon 1 m ahead of a mic facing it: 98.7; turned by 60 deg (mic -6 dB edge): 92.7
    ahead = propagate(OMNI, (1000.0, 0.0), NO_WALLS, S, math.pi)
    turned = propagate(OMNI, (1000.0, 0.0), NO_WALLS, S, math.pi + math.radians(60.0))
    assert ahead.level_db - turned.level_db == pytest.approx(6.0)
    # exactly abeam (90 deg): -6 * (90/60)**2 = -13.5 dB, still heard
    abeam = propagate(OMNI, (1000.0, 0.0), NO_WALLS, S, math.pi / 2)
    assert abeam.level_db == pytest.approx(98.7 - 13.5)
    # more than 90 deg off the heading: not heard
    assert propagate(OMNI, (1000.0, 0.0), NO_WALLS, S, math.radians(80.0)) is None
    assert propagate(OMNI, (1000.0, 0.0), NO_WALLS, S, 0.0) is None


WALL = np.array([[1500.0, -500.0, 1500.0, 500.0]])


def test_wall_drops_the_burst():
    assert propagate(OMNI, (3000.0, 0.0), WALL, S, math.pi) is None
    # the same wall off to the side does not block
    side = np.array([[1500.0, 500.0, 1500.0, 1500.0]])
    assert propagate(OMNI, (3000.0, 0.0), side, S, math.pi).direct


def test_wall_gives_a_late_weak_echo():
    echo = AcousticSettings(occlusion="echo")
    direct = propagate(OMNI, (3000.0, 0.0), NO_WALLS, echo, math.pi)
    late = propagate(OMNI, (3000.0, 0.0), WALL, echo, math.pi)
    assert late is not None and not late.direct and direct.direct
    # path 3000 * 1.3 = 3900 mm: delay 3900 / 343420 = 0.0113563566 s
    assert late.delay_s == pytest.approx(0.0113563566, rel=1e-8)
    assert late.delay_s == pytest.approx(direct.delay_s * 1.3)
    # 100 - 20 log10(3.9) - 1.3 * 3.9 - 10 = 100 - 11.8213 - 5.07 - 10 = 73.1087
    assert late.level_db == pytest.approx(73.1087, abs=1e-4)
    # direct: 100 - 9.5424 - 3.9 = 86.5576
    assert direct.level_db == pytest.approx(86.5576, abs=1e-4)


def test_people_block_too():
    person = np.array([[1500.0, 100.0, 250.0]])  # circle across the path
    assert propagate(OMNI, (3000.0, 0.0), NO_WALLS, S, math.pi, person) is None
    away = np.array([[1500.0, 400.0, 250.0]])
    assert propagate(OMNI, (3000.0, 0.0), NO_WALLS, S, math.pi, away) is not None


def test_beacon_on_a_wall_is_not_hidden_by_it():
    wall = np.array([[0.0, -1000.0, 0.0, 1000.0]])
    assert not path_blocked((0.0, 0.0), (2000.0, 0.0), wall)
    assert path_blocked((-10.0, 0.0), (2000.0, 0.0), wall)


def test_below_min_snr_is_not_heard():
    # at 3 m the level is 86.5576 dB; a 77 dB noise floor leaves 9.56 dB < 10 dB
    assert propagate(OMNI, (3000.0, 0.0), NO_WALLS, AcousticSettings(noise_db=77.0),
                     math.pi) is None
    # 76 dB: 10.56 dB SNR is enough
    a = propagate(OMNI, (3000.0, 0.0), NO_WALLS, AcousticSettings(noise_db=76.0), math.pi)
    assert a.snr_db == pytest.approx(10.5576, abs=1e-4)


def test_mic_positions():
    # facing +x: A on the left (+y), B on the right
    assert mic_positions((0.0, 0.0, 0.0), 200.0) == ((0.0, 100.0), (0.0, -100.0))
    (ax, ay), (bx, by) = mic_positions(Pose(1000.0, 2000.0, math.pi / 2), 200.0)
    # facing +y: left is -x
    assert (ax, ay) == pytest.approx((900.0, 2000.0))
    assert (bx, by) == pytest.approx((1100.0, 2000.0))


def test_itd_straight_ahead_is_zero():
    a, b = burst_arrivals(BeaconSpec("b", 3000.0, 0.0, "1"), Pose(0, 0, 0), NO_WALLS, S)
    assert itd(a, b) == pytest.approx(0.0, abs=1e-12)


def test_itd_left_positive_right_negative():
    # beacon at +y, robot facing +x: A at (0, 100) is 2900 mm, B at (0, -100) 3100 mm away;
    # itd = 200 / 343420 = 582.38 us
    a, b = burst_arrivals(BeaconSpec("b", 0.0, 3000.0, "1"), (0.0, 0.0, 0.0), NO_WALLS, S)
    assert itd(a, b) == pytest.approx(200.0 / 343420.0)
    assert itd(a, b) == pytest.approx(582.4e-6, abs=0.05e-6)
    a, b = burst_arrivals(BeaconSpec("b", 0.0, -3000.0, "1"), (0.0, 0.0, 0.0), NO_WALLS, S)
    assert itd(a, b) == pytest.approx(-582.38e-6, abs=0.01e-6)
    # 30 deg left at 3 m: far-field a/c * sin(30) = 291.2 us, exact path difference close
    t = math.radians(30.0)
    a, b = burst_arrivals(BeaconSpec("b", 3000 * math.cos(t), 3000 * math.sin(t), "1"),
                          (0.0, 0.0, 0.0), NO_WALLS, S)
    assert itd(a, b) == pytest.approx(291.2e-6, rel=0.01)


def test_itd_is_a_plain_difference():
    assert itd(Arrival(0.010, 80, 40, True), Arrival(0.0105, 80, 40, True)) == \
        pytest.approx(0.0005)


def test_jitter_sigma():
    # >= 30 dB: the base 2 us
    assert jitter_sigma(40.0, S) == pytest.approx(2e-6)
    assert jitter_sigma(30.0, S) == pytest.approx(2e-6)
    # 20 dB: 2 * 10**(10/20) = 6.3246 us
    assert jitter_sigma(20.0, S) == pytest.approx(6.3246e-6, rel=1e-4)


def test_burst_jitter_is_seeded_and_sized():
    beacon = BeaconSpec("b", 3000.0, 0.0, "1")  # 3 m ahead: SNR about 46 dB, sigma 2 us
    clean, _ = burst_arrivals(beacon, (0.0, 0.0, 0.0), NO_WALLS, S)
    rng = np.random.default_rng(7)
    delays = np.array([burst_arrivals(beacon, (0.0, 0.0, 0.0), NO_WALLS, S, rng)[0].delay_s
                       for _ in range(2000)])
    assert abs(delays.mean() - clean.delay_s) < 0.3e-6
    assert delays.std() == pytest.approx(2e-6, rel=0.1)
    again = burst_arrivals(beacon, (0.0, 0.0, 0.0), NO_WALLS, S, np.random.default_rng(7))
    first = burst_arrivals(beacon, (0.0, 0.0, 0.0), NO_WALLS, S, np.random.default_rng(7))
    assert again == first


def test_settings_validate_occlusion():
    with pytest.raises(ValueError):
        AcousticSettings(occlusion="bounce")
