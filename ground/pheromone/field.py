"""What the server does around the computation: the reply's byte, and an evolving field.

Byte fitting. The reply carries one unsigned byte per antenna (``xmtbuf[2]=PL;
xmtbuf[3]=PR;``, L9289-9301) while an intensity is a sum of up to ``100·value`` per cell
(a unit trail gives about 150, a trail of value 100 about 15 000). Two rules:

* ``scale`` (the default): ``byte = min(255, floor(intensity / scale + 0.5))`` — the
  nearest integer, halves up, saturating at 255. The default scale is *auto*:
  :func:`auto_scale` makes a robot centred on a straight one-cell-wide trail of the map's
  strongest pheromone value, heading along it, read 200 at both antennas, so a trail's
  centre reads about 200 whatever σ, the cell size or the map's values, with headroom
  below 255 for wider or crossing trails.
* ``thesis``: what the C assignment of a double (or int) to ``unsigned char`` did on the
  compilers of the time: truncation to an integer, then the low 8 bits (mod 256). It
  wraps: 300.7 becomes 44.

Evaporation and deposit (5.3.1.1, eq. 5.34 and 5.36), off by default. Each cell is one
source with its own ``p0`` and start time ``t0``; its intensity is ``p0·(1 − (t − t0)/τ)``,
0 once ``t − t0 ≥ τ`` (eq. 5.34, linear). The map's values are the sources' ``p0`` at the
server's start. A query from a robot standing on a cell deposits ``D``: the cell's new
``p0`` is its current intensity plus ``D`` (at most 0x7F, so it never becomes a reserved
value) and its clock restarts — the superposition of eq. 5.36 within one cell. Reserved
cells (≥ 0x80) never change. Time comes from an injected clock.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from core.clock import Clock
from ground.pheromap import MAX_PHEROMONE, RESERVED, PheroMap, cell_at, is_pheromone
from ground.pheromone import DEFAULT_APERTURE, DEFAULT_SIGMA, Grid, fast

__all__ = ["AUTO_TARGET", "FIT_RULES", "FieldSnapshot", "Fit", "PheromoneField", "auto_scale",
           "fit_scale", "fit_thesis", "make_fit", "trail_grid"]

AUTO_TARGET = 200  # the byte a trail's centre reads with the auto scale
FIT_RULES = ("scale", "thesis")

Fit = Callable[[float], int]


def fit_scale(intensity: float, scale: float) -> int:
    """``min(255, floor(intensity/scale + 0.5))``: nearest, halves up, saturating."""
    return min(255, max(0, math.floor(intensity / scale + 0.5)))


def fit_thesis(intensity: float) -> int:
    """The C conversion into ``unsigned char`` (L9297-9299): truncate, keep the low byte."""
    return int(intensity) % 256


def trail_grid(value: float, sigma: float, cell: float) -> PheroMap:
    """An odd square map, wide enough for σ, with one row of ``value`` through (0, 0)."""
    reach = math.ceil(sigma / cell) + 2
    trail = PheroMap(2 * reach + 1, cell)
    trail.values[reach, :] = value
    return trail


def auto_scale(grid: Grid, sigma: float = DEFAULT_SIGMA,
               aperture: float = DEFAULT_APERTURE) -> float:
    """The scale that makes the centre of a trail of the map's strongest value read 200.

    The trail is straight, one cell wide, of the largest pheromone value in ``grid`` (1 if
    it has none), under a robot at its centre heading along it (both antennas then read
    the same). Falls back to 1 when that intensity is 0 (σ shorter than a cell).
    """
    values = np.asarray(grid.values)
    live = values[is_pheromone(values)]
    strongest = int(live.max()) if live.size else 1
    intensity = fast.compute(trail_grid(strongest, sigma, grid.cell), 0, 0, 0, sigma,
                        aperture).left
    return intensity / AUTO_TARGET if intensity > 0 else 1.0


def make_fit(rule: str, scale: float) -> Fit:
    """The byte rule ``"scale"`` (with ``scale``) or ``"thesis"``."""
    if rule == "thesis":
        return fit_thesis
    if rule == "scale":
        if not (math.isfinite(scale) and scale > 0):
            raise ValueError(f"scale must be a positive number, not {scale}")
        return lambda intensity: fit_scale(intensity, scale)
    raise ValueError(f"unknown fit rule {rule!r}; expected one of: {', '.join(FIT_RULES)}")


@dataclass
class FieldSnapshot:
    """A :class:`~ground.pheromone.Grid` of float intensities at one instant."""

    size: int
    cell: float
    field: PheromoneField
    now: float

    @property
    def values(self) -> np.ndarray:
        """Every cell's intensity at ``now``."""
        return self.block(0, self.size, 0, self.size)

    def block(self, r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
        """Intensities of rows [r0, r1) and columns [c0, c1) at ``now``."""
        return self.field.intensities(self.now, (slice(r0, r1), slice(c0, c1)))


class PheromoneField:
    """A map whose sources evaporate (eq. 5.34) and which robots reinforce (eq. 5.36)."""

    def __init__(self, pmap: PheroMap, clock: Clock, tau: float | None = None,
                 deposit: float = 0.0) -> None:
        if tau is not None and not (math.isfinite(tau) and tau > 0):
            raise ValueError(f"evaporation time constant must be positive, not {tau}")
        if not (math.isfinite(deposit) and deposit >= 0):
            raise ValueError(f"deposit must be a non-negative number, not {deposit}")
        self.map = pmap
        self.clock = clock
        self.tau = tau
        self.deposit_amount = deposit
        self._p0 = pmap.values.astype(np.float64)
        self._t0 = np.full(pmap.values.shape, clock.now())
        self._reserved = pmap.values >= RESERVED
        self.deposits = 0

    @property
    def size(self) -> int:
        return self.map.size

    @property
    def cell(self) -> float:
        return self.map.cell

    def intensities(self, now: float, where: tuple[slice, slice] | None = None) -> np.ndarray:
        """Cell intensities at ``now`` (eq. 5.34): ``p0·(1 − (now − t0)/τ)``, ≥ 0.

        Reserved cells keep their value, so the computation still ignores them.
        """
        key = where if where is not None else (slice(None), slice(None))
        p0 = self._p0[key]
        if self.tau is None:
            view = p0.view()
            view.flags.writeable = False  # the field's own array: callers only read it
            return view
        left = np.maximum(0.0, 1 - (now - self._t0[key]) / self.tau)
        return np.where(self._reserved[key], p0, p0 * left)

    def snapshot(self, now: float | None = None) -> FieldSnapshot:
        """The field as a grid for the computation, at ``now`` (default: the clock's now)."""
        return FieldSnapshot(self.size, self.cell, self, self.clock.now() if now is None
                             else now)

    def deposit(self, x: float, y: float, now: float | None = None) -> bool:
        """A robot at (x, y) reinforces its cell by the deposit amount; False if it cannot.

        Nothing happens outside the map, on a reserved cell or with a zero deposit.
        """
        where = cell_at(self.map, x, y)
        if where is None or self.deposit_amount == 0 or self._reserved[where]:
            return False
        now = self.clock.now() if now is None else now
        row, col = where
        here = (slice(row, row + 1), slice(col, col + 1))
        current = float(self.intensities(now, here)[0, 0])
        self._p0[where] = min(float(MAX_PHEROMONE), current + self.deposit_amount)
        self._t0[where] = now
        self.deposits += 1
        return True

    def to_map(self, now: float | None = None) -> PheroMap:
        """The field at ``now`` as a byte map (nearest value, halves up), e.g. to save it."""
        now = self.clock.now() if now is None else now
        values = np.floor(self.intensities(now) + 0.5).astype(np.uint8)
        return PheroMap(self.size, self.cell, values)
