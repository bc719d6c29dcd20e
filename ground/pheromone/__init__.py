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

from ground.pheromone import fast, reference
from ground.pheromone.base import (DEFAULT_APERTURE, DEFAULT_SIGMA, IMPLEMENTATIONS, Compute,
                                   Grid, Intensities, check_parameters)

__all__ = ["DEFAULT_APERTURE", "DEFAULT_SIGMA", "IMPLEMENTATIONS", "Compute", "Grid",
           "Intensities", "check_parameters", "implementation"]


def implementation(name: str) -> Compute:
    """The ``compute`` function of an implementation: ``"fast"`` or ``"reference"``."""
    table: dict[str, Compute] = {"fast": fast.compute, "reference": reference.compute}
    try:
        return table[name]
    except KeyError:
        raise ValueError(f"unknown implementation {name!r}; expected one of: "
                         f"{', '.join(IMPLEMENTATIONS)}") from None
