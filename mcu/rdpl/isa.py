"""RDPL binary format: the one definition shared by the compiler and the virtual machine.

A program is the image the decision MCU keeps in its 4 KB EEPROM (thesis L5134-5158) and
its decoder (Annex A2, L6750-8440) walks with ``fetch()`` / ``next()``.  The image is
**headerless**, exactly as the thesis decoder expects: offset 0 holds the first opcode,
because ``next()`` sets ``xprg = 0`` after the end-of-cycle opcode.  The mandatory
read-inputs opcode at offset 0 doubles as the format check; a header would shift every
address of the thesis layout.  The layout::

    offset 0      0x00               read inputs (Fig 4.2: every cycle starts here)
    offset 1..    function, function, ...   (one of the opcodes below each)
    last byte     0x0F               write outputs, back to offset 0

Opcodes, lengths and operand order follow ``next()`` (L7323-7470) and ``getop*()``
(L7480-7725).  ``R`` is one byte holding an index into the resource table
:data:`RESOURCES` (the decoder's ``rt[]``), ``#`` an immediate byte, ``##`` a 16-bit
immediate, little-endian (low byte first), two's complement::

    op  mnemonic len  bytes after the opcode         decoder
    00  (read)    1   -                              read_analog_input(); read_di()
    04  AND       6   R:DEST R:OP1 R:OP2 R:OP3 R:OP4 getopl
    05  NAND      6   R:DEST R:OP1 R:OP2 R:OP3 R:OP4 getopl
    06  OR        6   R:DEST R:OP1 R:OP2 R:OP3 R:OP4 getopl
    07  NOR       6   R:DEST R:OP1 R:OP2 R:OP3 R:OP4 getopl
    08  XOR       6   R:DEST R:OP1 R:OP2 R:OP3 R:OP4 getopl
    09  FF        5   R:DEST R:SET R:RESET #:PRIORITY getopf
    0A  TIMER     6   #:TMR #:TYPE R:INPUT #:EDGE #:K getopt
    0B  COUNTER   5   R:DEST R:DIR R:CLOCK #:EDGE      getopc
    0C  DCOMP     5   R:DEST R:OP1 R:OP2 #:MASK        getopd
    0D  ACOMP     4   R:DEST R:OP1 R:OP2               getopa
    0E  MOVE      9   R:TRIGGER ##:X ##:Y ##:HEADING #:EDGE   getopm (not printed)
    0F  (end)     1   -                              write_do(); xprg = 0
    10  STC       5   R:DEST R:SRC R:COND #:EDGE       getops
    11  STIC      5   R:DEST #:K R:COND #:EDGE         getopsi
    12  OPER      6   R:DESTH R:DESTL R:OP1 R:OP2 R:SELOP getopar1
    13  MUL       5   R:DESTH R:DESTL R:OP1 R:OP2      getopar2
    16  EVENT     4   #:CODE R:INPUT #:EDGE            getope

Points where this format departs from, or completes, the printed decoder:

* MOVE: ``next()`` jumps back to 0 after opcode 0x0E and ``getopm()`` is not printed; the
  length here (9) comes from the operands of section 4.2.3.2, ``MOVE TRIGGER, GOAL_X,
  GOAL_Y, GOAL_HEADING, EDGE``, with the coordinates (mm, mm, degrees) as 16-bit
  immediates.
* STC: ``getops()`` reads EDGE at ``xprg+5`` although the instruction is 5 bytes long
  (that byte is the next opcode); EDGE is the byte at offset 4, like STIC's.
* Opcodes 0x01-0x03 (1-byte no-ops in ``next()``), 0x14, 0x15 and everything above 0x16
  are not part of the format; 0x00 is allowed only at offset 0 and 0x0F only as the last
  byte (the compiler never emits anything else, and bytes after 0x0F are unreachable).
* Immediates are range-checked even where the decoder masks them (``& 0x1f``, ``& 0x03``):
  a byte the mask would silently change is an error.
"""

from __future__ import annotations

import enum
from collections.abc import Sequence
from dataclasses import dataclass

EEPROM_SIZE = 4096
"""Bytes of EEPROM holding the program on the decision MCU (thesis L5136-5138)."""

OP_READ_INPUTS = 0x00
"""1 byte, offset 0: refresh I0-I15 / NI0-NI15 / A0-A7 (decoder case 0x00, Fig 4.2)."""

OP_END = 0x0F
"""1 byte, last: write O0-O15 to the outputs, go back to offset 0 (decoder case 0x0f)."""


class Kind(enum.Enum):
    """Kinds of resources (table 4.1, 4.2) and of operand slots (table 4.6).

    Resource kinds: ``BOOL`` history byte (Fig 4.3), ``BYTE`` 8-bit integer (M0-M7,
    STATUS), ``ANALOG`` analog input 0-255 (read only), ``GENERAL`` Y0-Y95 (boolean or
    integer, table 4.2).  Resource slots: ``BOOL`` takes BOOL or GENERAL, ``BYTE`` takes
    BYTE, ANALOG or GENERAL, ``ANY`` any resource.  Immediate slots: ``IMM8``, ``IMM16``,
    ``TIMER`` (timer number 0-31), ``EDGE`` (0-3), ``MODE`` (timer TYPE, MONO/OSC),
    ``PRIORITY`` (FF, 0/1), ``EVENT`` (event code 0-15).
    """

    BOOL = "bool"
    BYTE = "byte"
    ANALOG = "analog"
    GENERAL = "general"
    ANY = "any"
    IMM8 = "imm8"
    IMM16 = "imm16"
    TIMER = "timer"
    EDGE = "edge"
    MODE = "mode"
    PRIORITY = "priority"
    EVENT = "event"

    @property
    def is_resource(self) -> bool:
        """True for a slot holding a resource index (``rt[prgbuf[..]]`` in the decoder)."""
        return self in _RESOURCE_SLOTS

    def accepts(self, resource_kind: Kind) -> bool:
        """True if a resource of ``resource_kind`` may fill a slot of this kind."""
        return resource_kind in _ACCEPTS.get(self, ())


_RESOURCE_SLOTS = frozenset({Kind.BOOL, Kind.BYTE, Kind.ANY})
_ACCEPTS: dict[Kind, frozenset[Kind]] = {
    Kind.BOOL: frozenset({Kind.BOOL, Kind.GENERAL}),
    Kind.BYTE: frozenset({Kind.BYTE, Kind.ANALOG, Kind.GENERAL}),
    Kind.ANY: frozenset({Kind.BOOL, Kind.BYTE, Kind.ANALOG, Kind.GENERAL}),
}


@dataclass(frozen=True, slots=True)
class Resource:
    """One entry of the resource table ``rt[]``: ``index`` is the operand byte."""

    name: str
    index: int
    kind: Kind
    writable: bool


def _build_resources() -> tuple[Resource, ...]:
    """The index table (the thesis names ``offset_QRUN``/``offset_YTMR0``/``offset_STATUS``/
    ``offset_S0`` but prints no values); groups are contiguous because the decoder
    addresses ``offset_YTMR0 + n`` and ``offset_S0 + i`` (L8390, L8426)."""
    groups: list[tuple[str, int, Kind, bool]] = [
        ("I", 16, Kind.BOOL, False),        # 0x00-0x0F inputs, refreshed by opcode 0x00
        ("NI", 16, Kind.BOOL, False),       # 0x10-0x1F their complements
        ("O", 16, Kind.BOOL, True),         # 0x20-0x2F outputs
        ("A", 8, Kind.ANALOG, False),       # 0x30-0x37 analog inputs
        ("M", 8, Kind.BYTE, True),          # 0x38-0x3F integer memory
        ("Y", 96, Kind.GENERAL, True),      # 0x40-0x9F boolean or integer memory
        ("YTMR", 32, Kind.BOOL, False),     # 0xA0-0xBF timer outputs, written by TIMER
        ("STATUS", 1, Kind.BYTE, True),     # 0xC0
        ("S", 16, Kind.BOOL, False),        # 0xC1-0xD0 one-hot decode of STATUS & 0x0F
        ("0L", 1, Kind.BOOL, False),        # 0xD1 logic zero
        ("1L", 1, Kind.BOOL, False),        # 0xD2 logic one
        ("QRUN", 1, Kind.BOOL, False),      # 0xD3 run flag: the decoder runs while != 0
    ]
    table: list[Resource] = []
    for prefix, count, kind, writable in groups:
        for n in range(count):
            name = prefix if count == 1 else f"{prefix}{n}"
            table.append(Resource(name, len(table), kind, writable))
    return tuple(table)


RESOURCES: tuple[Resource, ...] = _build_resources()
RESOURCE_BY_NAME: dict[str, Resource] = {r.name: r for r in RESOURCES}
RESOURCE_BY_INDEX: dict[int, Resource] = {r.index: r for r in RESOURCES}

CONSTANTS: dict[str, int] = {
    "RISE": 1, "FALL": 2,     # table 4.2: edges of a history byte (value & 3)
    "LOW": 0, "HIGH": 3,      # levels 00 / 11 (table 4.5 EDGE 0 and 3)
    "UP": 1, "DOWN": 0,       # table 4.2: COUNTER direction
    "MONO": 0, "OSC": 1,      # TIMER TYPE (section "Funcţia TIMER")
    "ADD": 0, "SUB": 1,       # OPER SELOP (foper(): bit 0 clear adds, set subtracts)
}
"""Predefined constants (table 4.2 plus LOW/HIGH/ADD/SUB)."""


@dataclass(frozen=True, slots=True)
class OperandSpec:
    """One operand slot: ``size`` bytes (2 for IMM16), accepted ``low..high`` for
    immediates, ``writes`` for a destination (must be a writable resource)."""

    role: str
    kind: Kind
    size: int
    low: int = 0
    high: int = 255
    writes: bool = False


@dataclass(frozen=True, slots=True)
class InstructionSpec:
    """One function of table 4.6 (or a pseudo-instruction 0x00 / 0x0F)."""

    mnemonic: str
    opcode: int
    operands: tuple[OperandSpec, ...]

    @property
    def length(self) -> int:
        """Bytes of the instruction, opcode included."""
        return 1 + sum(op.size for op in self.operands)


def _res(role: str, kind: Kind, writes: bool = False) -> OperandSpec:
    return OperandSpec(role, kind, 1, writes=writes)


def _imm(role: str, kind: Kind, low: int, high: int) -> OperandSpec:
    return OperandSpec(role, kind, 2 if kind is Kind.IMM16 else 1, low, high)


def _logic(mnemonic: str, opcode: int) -> InstructionSpec:
    ops = (_res("DEST", Kind.BOOL, writes=True),
           *(_res(f"OP{n}", Kind.BOOL) for n in range(1, 5)))
    return InstructionSpec(mnemonic, opcode, ops)


_EDGE = _imm("EDGE", Kind.EDGE, 0, 3)
_INT16 = (-32768, 32767)

_FUNCTIONS: tuple[InstructionSpec, ...] = (
    _logic("AND", 0x04), _logic("NAND", 0x05), _logic("OR", 0x06),
    _logic("NOR", 0x07), _logic("XOR", 0x08),
    InstructionSpec("FF", 0x09, (_res("DEST", Kind.ANY, writes=True), _res("SET", Kind.ANY),
                                 _res("RESET", Kind.ANY), _imm("PRIORITY", Kind.PRIORITY, 0, 1))),
    InstructionSpec("TIMER", 0x0A, (_imm("TMR", Kind.TIMER, 0, 31), _imm("TYPE", Kind.MODE, 0, 1),
                                    _res("INPUT", Kind.BOOL), _EDGE, _imm("K", Kind.IMM8, 1, 255))),
    InstructionSpec("COUNTER", 0x0B, (_res("DEST", Kind.BYTE, writes=True), _res("DIR", Kind.BOOL),
                                      _res("CLOCK", Kind.BOOL), _imm("EDGE", Kind.EDGE, 1, 2))),
    InstructionSpec("DCOMP", 0x0C, (_res("DEST", Kind.BOOL, writes=True), _res("OP1", Kind.BYTE),
                                    _res("OP2", Kind.BYTE), _imm("MASK", Kind.IMM8, 0, 255))),
    InstructionSpec("ACOMP", 0x0D, (_res("DEST", Kind.BOOL, writes=True), _res("OP1", Kind.BYTE),
                                    _res("OP2", Kind.BYTE))),
    InstructionSpec("MOVE", 0x0E, (_res("TRIGGER", Kind.ANY), _imm("X", Kind.IMM16, *_INT16),
                                   _imm("Y", Kind.IMM16, *_INT16),
                                   _imm("HEADING", Kind.IMM16, -360, 360), _EDGE)),
    InstructionSpec("STC", 0x10, (_res("DEST", Kind.ANY, writes=True), _res("SRC", Kind.ANY),
                                  _res("COND", Kind.BOOL), _EDGE)),
    InstructionSpec("STIC", 0x11, (_res("DEST", Kind.ANY, writes=True),
                                   _imm("K", Kind.IMM8, 0, 255), _res("COND", Kind.BOOL), _EDGE)),
    InstructionSpec("OPER", 0x12, (_res("DESTH", Kind.BYTE, writes=True),
                                   _res("DESTL", Kind.BYTE, writes=True),
                                   _res("OP1", Kind.BYTE), _res("OP2", Kind.BYTE),
                                   _res("SELOP", Kind.BOOL))),
    InstructionSpec("MUL", 0x13, (_res("DESTH", Kind.BYTE, writes=True),
                                  _res("DESTL", Kind.BYTE, writes=True),
                                  _res("OP1", Kind.BYTE), _res("OP2", Kind.BYTE))),
    InstructionSpec("EVENT", 0x16, (_imm("CODE", Kind.EVENT, 0, 15), _res("INPUT", Kind.BOOL),
                                    _EDGE)),
)

READ_INPUTS = InstructionSpec("READ", OP_READ_INPUTS, ())
"""Pseudo-instruction at offset 0; not written in source, the compiler adds it."""
END = InstructionSpec("EOC", OP_END, ())
"""Pseudo-instruction ending the image; not written in source, the compiler adds it."""

INSTRUCTIONS: dict[str, InstructionSpec] = {s.mnemonic: s for s in _FUNCTIONS}
BY_OPCODE: dict[int, InstructionSpec] = {s.opcode: s for s in (READ_INPUTS, END, *_FUNCTIONS)}

# TIMER with TYPE=OSC and EDGE 1 or 2 is "combinaţie invalidă" (table 4.5).
_OSC_EDGES = frozenset({0, 3})


@dataclass(frozen=True, slots=True)
class Decoded:
    """One instruction of a program: resource indices or immediate values, in slot order."""

    offset: int
    spec: InstructionSpec
    operands: tuple[int, ...]


class ProgramError(ValueError):
    """A byte image that is not a valid RDPL program; ``offset`` is the offending byte."""

    def __init__(self, offset: int, reason: str) -> None:
        super().__init__(offset, reason)
        self.offset = offset
        self.reason = reason

    def __str__(self) -> str:
        return f"offset {self.offset:#05x}: {self.reason}"


def check_operand(spec: InstructionSpec, slot: OperandSpec, value: int) -> str | None:
    """Why ``value`` cannot fill ``slot`` of ``spec`` (None if it can)."""
    where = f"{spec.mnemonic} {slot.role}"
    if not slot.kind.is_resource:
        if not slot.low <= value <= slot.high:
            return f"{where}: {value} is out of range {slot.low}..{slot.high}"
        return None
    resource = RESOURCE_BY_INDEX.get(value)
    if resource is None:
        return f"{where}: {value:#04x} is not a resource index"
    if not slot.kind.accepts(resource.kind):
        return f"{where}: {resource.name} is {resource.kind.value}, expected {slot.kind.value}"
    if slot.writes and not resource.writable:
        return f"{where}: {resource.name} is read-only"
    return None


def check_instruction(spec: InstructionSpec, operands: Sequence[int]) -> tuple[int, str] | None:
    """First problem with a whole operand list as ``(slot number, reason)``, or None."""
    for n, (slot, value) in enumerate(zip(spec.operands, operands, strict=True)):
        reason = check_operand(spec, slot, value)
        if reason is not None:
            return n, reason
    if spec.opcode == INSTRUCTIONS["TIMER"].opcode and operands[1] == CONSTANTS["OSC"] \
            and operands[3] not in _OSC_EDGES:
        return 3, f"TIMER EDGE: {operands[3]} is invalid with TYPE=OSC (table 4.5: 0 or 3)"
    return None


def encode_instruction(spec: InstructionSpec, operands: Sequence[int]) -> bytes:
    """Bytes of one instruction; ValueError if the operands do not fit the slots."""
    if len(operands) != len(spec.operands):
        raise ValueError(f"{spec.mnemonic} takes {len(spec.operands)} operands, "
                         f"got {len(operands)}")
    problem = check_instruction(spec, operands)
    if problem is not None:
        raise ValueError(problem[1])
    out = bytearray([spec.opcode])
    for slot, value in zip(spec.operands, operands, strict=True):
        out += (value & 0xFFFF).to_bytes(2, "little") if slot.size == 2 else bytes([value])
    return bytes(out)


def _read_operands(spec: InstructionSpec, data: bytes, offset: int) -> tuple[tuple[int, ...],
                                                                            list[int]]:
    """Operand values of the instruction at ``offset`` and the offset of each slot."""
    values: list[int] = []
    where: list[int] = []
    at = offset + 1
    for slot in spec.operands:
        if slot.size == 2:
            values.append(int.from_bytes(data[at:at + 2], "little", signed=True))
        else:
            values.append(data[at])
        where.append(at)
        at += slot.size
    return tuple(values), where


def _decode_one(data: bytes, offset: int) -> Decoded:
    """Decode and validate the instruction at ``offset`` (not 0x00 / 0x0F)."""
    opcode = data[offset]
    spec = BY_OPCODE.get(opcode)
    if spec is None:
        raise ProgramError(offset, f"unknown opcode {opcode:#04x}")
    if opcode == OP_READ_INPUTS:
        raise ProgramError(offset, "read-inputs opcode 0x00 is only allowed at offset 0")
    left = len(data) - offset
    if left < spec.length:
        raise ProgramError(offset, f"{spec.mnemonic} needs {spec.length} bytes, "
                                   f"only {left} left")
    operands, where = _read_operands(spec, data, offset)
    problem = check_instruction(spec, operands)
    if problem is not None:
        raise ProgramError(where[problem[0]], problem[1])
    return Decoded(offset, spec, operands)


def decode_program(data: bytes) -> tuple[Decoded, ...]:
    """Decode a whole image, READ at offset 0 through EOC as the last byte, validating
    every byte; raises :class:`ProgramError` (and nothing else) for any input."""
    data = bytes(data)
    if len(data) > EEPROM_SIZE:
        raise ProgramError(EEPROM_SIZE, f"program is {len(data)} bytes, larger than the "
                                        f"{EEPROM_SIZE}-byte EEPROM")
    if not data:
        raise ProgramError(0, "empty program")
    if data[0] != OP_READ_INPUTS:
        raise ProgramError(0, f"program must start with the read-inputs opcode 0x00, "
                              f"found {data[0]:#04x}")
    out = [Decoded(0, READ_INPUTS, ())]
    offset = 1
    while offset < len(data):
        if data[offset] == OP_END:
            if offset != len(data) - 1:
                extra = len(data) - offset - 1
                raise ProgramError(offset + 1, f"{extra} byte{'s' if extra > 1 else ''} after "
                                               f"the end-of-cycle opcode 0x0f")
            out.append(Decoded(offset, END, ()))
            return tuple(out)
        decoded = _decode_one(data, offset)
        out.append(decoded)
        offset += decoded.spec.length
    raise ProgramError(len(data), "missing end-of-cycle opcode 0x0f")
