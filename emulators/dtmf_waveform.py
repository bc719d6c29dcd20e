"""DTMF beacon bursts as waveforms, and an MT8870-like decoder for them.

Each ultrasonic beacon emits a short burst of 40 kHz carrier, amplitude-modulated by the
two DTMF tones of its key (ITU-T Q.23); the robot's receiver demodulates the envelope and
an MT8870 decodes the tone pair. This module models that chain at sample level, with
numpy only (no I/O, no global state):

* :func:`synthesize` -- the demodulated (baseband) tone pair at 8 kHz, or with
  ``carrier_hz`` the AM passband signal ``(1 + m*tones)*cos(2*pi*fc*t)``; optional white
  Gaussian noise, frequency error and twist.
* :func:`demodulate` -- envelope detector: full-wave rectifier + block-average low-pass
  and decimation to ``out_fs``.
* :func:`goertzel_power` (the Goertzel 1958 recurrence) and :func:`dtmf_powers` (the
  same eight powers for one 205-sample block, as one matrix product).
* :class:`Mt8870Model` -- block-by-block tone-pair validation followed by the MT8870
  steering (guard-time) logic; :meth:`Mt8870Model.decode` returns :class:`Detection`.
* :func:`identification_rate` -- Monte-Carlo fraction of bursts decoded as the right key.

Detector constants: N = 205 samples at 8 kHz (25.6 ms, bin width 39.0 Hz), bins
k = 18, 20, 22, 24 (rows) and 31, 34, 38, 42 (columns). Timing: the MT8870D datasheet
guard time tGTP = R*C*ln(VDD/(VDD - VTSt)) = 300 kOhm * 0.1 uF * ln(5/(5 - 2.35)) = 19.0 ms,
tGTA = R*C*ln(VDD/VTSt) = 22.7 ms. Acceptance limits from ITU-T Q.24: frequency operate
<= 1.5 %, non-operate >= 3.5 %; duration operate 40 ms, non-operate 23 ms; interruption
10 ms; twist 8 dB normal (high group stronger), 4 dB reverse.

Reference: ``docs/dtmf_waveform.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

FS = 8000.0
N = 205
BINS = (18, 20, 22, 24, 31, 34, 38, 42)
ROW_BINS = BINS[:4]
COL_BINS = BINS[4:]

#: key -> MT8870 output Q4..Q1 (MT8870D datasheet, Table 1 "Functional Decode Table").
MT8870_CODES: dict[str, int] = {
    **{str(d): d for d in range(1, 10)},
    "0": 10, "*": 11, "#": 12, "A": 13, "B": 14, "C": 15, "D": 0,
}

# Steering RC of the MT8870D basic circuit: R = 300 kOhm, C = 0.1 uF, VDD = 5 V,
# VTSt = 2.35 V (typical).
_RC = 300e3 * 0.1e-6
T_GTP = _RC * math.log(5.0 / (5.0 - 2.35))    # 19.04 ms
T_GTA = _RC * math.log(5.0 / 2.35)            # 22.65 ms

# Frequency estimation inside a block: phases of two overlapping 154-sample windows
# (samples 0..153 and 51..204) at the peak bin; their phase difference is
# 2*pi*(f - f_bin)/fs * 51, unambiguous for |f - f_bin| < fs/(2*51) = 78 Hz, which covers
# the worst Q.24 non-operate offset (3.5 % of 1633 Hz is 57 Hz, +6 Hz bin offset).
_LAG = 51
_WIN = N - _LAG


def _tones() -> dict[str, tuple[float, float]]:
    from wires.dtmf import TONES
    return dict(TONES)


@dataclass(frozen=True)
class Detection:
    """One latched key: ``t_std`` = StD rise, ``t_end`` = predicted StD fall (s)."""

    key: str
    code: int
    t_std: float
    t_end: float


# -- synthesis -------------------------------------------------------------------------

def synthesize(key: str, duration_s: float, fs: float = FS, snr_db: float | None = None,
               rng: np.random.Generator | None = None, freq_error: float = 0.0,
               twist_db: float = 0.0, carrier_hz: float | None = None,
               mod_index: float = 0.8) -> np.ndarray:
    """One DTMF burst of ``duration_s`` seconds sampled at ``fs``.

    Without ``carrier_hz``: the demodulated envelope, ``a_lo*cos(2*pi*f_row*t) +
    a_hi*cos(2*pi*f_col*t)`` with ``a_hi/a_lo = 10**(twist_db/20)`` and
    ``a_lo + a_hi = 1`` (peak <= 1); both frequencies scaled by ``1 + freq_error``.
    With ``carrier_hz``: ``(1 + mod_index*tones)*cos(2*pi*carrier_hz*t)`` (needs
    ``fs > 2*(carrier_hz + 1.7 kHz)``). ``snr_db`` adds white Gaussian noise whose power
    is the tone power (``(a_lo**2 + a_hi**2)/2``, times ``mod_index**2/2`` on the
    carrier) divided by ``10**(snr_db/10)``.
    """
    tones = _tones()
    if key not in tones:
        raise ValueError(f"unknown DTMF key {key!r}")
    if duration_s < 0 or fs <= 0:
        raise ValueError("duration_s must be >= 0 and fs > 0")
    f_row, f_col = (f * (1.0 + freq_error) for f in tones[key])
    hi = 10.0 ** (twist_db / 20.0)
    a_lo, a_hi = 1.0 / (1.0 + hi), hi / (1.0 + hi)
    t = np.arange(int(round(duration_s * fs))) / fs
    x = a_lo * np.cos(2 * np.pi * f_row * t) + a_hi * np.cos(2 * np.pi * f_col * t)
    p_sig = (a_lo ** 2 + a_hi ** 2) / 2.0
    if carrier_hz is not None:
        if fs <= 2.0 * (carrier_hz + max(f_row, f_col)):
            raise ValueError(f"fs {fs} Hz too low for a {carrier_hz} Hz carrier")
        x = (1.0 + mod_index * x) * np.cos(2 * np.pi * carrier_hz * t)
        p_sig *= mod_index ** 2 / 2.0
    if snr_db is not None:
        rng = rng if rng is not None else np.random.default_rng()
        sigma = math.sqrt(p_sig / 10.0 ** (snr_db / 10.0))
        x = x + rng.normal(0.0, sigma, x.size)
    return x


def demodulate(x: np.ndarray, fs: float, carrier_hz: float,
               out_fs: float = FS) -> np.ndarray:
    """Envelope detector: ``|x|``, mean over blocks of ``fs/out_fs`` samples, minus DC.

    ``fs/out_fs`` must be an integer. For a full-wave rectified carrier the block mean is
    ``(2/pi)*envelope``; it is scaled back by ``pi/2``. The average over ``q = fs/out_fs``
    samples is a boxcar low-pass whose first null sits at ``out_fs``; when the block holds
    a whole number of carrier half-periods (e.g. 320 kHz / 8 kHz = 40 samples = 5 periods
    of 40 kHz) the carrier ripple cancels exactly. The DC (the unmodulated carrier level)
    is removed by subtracting the mean, so the result is ``mod_index*tones`` (+ noise),
    to within the boxcar's ``sinc(f/out_fs)`` roll-off and a few per cent of rectifier
    sampling error (8 samples per carrier period: mean |cos| 0.604 instead of 2/pi).
    """
    q = fs / out_fs
    if abs(q - round(q)) > 1e-9 or q < 1:
        raise ValueError(f"fs/out_fs = {q} must be an integer >= 1")
    if carrier_hz <= 0 or carrier_hz >= fs / 2:
        raise ValueError("carrier_hz must be within (0, fs/2)")
    q = int(round(q))
    x = np.asarray(x, dtype=float)
    m = x.size // q
    env = np.abs(x[:m * q]).reshape(m, q).mean(axis=1) * (np.pi / 2.0)
    return env - env.mean() if m else env


# -- Goertzel --------------------------------------------------------------------------

def goertzel_power(block: np.ndarray, k: int, n: int) -> float:
    """|X(k)|^2 of the first ``n`` samples of ``block`` by the Goertzel recurrence.

    ``s[i] = x[i] + 2cos(2*pi*k/n)*s[i-1] - s[i-2]``, then
    ``|X(k)|^2 = s[n-1]^2 + s[n-2]^2 - 2cos(2*pi*k/n)*s[n-1]*s[n-2]``.
    """
    coeff = 2.0 * math.cos(2.0 * math.pi * k / n)
    s1 = s2 = 0.0
    for v in np.asarray(block, dtype=float)[:n]:
        s1, s2 = float(v) + coeff * s1 - s2, s1
    return s1 * s1 + s2 * s2 - coeff * s1 * s2


_NIDX = np.arange(N)
_W = np.exp(-2j * np.pi * np.outer(_NIDX, BINS) / N)         # (205, 8)


def dtmf_powers(block: np.ndarray) -> np.ndarray:
    """The eight Goertzel powers |X(k)|^2 (k = 18 ... 42, N = 205) of one block."""
    b = np.asarray(block, dtype=float)
    if b.shape != (N,):
        raise ValueError(f"block must have {N} samples, got shape {b.shape}")
    return np.abs(b @ _W) ** 2


# -- MT8870 model ----------------------------------------------------------------------

class Mt8870Model:
    """Block-by-block DTMF validation + MT8870 steering, on an 8 kHz signal.

    Each block of N = 205 samples (hop ``hop`` samples, default 41 = 5.1 ms) is a *valid
    pair* when all of these hold (see ``docs/dtmf_waveform.md`` for the reasoning):

    1. block energy per sample >= ``min_power`` (a squelch);
    2. in each group (rows, columns) the strongest bin is >= ``group_margin_db`` above the
       other three;
    3. the frequency estimated for each peak (phase advance between two overlapping
       windows) is within ``freq_tolerance`` of the key's nominal frequency (+ 2 Hz);
    4. the two peak powers, each corrected for the scalloping loss at its estimated
       offset from the bin centre, hold >= ``min_fraction`` of the block energy;
    5. both windows of the frequency estimate see the tone (magnitudes within a factor
       2), i.e. the tone fills at least about half of the block;
    6. twist (column power / row power, corrected) <= ``normal_twist_db`` and
       >= ``-reverse_twist_db``.

    The 5.1 ms hop gives the steering a time resolution well under tGTP and the 10 ms
    interruption; with ``min_fraction`` 0.6 a clean tone is first valid ~15 ms after it
    starts (MT8870D tDP: 5..14 ms), so StD rises ~36..41 ms after the start (tREC).

    Steering: ESt is taken high at the end of each valid block. When the same key has
    been valid for ``t_gtp`` (first to latest valid block end), the code latches and StD
    rises (``t_std``). Before the latch, ESt low for longer than ``interruption_s`` or a
    different key restarts acquisition; after it, StD falls ``t_gta`` after the last valid
    block end (``t_end``) unless the key comes back first.
    """

    def __init__(self, *, hop: int = 41, min_power: float = 1e-6,
                 group_margin_db: float = 6.0, freq_tolerance: float = 0.025,
                 min_fraction: float = 0.6, normal_twist_db: float = 8.0,
                 reverse_twist_db: float = 4.0, t_gtp: float = T_GTP, t_gta: float = T_GTA,
                 interruption_s: float = 0.010) -> None:
        if not 1 <= hop <= N:
            raise ValueError(f"hop must be within 1..{N}")
        self.hop = hop
        self.min_power = min_power
        self.group_margin = 10.0 ** (group_margin_db / 10.0)
        self.freq_tolerance = freq_tolerance
        self.min_fraction = min_fraction
        self.normal_twist = 10.0 ** (normal_twist_db / 10.0)
        self.reverse_twist = 10.0 ** (-reverse_twist_db / 10.0)
        self.t_gtp, self.t_gta, self.interruption_s = t_gtp, t_gta, interruption_s
        tones = _tones()
        self.rows = sorted({r for r, _ in tones.values()})
        self.cols = sorted({c for _, c in tones.values()})
        self.key_of = {(self.rows.index(r), self.cols.index(c)): k
                       for k, (r, c) in tones.items()}

    def block_keys(self, signal: np.ndarray) -> tuple[np.ndarray, list[str | None]]:
        """End time (s) of each block and its valid key (or None)."""
        x = np.asarray(signal, dtype=float)
        if x.size < N:
            return np.zeros(0), []
        starts = np.arange(0, x.size - N + 1, self.hop)
        frames = x[starts[:, None] + _NIDX]                          # (B, 205)
        energy = np.einsum("ij,ij->i", frames, frames)
        p = np.abs(frames @ _W) ** 2                                 # (B, 8)
        rows = np.arange(len(starts))
        ir = np.argmax(p[:, :4], axis=1)
        ic = np.argmax(p[:, 4:], axis=1) + 4
        pr, pc = p[rows, ir], p[rows, ic]
        p_masked = p.copy()
        p_masked[rows, ir] = 0.0
        p_masked[rows, ic] = 0.0
        other_r = p_masked[:, :4].max(axis=1)
        other_c = p_masked[:, 4:].max(axis=1)
        # frequency estimate of both peaks from two overlapping windows
        kk = np.array(BINS, dtype=float)
        pk = np.stack([ir, ic], axis=1)                              # (B, 2)
        w_a = _W[:_WIN][:, pk].transpose(1, 0, 2)                     # (B, 154, 2)
        w_b = _W[_LAG:][:, pk].transpose(1, 0, 2)
        xa = np.einsum("bn,bnj->bj", frames[:, :_WIN], w_a)
        xb = np.einsum("bn,bnj->bj", frames[:, _LAG:], w_b)
        d_bins = np.angle(xb * np.conj(xa)) / (2 * np.pi * _LAG) * N   # offset in bins
        # a tone filling the block gives |xa| == |xb|; a tone in less than about half
        # of it leaves one window nearly empty and its phase (so f_est) meaningless
        ma, mb = np.abs(xa), np.abs(xb)
        steady = np.all(np.minimum(ma, mb) >= 0.5 * np.maximum(ma, mb), axis=1)
        f_est = (kk[pk] + d_bins) * FS / N
        nominal = np.stack([np.asarray(self.rows, float)[ir],
                            np.asarray(self.cols, float)[ic - 4]], axis=1)
        f_ok = np.all(np.abs(f_est - nominal) <= self.freq_tolerance * nominal + 2.0, axis=1)
        # scalloping of a rectangular 205-sample window at the estimated offset
        gain = np.maximum(np.sinc(d_bins) ** 2, 0.05)
        pr_c, pc_c = pr / gain[:, 0], pc / gain[:, 1]
        # |X|^2 of a full-block tone of amplitude A is (A*N/2)^2 and its energy N*A^2/2,
        # so 2*|X|^2/N is the tone's share of the block energy.
        with np.errstate(divide="ignore", invalid="ignore"):
            fraction = 2.0 * (pr_c + pc_c) / (N * energy)
            twist = pc_c / pr_c
        valid = ((energy >= self.min_power * N)
                 & (pr >= self.group_margin * other_r)
                 & (pc >= self.group_margin * other_c)
                 & f_ok
                 & (fraction >= self.min_fraction)
                 & steady
                 & (twist <= self.normal_twist) & (twist >= self.reverse_twist))
        keys = [self.key_of[(int(a), int(b) - 4)] if v else None
                for a, b, v in zip(ir, ic, valid)]
        return (starts + N) / FS, keys

    def decode(self, signal: np.ndarray, fs: float = FS) -> list[Detection]:
        """Detections in ``signal`` (8 kHz samples); times in s from its first sample.

        The signal is taken as preceded and followed by silence (one block each side).
        """
        if fs != FS:
            raise ValueError(f"the model works at {FS:.0f} Hz, got fs={fs}")
        # the receiver listens before and after the signal: pad one block of silence on
        # each side so the first and last samples pass through partly filled blocks
        x = np.asarray(signal, dtype=float)
        pad = np.zeros(N)
        times, keys = self.block_keys(np.concatenate([pad, x, pad]))
        times = times - N / FS
        out: list[Detection] = []
        cand: str | None = None
        t_first = t_last = 0.0
        t_std: float | None = None
        eps = 1e-9

        def close() -> None:
            if cand is not None and t_std is not None:
                out.append(Detection(cand, MT8870_CODES[cand], t_std, t_last + self.t_gta))

        for t, key in zip(times, keys):
            t = float(t)
            if cand is not None:
                gap = t - t_last                        # how long ESt has been low
                limit = self.t_gta if t_std is not None else self.interruption_s
                if (key is None and gap > limit + eps) or (key is not None and key != cand):
                    close()
                    cand, t_std = None, None
            if key is None:
                continue
            if cand is None:
                cand, t_first, t_std = key, t, None
            t_last = t
            if t_std is None and t - t_first >= self.t_gtp - eps:
                t_std = t
        close()
        return out


def identification_rate(key: str, snr_db: float, trials: int, rng: np.random.Generator,
                        duration_s: float = 0.1, model: Mt8870Model | None = None) -> float:
    """Fraction of ``trials`` noisy bursts decoded as ``key`` only (no other key)."""
    model = model if model is not None else Mt8870Model()
    hits = 0
    for _ in range(trials):
        dets = model.decode(synthesize(key, duration_s, snr_db=snr_db, rng=rng))
        hits += bool(dets) and all(d.key == key for d in dets)
    return hits / trials if trials else 0.0
