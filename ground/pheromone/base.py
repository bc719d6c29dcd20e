"""What every implementation of the pheromone computation shares: the map it reads
(:class:`Grid`), its result (:class:`Intensities`), the default parameters and their check
(:mod:`ground.pheromone`)."""


from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple, Protocol

import numpy as np

__all__ = ["DEFAULT_APERTURE", "DEFAULT_SIGMA", "IMPLEMENTATIONS", "Compute", "Grid",
           "Intensities", "check_parameters"]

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
