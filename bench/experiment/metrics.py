"""Trajectory metrics for the trail-following and goal experiments (pure numpy, no I/O).

Units: positions and distances in mm (map frame: x right, y up), times in s. A trajectory
is sampled as ``t`` (shape ``(K,)``) and ``xy`` (shape ``(K, 2)``); a trail is a polyline
``path`` of shape ``(M, 2)``. Definitions and formulas: ``docs/experiments.md``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["GoalMetrics", "TrackMetrics", "as_dict", "clearance", "cross_track",
           "goal_metrics", "settling_index", "track_metrics", "travelled"]

DEFAULT_BAND = 150.0  # mm: settled once |xte| stays within this (3/4 of a 200 mm cell)
DEFAULT_END_MARGIN = 200.0  # mm: the last stretch of the trail, where the robot stops


def _points(xy: np.ndarray, name: str = "xy") -> np.ndarray:
    a = np.asarray(xy, dtype=float)
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"{name} must have shape (K, 2), not {a.shape}")
    return a


def _polyline(path: np.ndarray) -> np.ndarray:
    """``path`` as float (M, 2) with consecutive repeated points removed (M >= 2)."""
    p = _points(path, "path")
    if len(p) > 1:
        keep = np.concatenate([[True], np.any(np.diff(p, axis=0) != 0, axis=1)])
        p = p[keep]
    if len(p) < 2:
        raise ValueError("path needs at least two distinct points")
    return p


def _segment_distances(xy: np.ndarray, a: np.ndarray, b: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Distances (K, N) from each point to each segment ``a[n]``-``b[n]``, and the clamped
    projection parameters u in [0, 1] (zero-length segments are their start point)."""
    d = b - a                                           # (N, 2)
    rel = xy[:, None, :] - a[None, :, :]                # (K, N, 2)
    len2 = np.einsum("ij,ij->i", d, d)                  # (N,)
    dot = np.einsum("knj,nj->kn", rel, d)               # (K, N)
    u = np.clip(np.divide(dot, len2, out=np.zeros_like(dot), where=len2 > 0), 0.0, 1.0)
    foot = a[None, :, :] + u[:, :, None] * d[None, :, :]
    return np.hypot(*np.moveaxis(xy[:, None, :] - foot, -1, 0)), u


def cross_track(xy: np.ndarray, path: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Signed distance of each point to the nearest segment of the polyline (positive = left
    of the path's direction), and the arc-length position s (mm along the path) of the
    nearest point.

    The nearest point of segment ``a``-``b`` to ``p`` is ``a + u (b - a)`` with
    ``u = clip(((p - a) . (b - a)) / |b - a|^2, 0, 1)``; of equally near segments the first
    along the path wins. The sign is that of the cross product ``(b - a) x (p - a)`` of the
    winning segment (a point on that segment's line counts as left). Points beyond an end
    are measured to the end point (``s = 0`` or ``s = L``, the path length). Returns two
    ``(K,)`` arrays, mm.
    """
    p = _points(xy)
    poly = _polyline(path)
    a, b = poly[:-1], poly[1:]
    seg_len = np.hypot(*(b - a).T)
    start_s = np.concatenate([[0.0], np.cumsum(seg_len)[:-1]])
    dist, u = _segment_distances(p, a, b)
    k = np.arange(len(p))
    best = np.argmin(dist, axis=1) if len(p) else np.zeros(0, dtype=int)
    d = (b - a)[best]
    rel = p - a[best]
    cross = d[:, 0] * rel[:, 1] - d[:, 1] * rel[:, 0]
    xte = np.where(cross < 0, -1.0, 1.0) * dist[k, best]
    s = start_s[best] + u[k, best] * seg_len[best]
    return xte, s


def travelled(xy: np.ndarray) -> np.ndarray:
    """Cumulative distance along the samples, mm: ``d[0] = 0``,
    ``d[i] = d[i-1] + |xy[i] - xy[i-1]|``."""
    p = _points(xy)
    if len(p) == 0:
        return np.zeros(0)
    return np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])


def settling_index(xte: np.ndarray, band: float) -> int | None:
    """The first index ``i`` such that ``|xte[j]| <= band`` for all ``j >= i``; ``None`` if
    the last sample is outside the band (or there are no samples). NaN counts as outside."""
    inside = np.abs(np.asarray(xte, dtype=float)) <= band
    if inside.size == 0 or not inside[-1]:
        return None
    outside = np.flatnonzero(~inside)
    return int(outside[-1]) + 1 if outside.size else 0


@dataclass(frozen=True)
class TrackMetrics:
    """How well a run followed a trail (see :func:`track_metrics`)."""

    distance_mm: float  # total distance travelled
    duration_s: float  # t[-1] - t[0]
    settle_distance_mm: float | None  # distance travelled until settling (None: never)
    rms_xte_mm: float | None  # RMS cross-track error over the evaluated samples
    max_xte_mm: float | None  # largest |cross-track error| over the evaluated samples
    samples: int  # number of evaluated samples (those that enter rms/max)


def track_metrics(t: np.ndarray, xy: np.ndarray, path: np.ndarray,
                  band: float = DEFAULT_BAND, end_margin: float = DEFAULT_END_MARGIN
                  ) -> TrackMetrics:
    """Trail-following metrics of one run.

    The run settles at ``settling_index(xte, band)`` (it stays within the band from there
    on). The evaluated samples start where the run first *enters* the band, so an overshoot
    after reaching the trail counts in RMS and max: those with index ``>=`` that entry whose
    nearest path point lies strictly after the path's start (``s > 0``) and more than
    ``end_margin`` before its end (``L - s > end_margin``, L the path length; with
    ``end_margin = 0`` that is "not clamped to the end"). RMS and max ``|xte|`` are over
    those; ``None`` when there are none (or the run never came within the band).
    """
    tt = np.asarray(t, dtype=float)
    p = _points(xy)
    if tt.shape != (len(p),):
        raise ValueError(f"t must have shape ({len(p)},), not {tt.shape}")
    if len(p) == 0:
        raise ValueError("no samples")
    xte, s = cross_track(p, path)
    poly = _polyline(path)
    length = float(np.hypot(*np.diff(poly, axis=0).T).sum())
    dist = travelled(p)
    settle = settling_index(xte, band)
    inside = np.flatnonzero(np.abs(xte) <= band)
    rms = peak = None
    count = 0
    settle_mm = None if settle is None else float(dist[settle])
    if inside.size:
        idx = np.arange(len(p))
        used = (idx >= inside[0]) & (s > 0) & (length - s > end_margin)
        count = int(used.sum())
        if count:
            e = xte[used]
            rms = float(np.sqrt(np.mean(e * e)))
            peak = float(np.max(np.abs(e)))
    return TrackMetrics(distance_mm=float(dist[-1]), duration_s=float(tt[-1] - tt[0]),
                        settle_distance_mm=settle_mm, rms_xte_mm=rms, max_xte_mm=peak,
                        samples=count)


@dataclass(frozen=True)
class GoalMetrics:
    """Whether and when a run reached a goal point (see :func:`goal_metrics`)."""

    reached: bool
    time_to_goal_s: float | None  # t at the first sample nearer than `near`, minus t[0]
    final_distance_mm: float  # distance to the goal at the last sample
    min_distance_mm: float  # smallest distance to the goal over the run


def goal_metrics(t: np.ndarray, xy: np.ndarray, goal: tuple[float, float],
                 near: float) -> GoalMetrics:
    """Goal metrics: ``d[k] = |xy[k] - goal|``; reached when ``d[k] < near`` for some k;
    ``time_to_goal_s = t[k0] - t[0]`` for the first such ``k0`` (``None`` if never)."""
    tt = np.asarray(t, dtype=float)
    p = _points(xy)
    if tt.shape != (len(p),) or len(p) == 0:
        raise ValueError(f"t must have shape ({len(p)},) with K >= 1, not {tt.shape}")
    d = np.hypot(p[:, 0] - goal[0], p[:, 1] - goal[1])
    hits = np.flatnonzero(d < near)
    return GoalMetrics(reached=bool(hits.size),
                       time_to_goal_s=float(tt[hits[0]] - tt[0]) if hits.size else None,
                       final_distance_mm=float(d[-1]), min_distance_mm=float(d.min()))


def clearance(xy: np.ndarray, radius: float, segments: np.ndarray,
              circles: Callable[[float], np.ndarray] | None = None,
              t: np.ndarray | None = None) -> float:
    """Smallest gap between the robot's body (a disc of ``radius`` mm) and the obstacles.

    ``min_k min(dist(xy[k], nearest segment), min_p (|xy[k] - c_p(t[k])| - r_p)) - radius``
    where ``segments`` is an ``(N, 4)`` array of ``x1 y1 x2 y2`` (walls and obstacle edges,
    e.g. ``Room.segments()``) and ``circles(t)`` returns the people at time ``t`` as a
    ``(P, 3)`` array of ``x y r`` (needs ``t``). Negative = overlap; ``inf`` if there is
    nothing to hit.
    """
    p = _points(xy)
    best = np.full(len(p), np.inf)
    segs = np.asarray(segments, dtype=float).reshape(-1, 4)
    if len(segs) and len(p):
        dist, _ = _segment_distances(p, segs[:, :2], segs[:, 2:])
        best = np.minimum(best, dist.min(axis=1))
    if circles is not None:
        if t is None:
            raise ValueError("circles needs the sample times t")
        tt = np.asarray(t, dtype=float)
        if tt.shape != (len(p),):
            raise ValueError(f"t must have shape ({len(p)},), not {tt.shape}")
        for k in range(len(p)):
            c = np.asarray(circles(float(tt[k])), dtype=float).reshape(-1, 3)
            if len(c):
                gap = np.hypot(c[:, 0] - p[k, 0], c[:, 1] - p[k, 1]) - c[:, 2]
                best[k] = min(best[k], float(gap.min()))
    if best.size == 0:
        return math.inf
    return float(best.min()) - radius


def _json_value(v: Any) -> Any:
    if v is None or isinstance(v, (bool, np.bool_)):
        return None if v is None else bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        return round(float(v), 1) if math.isfinite(v) else None
    return v


def as_dict(*metrics: Any) -> dict[str, Any]:
    """Merge metric dataclasses (or plain mappings, e.g. ``{"clearance_mm": c}``) into one
    flat JSON-ready dict, in argument order: ``None`` stays ``None``, floats are rounded to
    1 decimal, non-finite floats become ``None``, bools and ints are kept. A field name that
    occurs twice raises ``ValueError``."""
    out: dict[str, Any] = {}
    for m in metrics:
        if dataclasses.is_dataclass(m) and not isinstance(m, type):
            items = [(f.name, getattr(m, f.name)) for f in dataclasses.fields(m)]
        elif isinstance(m, Mapping):
            items = list(m.items())
        else:
            raise TypeError(f"not a metrics dataclass or mapping: {m!r}")
        for name, value in items:
            if name in out:
                raise ValueError(f"duplicate metric {name!r}")
            out[name] = _json_value(value)
    return out
