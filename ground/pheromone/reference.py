"""A literal transcription of the thesis's pheromone server computation (Annex B1).

One method per C function, in the C order, with the C globals as attributes (their C names
in the comments): ``parse_buffer`` (L8640-8658), ``cell`` (L8694-8736), ``locate``
(L8819-8853), ``distance`` (L8857-8876), ``miu`` (L8880-8898), ``compute_pheromone``
(L8904-9029). It loops over every cell of the map for each antenna, as the thesis does:
it is the definition of the numbers, not a fast path (see :mod:`ground.pheromone.fast`).

Quirks kept on purpose (each is marked ``QUIRK`` where it happens):

* φ is converted with 3.14, not π (L8654): 90° is 1.5700 rad.
* ``aperture/2`` and ``CELLSIZE/100`` are C integer divisions when their operands are
  integers (an odd aperture loses half a mm; the skip distance for a 250 mm cell is 2).
* The antennas are floored to whole mm (L8843-8849) before the distances, while the line
  through them (A, B, C) uses the unrounded positions (L8837-8841).
* Only cells in the front half-plane ``A·cx + B·cy + C ≥ 0`` count, the line itself
  included (L8728).
* ``miu`` reads the global ``SIGMA``; ``compute_pheromone(sensitivity)`` ignores its
  argument (main() sets ``SIGMA`` before the call, L8623-8625).
* ``Φ = asin((cx − ax)/d)`` lies in [−π/2, π/2], so ``cos Φ = |cy − ay|/d`` ≥ 0: the sum
  vector loses the sign of the y offset (L8954-8962).
* A cell closer than ``CELLSIZE/100`` to an antenna is skipped (L8952).
* Values ≥ 0x80 are ignored (L8726); values may be floats (an evaporating field): the
  arithmetic is the same.

Arithmetic is IEEE double as a compiler with SSE2 does it; the thesis's DOS compiler
(16-bit ``int``, x87 80-bit intermediates) could differ in the last bit of a sum, and its
16-bit cell coordinates would wrap for maps wider than 327 cells. The bench uses Python
integers (no wrap) for the C ``int`` variables.
"""

from __future__ import annotations

import math

from ground.pheromone.base import (DEFAULT_APERTURE, DEFAULT_SIGMA, Grid, Intensities,
                              check_parameters)

__all__ = ["ThesisServer", "c_half", "compute", "vector_length"]


def c_half(value: float, divisor: int) -> float:
    """``value / divisor`` as C evaluates it: integer division when ``value`` is whole.

    ``aperture/2`` (L8829) and ``CELLSIZE/100`` (L8952) are int expressions in the thesis.
    """
    if float(value).is_integer():
        return int(value) // divisor  # QUIRK: C int division (both operands positive here)
    return value / divisor


def vector_length(sum1: float, sum2: float) -> float:
    """``sqrt(pow(sum1,2) + pow(sum2,2))`` (L8970-8972, L9013-9015), through libm's pow."""
    return math.sqrt(math.pow(sum1, 2) + math.pow(sum2, 2))


class ThesisServer:
    """The globals and functions of Annex B1 for one map."""

    def __init__(self, grid: Grid, sigma: float = DEFAULT_SIGMA,
                 aperture: float = DEFAULT_APERTURE) -> None:
        check_parameters(grid, sigma, aperture)
        self.map = grid.values.ravel().tolist()  # MAP[], as read_map fills it (L8660-8690)
        self.cell_counter = len(self.map)  # cell_counter
        self.cellsize = int(grid.cell)  # CELLSIZE, an integer macro
        self.sigma = sigma  # SIGMA, a global (L8623)
        self.aperture = aperture  # aperture, b
        self.current_x = self.current_y = 0
        self.current_phi: float = 0
        self.current_phi_radians = 0.0
        self.a = self.b = self.c = 0.0  # A, B, C: the line through the antennas
        self.rax = self.ray = self.lax = self.lay = 0  # the antennas, floored
        self.cell_x = self.cell_y = 0  # set by cell(i)
        self.cell_value: float = 0  # set by cell(i)
        self.pl = self.pr = 0.0  # PL, PR
        self.qnil = 0

    def parse_buffer(self, x: int, y: int, phi: float) -> None:
        """The pose of a query (L8640-8658); the bytes are decoded by :mod:`wires.radio`."""
        self.current_x = x
        self.current_y = y
        self.current_phi = phi
        # QUIRK (L8654): 3.14 stands for π.
        self.current_phi_radians = (self.current_phi * 3.14) / 180

    def cell(self, i: int) -> float:
        """1.0 when cell ``i`` counts for the current pose, else 0; sets cell_x/y/value."""
        n = int(math.sqrt(self.cell_counter))  # N=sqrt(cell_counter): double -> int
        s = self.cell_counter
        if i > s:
            return 0
        temp = -(n // 2) + (i % n)  # C int arithmetic; N/2 truncates
        temp = temp * self.cellsize
        self.cell_x = temp
        self.cell_y = ((n // 2) - i // n) * self.cellsize  # row 0 is the top (y up)
        self.cell_value = self.map[i]
        if self.cell_value == 0:
            return 0
        if self.cell_value >= 0x80:  # QUIRK: reserved values are never pheromone (L8726)
            return 0
        # QUIRK (L8728): the front half-plane, the line through the antennas included.
        if (self.a * self.cell_x + self.b * self.cell_y + self.c) >= 0:
            a = 1.0
        else:
            a = 0.0
        return a

    def locate(self) -> None:
        """The antennas and the line through them (L8819-8853)."""
        half = c_half(self.aperture, 2)  # QUIRK: (aperture/2), an int division
        rax = float(self.current_x) + half * math.sin(self.current_phi_radians)
        lax = float(self.current_x) - half * math.sin(self.current_phi_radians)
        ray = float(self.current_y) - half * math.cos(self.current_phi_radians)
        lay = float(self.current_y) + half * math.cos(self.current_phi_radians)
        self.a = lay - ray
        self.b = rax - lax
        self.c = lax * ray - rax * lay
        # QUIRK (L8843-8849): the antennas used for distances are floored to whole mm.
        self.rax = math.floor(rax)
        self.ray = math.floor(ray)
        self.lax = math.floor(lax)
        self.lay = math.floor(lay)

    @staticmethod
    def distance(x1: int, y1: int, x2: int, y2: int) -> float:
        """Euclidean distance of two int points (L8857-8876)."""
        d1 = float(int(x1)) - float(int(x2))  # the parameters are C ints
        d1 = math.pow(d1, 2)
        d2 = float(int(y1)) - float(int(y2))
        d2 = math.pow(d2, 2)
        return math.sqrt(d1 + d2)

    def miu(self, dist: float) -> int:
        """Intensity ×100 of the current cell at ``dist``: eq. 5.33 (L8880-8898)."""
        # QUIRK: the global SIGMA, not compute_pheromone's argument.
        u = self.cell_value * (1 - (dist / self.sigma))
        u = 100 * u
        i = math.floor(u)  # floor, then the double is stored in an int
        if i < 0:
            return 0
        return i

    def compute_pheromone(self, sensitivity: float) -> None:
        """PR then PL: the vector sums over the front cells (L8904-9029, eq. 5.38-5.41)."""
        del sensitivity  # QUIRK: unused by the C code; miu() reads SIGMA
        self.pr = self._antenna_loop(right=True)
        self.pl = self._antenna_loop(right=False)
        self.qnil = 0
        if self.pl == 0 and self.pr == 0:
            self.qnil = 1

    def _antenna_loop(self, right: bool) -> float:
        """One of the two loops of compute_pheromone (L8938-8972, L8982-9015)."""
        ax, ay = (self.rax, self.ray) if right else (self.lax, self.lay)
        sum1 = 0.0
        sum2 = 0.0
        for i in range(self.cell_counter):
            if right and self.map[i] == 0:  # only the first (right) loop has this test
                continue
            k = self.cell(i)
            if (k > 0) and (k < 0x80):
                dist = self.distance(self.cell_x, self.cell_y, ax, ay)
                # QUIRK (L8952): CELLSIZE/100 is an int division.
                if dist < c_half(self.cellsize, 100):
                    continue
                temp = (self.cell_x - ax) / dist
                phi_i = math.asin(temp)  # QUIRK: asin, so cos(phi_i) >= 0
                pi = int(k * self.miu(dist))  # PiR=k*miu(...): double stored in an int
                sum1 = sum1 + pi * math.sin(phi_i)
                sum2 = sum2 + pi * math.cos(phi_i)
        return vector_length(sum1, sum2)


def compute(grid: Grid, x: float, y: float, phi_deg: float, sigma: float = DEFAULT_SIGMA,
            aperture: float = DEFAULT_APERTURE) -> Intensities:
    """Raw (left, right) intensities for a robot at (x, y) mm heading ``phi_deg``."""
    server = ThesisServer(grid, sigma, aperture)
    server.parse_buffer(x, y, phi_deg)
    server.locate()
    server.compute_pheromone(sigma)
    return Intensities(server.pl, server.pr)
