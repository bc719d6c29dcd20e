"""Ultrasonic beacon acoustics: from a strobed beacon to the two microphones of a robot.

Thesis §3.5.1 (Fig 3.11–3.16): beacons stand at known positions, each identified by a DTMF
key; when strobed, a beacon emits a 100 ms burst of 40 kHz carrier amplitude-modulated by
its two DTMF tones. Two microphones ``a`` apart on the robot's lateral axis hear the burst
at slightly different times; that interaural time difference (ITD) gives the bearing.

Pure functions and frozen value types: no clock, no state, no I/O. Units: mm, seconds,
radians internally (degrees in the dataclass fields, as in configuration files), sound
levels in dB SPL. Randomness comes from an injected ``numpy.random.Generator``.

Models (see ``docs/acoustics.md`` for the sources):

* speed of sound ``c = 331.3 + 0.606·T`` m/s (linear form, within 0.5 % from −30 to
  +50 °C);
* level = source level at 1 m − spherical spreading ``20·log10(d / 1 m)`` − air
  absorption ``α·d`` (≈ 1.3 dB/m at 40 kHz, 20 °C, 50 % RH, ISO 9613-1) + beacon beam
  pattern + microphone pattern;
* both patterns are Gaussian in amplitude, i.e. quadratic in dB: ``−6 dB · (θ / (β/2))²``,
  with the total −6 dB angle β (85° for a Pro-Wave 400PT120 transmitter); the microphones
  hear nothing from behind the robot (more than 90° off its heading);
* occlusion: a direct path crossing a wall or an obstacle edge is either lost (``"drop"``)
  or replaced by a longer, weaker echo (``"echo"``);
* timing jitter of the receiver's arrival detection grows as the SNR amplitude falls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "speed_of_sound", "speed_mm_s", "BeaconSpec", "AcousticSettings", "Arrival",
    "mic_positions", "beam_loss_db", "path_blocked", "propagate", "jitter_sigma",
    "burst_arrivals", "itd",
    "BEAM_EDGE_DB", "MIC_MAX_OFF_AXIS",
]

#: Attenuation at the edge of a "total −6 dB beam angle" (datasheet convention).
BEAM_EDGE_DB = 6.0
#: A microphone hears nothing from further than this off the robot's heading: the
#: receivers face forward and the robot's own body shadows them from behind.
MIC_MAX_OFF_AXIS = math.pi / 2
#: Distances below this (mm) are treated as this for spreading loss (near field not modelled).
_MIN_RANGE = 1.0
_EPS = 1e-9
#: SNR at which the timing jitter equals its base value.
_JITTER_REF_SNR_DB = 30.0


def speed_of_sound(temp_c: float) -> float:
    """Speed of sound in air, m/s: ``331.3 + 0.606·T`` (T in °C). 343.42 m/s at 20 °C."""
    return 331.3 + 0.606 * temp_c


def speed_mm_s(temp_c: float) -> float:
    """Speed of sound in air, mm/s (``1000 · speed_of_sound``)."""
    return 1000.0 * speed_of_sound(temp_c)


@dataclass(frozen=True)
class BeaconSpec:
    """A beacon: position (mm), DTMF key, source level and radiation pattern.

    ``level_db``: SPL (dB) at 1 m on the axis. ``heading_deg``: the direction the transducer
    faces in the world frame (degrees, 0 = +x, CCW); None = omnidirectional in the plane.
    ``beam_deg``: total −6 dB beam angle. ``address``: the strobe address of the beacon."""

    name: str
    x: float
    y: float
    key: str
    level_db: float = 100.0
    heading_deg: float | None = None
    beam_deg: float = 85.0
    address: int = 1


@dataclass(frozen=True)
class AcousticSettings:
    """The acoustic environment and the robot's receiver.

    ``temp_c``: the true air temperature (°C). ``absorption_db_m``: air absorption at
    40 kHz. ``noise_db``: noise floor SPL in the receiver band. ``mic_beam_deg``: total
    −6 dB angle of each microphone. ``mic_spacing_mm``: the baseline ``a``. ``occlusion``:
    ``"drop"`` or ``"echo"``; an echo path is ``echo_extra`` longer (fraction) and
    ``echo_loss_db`` weaker at the reflection. ``timing_jitter_us``: standard deviation of
    the arrival-time detection at 30 dB SNR and above. ``min_snr_db``: below this SNR the
    receiver detects nothing."""

    temp_c: float = 20.0
    absorption_db_m: float = 1.3
    noise_db: float = 40.0
    mic_beam_deg: float = 120.0
    mic_spacing_mm: float = 200.0
    occlusion: str = "drop"
    echo_extra: float = 0.3
    echo_loss_db: float = 10.0
    timing_jitter_us: float = 2.0
    min_snr_db: float = 10.0

    def __post_init__(self) -> None:
        if self.occlusion not in ("drop", "echo"):
            raise ValueError(f"occlusion must be 'drop' or 'echo', not {self.occlusion!r}")
        if self.mic_spacing_mm < 0:
            raise ValueError("mic_spacing_mm must be >= 0")
        if self.echo_extra < 0:
            raise ValueError("echo_extra must be >= 0")


@dataclass(frozen=True)
class Arrival:
    """One burst at one microphone: delay after emission (s), level (dB SPL), SNR (dB),
    and whether it came by the direct path (False: an echo around an obstacle)."""

    delay_s: float
    level_db: float
    snr_db: float
    direct: bool


def _xyth(pose: Any) -> tuple[float, float, float]:
    """``(x, y, th)`` of a :class:`emulators.physics.Pose` or of a 3-sequence."""
    if hasattr(pose, "th"):
        return float(pose.x), float(pose.y), float(pose.th)
    x, y, th = pose
    return float(x), float(y), float(th)


def mic_positions(pose_xy_th: Any, spacing: float
                  ) -> tuple[tuple[float, float], tuple[float, float]]:
    """World positions of microphone A (robot's left, +y in the robot frame) and B (its
    right), each ``spacing / 2`` from the robot's centre on its lateral axis.

    ``pose_xy_th``: a ``Pose`` or ``(x, y, th)`` (mm, mm, rad)."""
    x, y, th = _xyth(pose_xy_th)
    h = spacing / 2
    lx, ly = -math.sin(th) * h, math.cos(th) * h  # the robot's +y axis, scaled
    return (x + lx, y + ly), (x - lx, y - ly)


def beam_loss_db(off_axis: float, beam: float) -> float:
    """Gain (dB, ≤ 0) of a Gaussian beam ``off_axis`` radians off its axis: quadratic in dB,
    ``−6 dB`` at ``±beam/2`` (``beam``: total −6 dB angle, radians)."""
    half = beam / 2
    if half <= 0:
        return 0.0 if abs(off_axis) < _EPS else -math.inf
    return -BEAM_EDGE_DB * (off_axis / half) ** 2


def _wrap(a: float) -> float:
    return math.remainder(a, math.tau)


def path_blocked(p: tuple[float, float], q: tuple[float, float], segments: np.ndarray,
                 circles: np.ndarray | None = None) -> bool:
    """Whether the straight path ``p → q`` crosses any segment ``(N, 4)`` (``x1 y1 x2 y2``)
    or passes through any circle ``(M, 3)`` (``cx cy r``).

    Vectorised segment–segment test: path ``p + t·d``, segment ``s + u·e``, crossing when
    ``0 < t < 1`` and ``0 ≤ u ≤ 1``; the path's own end points never count (a beacon
    mounted on a wall is not hidden by it). Collinear overlaps are not counted as crossings.
    """
    px, py = p
    dx, dy = q[0] - px, q[1] - py
    seg = np.asarray(segments, dtype=float).reshape(-1, 4)
    if len(seg):
        sx, sy = seg[:, 0], seg[:, 1]
        ex, ey = seg[:, 2] - sx, seg[:, 3] - sy
        wx, wy = sx - px, sy - py
        denom = dx * ey - dy * ex
        ok = np.abs(denom) > _EPS
        safe = np.where(ok, denom, 1.0)
        t = (wx * ey - wy * ex) / safe
        u = (wx * dy - wy * dx) / safe
        if np.any(ok & (t > _EPS) & (t < 1 - _EPS) & (u >= 0) & (u <= 1)):
            return True
    if circles is not None:
        cir = np.asarray(circles, dtype=float).reshape(-1, 3)
        if len(cir):
            dd = dx * dx + dy * dy
            cx, cy, r = cir[:, 0], cir[:, 1], cir[:, 2]
            t = np.clip(((cx - px) * dx + (cy - py) * dy) / (dd if dd > 0 else 1.0), 0, 1)
            dist = np.hypot(px + t * dx - cx, py + t * dy - cy)
            if np.any(dist < r):
                return True
    return False


def _level(beacon: BeaconSpec, path_mm: float, settings: AcousticSettings) -> float:
    d_m = max(path_mm, _MIN_RANGE) / 1000.0
    return beacon.level_db - 20.0 * math.log10(d_m) - settings.absorption_db_m * d_m


def propagate(beacon: BeaconSpec, mic_xy: tuple[float, float], segments: np.ndarray,
              settings: AcousticSettings, facing_th: float,
              circles: np.ndarray | None = None) -> Arrival | None:
    """The burst of ``beacon`` at a microphone at ``mic_xy`` (mm) facing ``facing_th``
    (rad, the robot's heading); None if it is not heard.

    * delay = path length / speed of sound at ``settings.temp_c``;
    * level = ``level_db − 20·log10(d/1 m) − absorption·d`` + beacon pattern (when the
      beacon has a heading) + microphone pattern; a beacon more than 90° off the
      microphone's axis is not heard at all (None);
    * a direct path crossing ``segments`` (or ``circles``: people, other robots) is dropped
      (``occlusion="drop"``) or replaced (``"echo"``) by an arrival over a path
      ``1 + echo_extra`` times as long (spreading and absorption over that length) and
      ``echo_loss_db`` weaker, with ``direct=False``; the patterns keep the direct
      directions;
    * None when the SNR (level − ``noise_db``) is below ``min_snr_db``.
    """
    mx, my = mic_xy
    vx, vy = mx - beacon.x, my - beacon.y
    d = math.hypot(vx, vy)
    # Microphone pattern: direction from the mic to the beacon, relative to its axis.
    if d > 0:
        off_mic = _wrap(math.atan2(-vy, -vx) - facing_th)
        if abs(off_mic) > MIC_MAX_OFF_AXIS + _EPS:
            return None
        gain = beam_loss_db(off_mic, math.radians(settings.mic_beam_deg))
        if beacon.heading_deg is not None:
            off_tx = _wrap(math.atan2(vy, vx) - math.radians(beacon.heading_deg))
            gain += beam_loss_db(off_tx, math.radians(beacon.beam_deg))
    else:
        gain = 0.0
    path, extra_loss, direct = d, 0.0, True
    if path_blocked((beacon.x, beacon.y), (mx, my), segments, circles):
        if settings.occlusion == "drop":
            return None
        path, extra_loss, direct = d * (1.0 + settings.echo_extra), settings.echo_loss_db, False
    level = _level(beacon, path, settings) + gain - extra_loss
    snr = level - settings.noise_db
    if not snr >= settings.min_snr_db:  # also rejects nan / -inf
        return None
    return Arrival(delay_s=path / speed_mm_s(settings.temp_c), level_db=level, snr_db=snr,
                   direct=direct)


def jitter_sigma(snr_db: float, settings: AcousticSettings) -> float:
    """Standard deviation (s) of an arrival-time detection at ``snr_db``:
    ``timing_jitter_us · 10^((30 − snr)/20)``, never below ``timing_jitter_us``."""
    base = settings.timing_jitter_us
    return max(base, base * 10.0 ** ((_JITTER_REF_SNR_DB - snr_db) / 20.0)) / 1e6


def burst_arrivals(beacon: BeaconSpec, pose: Any, segments: np.ndarray,
                   settings: AcousticSettings, rng: np.random.Generator | None = None,
                   circles: np.ndarray | None = None
                   ) -> tuple[Arrival | None, Arrival | None]:
    """The burst at microphones A (left) and B (right) of a robot at ``pose`` (a ``Pose``
    or ``(x, y, th)``), each with Gaussian timing jitter of :func:`jitter_sigma` drawn from
    ``rng`` (none without ``rng``); delays never go below 0."""
    mics = mic_positions(pose, settings.mic_spacing_mm)
    th = _xyth(pose)[2]
    out: list[Arrival | None] = []
    for xy in mics:
        a = propagate(beacon, xy, segments, settings, th, circles)
        if a is not None and rng is not None and settings.timing_jitter_us > 0:
            delay = a.delay_s + float(rng.normal(0.0, jitter_sigma(a.snr_db, settings)))
            a = Arrival(max(delay, 0.0), a.level_db, a.snr_db, a.direct)
        out.append(a)
    return out[0], out[1]


def itd(a: Arrival, b: Arrival) -> float:
    """Interaural time difference ``b.delay − a.delay`` (s): positive when the source is on
    the robot's left (it reaches A first)."""
    return b.delay_s - a.delay_s
