"""The pheromone map: the thesis's ``map.txt``, a square grid of one byte per cell.

Format (Annex B1, ``read_map``, thesis L8660-8690): a text file of decimal integers separated
by any whitespace, in any layout; the cells are read in order into ``MAP[]`` and the grid
side is ``N = sqrt(count)``. Cell ``i`` is row ``i // N``, column ``i % N``; its centre is
(``cell``, L8694-8736, C integer arithmetic)::

    x = (-(N / 2) + i % N) * CELLSIZE        # N / 2 is C integer division: N // 2
    y = ((N / 2) - i / N) * CELLSIZE         # row 0 is the top row; y grows upwards

so for odd N the grid is centred on (0, 0) and for even N the origin is the centre of cell
(N/2, N/2), one cell right of and below the middle.

The cell size: the thesis's ``CELLSIZE`` is a constant compiled into its server, and its
file holds only the cells. The bench's file records it in a header line before the cells,
``# cell MM`` (mm, a plain decimal number in ``MIN_CELL_MM..MAX_CELL_MM``), which
:func:`save_map` always writes; a file without one, such as the thesis's, has cells of
:data:`CELL_MM`. A cell size passed to :func:`parse_map` or :func:`load_map` is used for a
file without a header and must agree with the one a header records.

Values (thesis L8724-8726): 0 is no pheromone, 1..0x7F a pheromone source of that
intensity, 0x80..0xFF are never counted by the pheromone computation. The bench gives
0xFF the meaning *wall* (an obstacle the map editor draws) and keeps 0x80..0xFE reserved:
loaded, saved and shown unchanged, ignored by the computation.

Errors: :func:`parse_map` and :func:`load_map` return a :class:`PheroMap` or raise
:class:`MapError`, whose message reads ``SOURCE:LINE:COL: message`` (1-based; a non-square
count is reported just after the last number). No other exception escapes the parser.
``docs/map.md`` lists the messages.
"""

from __future__ import annotations

import argparse
import math
import re
from dataclasses import dataclass, field

import numpy as np

from core.errors import BenchError

__all__ = ["CELL_MM", "EMPTY", "MAX_CELL_MM", "MAX_PHEROMONE", "MIN_CELL_MM", "RESERVED",
           "WALL", "MapError", "PheroMap", "cell_arg", "cell_at", "cell_centre", "format_map",
           "is_pheromone", "load_map", "parse_cell", "parse_map", "save_map"]

CELL_MM = 200.0  # the thesis's CELLSIZE: a = 200 mm in the experiments (L5160-5252)
# Bounds of a cell size: the robot's coordinates are whole mm, and a cell of more than 10 m
# is a typing slip rather than a map (it also keeps the geometry's arithmetic finite).
MIN_CELL_MM = 1.0
MAX_CELL_MM = 10_000.0
HEADER_KEY = "cell"  # the header line: '# cell MM'
EMPTY = 0
MAX_PHEROMONE = 0x7F  # the largest value the computation counts (L8726: >= 0x80 skipped)
RESERVED = 0x80  # first value the computation ignores
WALL = 0xFF  # the bench's meaning for 0xFF: an obstacle cell

_TOKEN = re.compile(r"\S+", re.ASCII)
_INTEGER = re.compile(r"[+-]?[0-9]+", re.ASCII)
_PLAIN = re.compile(r"[0-9\s]*", re.ASCII)
# A cell size as written: plain ASCII decimal, optionally with an exponent (what save_map
# writes); float() alone would also take '1_000', 'nan' and non-ASCII digits.
_DECIMAL = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?", re.ASCII)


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
        number = (int, float, np.integer, np.floating)
        if isinstance(self.cell, bool) or not isinstance(self.cell, number):
            raise ValueError(f"cell size must be a number of mm, not {self.cell!r}")
        problem = _cell_problem(float(self.cell))
        if problem:
            raise ValueError(f"cell size {float(self.cell):g} {problem}")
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


def parse_cell(text: str) -> float:
    """A cell size in mm from its text (the header's value, a ``--cell`` option).

    A plain decimal number (``100``, ``62.5``, ``1e3``) in ``MIN_CELL_MM..MAX_CELL_MM``;
    otherwise :class:`ValueError` saying why (``cell size 'nan' is not a finite number``).
    """
    shown = _show(text)
    if not _DECIMAL.fullmatch(text):
        try:
            special = float(text)
        except ValueError:
            special = 0.0
        if not math.isfinite(special):  # 'nan', 'inf': name the problem, not the syntax
            raise ValueError(f"cell size {shown} is not a finite number")
        raise ValueError(f"cell size {shown} is not a number")
    value = float(text)
    problem = _cell_problem(value)
    if problem:
        raise ValueError(f"cell size {shown} {problem}")
    return value


def cell_arg(text: str) -> float:
    """An argparse type for a cell-size option, checked as the header is (:func:`parse_cell`)."""
    try:
        return parse_cell(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def parse_map(text: str, source: str = "map.txt", cell: float | None = None) -> PheroMap:
    """Read a map from its text; raise :class:`MapError` (``SOURCE:LINE:COL: ...``).

    The cell size is the one the header records, else ``cell``, else :data:`CELL_MM`; a
    ``cell`` given that differs from the recorded one is an error naming both (the map is
    never rescaled).
    """
    recorded, where, header_lines, body = _read_header(text, source)
    if recorded is not None and cell is not None and cell != recorded:
        raise MapError(f"{where}: the map records a cell size of {recorded:g} mm, "
                       f"not the {cell:g} mm given")
    numbers = _fast_numbers(body)
    if numbers is None:
        numbers = _checked_numbers(body, source, header_lines + 1)
    count = len(numbers)
    size = math.isqrt(count)
    if size * size != count:
        line, col = _end_position(body, header_lines + 1)
        raise MapError(f"{source}:{line}:{col}: {count} cells is not a square number")
    if cell is None:
        cell = CELL_MM if recorded is None else recorded
    return PheroMap(size, cell, np.asarray(numbers, dtype=np.uint8).reshape(size, size))


def load_map(path: str, cell: float | None = None) -> PheroMap:
    """Read a map file (see the module docstring and :func:`parse_map`); raise
    :class:`MapError`."""
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError as e:
        raise MapError(f"{path}: cannot read: {e.strerror or e}") from None
    return parse_map(data.decode("utf-8", errors="replace"), str(path), cell)


def format_map(pmap: PheroMap) -> str:
    """The map as file text: the ``# cell MM`` header, then one row per line, values
    right-aligned and separated by spaces."""
    width = len(str(int(pmap.values.max())))
    return f"# {HEADER_KEY} {_format_cell(pmap.cell)}\n" + "".join(
        " ".join(f"{v:{width}d}" for v in row) + "\n" for row in pmap.values.tolist())


def save_map(pmap: PheroMap, path: str) -> None:
    """Write the map so that :func:`load_map` reads it back identically, cell size included."""
    with open(path, "w", encoding="ascii") as f:
        f.write(format_map(pmap))


def _cell_problem(value: float) -> str | None:
    """Why ``value`` is not a cell size in mm (the end of a message), or None."""
    if not math.isfinite(value):
        return "is not a finite number"
    if value <= 0:
        return "is not positive"
    if value < MIN_CELL_MM:
        return f"is less than {MIN_CELL_MM:g} mm"
    if value > MAX_CELL_MM:
        return f"is more than {MAX_CELL_MM:g} mm"
    return None


def _format_cell(cell: float) -> str:
    """A cell size as the header writes it: whole mm as an integer, else the shortest text
    that reads back as the same float."""
    value = float(cell)
    return str(int(value)) if value.is_integer() else repr(value)


def _read_header(text: str, source: str) -> tuple[float | None, str, int, str]:
    """Split off the header: (recorded cell size or None, where its value is, number of
    lines up to the last header line, the text after that line).

    Header lines are the lines whose first token starts with '#' before the first cell;
    blank lines may come between them. Blank lines after the last one belong to the cells'
    text, so that positions in it are those of the file.
    """
    recorded: float | None = None
    where = ""
    header_lines = 0
    body_start = 0
    start, line_no = 0, 0
    while start <= len(text):
        end = text.find("\n", start)
        end = len(text) if end < 0 else end
        line_no += 1
        first = _TOKEN.search(text, start, end)
        if first is not None and not first.group().startswith("#"):
            break
        if first is not None:
            value, at = _header_value(text[start:end], source, line_no)
            if recorded is not None:
                raise MapError(f"{at}: a second cell size: line {header_lines} already "
                               f"records {recorded:g} mm")
            recorded, where = value, at
            header_lines, body_start = line_no, end + 1
        start = end + 1
    return recorded, where, header_lines, text[body_start:]


def _header_value(line: str, source: str, line_no: int) -> tuple[float, str]:
    """The cell size of one header line ``# cell MM`` and where the value is; raise
    :class:`MapError` at the offending token."""
    tokens = [(m.start() + 1, m.group()) for m in _TOKEN.finditer(line)]
    col, mark = tokens[0]
    words = tokens[1:] if mark == "#" else [(col + 1, mark[1:]), *tokens[1:]]  # '#cell'
    expected = f"expected '# {HEADER_KEY} MM'"
    if not words:
        raise MapError(f"{source}:{line_no}:{col}: empty header line: {expected}")
    key_col, key = words[0]
    if key != HEADER_KEY:
        raise MapError(f"{source}:{line_no}:{key_col}: unknown header {_show(key)}: "
                       f"{expected}")
    if len(words) == 1:
        raise MapError(f"{source}:{line_no}:{key_col + len(key)}: no cell size after "
                       f"{_show(HEADER_KEY)}: {expected}")
    if len(words) > 2:
        extra_col, extra = words[2]
        raise MapError(f"{source}:{line_no}:{extra_col}: {_show(extra)} after the cell size: "
                       f"{expected}")
    value_col, text = words[1]
    where = f"{source}:{line_no}:{value_col}"
    try:
        return parse_cell(text), where
    except ValueError as e:
        raise MapError(f"{where}: {e}") from None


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


def _checked_numbers(text: str, source: str, first_line: int = 1) -> list[int]:
    """Every cell, each token checked and located (``text`` starts on line ``first_line`` of
    the file); raises :class:`MapError`."""
    numbers: list[int] = []
    for line_no, line in enumerate(text.split("\n"), start=first_line):
        for k, m in enumerate(_TOKEN.finditer(line)):
            where = f"{source}:{line_no}:{m.start() + 1}"
            token = m.group()
            if k == 0 and token.startswith("#"):
                raise MapError(f"{where}: a header line after the cells: header lines "
                               f"('# {HEADER_KEY} MM') come first")
            if not _INTEGER.fullmatch(token):
                raise MapError(f"{where}: {_show(token)} is not an integer")
            # more than 3 significant digits is out of range anyway; int() of thousands of
            # digits would hit Python's conversion limit
            value = int(token) if len(token.lstrip("+-").lstrip("0")) <= 3 else 256
            if not 0 <= value <= 255:
                raise MapError(f"{where}: {_show(token)} is out of range 0..255")
            numbers.append(value)
    if not numbers:
        raise MapError(f"{source}:{first_line}:1: empty map: no cells")
    return numbers


def _end_position(text: str, first_line: int = 1) -> tuple[int, int]:
    """Line and column just after the last number of the text (which starts on line
    ``first_line`` of the file)."""
    last = None
    for line_no, line in enumerate(text.split("\n"), start=first_line):
        for m in _TOKEN.finditer(line):
            last = line_no, m.end() + 1
    return last or (first_line, 1)


def _show(token: str) -> str:
    """A token as quoted in an error message (shortened when long)."""
    return repr(token if len(token) <= 20 else token[:20] + "…")
