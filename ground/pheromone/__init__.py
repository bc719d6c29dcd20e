"""The pheromone computation of the pheromone server (thesis 5.3.1.3, Annex B1).

Given a map, a robot pose (x, y in mm, heading φ in degrees) and the parameters σ (the
sensitivity radius, ``SIGMA``) and b (the aperture between the two virtual antennas), it
returns the raw pheromone intensities at the left and right antennas.

* :mod:`ground.pheromone.reference` — a literal transcription of the thesis's C code, a
  loop over every cell of the map; slow, the definition.
* :mod:`ground.pheromone.fast` — the same numbers (bit for bit) from a window of the cells
  within σ of each antenna, with numpy.
* :mod:`ground.pheromone.field` — what the server adds around it: fitting an intensity
  into the reply's byte, and the optional evaporation and deposit of the field.

A computation reads only ``size``, ``cell`` and ``values`` of its map argument (the
:class:`Grid` protocol): a :class:`ground.pheromap.PheroMap`, or the floating-point
snapshot of an evolving :class:`ground.pheromone.field.PheromoneField`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple, Protocol

import numpy as np

__all__ = ["DEFAULT_APERTURE", "DEFAULT_SIGMA", "IMPLEMENTATIONS", "Compute", "Grid",
           "Intensities", "check_parameters", "implementation"]

DEFAULT_SIGMA = 680.0  # SIGMA=680 in main() (L8623); the experiments quote 600 mm (L5160)
DEFAULT_APERTURE = 380.0  # b = 380 mm, the wheel base of the Pioneer 3-DX (L5160-5252)


class Grid(Protocol):
    """What a computation reads of a map."""

    size: int
    cell: float
    values: np.ndarray


class Intensities(NamedTuple):
    """Raw intensities at the two antennas (``PL``, ``PR`` of the thesis, before the byte)."""

    left: float
    right: float

    @property
    def qnil(self) -> bool:
        """No pheromone at either antenna (the thesis's ``qnil`` flag, L9017-9023)."""
        return self.left == 0 and self.right == 0


Compute = Callable[..., Intensities]

IMPLEMENTATIONS = ("fast", "reference")


def check_parameters(grid: Grid, sigma: float, aperture: float) -> None:
    """Reject parameters the thesis's C code could not have run with.

    The cell size must be a whole number of mm, at least 100: ``CELLSIZE`` is an integer
    macro, and ``CELLSIZE/100`` (integer division) is the minimum distance below which a
    cell is skipped (L8952); with a cell under 100 mm it is 0 and a cell right under an
    antenna would divide 0 by 0 (L8954).
    """
    if not float(grid.cell).is_integer() or grid.cell < 100:
        raise ValueError(f"cell size must be a whole number of mm, at least 100, "
                         f"not {grid.cell}")
    if not (math.isfinite(sigma) and sigma > 0):
        raise ValueError(f"sigma must be a positive number of mm, not {sigma}")
    if not (math.isfinite(aperture) and aperture >= 0):
        raise ValueError(f"aperture must be a non-negative number of mm, not {aperture}")


def implementation(name: str) -> Compute:
    """The ``compute`` function of an implementation: ``"fast"`` or ``"reference"``."""
    from ground.pheromone import fast, reference  # both import this package

    table: dict[str, Compute] = {"fast": fast.compute, "reference": reference.compute}
    try:
        return table[name]
    except KeyError:
        raise ValueError(f"unknown implementation {name!r}; expected one of: "
                         f"{', '.join(IMPLEMENTATIONS)}") from None
