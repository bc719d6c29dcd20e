"""DTMF waveform mode: synthesis, Goertzel powers, the MT8870 model and the carrier path."""

import math

import numpy as np
import pytest

from emulators.dtmf_waveform import (
    BINS, FS, MT8870_CODES, N, T_GTA, T_GTP, Detection, Mt8870Model, demodulate,
    dtmf_powers, goertzel_power, identification_rate, synthesize,
)

pytestmark = pytest.mark.timeout(60)

# ITU-T Q.23 frequency table and MT8870D Table 1 codes, written out literally.
LITERAL_TONES = {
    "1": (697, 1209), "2": (697, 1336), "3": (697, 1477), "A": (697, 1633),
    "4": (770, 1209), "5": (770, 1336), "6": (770, 1477), "B": (770, 1633),
    "7": (852, 1209), "8": (852, 1336), "9": (852, 1477), "C": (852, 1633),
    "*": (941, 1209), "0": (941, 1336), "#": (941, 1477), "D": (941, 1633),
}
LITERAL_CODES = {"1": 1, "2": 2, "3": 3, "4": 4, "5": 5, "6": 6, "7": 7, "8": 8, "9": 9,
                 "0": 10, "*": 11, "#": 12, "A": 13, "B": 14, "C": 15, "D": 0}
KEYS = tuple(LITERAL_TONES)
BLOCK_S = N / FS                      # 25.6 ms


@pytest.fixture(scope="module")
def model():
    return Mt8870Model()


def keys_of(dets):
    return [d.key for d in dets]


def test_tables_match_the_datasheets():
    from wires.dtmf import TONES
    assert {k: tuple(v) for k, v in TONES.items()} == LITERAL_TONES
    assert MT8870_CODES == LITERAL_CODES
    assert BINS == (18, 20, 22, 24, 31, 34, 38, 42)
    # tGTP = 300 kOhm * 0.1 uF * ln(5 / (5 - 2.35)) = 0.03 s * 0.6349 = 19.05 ms
    assert T_GTP == pytest.approx(0.01905, abs=5e-5)
    assert T_GTA == pytest.approx(0.02265, abs=5e-5)


def test_goertzel_pure_tone_at_bin_centre():
    # x[n] = A cos(2 pi k n / N) = (A/2)(e^{j..} + e^{-j..}); the DFT sum at bin k adds
    # N copies of A/2 (the other exponential sums to 0 over a whole number of periods),
    # so X(k) = A N / 2 and |X(k)|^2 = (A N / 2)^2. A = 0.5, N = 205:
    # (0.5 * 205 / 2)^2 = 51.25^2 = 2626.5625.
    a, k = 0.5, 31
    x = a * np.cos(2 * np.pi * k * np.arange(N) / N)
    assert goertzel_power(x, k, N) == pytest.approx(2626.5625, rel=1e-9)
    powers = dtmf_powers(x)
    assert powers[BINS.index(k)] == pytest.approx(2626.5625, rel=1e-9)
    # integer bins of the same N are orthogonal: the other seven are ~0
    others = np.delete(powers, BINS.index(k))
    assert others.max() < 1e-9 * 2626.5625
    for kk in BINS:
        if kk != k:
            assert goertzel_power(x, kk, N) < 1e-9 * 2626.5625


def test_vectorised_powers_equal_the_recurrence():
    x = np.random.default_rng(5).normal(size=N)
    expected = [goertzel_power(x, k, N) for k in BINS]
    np.testing.assert_allclose(dtmf_powers(x), expected, rtol=1e-9)
    with pytest.raises(ValueError):
        dtmf_powers(x[:-1])


def test_synthesize_levels_and_twist():
    x = synthesize("5", 1.0)                                 # 770 + 1336 Hz, 1 s
    assert x.size == 8000 and np.abs(x).max() <= 1.0 + 1e-12
    # a_lo = a_hi = 0.5: power 2 * 0.5^2 / 2 = 0.25
    assert np.mean(x ** 2) == pytest.approx(0.25, rel=1e-3)
    y = synthesize("5", 0.2, twist_db=6.0)[:N]
    p = dtmf_powers(y)
    twist = 10 * math.log10(p[5] / p[1])                     # col 1336 (k=34) / row 770
    assert twist == pytest.approx(6.0, abs=1.5)              # +- scalloping of the bins
    noisy = synthesize("5", 1.0, snr_db=0.0, rng=np.random.default_rng(1))
    assert np.mean((noisy - x) ** 2) == pytest.approx(0.25, rel=0.05)
    with pytest.raises(ValueError):
        synthesize("E", 0.1)


@pytest.mark.parametrize("duration", [0.040, 0.100])
def test_every_key_decodes_once_with_std_in_window(model, duration):
    lead = 0.050
    for key in KEYS:
        x = np.concatenate([np.zeros(int(lead * FS)), synthesize(key, duration)])
        dets = model.decode(x)
        assert keys_of(dets) == [key], key
        d = dets[0]
        assert isinstance(d, Detection) and d.code == LITERAL_CODES[key]
        assert T_GTP <= d.t_std - lead <= T_GTP + 2 * BLOCK_S, (key, d)
        assert d.t_end > d.t_std


def test_duration_non_operate_and_operate(model):
    # Q.24: 40 ms must operate, < 23 ms must not.
    for key in KEYS:
        assert model.decode(synthesize(key, 0.020)) == [], key
        assert model.decode(synthesize(key, 0.022)) == [], key
        assert keys_of(model.decode(synthesize(key, 0.040))) == [key], key


def test_frequency_tolerance(model):
    # Bins are 8000/205 = 39.0 Hz wide, so the Goertzel magnitude alone cannot tell +1.5 %
    # from +3.5 %: 770 Hz * 1.035 = 797 Hz is only 0.42 bin from k=20 (-2.4 dB), less
    # loss than 1336 Hz * 1.015 = 1356 Hz, 0.75 bin from k=34 (-10.5 dB), which must pass.
    # The model therefore estimates each tone's frequency from the phase advance between
    # two windows 51 samples apart (unambiguous to +-78 Hz > 3.5 % of 1633 Hz) and accepts
    # within 2.5 % + 2 Hz of nominal, midway between the Q.24 operate (1.5 %) and
    # non-operate (3.5 %) limits; the level checks use the power corrected for the
    # scalloping loss at the estimated offset.
    for fe in (0.015, -0.015):
        for key in KEYS:
            assert keys_of(model.decode(synthesize(key, 0.1, freq_error=fe))) == [key], \
                (key, fe)
    for fe in (0.035, -0.035):
        for key in KEYS:
            assert model.decode(synthesize(key, 0.1, freq_error=fe)) == [], (key, fe)


def test_twist(model):
    # Q.24: normal twist (high group stronger) up to 8 dB, reverse up to 4 dB.
    for key in KEYS:
        assert keys_of(model.decode(synthesize(key, 0.1, twist_db=6.0))) == [key], key
        assert keys_of(model.decode(synthesize(key, 0.1, twist_db=-3.0))) == [key], key
        assert model.decode(synthesize(key, 0.1, twist_db=12.0)) == [], key
        assert model.decode(synthesize(key, 0.1, twist_db=-6.0)) == [], key


def test_snr(model):
    rng = np.random.default_rng(2026)
    for key in KEYS:
        assert keys_of(model.decode(synthesize(key, 0.1, snr_db=20.0, rng=rng))) == [key]
    assert identification_rate("5", -10.0, 20, rng) <= 0.1
    rates = [identification_rate("8", snr, 20, rng) for snr in (-5.0, 0.0, 1.0, 2.0, 5.0)]
    assert rates[0] <= 0.1 and rates[-1] == 1.0
    assert all(b >= a - 0.15 for a, b in zip(rates, rates[1:])), rates


def test_noise_only_and_silence_give_nothing(model):
    rng = np.random.default_rng(3)
    assert model.decode(rng.normal(0.0, 0.5, 4000)) == []
    assert model.decode(np.zeros(4000)) == []
    assert model.decode(np.zeros(10)) == []


def test_dropouts_and_sequences(model):
    x = synthesize("9", 0.1)
    short = x.copy()
    short[400:440] = 0.0                                     # 5 ms dropout: bridged
    assert keys_of(model.decode(short)) == ["9"]
    gap = np.concatenate([x, np.zeros(int(0.040 * FS)), x])   # 40 ms pause: two digits
    dets = model.decode(gap)
    assert keys_of(dets) == ["9", "9"] and dets[0].t_end <= dets[1].t_std
    seq = np.concatenate([synthesize("1", 0.05), np.zeros(400), synthesize("#", 0.05)])
    assert keys_of(model.decode(seq)) == ["1", "#"]
    with pytest.raises(ValueError):
        model.decode(x, fs=16000)


def test_carrier_path():
    fs, fc = 320000.0, 40000.0
    rng = np.random.default_rng(11)
    x = synthesize("7", 0.050, fs=fs, snr_db=20.0, rng=rng, carrier_hz=fc)
    assert x.size == 16000
    env = demodulate(x, fs, fc)
    assert env.size == 400
    # the envelope is ~mod_index * tones: at the two tone bins (852 Hz k=22, 1209 Hz k=31)
    # the power ratio to the baseband burst is ~0.8^2 = 0.64, less the boxcar low-pass
    # (sinc^2(f/8000) ~ 0.96) and the 8-samples-per-period rectifier (~0.95^2)
    base = synthesize("7", 0.050)
    ratio = dtmf_powers(env[100:305]) / dtmf_powers(base[100:305])
    assert 0.45 < ratio[2] < 0.7 and 0.45 < ratio[4] < 0.7, ratio
    dets = Mt8870Model().decode(env)
    assert keys_of(dets) == ["7"] and dets[0].code == 7
    with pytest.raises(ValueError):
        demodulate(x, fs, fc, out_fs=7000)
    with pytest.raises(ValueError):
        synthesize("7", 0.01, fs=8000, carrier_hz=fc)
