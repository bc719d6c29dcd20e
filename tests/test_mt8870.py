"""MT8870 receiver model: steering times, StD validation, frequency tolerance, ITD timer."""

import numpy as np
import pytest

from emulators.mt8870 import (
    DTMF_TONES, Mt8870Timing, StdEvent, ToneBurst, detect, frequency_ok, itd_measurement,
    noise_dropouts, tones,
)

pytestmark = pytest.mark.timeout(60)

T = Mt8870Timing()
# RC = 300e3 * 0.1e-6 = 0.03 s
# t_gtp = 0.03 * ln(5 / 2.65) = 0.03 * 0.6348782724 = 0.01904634817 s
# t_gta = 0.03 * ln(5 / 2.35) = 0.03 * 0.7550225843 = 0.02265067753 s
T_GTP = 0.01904634817
T_GTA = 0.02265067753
T_REC = 0.011 + T_GTP  # 0.03004634817 s
T_ID = 0.004 + T_GTA  # 0.02665067753 s

# MT8870D functional decode table (Q4..Q1)
CODES = {"1": 1, "2": 2, "3": 3, "4": 4, "5": 5, "6": 6, "7": 7, "8": 8, "9": 9, "0": 10,
         "*": 11, "#": 12, "A": 13, "B": 14, "C": 15, "D": 0}


def test_steering_times():
    assert T.t_gtp == pytest.approx(T_GTP, abs=1e-7)
    assert T.t_gta == pytest.approx(T_GTA, abs=1e-7)
    assert T.t_rec == pytest.approx(T_REC, abs=1e-7)
    assert T.t_id == pytest.approx(T_ID, abs=1e-7)
    assert round(T.t_gtp * 1000, 1) == 19.0
    assert round(T.t_gta * 1000, 1) == 22.7
    assert round(T.t_rec * 1000, 1) == 30.0


def test_clean_100_ms_burst():
    ev = detect(ToneBurst("5", start=1.0, duration=0.100, snr_db=40.0), T)
    # rise 1.0 + 0.0300463; fall 1.1 + 0.0266507 = 1.1266507
    assert ev == StdEvent("5", 5, pytest.approx(1.0300463, abs=1e-7),
                          pytest.approx(1.1266507, abs=1e-7))


def test_short_bursts():
    assert detect(ToneBurst("1", 0.0, 0.025, 40.0), T) is None  # 25 ms < 30.05 ms
    assert detect(ToneBurst("1", 0.0, 0.030, 40.0), T) is None  # 30 ms < 30.05 ms
    ev = detect(ToneBurst("1", 0.0, 0.031, 40.0), T)  # 31 ms: StD at 30.05, low 31 + 26.65
    assert ev.t_std == pytest.approx(T_REC)
    assert ev.t_low == pytest.approx(0.031 + T_ID)


def test_short_dropout_is_bridged():
    ev = detect(ToneBurst("1", 0.0, 0.100, 40.0, dropouts=((0.020, 0.005),)), T)
    assert ev.t_std == pytest.approx(T_REC)  # no offset
    assert ev.t_low == pytest.approx(0.100 + T_ID)


def test_long_dropout_restarts_validation():
    # gap 20..35 ms > 10 ms: the run restarts at 35 ms, StD at 35 + 30.05 = 65.05 ms
    ev = detect(ToneBurst("1", 0.0, 0.100, 40.0, dropouts=((0.020, 0.015),)), T)
    assert ev.t_std == pytest.approx(0.035 + T_REC)
    assert ev.t_low == pytest.approx(0.100 + T_ID)
    # in a 60 ms burst the second run (35..60 ms = 25 ms) is too short: nothing
    assert detect(ToneBurst("1", 0.0, 0.060, 40.0, dropouts=((0.020, 0.015),)), T) is None


def test_gaps_after_latch():
    # StD at 30.05 ms; a 15 ms gap at 60 ms is < t_id (26.65 ms): StD stays high to the end
    ev = detect(ToneBurst("1", 0.0, 0.100, 40.0, dropouts=((0.060, 0.015),)), T)
    assert ev.t_std == pytest.approx(T_REC)
    assert ev.t_low == pytest.approx(0.100 + T_ID)
    # a 30 ms gap at 40 ms (>= t_id): StD falls at 40 + 26.65 = 66.65 ms
    ev = detect(ToneBurst("1", 0.0, 0.100, 40.0, dropouts=((0.040, 0.030),)), T)
    assert ev.t_low == pytest.approx(0.040 + T_ID)


def test_dropouts_at_the_edges():
    # a dropout over the first 10 ms just delays the start: StD at 10 + 30.05 ms
    ev = detect(ToneBurst("1", 2.0, 0.100, 40.0, dropouts=((0.0, 0.010),)), T)
    assert ev.t_std == pytest.approx(2.010 + T_REC)
    # one over the last 20 ms ends the tone at 80 ms
    ev = detect(ToneBurst("1", 2.0, 0.100, 40.0, dropouts=((0.080, 0.050),)), T)
    assert ev.t_low == pytest.approx(2.080 + T_ID)


def test_snr_below_min():
    assert detect(ToneBurst("1", 0.0, 0.1, 9.9), T, min_snr_db=10.0) is None
    assert detect(ToneBurst("1", 0.0, 0.1, 10.0), T, min_snr_db=10.0) is not None


def test_frequency_edges():
    # 1000 Hz: accept up to 0.015 * 1000 + 2 = 17 Hz, reject from 0.035 * 1000 = 35 Hz
    assert frequency_ok(1000.0, 1017.0, T)
    assert frequency_ok(1000.0, 983.0, T)
    assert not frequency_ok(1000.0, 1035.0, T)
    assert not frequency_ok(1000.0, 965.0, T)
    # 1026 Hz: p = (35 - 26) / (35 - 17) = 0.5
    rng = np.random.default_rng(3)
    share = np.mean([frequency_ok(1000.0, 1026.0, T, rng) for _ in range(4000)])
    assert share == pytest.approx(0.5, abs=0.03)
    # 1020 Hz: p = 15 / 18 = 0.833; 1032 Hz: p = 3 / 18 = 0.167
    share = np.mean([frequency_ok(1000.0, 1020.0, T, rng) for _ in range(4000)])
    assert share == pytest.approx(0.833, abs=0.03)
    share = np.mean([frequency_ok(1000.0, 1032.0, T, rng) for _ in range(4000)])
    assert share == pytest.approx(0.167, abs=0.03)
    # without rng: inner half of the band accepted
    assert frequency_ok(1000.0, 1025.0, T) and not frequency_ok(1000.0, 1027.0, T)


def test_burst_frequency_error():
    # +1.6 %: 697 Hz is off 11.15 Hz (limit 12.455), 1633 Hz 26.13 Hz (limit 26.495): ok
    assert detect(ToneBurst("A", 0.0, 0.1, 40.0, freq_error=0.016), T) is not None
    # +3.6 % is beyond 3.5 % for both tones
    assert detect(ToneBurst("A", 0.0, 0.1, 40.0, freq_error=0.036), T) is None
    assert detect(ToneBurst("A", 0.0, 0.1, 40.0, freq_error=-0.036), T) is None


def test_codes_for_every_key():
    for key, code in CODES.items():
        ev = detect(ToneBurst(key, 0.0, 0.1, 40.0), T)
        assert (ev.key, ev.code) == (key, code)
    assert detect(ToneBurst("d", 0.0, 0.1, 40.0), T).code == 0
    with pytest.raises(ValueError):
        detect(ToneBurst("E", 0.0, 0.1, 40.0), T)


def test_tone_table():
    assert len(DTMF_TONES) == 16
    assert tones("1") == (697.0, 1209.0)
    assert tones("0") == (941.0, 1336.0)
    assert tones("#") == (941.0, 1477.0)
    assert tones("D") == (941.0, 1633.0)


def test_noise_dropouts():
    rng = np.random.default_rng(11)
    assert noise_dropouts(0.1, 20.0, rng) == ()
    assert noise_dropouts(0.1, 15.0, rng) == ()
    drops = noise_dropouts(0.1, 10.0, np.random.default_rng(11))
    assert drops == noise_dropouts(0.1, 10.0, np.random.default_rng(11))
    assert len(drops) > 0
    assert all(0 <= o < 0.1 and 0 < n and o + n <= 0.1 + 1e-12 for o, n in drops)
    assert list(drops) == sorted(drops)
    # mean count at 10 dB: 20 * (15 - 10) = 100 /s * 0.1 s = 10 dropouts per burst
    counts = [len(noise_dropouts(0.1, 10.0, rng)) for _ in range(500)]
    assert np.mean(counts) == pytest.approx(10.0, rel=0.1)


def test_noisy_bursts_sometimes_fail():
    rng = np.random.default_rng(5)
    results = [detect(ToneBurst("3", 0.0, 0.1, 10.0,
                                dropouts=noise_dropouts(0.1, 10.0, rng)), T)
               for _ in range(300)]
    fails = sum(r is None for r in results)
    assert 0 < fails < 300
    clean = [detect(ToneBurst("3", 0.0, 0.1, 30.0, dropouts=noise_dropouts(0.1, 30.0, rng)), T)
             for _ in range(20)]
    assert all(r is not None for r in clean)


def test_itd_timer():
    # 200 mm / 343420 mm/s = 582.38 us -> 582 counts of 1 us
    assert itd_measurement(200.0 / 343420.0) == 582
    assert itd_measurement(-200.0 / 343420.0) == -582
    assert itd_measurement(0.0) == 0
    # 4 us ticks: 582.38 / 4 = 145.6 -> 146 ticks = 584 us
    assert itd_measurement(582.38e-6, resolution_s=4e-6) == 584
    # random counter phase: 582 or 583, 582.38 on average
    rng = np.random.default_rng(2)
    vals = [itd_measurement(582.38e-6, rng=rng) for _ in range(4000)]
    assert set(vals) == {582, 583}
    assert np.mean(vals) == pytest.approx(582.38, abs=0.03)
    # edge jitter widens the spread
    vals = [itd_measurement(582.38e-6, jitter_s=3e-6, rng=rng) for _ in range(4000)]
    assert np.std(vals) == pytest.approx(3.0, rel=0.1)
