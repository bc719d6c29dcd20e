"""Compile a decoded RDPL program into one Python function per program.

:class:`mcu.rdpl.vm.Interpreter` walks the instruction list and dispatches on every
function; here the list is turned, once, at load time, into the source of a single
straight-line function, one block of statements per RDPL function, with every resource
index and immediate written in as a literal, and then compiled by ``compile()``::

    def scan(r, T, V, R, W, D, M, E):
        # 0000 READ
        R()
        # 0001 OR Y1,I1,I2,I3,0L
        r[65] = (r[65] << 1 | (r[1] | r[2] | r[3]) & 1) & 255
        ...
        # 0027 EOC
        W()
        D(1)
        return True

``r`` is ``rt[]``, ``T`` ``TTAB[]``, ``V`` ``OSCVAL[]``; ``R``/``W`` read the inputs and
write the outputs, ``D(k)`` runs ``dcdstatus()`` k times, ``M``/``E`` emit a MOVE goal or
an EVENT record (the primitives of :class:`mcu.rdpl.vm.Machine`).

The semantics are exactly the interpreter's (the tests compare both on random programs).
The only rewrites are exact ones:

* the constants ``0L`` (0x00) and ``1L`` (0xFF), which no program can write (they are
  read-only in :mod:`mcu.rdpl.isa`), are folded into the logic functions: ``AND`` with
  ``1L`` drops the operand, with ``0L`` is 0, and so on; a repeated operand of AND/OR is
  read once, a pair in XOR cancels;
* in thesis mode the ``dcdstatus()`` after every instruction (L7474) is batched: between
  two instructions that read an S variable or write STATUS, nothing observes S0-S15 and
  STATUS is constant, so k consecutive calls are one ``D(k)``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

from mcu.rdpl import isa
from mcu.rdpl.isa import Decoded

if TYPE_CHECKING:
    from mcu.rdpl.vm import Layout

__all__ = ["CompiledScan", "compile_scan"]

ScanFunction = Callable[..., bool]


@dataclass(frozen=True, slots=True)
class CompiledScan:
    """The generated function and its source (for reading and debugging)."""

    function: ScanFunction
    source: str


def compile_scan(instructions: Sequence[Decoded], program: bytes, compat: str,
                 layout: Layout) -> CompiledScan:
    """Generate and compile the scan function of a decoded program (``program`` is the
    image, needed for the thesis-mode STC that reads one byte past itself)."""
    gen = _Generator(program, compat == "thesis", layout)
    source = gen.build(instructions)
    namespace: dict[str, object] = {}
    exec(compile(source, "<rdpl scan>", "exec"), namespace)  # noqa: S102 (generated code)
    return CompiledScan(namespace["scan"], source)  # type: ignore[arg-type]


def _describe(ins: Decoded) -> str:
    """``OFFSET MNEMONIC operands`` with resource names, for the comments."""
    parts = []
    for slot, value in zip(ins.spec.operands, ins.operands, strict=True):
        if slot.kind.is_resource:
            parts.append(isa.RESOURCE_BY_INDEX[value].name)
        else:
            parts.append(str(value))
    return f"{ins.offset:04X} {ins.spec.mnemonic} {','.join(parts)}".rstrip()


class _Generator:
    def __init__(self, program: bytes, thesis: bool, layout: Layout) -> None:
        self.program = program
        self.thesis = thesis
        self.layout = layout
        self.lines: list[str] = []
        self.s_range = range(layout.s0, layout.s0 + 16)

    # -- helpers -----------------------------------------------------------------------

    def emit(self, line: str, depth: int = 1) -> None:
        self.lines.append("    " * depth + line)

    def ref(self, index: int) -> str:
        """The value of resource ``index``: a literal for the read-only constants."""
        if index == self.layout.zero:
            return "0"
        if index == self.layout.one:
            return "255"
        return f"r[{index}]"

    def shift(self, dest: int, bit: str, depth: int = 1) -> None:
        """``rt[dest] = (rt[dest] << 1 | bit) & 0xFF``; ``bit`` is 0/1 or a bool."""
        if bit == "0":
            self.emit(f"r[{dest}] = r[{dest}] << 1 & 255", depth)
        else:
            self.emit(f"r[{dest}] = (r[{dest}] << 1 | {bit}) & 255", depth)

    def edge_test(self, index: int, edge: int) -> str:
        return f"({self.ref(index)} & 3) == {edge}"

    def logic_bit(self, mnemonic: str, operands: Sequence[int]) -> str:
        """Bit 0 of AND/OR/XOR of the operands, folded, complemented for NAND/NOR."""
        zero, one = self.layout.zero, self.layout.one
        base = {"NAND": "AND", "NOR": "OR"}.get(mnemonic, mnemonic)
        invert = base != mnemonic
        constant: int | None = None
        terms: list[int] = []
        if base == "AND":
            if zero in operands:
                constant = 0
            else:
                terms = list(dict.fromkeys(i for i in operands if i != one))
                constant = None if terms else 1
            op = " & "
        elif base == "OR":
            if one in operands:
                constant = 1
            else:
                terms = list(dict.fromkeys(i for i in operands if i != zero))
                constant = None if terms else 0
            op = " | "
        else:   # XOR: 0L drops out, 1L flips, a pair cancels
            flip = operands.count(one) & 1
            counts: dict[int, int] = {}
            for i in operands:
                if i not in (zero, one):
                    counts[i] = counts.get(i, 0) + 1
            terms = [i for i, c in counts.items() if c & 1]
            invert ^= bool(flip)
            constant = None if terms else 0
            op = " ^ "
        if constant is not None:
            return str(constant ^ 1 if invert else constant)
        expr = op.join(f"r[{i}]" for i in terms)
        if len(terms) > 1:
            expr = f"({expr})"
        return f"({expr} & 1 ^ 1)" if invert else f"{expr} & 1"

    def needs_status(self, ins: Decoded) -> bool:
        """True if ``ins`` reads an S variable or may write STATUS (thesis batching)."""
        for slot, value in zip(ins.spec.operands, ins.operands, strict=True):
            if not slot.kind.is_resource:
                continue
            if slot.writes and value == self.layout.status:
                return True
            if not slot.writes and value in self.s_range:
                return True
        return False

    # -- the program -------------------------------------------------------------------

    def build(self, instructions: Sequence[Decoded]) -> str:
        self.lines = ["def scan(r, T, V, R, W, D, M, E):"]
        pending = 0   # thesis: dcdstatus() calls not yet applied
        for ins in instructions:
            opcode = ins.spec.opcode
            self.emit(f"# {_describe(ins)}")
            if self.thesis and pending and self.needs_status(ins):
                self.emit(f"D({pending})")
                pending = 0
            if opcode == isa.OP_READ_INPUTS:
                self.emit("R()")
            elif opcode == isa.OP_END:
                self.emit("W()")
                self.emit(f"D({pending + 1})")
                self.emit("return True")
                break
            else:
                getattr(self, f"f_{ins.spec.mnemonic.lower()}")(ins)
                if opcode == 0x0E and self.thesis:   # next(): xprg=0 after MOVE (L7414)
                    self.emit(f"D({pending + 1})")
                    self.emit("return False")
                    break
            if self.thesis:
                pending += 1
        return "\n".join(self.lines) + "\n"

    def f_logic(self, ins: Decoded) -> None:
        dest, *ops = ins.operands
        self.shift(dest, self.logic_bit(ins.spec.mnemonic, ops))

    f_and = f_nand = f_or = f_nor = f_xor = f_logic

    def f_ff(self, ins: Decoded) -> None:
        dest, s, r, priority = ins.operands
        self.emit(f"if {self.ref(s)} & 1:")
        self.emit(f"if {self.ref(r)} & 1:", 2)
        self.shift(dest, str(priority & 1), 3)
        self.emit("else:", 2)
        self.shift(dest, "1", 3)
        self.emit(f"elif {self.ref(r)} & 1:")
        self.shift(dest, "0", 2)
        if not self.thesis:   # SET=RESET=0: the intended hold shifts the level in
            self.emit("else:")
            self.shift(dest, f"r[{dest}] & 1", 2)

    def f_timer(self, ins: Decoded) -> None:
        tmr, kind, clock, edge, k = ins.operands
        n = tmr & 0x1F
        y = self.layout.ytmr0 + n
        if kind & 1 == 0:     # monostable
            self.emit(f"if {self.edge_test(clock, edge)}:")
            self.emit(f"T[{n}] = {k}", 2)
            self.shift(y, "1", 2)
            self.emit("else:")
            self.shift(y, f"(T[{n}] != 0)", 2)
        elif edge in (0, 3):  # oscillator
            self.emit(f"if {self.edge_test(clock, edge)}:")
            self.emit(f"if T[{n}] == 0:", 2)
            self.emit(f"T[{n}] = {k}", 3)
            self.emit(f"V[{n}] ^= 255", 3)
            self.shift(y, f"(V[{n}] != 0)", 2)
            self.emit("else:")
            self.shift(y, "0", 2)
        else:                 # OSC with EDGE 1/2 never runs (decode_program refuses it)
            self.shift(y, "0")

    def f_counter(self, ins: Decoded) -> None:
        dest, direction, clock, edge = ins.operands
        if edge not in (1, 2):
            self.emit("pass")
            return
        self.emit(f"if {self.edge_test(clock, edge)}:")
        self.emit(f"if {self.ref(direction)} & 1:", 2)
        self.emit(f"if r[{dest}] != 255:", 3)
        self.emit(f"r[{dest}] += 1", 4)
        self.emit(f"elif r[{dest}]:", 2)
        self.emit(f"r[{dest}] -= 1", 3)

    def f_dcomp(self, ins: Decoded) -> None:
        dest, a, b, mask = ins.operands
        self.shift(dest, f"(({self.ref(a)} & {mask}) == ({self.ref(b)} & {mask}))")

    def f_acomp(self, ins: Decoded) -> None:
        dest, a, b = ins.operands
        self.shift(dest, f"({self.ref(a)} >= {self.ref(b)})")

    def f_stc(self, ins: Decoded) -> None:
        dest, src, cond, edge = ins.operands
        if self.thesis:       # getops reads EDGE one byte past the instruction (L7646)
            edge = self.program[ins.offset + 5] & 0x03
        self.emit(f"if {self.edge_test(cond, edge)}:")
        self.emit(f"r[{dest}] = {self.ref(src)}", 2)

    def f_stic(self, ins: Decoded) -> None:
        dest, k, cond, edge = ins.operands
        self.emit(f"if {self.edge_test(cond, edge & 3)}:")
        self.emit(f"r[{dest}] = {k}", 2)

    def f_oper(self, ins: Decoded) -> None:
        desth, destl, a, b, sel = ins.operands
        high = "t & 255" if self.thesis else "t >> 8"
        self.emit(f"if {self.ref(sel)} & 1:")
        self.emit(f"t = {self.ref(a)} - {self.ref(b)}", 2)
        self.emit("if t < 0:", 2)
        self.emit(f"r[{desth}] = 128", 3)
        self.emit(f"r[{destl}] = -t & 255", 3)
        if self.thesis:       # the following if(temp>=0) also runs (L8066)
            self.emit(f"r[{desth}] = 0", 3)
            self.emit(f"r[{destl}] = -t & 255", 3)
        self.emit("else:", 2)
        self.emit(f"r[{desth}] = 0", 3)
        self.emit(f"r[{destl}] = t & 255", 3)
        self.emit("else:")
        self.emit(f"t = {self.ref(a)} + {self.ref(b)}", 2)
        self.emit(f"r[{desth}] = {high}", 2)
        self.emit(f"r[{destl}] = t & 255", 2)

    def f_mul(self, ins: Decoded) -> None:
        desth, destl, a, b = ins.operands
        high = "t & 255" if self.thesis else "t >> 8"
        self.emit(f"t = {self.ref(a)} * {self.ref(b)}")
        self.emit(f"r[{desth}] = {high}")
        self.emit(f"r[{destl}] = t & 255")

    def f_move(self, ins: Decoded) -> None:
        trigger, x, y, heading, edge = ins.operands
        self.emit(f"if {self.edge_test(trigger, edge)}:")
        self.emit(f"M({x}, {y}, {heading})", 2)

    def f_event(self, ins: Decoded) -> None:
        code, inp, edge = ins.operands
        self.emit(f"if {self.edge_test(inp, edge & 3)}:")
        self.emit(f"E({code & 0x0F})", 2)
