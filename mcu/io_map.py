"""The decision MCU's I/O map: which MODBUS module point feeds each VM input, and which
coil each VM output drives (docs/decision.md, "Mapping").

A map file (YAML) is one mapping from VM points to module points::

    I0: 1.di0          # I0 <- module 1, discrete input 0 (FC 02)
    I1: 1.coil32       # I1 <- module 1, coil 32 (FC 01)
    A0: 2.ir0          # A0 <- module 2, input register 0 (FC 04)
    A1: 2.hr3          # A1 <- module 2, holding register 3 (FC 03)
    O0: 1.coil0        # O0 -> module 1, coil 0 (FC 0F)
    O1: ~              # not connected

The file replaces the default map (:func:`default_map`) as a whole: points it does not
name are not connected (an input reads 0, an output is not written). Errors are reported
all at once as ``FILE:LINE: message`` lines (:class:`MapError`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from yaml.nodes import MappingNode, ScalarNode

from core.files import MAX_YAML_BYTES, UnreadableFile, compose_yaml, read_text
from core.numbers import NumberError, Range, shown

__all__ = ["ANALOG_TABLES", "INPUT_TABLES", "OUTPUT_TABLES", "IoMap", "MapError", "Point",
           "default_map", "load_map", "parse_map"]

INPUT_TABLES = ("di", "coil")
"""Tables a digital input I0-I15 may read: discrete inputs (FC 02), coils (FC 01)."""
ANALOG_TABLES = ("ir", "hr")
"""Tables an analog input A0-A7 may read: input registers (FC 04), holding (FC 03)."""
OUTPUT_TABLES = ("coil",)
"""Tables an output O0-O15 may write: coils (FC 0F)."""

_POINT = re.compile(r"([IAO])([0-9]{1,5})")  # more digits: no point of the VM's
_REF = re.compile(r"([0-9]+)\.([a-z]+)([0-9]+)")
_KINDS = {"I": (16, INPUT_TABLES), "A": (8, ANALOG_TABLES), "O": (16, OUTPUT_TABLES)}
MODULE = Range(1, 247, integer=True)  # MODBUS server ids (core.numbers)
ADDRESS = Range(0, 65535, integer=True)


@dataclass(frozen=True, slots=True, order=True)
class Point:
    """A module point: server id, table (``di``, ``coil``, ``ir``, ``hr``), address."""

    module: int
    table: str
    address: int

    def __str__(self) -> str:
        return f"{self.module}.{self.table}{self.address}"


@dataclass(frozen=True)
class IoMap:
    """VM point number → module point, for the digital inputs, analog inputs, outputs."""

    inputs: dict[int, Point]
    analog: dict[int, Point]
    outputs: dict[int, Point]

    def read_points(self) -> list[Point]:
        """Every module point read, sorted (by module, table, address)."""
        return sorted(set(self.inputs.values()) | set(self.analog.values()))

    def modules(self) -> list[int]:
        """Server ids the map uses, sorted."""
        points = [*self.inputs.values(), *self.analog.values(), *self.outputs.values()]
        return sorted({p.module for p in points})


def default_map() -> IoMap:
    """I0-I15 = id 1 DI 0-15, A0-A7 = id 2 IR 0-7, O0-O15 = id 1 coils 0-15."""
    return IoMap({n: Point(1, "di", n) for n in range(16)},
                 {n: Point(2, "ir", n) for n in range(8)},
                 {n: Point(1, "coil", n) for n in range(16)})


class MapError(ValueError):
    """A bad map file; ``messages`` are the ``FILE:LINE: message`` lines."""

    def __init__(self, messages: list[str]) -> None:
        super().__init__("\n".join(messages))
        self.messages = messages


def _point(text: str, kind: str, errors: list[str], where: str) -> Point | None:
    m = _REF.fullmatch(text)
    if m is None:
        errors.append(f"{where}: expected a module point like 1.di0, got {shown(text)}")
        return None
    table, tables = m.group(2), _KINDS[kind][1]
    module = _number(m.group(1), MODULE, "module id", errors, where)
    if table not in tables:
        errors.append(f"{where}: table {table!r} cannot feed a {kind} point "
                      f"(expected one of: {', '.join(tables)})")
    address = _number(m.group(3), ADDRESS, "address", errors, where)
    if module is None or address is None or table not in tables:
        return None
    return Point(module, table, address)


def _number(digits: str, rule: Range, what: str, errors: list[str], where: str) -> int | None:
    """The number ``digits`` writes if ``rule`` takes it; else None, with the error."""
    try:
        return int(rule.parse(digits))
    except NumberError:
        cut = digits if len(digits) <= 12 else digits[:9] + "..."
        errors.append(f"{where}: {what} {cut.lstrip('0') or '0'} out of range "
                      f"{rule.describe()}")
        return None


def parse_map(text: str, source: str = "<map>") -> IoMap:
    """The map described by ``text``; :class:`MapError` with every problem found."""
    root, problems = compose_yaml(text, source)  # the bench's one YAML loader and limits
    if problems:
        raise MapError([f"{p.source}:{p.line}: {p.message}" for p in problems])
    if root is None:
        message = "expected a mapping of points (I0: 1.di0 ...), got an empty file"
        raise MapError([f"{source}:1: {message}"])
    if not isinstance(root, MappingNode):
        line = root.start_mark.line + 1
        raise MapError([f"{source}:{line}: expected a mapping of points (I0: 1.di0 ...)"])
    errors: list[str] = []
    tables: dict[str, dict[int, Point]] = {"I": {}, "A": {}, "O": {}}
    seen: set[str] = set()
    driven: dict[Point, str] = {}
    for key, value in root.value:
        where = f"{source}:{key.start_mark.line + 1}"
        name = key.value if isinstance(key, ScalarNode) else None
        m = _POINT.fullmatch(name) if isinstance(name, str) else None
        if m is None or int(m.group(2)) >= _KINDS[m.group(1)][0]:
            errors.append(f"{where}: unknown point {shown(name)} (expected I0-I15, A0-A7 or "
                          "O0-O15)")
            continue
        kind, number = m.group(1), int(m.group(2))
        name = f"{kind}{number}"
        if name in seen:
            errors.append(f"{where}: {name} mapped twice")
            continue
        seen.add(name)
        where = f"{source}:{value.start_mark.line + 1}"
        if not isinstance(value, ScalarNode):
            errors.append(f"{where}: {name}: expected a module point like 1.di0")
            continue
        if value.tag == "tag:yaml.org,2002:null" or value.value in ("", "~", "null"):
            continue
        point = _point(str(value.value), kind, errors, f"{where}: {name}")
        if point is None:
            continue
        if kind == "O":
            if point in driven:
                errors.append(f"{where}: {name}: coil {point} is already driven by "
                              f"{driven[point]}")
                continue
            driven[point] = name
        tables[kind][number] = point
    if errors:
        raise MapError(errors)
    return IoMap(tables["I"], tables["A"], tables["O"])


def load_map(path: str | None) -> IoMap:
    """The map in the file at ``path``, or :func:`default_map` for ``None``."""
    if path is None:
        return default_map()
    try:
        text = read_text(path, MAX_YAML_BYTES)
    except UnreadableFile as e:
        raise MapError([f"{path}:{e.line or 1}: cannot read the map: {e.message}"]) from None
    return parse_map(text, path)
