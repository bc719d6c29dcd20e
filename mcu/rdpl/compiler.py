"""RDPL compiler and disassembler, after the thesis's XPLC (Annex A1, L5659-6750).

``rdplc prog.src`` writes ``prog.lst`` (address, code bytes, source line and error of every
line, then ``Lines compiled: N. Total errors E``) and, only when E = 0, ``prog.bin`` (a stale
``prog.bin`` is deleted, as XPLC's ``DEL`` does).  Errors also go to stderr as
``prog.src:LINE:COL: error: message``; the exit status is 1 when there are errors.
``rdplc --disasm prog.bin`` prints a binary back in source syntax.

A source is UTF-8 text (ASCII is the language's; other characters may stand in comments and
quotes), read by :func:`read_source` here and by the decision MCU alike; a file that is not
is one error at its first bad byte, and is not compiled. Both outputs are written whole or
not at all (a temporary file renamed over the old one).

Source syntax (chapter 4, L2020-2040, L6295-6315)::

    [label]  MNEMONIC  operand, operand, ...   ; comment
    NAME     EQU       value                   ; comment

Everything outside quotes is upper-cased.  A token in column 1 is a label unless it is a
mnemonic; labels only name a line (RDPL has no jumps).  An operand is a resource name
(table 4.1/4.2), a number (decimal, ``$hex``, ``%binary``, ``'c'`` / ``"c"``, optional
leading ``-``), a predefined constant (:data:`~mcu.rdpl.isa.CONSTANTS`) or an EQU symbol.
An EQU value is one such term, so a symbol names either a number or a resource; it may use
only symbols defined on earlier lines, while operands may use symbols defined anywhere
(two passes).  One error is reported per line, as XPLC does (``error_code`` per line).
The compiler puts the read-inputs opcode 0x00 first and the end-of-cycle opcode 0x0F last
(:mod:`mcu.rdpl.isa`); neither is written in the source.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from core.files import UnreadableFile, read_bytes, read_text, shipped_path, write_atomic
from core.numbers import MAX_DIGITS
from core.version import add_version
from mcu.rdpl import isa
from mcu.rdpl.isa import (CONSTANTS, EEPROM_SIZE, INSTRUCTIONS, OP_END, OP_READ_INPUTS,
                          RESOURCE_BY_INDEX, RESOURCE_BY_NAME, InstructionSpec, Kind,
                          OperandSpec, Resource)

_IDENT = re.compile(r"[A-Z_][A-Z0-9_]*")
_RESOURCE_LIKE = re.compile(r"(NI|YTMR|I|O|A|M|Y|S)[0-9]+|[0-9]+L")
_NUMBER_START = "0123456789$%'\"-"
_RESERVED = frozenset({*RESOURCE_BY_NAME, *CONSTANTS, *INSTRUCTIONS, "EQU"})
_BOOL_NUMBER_SLOTS = frozenset({("COUNTER", "DIR"), ("OPER", "SELOP")})
"""Slots where a number 0/1 (UP/DOWN, ADD/SUB) stands for 0L/1L: the decoder reads them
through ``rt[]`` ("TYPE nu este operand imediat", getopc L7505)."""
_EQU_RANGE = (-32768, 65535)
#: Largest source read: 25 times a source that fills the 4 KB EEPROM (about 40 KB).
MAX_SOURCE_BYTES = 1 << 20
_RESOURCE_WORDS = {Kind.BOOL: "a boolean resource", Kind.BYTE: "an integer resource",
                   Kind.ANALOG: "an analog input", Kind.GENERAL: "a general memory byte",
                   Kind.ANY: "a resource"}
_EDGE_NAMES = {0: "LOW", 1: "RISE", 2: "FALL", 3: "HIGH"}
_DISASM_NAMES = {("TIMER", "TYPE"): {0: "MONO", 1: "OSC"},
                 ("COUNTER", "DIR"): {0xD1: "DOWN", 0xD2: "UP"},
                 ("OPER", "SELOP"): {0xD1: "ADD", 0xD2: "SUB"}}


@dataclass(frozen=True, slots=True)
class Diagnostic:
    """One compile error at 1-based ``line`` and ``col``."""

    line: int
    col: int
    message: str

    def format(self, filename: str) -> str:
        """``file:line:col: error: message`` (the bench's error style)."""
        return f"{filename}:{self.line}:{self.col}: error: {self.message}"


@dataclass(frozen=True, slots=True)
class ListedLine:
    """One source line as the listing shows it."""

    number: int
    address: int
    code: bytes
    source: str
    error: Diagnostic | None


@dataclass(frozen=True, slots=True)
class Compilation:
    """Result of :func:`compile_source`: ``code`` is the whole image, empty on errors."""

    code: bytes
    lines: tuple[ListedLine, ...]
    errors: tuple[Diagnostic, ...]
    end_address: int

    @property
    def ok(self) -> bool:
        return not self.errors

    def listing(self, filename: str) -> str:
        """The ``.lst`` text (see docs/rdpl.md, "Listing")."""
        out = [f"RDPL compiler list file: {filename}", "",
               " line  addr  code                       source",
               _listed(None, 0, bytes([OP_READ_INPUTS]), "(read inputs)")]
        for line in self.lines:
            out.append(_listed(line.number, line.address, line.code, line.source))
            if line.error is not None:
                out.append(f"***** {line.error.format(filename)}")
        out.append(_listed(None, self.end_address, bytes([OP_END]), "(end of cycle)"))
        out += ["", f"Lines compiled: {len(self.lines)}. Total errors {len(self.errors)}"]
        return "\n".join(out) + "\n"


class CompileError(ValueError):
    """Raised by :func:`compile_program`; ``errors`` holds every diagnostic."""

    def __init__(self, errors: Sequence[Diagnostic], filename: str = "<source>") -> None:
        self.errors = tuple(errors)
        super().__init__("\n".join(e.format(filename) for e in self.errors))


def _listed(number: int | None, address: int, code: bytes, source: str) -> str:
    shown = "    -" if number is None else f"{number:5d}"
    return f"{shown}  {address:04X}  {code.hex(' ').upper():<27}{source}".rstrip()


class _Fault(Exception):
    """A line's error, carried from deep inside the parser to the line loop."""

    def __init__(self, col: int, message: str) -> None:
        super().__init__(message)
        self.col = col
        self.message = message


@dataclass(frozen=True, slots=True)
class _Token:
    text: str
    col: int


@dataclass(frozen=True, slots=True)
class _Symbol:
    line: int
    value: Resource | int | None   # None: a label


@dataclass(slots=True)
class _Line:
    number: int
    source: str
    label: _Token | None = None
    mnemonic: _Token | None = None
    operands: list[_Token] = field(default_factory=list)
    equ: _Token | None = None      # the value token of an EQU line
    end_col: int = 1
    spec: InstructionSpec | None = None
    address: int = 0
    code: bytes = b""
    error: Diagnostic | None = None

    def fail(self, col: int, message: str) -> None:
        if self.error is None:
            self.error = Diagnostic(self.number, col, message)


# ---- pass 0: one line into fields -------------------------------------------------------

def _code_part(text: str) -> str:
    """The line without its comment, upper-cased outside quotes (readline, L6295)."""
    out: list[str] = []
    quote, quote_col = "", 0
    for i, ch in enumerate(text):
        if quote:
            out.append(ch)
            quote = "" if ch == quote else quote
        elif ch == ";":
            break
        else:
            if ch in "'\"":
                quote, quote_col = ch, i + 1
            out.append(ch.upper())
    if quote:
        raise _Fault(quote_col, "unterminated quote")
    return "".join(out).rstrip()


def _word(code: str, pos: int) -> tuple[_Token | None, int]:
    """The next whitespace-delimited word at or after ``pos``."""
    while pos < len(code) and code[pos].isspace():
        pos += 1
    if pos >= len(code):
        return None, pos
    end = pos
    while end < len(code) and not code[end].isspace():
        end += 1
    return _Token(code[pos:end], pos + 1), end


def _operands(code: str, start: int) -> list[_Token]:
    """Comma-separated operands (commas inside quotes do not count)."""
    if not code[start:].strip():
        return []
    spans: list[tuple[int, int]] = []
    quote, begin = "", start
    for i in range(start, len(code)):
        ch = code[i]
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "'\"":
            quote = ch
        elif ch == ",":
            spans.append((begin, i))
            begin = i + 1
    spans.append((begin, len(code)))
    return [_operand_token(code, b, e) for b, e in spans]


def _operand_token(code: str, begin: int, end: int) -> _Token:
    raw = code[begin:end]
    text = raw.strip()
    if not text:
        return _Token("", end + 1)
    col = begin + len(raw) - len(raw.lstrip()) + 1
    if text[0] not in "'\"":
        gap = re.search(r"\s+(\S)", text)
        if gap:
            raise _Fault(col + gap.start(1), f"expected ',' before '{text[gap.start(1):]}'")
    return _Token(text, col)


def _split(number: int, source: str) -> _Line:
    """Fields of one line: label, mnemonic and operands, or an EQU (breakline, L5838)."""
    line = _Line(number, source)
    code = _code_part(source)
    line.end_col = len(code) + 1
    first, pos = _word(code, 0)
    if first is None:
        return line
    second, after = _word(code, pos)
    if second is not None and second.text == "EQU":
        line.label = first
        value, _ = _word(code, after)
        if value is None:
            raise _Fault(line.end_col, "EQU needs a value")
        line.equ = _Token(code[value.col - 1:], value.col)   # the rest: "' '" is one value
        extra = re.search(r"\s+(\S)", line.equ.text)
        if extra and line.equ.text[0] not in "'\"":
            raise _Fault(value.col + extra.start(1), "EQU takes one value")
        return line
    if first.text == "EQU":
        raise _Fault(first.col, "EQU needs a name before it")
    if first.col == 1 and first.text not in INSTRUCTIONS:
        line.label, line.mnemonic = first, second
        start = after
    else:
        line.mnemonic = first
        start = pos
    if line.mnemonic is not None:
        line.operands = _operands(code, start)
    return line


# ---- terms: numbers, resources, symbols -------------------------------------------------

def _number(tok: _Token) -> int:
    """Value of a numeric constant; bad constant otherwise (gethex1/getbin1/getasc1...)."""
    text, sign = tok.text, 1
    if text.startswith("-"):
        text, sign = text[1:], -1
    patterns = ((r"[0-9]+", 10, 0), (r"\$[0-9A-F]+", 16, 1), (r"%[01]+", 2, 1))
    for pattern, base, skip in patterns:
        if re.fullmatch(pattern, text):
            if len(text) > MAX_DIGITS:  # no slot takes it; Python would refuse to convert it
                raise _Fault(tok.col, f"bad constant '{text[:20]}...': more than "
                                      f"{MAX_DIGITS} digits")
            return sign * int(text[skip:], base)
    if len(text) == 3 and text[0] in "'\"" and text[2] == text[0]:
        return sign * ord(text[1])
    raise _Fault(tok.col, f"bad constant '{tok.text}'")


def _term(tok: _Token, symbols: dict[str, _Symbol]) -> Resource | int | None:
    """A resource, a number, or None for a label; _Fault for anything else."""
    text = tok.text
    if text in RESOURCE_BY_NAME:
        return RESOURCE_BY_NAME[text]
    if text in CONSTANTS:
        return CONSTANTS[text]
    if text in symbols:
        return symbols[text].value
    if _RESOURCE_LIKE.fullmatch(text):
        raise _Fault(tok.col, f"unknown resource '{text}'")
    if text[0] in _NUMBER_START:
        return _number(tok)
    if _IDENT.fullmatch(text):
        raise _Fault(tok.col, f"undefined symbol '{text}'")
    raise _Fault(tok.col, f"bad operand '{text}'")


# ---- pass 1: symbols and addresses ------------------------------------------------------

def _define(line: _Line, symbols: dict[str, _Symbol]) -> None:
    """Enter a label or EQU name into the symbol table (store_label / handle_equ)."""
    assert line.label is not None
    name = line.label
    if not _IDENT.fullmatch(name.text):
        raise _Fault(name.col, f"bad symbol name '{name.text}'")
    if name.text in _RESERVED or _RESOURCE_LIKE.fullmatch(name.text):
        raise _Fault(name.col, f"'{name.text}' is a reserved name")
    if name.text in symbols:
        first = symbols[name.text].line
        raise _Fault(name.col, f"duplicate symbol '{name.text}' (first defined at line {first})")
    value = None
    if line.equ is not None:
        value = _term(line.equ, symbols)
        low, high = _EQU_RANGE
        if isinstance(value, int) and not low <= value <= high:
            raise _Fault(line.equ.col, f"EQU value {value} is out of range {low}..{high}")
    symbols[name.text] = _Symbol(line.number, value)


def _pass1(line: _Line, symbols: dict[str, _Symbol], address: int) -> int:
    """Define symbols, find the mnemonic, place the line; returns the next address."""
    line.address = address
    if line.label is not None:
        _define(line, symbols)
    if line.mnemonic is None:
        return address
    spec = INSTRUCTIONS.get(line.mnemonic.text)
    if spec is None:
        raise _Fault(line.mnemonic.col, f"unknown mnemonic '{line.mnemonic.text}'")
    line.spec = spec
    return address + spec.length


# ---- pass 2: operands into bytes --------------------------------------------------------

def _resource_slot(spec: InstructionSpec, slot: OperandSpec, tok: _Token,
                   value: Resource | int) -> int:
    where, expected = f"{spec.mnemonic} {slot.role}", _RESOURCE_WORDS[slot.kind]
    if isinstance(value, int):
        if (spec.mnemonic, slot.role) in _BOOL_NUMBER_SLOTS and value in (0, 1):
            return RESOURCE_BY_NAME[f"{value}L"].index
        raise _Fault(tok.col, f"{where}: expected {expected}, got the number {value}")
    if not slot.kind.accepts(value.kind):
        raise _Fault(tok.col, f"{where}: {value.name} is {_RESOURCE_WORDS[value.kind]}, "
                              f"expected {expected}")
    if slot.writes and not value.writable:
        raise _Fault(tok.col, f"{where}: {value.name} is read-only")
    return value.index


def _immediate_slot(spec: InstructionSpec, slot: OperandSpec, tok: _Token,
                    value: Resource | int) -> int:
    where = f"{spec.mnemonic} {slot.role}"
    if isinstance(value, Resource):
        raise _Fault(tok.col, f"{where}: expected an immediate value, got resource {value.name}")
    if not slot.low <= value <= slot.high:
        raise _Fault(tok.col, f"{where}: {value} is out of range {slot.low}..{slot.high}")
    return value


def _slot_value(spec: InstructionSpec, slot: OperandSpec, tok: _Token,
                symbols: dict[str, _Symbol]) -> int:
    if not tok.text:
        raise _Fault(tok.col, f"{spec.mnemonic}: missing operand {slot.role}")
    value = _term(tok, symbols)
    if value is None:
        raise _Fault(tok.col, f"'{tok.text}' is a label, not a value")
    if slot.kind.is_resource:
        return _resource_slot(spec, slot, tok, value)
    return _immediate_slot(spec, slot, tok, value)


def _pass2(line: _Line, symbols: dict[str, _Symbol]) -> None:
    spec = line.spec
    assert spec is not None and line.mnemonic is not None
    want, got = len(spec.operands), len(line.operands)
    if got > want:
        raise _Fault(line.operands[want].col,
                     f"{spec.mnemonic}: too many operands (expected {want}, got {got})")
    values = [_slot_value(spec, slot, tok, symbols)
              for slot, tok in zip(spec.operands, line.operands, strict=False)]
    if got < want:
        raise _Fault(line.end_col, f"{spec.mnemonic}: missing operand {spec.operands[got].role}")
    problem = isa.check_instruction(spec, values)
    if problem is not None:
        raise _Fault(line.operands[problem[0]].col, problem[1])
    line.code = isa.encode_instruction(spec, values)


# ---- driver -----------------------------------------------------------------------------

def _parse_all(text: str) -> list[_Line]:
    lines: list[_Line] = []
    for number, source in enumerate(text.splitlines(), start=1):
        try:
            lines.append(_split(number, source))
        except _Fault as fault:
            bad = _Line(number, source)
            bad.fail(fault.col, fault.message)
            lines.append(bad)
    return lines


def _place(lines: list[_Line], symbols: dict[str, _Symbol]) -> int:
    """Pass 1 over every line; flags the first line that overflows the EEPROM."""
    address, overflowed = 1, False
    for line in lines:
        if line.error is not None:
            line.address = address
            continue
        try:
            address = _pass1(line, symbols, address)
        except _Fault as fault:
            line.fail(fault.col, fault.message)
        if address + 1 > EEPROM_SIZE and not overflowed and line.mnemonic is not None:
            overflowed = True
            line.fail(line.mnemonic.col, f"program too large: {address + 1} bytes at this "
                                         f"line, the EEPROM holds {EEPROM_SIZE}")
    return address


def compile_source(text: str) -> Compilation:
    """Compile RDPL source text; never raises for bad source (errors are in the result)."""
    lines = _parse_all(text)
    symbols: dict[str, _Symbol] = {}
    end = _place(lines, symbols)
    for line in lines:
        if line.error is None and line.spec is not None:
            try:
                _pass2(line, symbols)
            except _Fault as fault:
                line.fail(fault.col, fault.message)
    errors = tuple(line.error for line in lines if line.error is not None)
    listed = tuple(ListedLine(ln.number, ln.address, ln.code, ln.source, ln.error)
                   for ln in lines)
    code = b"" if errors else bytes([OP_READ_INPUTS]) + b"".join(ln.code for ln in lines) \
        + bytes([OP_END])
    return Compilation(code, listed, errors, end)


def compile_program(text: str, filename: str = "<source>") -> bytes:
    """The binary image of ``text``; :class:`CompileError` if it has errors."""
    result = compile_source(text)
    if not result.ok:
        raise CompileError(result.errors, filename)
    return result.code


# ---- disassembler -----------------------------------------------------------------------

def _shown(spec: InstructionSpec, slot: OperandSpec, value: int) -> str:
    names = _DISASM_NAMES.get((spec.mnemonic, slot.role))
    if names and value in names:
        return names[value]
    if slot.kind.is_resource:
        return RESOURCE_BY_INDEX[value].name
    if slot.kind is Kind.EDGE:
        return _EDGE_NAMES[value]
    if slot.role == "MASK":
        return f"${value:02X}"
    return str(value)


def disassemble(data: bytes) -> list[str]:
    """Source lines for a binary image (validated by :func:`isa.decode_program`, so
    :class:`isa.ProgramError` on a bad image); compiling them gives the same bytes."""
    out: list[str] = []
    for item in isa.decode_program(data):
        if item.spec.opcode in (OP_READ_INPUTS, OP_END):
            continue
        ops = ",".join(_shown(item.spec, slot, value)
                       for slot, value in zip(item.spec.operands, item.operands, strict=True))
        out.append(f"        {item.spec.mnemonic:<8}{ops:<32}; {item.offset:04X}".rstrip())
    return out


# ---- command line -----------------------------------------------------------------------

def _source_path(name: str) -> tuple[Path, bool]:
    """The source to read, and whether it is a shipped example found from another folder
    (``rdplc mcu/rdpl/examples/doorbell.src`` anywhere). XPLC assumes the .src extension:
    ``rdplc prog`` reads ``prog.src``."""
    path = Path(name)
    if not path.exists() and path.suffix != ".src" and path.with_suffix(".src").exists():
        return path.with_suffix(".src"), False
    if not path.exists():
        shipped = shipped_path(name if path.suffix else f"{name}.src")
        if shipped is not None:
            return Path(shipped), True
    return path, False


def read_source(path: str | Path) -> str:
    """The text of an RDPL source file: UTF-8, at most :data:`MAX_SOURCE_BYTES`.
    :class:`CompileError` (one error, at the first bad byte) for one that is not;
    :class:`core.files.UnreadableFile` for one that cannot be read at all."""
    try:
        return read_text(path, MAX_SOURCE_BYTES)
    except UnreadableFile as exc:
        if exc.line is None:
            raise
        raise CompileError([Diagnostic(exc.line, exc.column or 1, exc.message)],
                           str(path)) from None


def read_image(path: str | Path) -> bytes:
    """The bytes of an RDPL binary, never more than the EEPROM's 4096 and one read (a
    bigger file is a :class:`isa.ProgramError`, as :func:`isa.decode_program` says of a
    program too large); :class:`core.files.UnreadableFile` for one that cannot be read."""
    try:
        return read_bytes(path, EEPROM_SIZE)
    except UnreadableFile as exc:
        if exc.line is None:
            raise
        raise isa.ProgramError(EEPROM_SIZE, f"the file is larger than the {EEPROM_SIZE}-byte "
                                            "EEPROM") from None


def _reason(exc: UnreadableFile) -> str:
    return exc.message.removeprefix("cannot read file: ")


def _compile_file(path: Path, out_dir: Path) -> int:
    stem = out_dir / path.stem
    binary, listing = stem.with_suffix(".bin"), stem.with_suffix(".lst")
    try:
        text = read_source(path)
    except UnreadableFile as exc:  # nothing there to compile: nothing written or deleted
        print(f"rdplc: cannot open source file {path}: {_reason(exc)}", file=sys.stderr)
        return 1
    except CompileError as exc:  # not UTF-8 or too large: a failed compile, no listing
        print(exc, file=sys.stderr)
        return _failed(binary)
    result = compile_source(text)
    for error in result.errors:
        print(error.format(str(path)), file=sys.stderr)
    print(f"Lines compiled: {len(result.lines)}. Total errors {len(result.errors)}")
    try:
        write_atomic(listing, result.listing(path.name).encode("utf-8"))
        if not result.ok:
            return _failed(binary)
        write_atomic(binary, result.code)
    except OSError as exc:
        print(f"rdplc: cannot write {exc.filename}: {exc.strerror}",
              file=sys.stderr)
        return _failed(binary)
    return 0


def _failed(binary: Path) -> int:
    """After a failed compile: the stale binary deleted (XPLC's ``DEL prog.bin``), status 1."""
    try:
        binary.unlink(missing_ok=True)
    except OSError as exc:
        print(f"rdplc: cannot delete the stale {binary}: {exc.strerror}", file=sys.stderr)
    return 1


def _disasm_file(path: Path) -> int:
    try:
        data = read_image(path)
    except UnreadableFile as exc:
        print(f"rdplc: cannot open binary file {path}: {_reason(exc)}", file=sys.stderr)
        return 1
    except isa.ProgramError as exc:
        print(f"{path}: {exc}", file=sys.stderr)
        return 1
    try:
        lines = disassemble(data)
    except isa.ProgramError as exc:
        print(f"{path}: {exc}", file=sys.stderr)
        return 1
    print(f"; disassembly of {path.name} ({len(data)} bytes)")
    print("\n".join(lines))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Console script ``rdplc``."""
    parser = argparse.ArgumentParser(prog="rdplc", description="RDPL compiler (XPLC).")
    parser.add_argument("file", help="source file (.src assumed) or, with --disasm, a .bin")
    parser.add_argument("--disasm", action="store_true", help="print a binary as source")
    parser.add_argument("--out-dir", metavar="DIR",
                        help="where prog.bin and prog.lst go (default: beside the source; "
                             "for a shipped example named from elsewhere, the current folder: "
                             "the installed package is no place to write)")
    add_version(parser)
    args = parser.parse_args(argv)
    if args.disasm:
        return _disasm_file(Path(args.file))
    source, shipped = _source_path(args.file)
    out_dir = Path(args.out_dir) if args.out_dir else Path.cwd() if shipped else source.parent
    return _compile_file(source, out_dir)


if __name__ == "__main__":
    sys.exit(main())
