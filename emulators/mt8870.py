"""The beacon receiver board: an MT8870 DTMF decoder and the ITD timer (thesis Fig 3.15).

Pure functions over times: a :class:`ToneBurst` (when the demodulated DTMF pair is present
at the decoder input) goes in, the delayed steering output StD (rise and fall times, and
the 4-bit code it latches) comes out. No clock, no state.

Steering model (MT8870D datasheet, "Steering Circuit" and Fig. 3/4; MS8870 AC table):

* the digital detector raises ESt ``t_dp`` after a valid tone pair appears and drops it
  ``t_da`` after it goes; the St/GT capacitor then needs ``t_gtp = RC·ln(VDD/(VDD−VTSt))``
  to charge to VTSt, when the code is latched and StD rises: a tone must last
  ``t_rec = t_dp + t_gtp`` (≈ 30 ms with the recommended 300 kΩ / 0.1 µF) to be accepted;
* StD falls when the tone has been absent for ``t_id = t_da + t_gta`` with
  ``t_gta = RC·ln(VDD/VTSt)``;
* before the code is latched, an interruption of the tone of up to ``max_interrupt``
  (10 ms, ITU-T Q.24 "signal interruption") is bridged; a longer one restarts the
  validation. After StD has risen, gaps shorter than ``t_id`` are bridged (the steering
  circuit "works in reverse to validate the interdigit pause");
* frequency deviation: accepted within ±(1.5 % + 2 Hz), rejected beyond ±3.5 % (MT8870D
  AC characteristics); in between the outcome is random with a linearly falling
  acceptance probability.

``detect`` reports the first StD pulse of a burst only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from wires.dtmf import MT8870_CODE

__all__ = [
    "Mt8870Timing", "ToneBurst", "StdEvent", "DTMF_TONES", "tones", "frequency_ok",
    "detect", "noise_dropouts", "itd_measurement",
]

#: Low-group and high-group frequency (Hz) of each key (ITU-T Q.23).
DTMF_TONES: dict[str, tuple[float, float]] = {
    key: (low, high)
    for low, row in zip((697.0, 770.0, 852.0, 941.0), ("123A", "456B", "789C", "*0#D"))
    for high, key in zip((1209.0, 1336.0, 1477.0, 1633.0), row)
}


def tones(key: str) -> tuple[float, float]:
    """The (low, high) tone pair of ``key`` ('0'–'9', '*', '#', 'A'–'D')."""
    try:
        return DTMF_TONES[key.upper()]
    except KeyError:
        raise ValueError(f"not a DTMF key: {key!r}") from None


@dataclass(frozen=True)
class Mt8870Timing:
    """Decoder timing and tolerances (s, Ω, F, V, fractions).

    ``t_dp``/``t_da``: tone-present / tone-absent detection times (MS8870 typ 11 / 4 ms).
    ``r_ohm``, ``c_f``, ``vdd``, ``vtst``: the single-RC steering network and the St/GT
    threshold (2.35 V typ). ``max_interrupt``: longest bridged interruption before the
    code is latched. ``accept_dev`` + ``accept_hz``: frequency deviation always accepted;
    ``reject_dev``: always rejected at or beyond."""

    t_dp: float = 0.011
    t_da: float = 0.004
    r_ohm: float = 300e3
    c_f: float = 0.1e-6
    vdd: float = 5.0
    vtst: float = 2.35
    max_interrupt: float = 0.010
    accept_dev: float = 0.015
    reject_dev: float = 0.035
    accept_hz: float = 2.0

    @property
    def rc(self) -> float:
        return self.r_ohm * self.c_f

    @property
    def t_gtp(self) -> float:
        """Guard time, tone present: ``RC·ln(VDD/(VDD−VTSt))`` (≈ 19.0 ms)."""
        return self.rc * math.log(self.vdd / (self.vdd - self.vtst))

    @property
    def t_gta(self) -> float:
        """Guard time, tone absent: ``RC·ln(VDD/VTSt)`` (≈ 22.7 ms)."""
        return self.rc * math.log(self.vdd / self.vtst)

    @property
    def t_rec(self) -> float:
        """Shortest accepted tone: ``t_dp + t_gtp`` (≈ 30.0 ms)."""
        return self.t_dp + self.t_gtp

    @property
    def t_id(self) -> float:
        """Shortest accepted pause, and StD's fall after the tone ends: ``t_da + t_gta``."""
        return self.t_da + self.t_gta


@dataclass(frozen=True)
class ToneBurst:
    """A DTMF pair at the decoder input: ``start`` and ``duration`` (s, receiver time),
    ``snr_db`` of the demodulated tones, ``freq_error`` (fraction, the same for both
    tones, e.g. 0.02 = 2 % high), and ``dropouts``: ``(offset, length)`` gaps (s), offsets
    from ``start``, during which the tone is lost."""

    key: str
    start: float
    duration: float
    snr_db: float
    freq_error: float = 0.0
    dropouts: tuple[tuple[float, float], ...] = ()


@dataclass(frozen=True)
class StdEvent:
    """A decoded key: its MT8870 4-bit ``code``, StD rise ``t_std`` and fall ``t_low`` (s)."""

    key: str
    code: int
    t_std: float
    t_low: float


def frequency_ok(nominal_hz: float, actual_hz: float, timing: Mt8870Timing,
                 rng: np.random.Generator | None = None) -> bool:
    """Whether the decoder accepts a tone of ``actual_hz`` for ``nominal_hz``.

    Deviation ≤ ``accept_dev·f + accept_hz``: accepted; ≥ ``reject_dev·f``: rejected; in
    between accepted with probability falling linearly from 1 to 0 across the band (one
    ``rng.random()`` draw; without ``rng``, accepted in the inner half of the band)."""
    dev = abs(actual_hz - nominal_hz)
    accept = timing.accept_dev * nominal_hz + timing.accept_hz
    reject = timing.reject_dev * nominal_hz
    if dev <= accept:
        return True
    if dev >= reject:
        return False
    p = (reject - dev) / (reject - accept)
    return p >= 0.5 if rng is None else bool(rng.random() < p)


def _present(burst: ToneBurst) -> list[tuple[float, float]]:
    """Intervals (offsets from the start) during which the tone is present."""
    gaps = sorted((max(0.0, o), min(burst.duration, o + n)) for o, n in burst.dropouts if n > 0)
    out, t = [], 0.0
    for g0, g1 in gaps:
        if g1 <= g0:
            continue
        if g0 > t:
            out.append((t, g0))
        t = max(t, g1)
    if burst.duration > t:
        out.append((t, burst.duration))
    return out


def detect(burst: ToneBurst, timing: Mt8870Timing = Mt8870Timing(), min_snr_db: float = 10.0,
           rng: np.random.Generator | None = None) -> StdEvent | None:
    """The first StD pulse a burst produces, or None.

    None when ``snr_db < min_snr_db``, when either tone's frequency is rejected
    (:func:`frequency_ok`), or when the tone never stays present for ``t_rec``. Present
    intervals separated by dropouts of at most ``max_interrupt`` form one run (bridged
    dropouts count as present time); a longer dropout ends the run. StD rises ``t_rec``
    after the start of the first run that lasts at least ``t_rec``; it then falls ``t_id``
    after the tone ends, where later gaps shorter than ``t_id`` do not end the tone."""
    low, high = tones(burst.key)
    if not burst.snr_db >= min_snr_db:
        return None
    scale = 1.0 + burst.freq_error
    if not (frequency_ok(low, low * scale, timing, rng)
            and frequency_ok(high, high * scale, timing, rng)):
        return None
    present = _present(burst)
    rise = None
    i = 0
    while i < len(present):
        run_start, run_end = present[i]
        j = i + 1
        while j < len(present) and present[j][0] - run_end <= timing.max_interrupt + 1e-12:
            run_end = present[j][1]
            j += 1
        if run_end - run_start >= timing.t_rec - 1e-12:
            rise = run_start + timing.t_rec
            break
        i = j
    if rise is None:
        return None
    end = run_end
    while j < len(present) and present[j][0] - end < timing.t_id:
        end = present[j][1]
        j += 1
    key = burst.key.upper()
    return StdEvent(key=key, code=MT8870_CODE[key], t_std=burst.start + rise,
                    t_low=burst.start + end + timing.t_id)


def noise_dropouts(burst_duration: float, snr_db: float, rng: np.random.Generator, *,
                   onset_db: float = 15.0, rate_per_db: float = 20.0,
                   mean_length: float = 0.003) -> tuple[tuple[float, float], ...]:
    """Random tone dropouts that noise causes in a burst, as ``(offset, length)`` pairs.

    At ``snr_db ≥ onset_db`` none. Below, a Poisson number of dropouts with rate
    ``rate_per_db · (onset_db − snr_db)`` per second (20 /s per dB: 100 /s at 10 dB SNR),
    offsets uniform over the burst, lengths exponential with mean ``mean_length`` (3 ms),
    clipped to the burst; sorted by offset. Lengths above ``max_interrupt`` (10 ms) are
    rare (e^(−10/3) ≈ 3.6 % of dropouts) but restart the steering, so a noisy burst
    sometimes fails validation."""
    if snr_db >= onset_db or burst_duration <= 0:
        return ()
    rate = rate_per_db * (onset_db - snr_db)
    n = int(rng.poisson(rate * burst_duration))
    if n == 0:
        return ()
    offsets = np.sort(rng.uniform(0.0, burst_duration, n))
    lengths = rng.exponential(mean_length, n)
    return tuple((float(o), float(min(length, burst_duration - o)))
                 for o, length in zip(offsets, lengths))


def itd_measurement(true_itd_s: float, resolution_s: float = 1e-6, jitter_s: float = 0.0,
                    rng: np.random.Generator | None = None) -> int:
    """The ITD timer of thesis Fig 3.15, in µs: a counter started by microphone A's detector
    edge and stopped by B's (started by B and stopped by A, reported negative, when B hears
    the burst first), counting ticks of ``resolution_s``.

    With ``rng``: Gaussian edge jitter ``jitter_s`` is added to the difference and the
    counter clock has a random phase, so the count is ``floor(|Δ|/res + φ)``, φ ~ U[0, 1)
    (unbiased on average); without ``rng``, ``round(|Δ|/res)``."""
    dt = true_itd_s
    if rng is not None and jitter_s > 0:
        dt += float(rng.normal(0.0, jitter_s))
    sign = -1 if dt < 0 else 1
    ticks = abs(dt) / resolution_s
    count = math.floor(ticks + rng.random()) if rng is not None else round(ticks)
    return int(round(sign * count * resolution_s * 1e6))
