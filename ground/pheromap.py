"""The pheromone map: the thesis's ``map.txt``, a square grid of one byte per cell.

Format (Annex B1, ``read_map``, thesis L8660-8690): a text file of decimal integers separated
by any whitespace, in any layout; the cells are read in order into ``MAP[]`` and the grid
side is ``N = sqrt(count)``. Cell ``i`` is row ``i // N``, column ``i % N``; its centre is
(``cell``, L8694-8736, C integer arithmetic)::

    x = (-(N / 2) + i % N) * CELLSIZE        # N / 2 is C integer division: N // 2
    y = ((N / 2) - i / N) * CELLSIZE         # row 0 is the top row; y grows upwards

so for odd N the grid is centred on (0, 0) and for even N the origin is the centre of cell
(N/2, N/2), one cell right of and below the middle.

Values (thesis L8724-8726): 0 is no pheromone, 1..0x7F a pheromone source of that
intensity, 0x80..0xFF are never counted by the pheromone computation. The bench gives
0xFF the meaning *wall* (an obstacle the map editor draws) and keeps 0x80..0xFE reserved:
loaded, saved and shown unchanged, ignored by the computation.

Errors: :func:`parse_map` and :func:`load_map` return a :class:`PheroMap` or raise
:class:`MapError`, whose message reads ``SOURCE:LINE:COL: message`` (1-based; a non-square
count is reported just after the last number). No other exception escapes the parser.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from bench.errors import BenchError

__all__ = ["CELL_MM", "EMPTY", "MAX_PHEROMONE", "RESERVED", "WALL", "MapError", "PheroMap",
           "cell_at", "cell_centre", "format_map", "is_pheromone", "load_map", "parse_map",
           "save_map"]

CELL_MM = 200.0  # the thesis's CELLSIZE: a = 200 mm in the experiments (L5160-5252)
EMPTY = 0
MAX_PHEROMONE = 0x7F  # the largest value the computation counts (L8726: >= 0x80 skipped)
RESERVED = 0x80  # first value the computation ignores
WALL = 0xFF  # the bench's meaning for 0xFF: an obstacle cell

_TOKEN = re.compile(r"\S+", re.ASCII)
_INTEGER = re.compile(r"[+-]?[0-9]+", re.ASCII)
_PLAIN = re.compile(r"[0-9\s]*", re.ASCII)


class MapError(BenchError):
    """A map file is unreadable or invalid: ``SOURCE:LINE:COL: message``."""


@dataclass
class PheroMap:
    """An N×N pheromone map: ``values[row, col]``, row 0 at the top (largest y).

    ``cell`` is the side of a cell in mm (the thesis's CELLSIZE). ``values`` defaults to an
    empty map (all zero); given, it must be an (N, N) array of integers in 0..255 and is
    stored as ``uint8``.
    """

    size: int
    cell: float = CELL_MM
    values: np.ndarray = field(default=None, repr=False)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if isinstance(self.size, bool) or not isinstance(self.size, (int, np.integer)) \
                or self.size < 1:
            raise ValueError(f"map size must be a positive integer, not {self.size!r}")
        self.size = int(self.size)
        if not (isinstance(self.cell, (int, float, np.number)) and math.isfinite(self.cell)
                and self.cell > 0):
            raise ValueError(f"cell size must be a positive number of mm, not {self.cell!r}")
        if self.values is None:
            self.values = np.zeros((self.size, self.size), dtype=np.uint8)
            return
        values = np.asarray(self.values)
        if values.shape != (self.size, self.size):
            raise ValueError(f"values must have shape ({self.size}, {self.size}), "
                             f"not {values.shape}")
        if values.dtype != np.uint8:
            if values.dtype.kind not in "iub" or values.size and (
                    values.min() < 0 or values.max() > 255):
                raise ValueError("values must be integers in 0..255")
            values = values.astype(np.uint8)
        self.values = values

    @property
    def cells(self) -> int:
        """Number of cells, N²."""
        return self.size * self.size


def is_pheromone(values: np.ndarray) -> np.ndarray:
    """Boolean mask of the cells the computation counts: 1..0x7F (thesis L8724-8726)."""
    return (values > EMPTY) & (values < RESERVED)


def cell_centre(pmap: PheroMap, row: int, col: int) -> tuple[float, float]:
    """Centre (x, y) in mm of cell (row, col), as the thesis's ``cell(i)`` (L8714-8720)."""
    half = pmap.size // 2  # C: N/2 on ints truncates (N > 0, so it is floor division)
    return (-half + col) * pmap.cell, (half - row) * pmap.cell


def cell_at(pmap: PheroMap, x: float, y: float) -> tuple[int, int] | None:
    """The cell (row, col) whose square contains (x, y), or ``None`` outside the map.

    A cell covers ``[cx - cell/2, cx + cell/2)`` in x and ``[cy - cell/2, cy + cell/2)`` in
    y around its centre (:func:`cell_centre`); the inverse of that formula, not the
    thesis's ``find_cell`` (L8753-8777), which the server loop never calls.
    """
    half = pmap.size // 2
    col = math.floor(x / pmap.cell + 0.5) + half
    row = half - math.floor(y / pmap.cell + 0.5)
    if 0 <= row < pmap.size and 0 <= col < pmap.size:
        return row, col
    return None


def parse_map(text: str, source: str = "map.txt", cell: float = CELL_MM) -> PheroMap:
    """Read a map from its text; raise :class:`MapError` (``SOURCE:LINE:COL: ...``)."""
    numbers = _fast_numbers(text)
    if numbers is None:
        numbers = _checked_numbers(text, source)
    count = len(numbers)
    size = math.isqrt(count)
    if size * size != count:
        line, col = _end_position(text)
        raise MapError(f"{source}:{line}:{col}: {count} cells is not a square number")
    return PheroMap(size, cell, np.asarray(numbers, dtype=np.uint8).reshape(size, size))


def load_map(path: str, cell: float = CELL_MM) -> PheroMap:
    """Read a map file (see the module docstring); raise :class:`MapError`."""
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as e:
        raise MapError(f"{path}: cannot read: {e.strerror or e}") from None
    return parse_map(data.decode("utf-8", errors="replace"), str(path), cell)


def format_map(pmap: PheroMap) -> str:
    """The map as text: one row per line, values right-aligned and separated by spaces."""
    width = len(str(int(pmap.values.max())))
    return "".join(" ".join(f"{v:{width}d}" for v in row) + "\n"
                   for row in pmap.values.tolist())


def save_map(pmap: PheroMap, path: str) -> None:
    """Write the map so that :func:`load_map` reads it back identically."""
    with open(path, "w", encoding="ascii") as f:
        f.write(format_map(pmap))


def _fast_numbers(text: str) -> np.ndarray | list[int] | None:
    """The cells of a well-formed text (digits and whitespace only, values ≤ 255), else None.

    The common case for big maps; anything unusual goes to :func:`_checked_numbers`, which
    locates the problem.
    """
    if not _PLAIN.fullmatch(text):
        return None
    tokens = text.split()
    if not tokens:
        return None
    if max(map(len, tokens)) > 3:
        return None
    numbers = np.array(tokens).astype(np.int64)
    if numbers.max() > 255:
        return None
    return numbers


def _checked_numbers(text: str, source: str) -> list[int]:
    """Every cell, each token checked and located; raises :class:`MapError`."""
    numbers: list[int] = []
    for line_no, line in enumerate(text.split("\n"), start=1):
        for m in _TOKEN.finditer(line):
            where = f"{source}:{line_no}:{m.start() + 1}"
            token = m.group()
            if not _INTEGER.fullmatch(token):
                raise MapError(f"{where}: {_show(token)} is not an integer")
            value = int(token)
            if not 0 <= value <= 255:
                raise MapError(f"{where}: {_show(token)} is out of range 0..255")
            numbers.append(value)
    if not numbers:
        raise MapError(f"{source}:1:1: empty map: no cells")
    return numbers


def _end_position(text: str) -> tuple[int, int]:
    """Line and column just after the last number of the text."""
    last = None
    for line_no, line in enumerate(text.split("\n"), start=1):
        for m in _TOKEN.finditer(line):
            last = line_no, m.end() + 1
    return last or (1, 1)


def _show(token: str) -> str:
    """A token as quoted in an error message (shortened when long)."""
    return repr(token if len(token) <= 20 else token[:20] + "…")
