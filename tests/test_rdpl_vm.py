"""The RDPL virtual machine (docs/rdpl_vm.md): every function in both compat modes, the
timebase, the Fig 4.5 example, malformed images, and compiled == interpreted.

Programs are built with ``isa.encode_instruction`` (the format itself is golden-tested in
test_rdpl_compiler.py). Every behavioural test runs on both engines.
"""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from mcu.rdpl import isa
from mcu.rdpl.isa import RESOURCE_BY_NAME, ProgramError
from mcu.rdpl.vm import (EVENT_BUFFER_SIZE, QUANTUM_TICKS, EventRecord, Machine,
                         MoveCommand, RtcTime, TickSource, month_length)

pytestmark = pytest.mark.timeout(60)

ENGINES = ("compiled", "interpreted")
COMPATS = ("intended", "thesis")


def op(mnemonic: str, *operands: str | int) -> bytes:
    """One instruction; a str operand is a resource name, an int an immediate."""
    values = [RESOURCE_BY_NAME[o].index if isinstance(o, str) else o for o in operands]
    return isa.encode_instruction(isa.INSTRUCTIONS[mnemonic], values)


def program(*instructions: bytes) -> bytes:
    return bytes([isa.OP_READ_INPUTS]) + b"".join(instructions) + bytes([isa.OP_END])


@pytest.fixture(params=ENGINES)
def engine(request: pytest.FixtureRequest) -> str:
    return request.param


@pytest.fixture
def make(engine: str):
    def factory(*instructions: bytes, compat: str = "intended") -> Machine:
        return Machine(program(*instructions), compat=compat, engine=engine)
    return factory


def scan_with(m: Machine, mask: int) -> None:
    m.set_inputs(mask)
    m.scan()


# --- history bytes and inputs -----------------------------------------------------------

def test_initial_state(make):
    m = make()
    assert m.value("NI0") == 0xFF and m.value("I0") == 0
    assert m.value("S0") == 0xFF and m.value("S1") == 0
    assert m.value("1L") == 0xFF and m.value("0L") == 0
    assert m.running and m.outputs == 0 and m.ticks == 0


def test_inputs_are_history_bytes(make):
    m = make()
    edges = []
    for level in (0, 1, 1, 0, 0):
        scan_with(m, level)
        edges.append((m.edge("I0"), m.edge("NI0")))
    assert edges == [(0, 3), (1, 2), (3, 0), (2, 1), (0, 3)]
    assert m.history("I0") == "00001100"
    assert m.history("NI0") == "11110011"


def test_analog_inputs_are_sampled_by_read(make):
    m = make()
    m.set_analog(3, 200)
    assert m.value("A3") == 0
    m.scan()
    assert m.value("A3") == 200


def test_outputs_written_at_end_of_cycle(make):
    m = make(op("AND", "O3", "I0", "1L", "1L", "1L"), op("OR", "O15", "I1", "0L", "0L", "0L"))
    m.set_inputs(0b11)
    result = m.scan()
    assert result.outputs == m.outputs == (1 << 3) | (1 << 15)
    assert result.complete
    scan_with(m, 0)
    assert m.outputs == 0


# --- logic functions --------------------------------------------------------------------

LOGIC = {
    "AND": lambda b: int(all(b)),
    "NAND": lambda b: 1 - int(all(b)),
    "OR": lambda b: int(any(b)),
    "NOR": lambda b: 1 - int(any(b)),
    "XOR": lambda b: sum(b) & 1,
}


@pytest.mark.parametrize("compat", COMPATS)
@pytest.mark.parametrize("mnemonic", sorted(LOGIC))
def test_logic_truth_table_and_history(make, mnemonic, compat):
    m = make(op(mnemonic, "Y0", "I0", "I1", "I2", "I3"), compat=compat)
    expected_bits = []
    for mask in range(16):
        scan_with(m, mask)
        bit = LOGIC[mnemonic]([mask >> n & 1 for n in range(4)])
        expected_bits.append(bit)
        assert m.level("Y0") == bool(bit), mask
    assert m.history("Y0") == "".join(map(str, expected_bits[-8:]))


def test_logic_with_constants(make):
    # AND with 1L ties, OR with 0L ties (L2420-2470), XOR with 1L inverts.
    m = make(op("AND", "Y0", "I0", "1L", "1L", "1L"), op("OR", "Y1", "I0", "0L", "0L", "0L"),
             op("XOR", "Y2", "I0", "1L", "0L", "0L"), op("AND", "Y3", "I0", "0L", "1L", "1L"),
             op("NOR", "Y4", "I0", "I0", "0L", "0L"), op("XOR", "Y5", "I0", "I0", "I1", "1L"))
    for mask in range(4):
        scan_with(m, mask)
        i0, i1 = mask & 1, mask >> 1 & 1
        assert [m.level(f"Y{n}") for n in range(6)] == [
            bool(i0), bool(i0), not i0, False, not i0, not i1]


def test_logic_dest_among_operands(make):
    # XOR Y0,Y0,1L: a toggle reading its own previous value (operands read before the write).
    m = make(op("XOR", "Y0", "Y0", "1L", "0L", "0L"))
    levels = []
    for _ in range(4):
        m.scan()
        levels.append(m.level("Y0"))
    assert levels == [True, False, True, False]
    assert m.history("Y0") == "00001010"


# --- FF -------------------------------------------------------------------------------

@pytest.mark.parametrize("compat", COMPATS)
@pytest.mark.parametrize("priority", [0, 1])
def test_ff_set_reset_priority(make, compat, priority):
    m = make(op("FF", "Y0", "I0", "I1", priority), compat=compat)
    scan_with(m, 0b01)
    assert m.level("Y0")                       # SET only
    scan_with(m, 0b10)
    assert not m.level("Y0")                   # RESET only
    scan_with(m, 0b11)                         # both: PRIORITY (0: reset wins)
    assert m.level("Y0") == bool(priority)
    scan_with(m, 0b10)
    scan_with(m, 0b11)
    assert m.level("Y0") == bool(priority)
    assert m.edge("Y0") == (1 if priority else 0)


def test_ff_hold_intended_shifts_the_level(make):
    m = make(op("FF", "Y0", "I0", "I1", 0))
    scan_with(m, 0b01)
    assert m.edge("Y0") == 1                   # rising
    scan_with(m, 0b00)
    assert m.edge("Y0") == 3                   # held: steady high, the edge lasted one cycle
    assert m.history("Y0") == "00000011"
    scan_with(m, 0b10)
    scan_with(m, 0b00)
    assert m.edge("Y0") == 0


def test_ff_hold_thesis_keeps_the_edge(make):
    # fff() case 0: break (L7880): no shift, so the rising edge is seen again every cycle.
    m = make(op("FF", "Y0", "I0", "I1", 0), op("COUNTER", "M0", "1L", "Y0", 1),
             compat="thesis")
    scan_with(m, 0b01)
    for _ in range(5):
        scan_with(m, 0b00)
    assert m.edge("Y0") == 1 and m.value("Y0") == 0x01
    assert m.value("M0") == 6                  # counted a "rise" on each of the 6 cycles


# --- comparators --------------------------------------------------------------------------

@pytest.mark.parametrize("a0, a1, expected", [(100, 100, True), (99, 100, False),
                                              (101, 100, True), (0, 0, True),
                                              (255, 0, True), (0, 255, False)])
def test_acomp(make, a0, a1, expected):
    m = make(op("ACOMP", "Y0", "A0", "A1"))
    m.set_analog(0, a0)
    m.set_analog(1, a1)
    m.scan()
    assert m.level("Y0") == expected


@pytest.mark.parametrize("a0, a1, mask, expected", [
    (0x35, 0x45, 0x0F, True),    # low nibbles equal, high differ: masked out
    (0x35, 0x46, 0x0F, False),
    (0x35, 0x45, 0xF0, False),
    (0x35, 0x3A, 0xF0, True),
    (0x81, 0x01, 0x7F, True),
    (0x12, 0xED, 0x00, True),    # empty mask: always equal
    (0xA5, 0xA5, 0xFF, True),
    (0xA5, 0xA4, 0xFF, False),
])
def test_dcomp_partial_mask(make, a0, a1, mask, expected):
    m = make(op("DCOMP", "Y0", "A0", "A1", mask))
    m.set_analog(0, a0)
    m.set_analog(1, a1)
    m.scan()
    assert m.level("Y0") == expected


# --- COUNTER --------------------------------------------------------------------------

def pulse(m: Machine, bit: int, times: int = 1, base: int = 0) -> None:
    for _ in range(times):
        scan_with(m, base | 1 << bit)
        scan_with(m, base)


def test_counter_up_on_rise_saturates_at_ff(make):
    # preset M0 = 250 on a rise of I1, count rises of I0
    m = make(op("STIC", "M0", 250, "I1", 1), op("COUNTER", "M0", "1L", "I0", 1))
    pulse(m, 1)
    assert m.value("M0") == 250
    pulse(m, 0, 4)
    assert m.value("M0") == 254
    pulse(m, 0)
    assert m.value("M0") == 0xFF
    pulse(m, 0, 3)
    assert m.value("M0") == 0xFF               # no overflow (L2655-2660)


def test_counter_down_on_fall_saturates_at_00(make):
    m = make(op("STIC", "M1", 2, "I1", 1), op("COUNTER", "M1", "0L", "I0", 2))
    pulse(m, 1)
    scan_with(m, 1)
    assert m.value("M1") == 2                  # rising edge: not the active one
    scan_with(m, 0)
    assert m.value("M1") == 1
    pulse(m, 0)
    assert m.value("M1") == 0
    pulse(m, 0, 3)
    assert m.value("M1") == 0x00


def test_counter_levels_do_not_count(make):
    m = make(op("COUNTER", "M0", "1L", "I0", 1))
    for _ in range(5):
        scan_with(m, 1)                        # held high: one rise only
    assert m.value("M0") == 1


def test_counter_direction_from_a_resource(make):
    # COUNTER M0,I0,I1,FALL (L2643-2650): up while I0 = 1, down while I0 = 0.
    m = make(op("COUNTER", "M0", "I0", "I1", 2))
    pulse(m, 1, 3, base=0b01)
    assert m.value("M0") == 3
    pulse(m, 1, 2, base=0b00)
    assert m.value("M0") == 1


# --- STC / STIC ---------------------------------------------------------------------------

@pytest.mark.parametrize("edge, copies_at", [(0, [0]), (1, [1]), (2, [3]), (3, [2])])
def test_stc_each_edge(make, edge, copies_at):
    # I0 over scans 0..3: 0, 1, 1, 0 -> edges 00, 01, 11, 10; A0 = 10 + scan number.
    m = make(op("STC", "M0", "A0", "I0", edge))
    copied = []
    for n, level in enumerate((0, 1, 1, 0)):
        m.set_analog(0, 10 + n)
        m.set_inputs(level)
        before = m.value("M0")
        m.scan()
        if m.value("M0") != before:
            copied.append(n)
    assert copied == copies_at
    if copied:
        assert m.value("M0") == 10 + copied[-1]   # the whole byte is copied


@pytest.mark.parametrize("follower, copies_on", [
    (op("AND", "Y9", "0L", "0L", "0L", "0L"), "low"),     # next opcode 0x04: & 3 = 0
    (b"", "high"),                                         # next opcode 0x0F: & 3 = 3
    (op("NAND", "Y9", "0L", "0L", "0L", "0L"), "rise"),   # 0x05: & 3 = 1
])
def test_stc_thesis_reads_edge_from_next_opcode(make, follower, copies_on):
    # getops(): op3=(prgbuf[xprg+5])&0x03 (L7646), one byte past the 5-byte STC.
    m = make(op("STC", "M0", "A0", "I0", 2), follower, compat="thesis")
    seen = {}
    for n, (name, level) in enumerate((("low", 0), ("rise", 1), ("high", 1), ("fall", 0))):
        m.set_analog(0, 10 + n)
        m.set_inputs(level)
        m.scan()
        seen[name] = m.value("M0") == 10 + n
    assert [k for k, v in seen.items() if v] == [copies_on]


def test_stc_intended_uses_its_own_edge(make):
    m = make(op("STC", "M0", "A0", "I0", 2), op("AND", "Y9", "0L", "0L", "0L", "0L"))
    m.set_analog(0, 77)
    for level in (0, 1, 1):
        scan_with(m, level)
    assert m.value("M0") == 0
    scan_with(m, 0)
    assert m.value("M0") == 77


@pytest.mark.parametrize("compat", COMPATS)
def test_stic(make, compat):
    m = make(op("STIC", "M2", 42, "I0", 2), op("STIC", "O1", 0xFF, "I1", 3), compat=compat)
    scan_with(m, 1)
    assert m.value("M2") == 0
    scan_with(m, 0)
    assert m.value("M2") == 42
    scan_with(m, 2)
    assert m.value("O1") == 0
    scan_with(m, 2)
    assert m.value("O1") == 0xFF and m.outputs == 0b10


# --- STATUS and S0-S15 --------------------------------------------------------------------

@pytest.mark.parametrize("status", [0, 7, 15, 0x17, 0xF3, 0xFF])
def test_status_low_nibble_one_hot(make, status):
    m = make(op("STIC", "STATUS", status, "1L", 3))
    m.scan()
    m.scan()
    assert m.value("STATUS") == status
    assert [m.level(f"S{i}") for i in range(16)] == [i == status & 0x0F for i in range(16)]


def test_status_intended_edge_lasts_one_cycle(make):
    # STATUS changes in cycle n: every function of cycle n+1 sees S3 rising.
    m = make(op("COUNTER", "M0", "1L", "S3", 1), op("STIC", "STATUS", 3, "I0", 1),
             op("COUNTER", "M1", "1L", "S3", 1), op("COUNTER", "M2", "1L", "S0", 2))
    scan_with(m, 1)
    assert (m.value("M0"), m.value("M1"), m.value("M2")) == (0, 0, 0)
    assert m.edge("S3") == 1 and m.edge("S0") == 2
    scan_with(m, 1)
    assert (m.value("M0"), m.value("M1"), m.value("M2")) == (1, 1, 1)
    assert m.edge("S3") == 3
    for _ in range(3):
        scan_with(m, 1)
    assert (m.value("M0"), m.value("M1"), m.value("M2")) == (1, 1, 1)


def test_status_thesis_decoded_after_every_instruction(make):
    # dcdstatus() in next() (L7474): only the function right after the change sees the edge.
    m = make(op("STIC", "STATUS", 3, "I0", 1), op("COUNTER", "M0", "1L", "S3", 1),
             op("COUNTER", "M1", "1L", "S3", 1), compat="thesis")
    scan_with(m, 1)
    assert (m.value("M0"), m.value("M1")) == (1, 0)
    assert m.value("S3") == 0b1111             # shifted after STIC, two COUNTERs and 0x0F
    assert m.value("S0") == 0xF0
    for _ in range(3):
        scan_with(m, 1)
    assert (m.value("M0"), m.value("M1")) == (1, 0)


def test_status_shift_count_per_cycle(make):
    # Intended: S shifted once per cycle; thesis: after every instruction, 0x00 and 0x0F
    # included (STATUS becomes 1 at the second of 5 instructions: 4 shifts see it).
    body = (op("STIC", "STATUS", 1, "1L", 3), op("AND", "Y0", "I0", "0L", "0L", "0L"),
            op("AND", "Y1", "I0", "0L", "0L", "0L"))
    intended, thesis = make(*body), make(*body, compat="thesis")
    intended.scan()
    thesis.scan()
    assert intended.history("S1") == "00000001" and intended.history("S0") == "11111110"
    assert thesis.history("S1") == "00001111" and thesis.history("S0") == "11110000"


# --- OPER / MUL ---------------------------------------------------------------------------

@pytest.mark.parametrize("compat, a0, a1, sel, high, low", [
    ("intended", 200, 100, "0L", 0x01, 0x2C),      # 300 = 0x12C
    ("thesis", 200, 100, "0L", 0x2C, 0x2C),        # temp&0xff00 >> 8 is temp & 0xff
    ("intended", 20, 30, "0L", 0x00, 50),
    ("thesis", 20, 30, "0L", 50, 50),
    ("intended", 255, 255, "0L", 0x01, 0xFE),
    ("thesis", 255, 255, "0L", 0xFE, 0xFE),
    ("intended", 150, 100, "1L", 0x00, 50),
    ("thesis", 150, 100, "1L", 0x00, 50),
    ("intended", 100, 150, "1L", 0x80, 50),        # sign-magnitude: 0x80 for negative
    ("thesis", 100, 150, "1L", 0x00, 50),          # if(temp>=0) after the negation
    ("intended", 0, 255, "1L", 0x80, 255),
    ("thesis", 0, 255, "1L", 0x00, 255),
    ("intended", 7, 7, "1L", 0x00, 0),
])
def test_oper(make, compat, a0, a1, sel, high, low):
    m = make(op("OPER", "M0", "M1", "A0", "A1", sel), compat=compat)
    m.set_analog(0, a0)
    m.set_analog(1, a1)
    m.scan()
    assert (m.value("M0"), m.value("M1")) == (high, low)


def test_oper_selop_from_an_input(make):
    m = make(op("OPER", "M0", "M1", "A0", "A1", "I0"))
    m.set_analog(0, 10)
    m.set_analog(1, 12)
    scan_with(m, 0)
    assert (m.value("M0"), m.value("M1")) == (0, 22)
    scan_with(m, 1)
    assert (m.value("M0"), m.value("M1")) == (0x80, 2)


@pytest.mark.parametrize("compat, a0, a1, high, low", [
    ("intended", 200, 100, 0x4E, 0x20),            # 20000 = 0x4E20
    ("thesis", 200, 100, 0x20, 0x20),
    ("intended", 255, 255, 0xFE, 0x01),            # 65025 = 0xFE01
    ("thesis", 255, 255, 0x01, 0x01),
    ("intended", 15, 17, 0x00, 0xFF),
    ("thesis", 15, 17, 0xFF, 0xFF),
    ("intended", 0, 255, 0, 0),
])
def test_mul(make, compat, a0, a1, high, low):
    m = make(op("MUL", "M0", "M1", "A0", "A1"), compat=compat)
    m.set_analog(0, a0)
    m.set_analog(1, a1)
    m.scan()
    assert (m.value("M0"), m.value("M1")) == (high, low)


@pytest.mark.parametrize("compat", COMPATS)
def test_mul_same_high_and_low_destination(make, compat):
    # DESTH is written first, DESTL last (L8092-8094): the low byte wins.
    m = make(op("MUL", "M0", "M0", "A0", "A1"), compat=compat)
    m.set_analog(0, 200)
    m.set_analog(1, 100)
    m.scan()
    assert m.value("M0") == 0x20


# --- TIMER ----------------------------------------------------------------------------

def align(m: Machine, quantum: int) -> None:
    """Tick to just after a boundary of ``quantum`` (the prescalers start at reset, so
    the first boundary of each quantum is at tick ``quantum``)."""
    m.tick(quantum)


TIMER_NUMBERS = [0, 7, 8, 15, 16, 23, 24, 31]


@pytest.mark.parametrize("compat", COMPATS)
@pytest.mark.parametrize("n", TIMER_NUMBERS)
def test_timer_mono_rise_duration_is_k_quanta(make, n, compat):
    q, k = QUANTUM_TICKS[n // 8], 3
    m = make(op("TIMER", n, 0, "I0", 1, k), compat=compat)
    name = f"YTMR{n}"
    align(m, q)
    scan_with(m, 0)
    assert not m.level(name)
    scan_with(m, 1)                            # triggered on the rising edge
    assert m.level(name) and m.timer(n) == k
    m.tick(k * q - 1)                          # K·Q - 1 tick
    scan_with(m, 1)
    assert m.level(name)
    m.tick(1)                                  # K·Q
    scan_with(m, 1)
    assert not m.level(name)
    m.tick(1)                                  # K·Q + 1 tick
    scan_with(m, 1)
    assert not m.level(name) and m.edge(name) == 0


@pytest.mark.parametrize("n", [8, 16])
def test_timer_free_running_prescaler(make, n):
    # Triggered one tick before a quantum boundary, the first quantum is one tick long:
    # the output lasts (K-1)·Q + 1 tick.
    q, k = QUANTUM_TICKS[n // 8], 3
    m = make(op("TIMER", n, 0, "I0", 1, k))
    m.tick(q - 1)
    scan_with(m, 1)
    m.tick((k - 1) * q)
    scan_with(m, 1)
    assert m.level(f"YTMR{n}")
    m.tick(1)
    scan_with(m, 1)
    assert not m.level(f"YTMR{n}")


def test_timer_mono_rise_retriggered_by_a_new_rise(make):
    m = make(op("TIMER", 1, 0, "I0", 1, 5))
    scan_with(m, 1)
    m.tick(2)
    scan_with(m, 0)
    scan_with(m, 1)                            # second rise at tick 2: restarts
    m.tick(4)
    scan_with(m, 1)                            # tick 6: would have ended at tick 5
    assert m.level("YTMR1")
    m.tick(1)
    scan_with(m, 1)
    assert not m.level("YTMR1")


def test_timer_mono_rise_not_retriggered_while_high(make):
    m = make(op("TIMER", 1, 0, "I0", 1, 5))
    levels = []
    for _ in range(8):
        scan_with(m, 1)
        levels.append(m.level("YTMR1"))
        m.tick()
    assert levels == [True] * 5 + [False] * 3


@pytest.mark.parametrize("n", [2, 9])
def test_timer_mono_fall(make, n):
    q, k = QUANTUM_TICKS[n // 8], 4
    m = make(op("TIMER", n, 0, "I0", 2, k))
    align(m, q)
    scan_with(m, 1)
    assert not m.level(f"YTMR{n}")             # the rise does not trigger
    scan_with(m, 0)
    assert m.level(f"YTMR{n}")
    m.tick(k * q - 1)
    scan_with(m, 0)
    assert m.level(f"YTMR{n}")
    m.tick(1)
    scan_with(m, 0)
    assert not m.level(f"YTMR{n}")


@pytest.mark.parametrize("edge, active", [(0, 0), (3, 1)])
def test_timer_mono_retriggerable_on_level(make, edge, active):
    # EDGE 0 / 3: retriggered on every scan the input is steady at 0 / 1; high for K·Q
    # after the last such scan (table 4.5).
    k = 5
    m = make(op("TIMER", 3, 0, "I0", edge, k))
    scan_with(m, active)
    scan_with(m, active)
    for _ in range(30):                        # held at the active level: stays high
        m.tick()
        scan_with(m, active)
        assert m.level("YTMR3")
    m.tick()                                   # the last retrigger was at tick 30
    scan_with(m, 1 - active)                   # the edge away from the level: no retrigger
    assert m.level("YTMR3")
    m.tick(k - 2)
    scan_with(m, 1 - active)                   # K·Q - 1 tick after the last retrigger
    assert m.level("YTMR3")
    m.tick(1)
    scan_with(m, 1 - active)                   # K·Q
    assert not m.level("YTMR3")


def test_timer_mono_level_not_triggered_by_the_edge_itself(make):
    # EDGE 3 compares the whole pair "11": the rising scan "01" does not trigger.
    m = make(op("TIMER", 3, 0, "I0", 3, 5))
    scan_with(m, 1)
    assert not m.level("YTMR3")
    scan_with(m, 1)
    assert m.level("YTMR3")


@pytest.mark.parametrize("compat", COMPATS)
def test_timer_osc_high_half_period_is_k_quanta(make, compat):
    k = 3
    m = make(op("TIMER", 2, 1, "I0", 3, k), compat=compat)
    levels = []
    for _ in range(14):
        scan_with(m, 1)
        levels.append(int(m.level("YTMR2")))
        m.tick()
    # the first scan sees the rising edge "01", not the enabling level "11"
    assert levels == [0, 1, 1, 1, 0, 0, 0, 1, 1, 1, 0, 0, 0, 1]
    scan_with(m, 0)                            # disabled: output low
    scan_with(m, 0)
    assert not m.level("YTMR2")


def test_timer_osc_low_100ms(make):
    # EDGE 0 enables while the input is 0 (it is at reset); K = 2, Q = 100 ms.
    m = make(op("TIMER", 8, 1, "I0", 0, 2))
    levels = []
    for _ in range(60):
        m.scan()
        levels.append(int(m.level("YTMR8")))
        m.tick()
    assert levels == [1] * 20 + [0] * 20 + [1] * 20


def test_timer_osc_resumes_its_phase(make):
    # disabling does not reset TTAB / OSCVAL (ftimer: else result=0, L8380)
    m = make(op("TIMER", 2, 1, "I0", 3, 4))
    scan_with(m, 1)
    scan_with(m, 1)                            # enabled: TTAB = 4, high
    m.tick()
    scan_with(m, 0)
    assert not m.level("YTMR2") and m.timer(2) == 3
    scan_with(m, 1)
    scan_with(m, 1)                            # re-enabled: TTAB not 0, OSCVAL still high
    assert m.level("YTMR2") and m.timer(2) == 3


def test_tick_bulk_equals_single_ticks(engine):
    code = program(op("TIMER", 0, 0, "I0", 1, 200), op("TIMER", 9, 0, "I0", 1, 37),
                   op("TIMER", 17, 0, "I0", 1, 5), op("TIMER", 25, 0, "I0", 1, 2))
    bulk, single = (Machine(code, engine=engine) for _ in range(2))
    for m in (bulk, single):
        m.tick(7)
        scan_with(m, 1)
    for n in (1, 9, 10, 95, 1000, 6000, 6007):
        bulk.tick(n)
        for _ in range(n):
            single.tick()
        assert bulk.snapshot() == single.snapshot(), n


@given(steps=st.lists(st.integers(0, 700), min_size=1, max_size=6))
@settings(max_examples=25, deadline=None)
def test_tick_bulk_equals_single_ticks_random(steps):
    code = program(op("TIMER", 0, 0, "I0", 1, 255), op("TIMER", 8, 0, "I0", 1, 255),
                   op("TIMER", 16, 0, "I0", 1, 7))
    bulk, single = Machine(code), Machine(code)
    for i, n in enumerate(steps):
        for m in (bulk, single):
            scan_with(m, i & 1)
        bulk.tick(n)
        for _ in range(n):
            single.tick()
        assert bulk.snapshot() == single.snapshot()


def test_tick_refuses_negative():
    with pytest.raises(ValueError):
        Machine(program()).tick(-1)


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def now(self) -> float:
        return self.t


def test_tick_source_follows_an_injected_clock():
    clock = FakeClock()
    source = TickSource(clock)
    assert source.poll() == 0
    got = []
    for t in (0.005, 0.035, 0.04, 0.0405, 10.0):
        clock.t = 100.0 + t
        got.append(source.poll())
    assert got == [0, 3, 1, 0, 996]          # 1000 ticks in 10 s, the remainders carried


def test_reset_restores_power_on_state(make):
    m = make(op("TIMER", 9, 0, "I0", 1, 5), op("EVENT", 1, "I0", 1),
             op("STIC", "STATUS", 4, "I0", 1))
    fresh = m.snapshot()
    m.tick(3)
    scan_with(m, 1)
    assert m.snapshot() != fresh
    m.reset()
    assert m.snapshot() == fresh


# --- real-time clock ----------------------------------------------------------------------

def test_rtc_counts_ticks():
    m = Machine(program())
    m.tick(100 * 3661 + 42)
    assert m.rtc == RtcTime(0, 1, 1, 1, 1, 1, 42)


@pytest.mark.parametrize("compat, month, day, after", [
    ("intended", 8, 30, (8, 31)), ("thesis", 8, 30, (9, 1)),      # August: 31 days
    ("intended", 9, 30, (10, 1)), ("thesis", 9, 30, (9, 31)),     # September: 30 days
    ("intended", 7, 31, (8, 1)), ("thesis", 7, 31, (8, 1)),
    ("intended", 12, 31, (1, 1)), ("thesis", 12, 30, (1, 1)),
])
def test_rtc_month_lengths(compat, month, day, after):
    m = Machine(program(), compat=compat)
    m.set_rtc(RtcTime(1, month, day, 23, 59, 59, 99))
    m.tick()
    assert (m.rtc.month, m.rtc.day) == after
    assert (m.rtc.hour, m.rtc.minute, m.rtc.second, m.rtc.hundredths) == (0, 0, 0, 0)


@pytest.mark.parametrize("compat", COMPATS)
def test_rtc_february_and_year(compat):
    assert month_length(2, 4, compat) == 29 and month_length(2, 5, compat) == 28
    m = Machine(program(), compat=compat)
    m.set_rtc(RtcTime(99, 12, month_length(12, 99, compat), 23, 59, 59, 99))
    m.tick()
    assert m.rtc == RtcTime(0, 1, 1)


# --- EVENT -------------------------------------------------------------------------------

@pytest.mark.parametrize("compat", COMPATS)
def test_event_records_code_and_time(make, compat):
    m = make(op("EVENT", 5, "I0", 1), op("EVENT", 15, "I1", 2), compat=compat)
    m.set_rtc(RtcTime(9, 3, 14, 15, 9, 26, 53))
    m.tick(250)
    result = m.scan()
    assert result.events == ()
    m.set_inputs(0b11)
    result = m.scan()
    stamp = RtcTime(9, 3, 14, 15, 9, 29, 3)
    assert result.events == (EventRecord(5, stamp, 250),)
    m.tick()
    m.set_inputs(0)
    result = m.scan()
    assert result.events == (EventRecord(15, RtcTime(9, 3, 14, 15, 9, 29, 4), 251),)
    assert m.events == (EventRecord(5, stamp, 250), result.events[0])
    m.clear_events()
    assert m.events == ()


def test_event_buffer_keeps_the_latest(make):
    m = make(op("EVENT", 1, "I0", 1))
    for n in range(EVENT_BUFFER_SIZE + 6):
        m.tick()
        pulse(m, 0)
    assert len(m.events) == EVENT_BUFFER_SIZE
    assert m.events[0].tick == 7 and m.events[-1].tick == EVENT_BUFFER_SIZE + 6


# --- MOVE --------------------------------------------------------------------------------

def test_move_emits_on_its_edge(make):
    m = make(op("MOVE", "I0", -1200, 32767, -90, 1), op("AND", "O0", "I0", "1L", "1L", "1L"))
    results = []
    for level in (0, 1, 1, 0, 1):
        m.set_inputs(level)
        results.append(m.scan())
    assert [len(r.moves) for r in results] == [0, 1, 0, 0, 1]
    assert results[1].moves == (MoveCommand(-1200, 32767, -90),)
    assert all(r.complete for r in results)
    assert results[1].outputs == 1             # the rest of the cycle ran


def test_move_level_edge_emits_every_cycle(make):
    m = make(op("MOVE", "I0", 1, 2, 3, 3))
    counts = []
    for _ in range(4):
        m.set_inputs(1)
        counts.append(len(m.scan().moves))
    assert counts == [0, 1, 1, 1]


def test_move_thesis_jumps_back_to_offset_0(make):
    # next(): case 0x0e: xprg=0 (L7414): the functions after MOVE and 0x0F never run.
    m = make(op("AND", "O0", "I0", "1L", "1L", "1L"), op("MOVE", "I0", 10, 20, 30, 1),
             op("AND", "O1", "I0", "1L", "1L", "1L"), compat="thesis")
    scan_with(m, 1)
    result = m.scan()
    assert not result.complete and result.outputs == 0 and m.outputs == 0
    assert m.level("O0") and not m.level("O1")
    m.set_inputs(0)
    assert m.scan().moves == ()
    m.set_inputs(1)
    assert m.scan().moves == (MoveCommand(10, 20, 30),)


# --- QRUN ---------------------------------------------------------------------------------

def test_qrun_stops_execution_not_time(make):
    m = make(op("TIMER", 1, 0, "I0", 1, 5), op("AND", "O0", "QRUN", "I0", "1L", "1L"),
             op("MOVE", "I0", 1, 1, 1, 3))
    scan_with(m, 1)
    scan_with(m, 1)
    assert m.outputs == 1
    m.running = False
    result = m.scan()
    assert not result.complete and result.moves == () and result.outputs == 1
    m.tick(5)
    assert m.timer(1) == 0
    m.running = True
    assert m.scan().complete and not m.level("YTMR1")


# --- Fig 4.5 -----------------------------------------------------------------------------

DOORBELL = (
    op("OR", "Y1", "I1", "I2", "I3", "0L"),
    op("FF", "Y2", "I0", "Y1", 0),
    op("TIMER", 16, 0, "I0", 1, 15),
    op("TIMER", 0, 0, "YTMR16", 2, 10),
    op("AND", "Y3", "YTMR0", "Y2", "1L", "1L"),
    op("MOVE", "Y3", 5000, 3500, 45, 1),
)


def run_doorbell(m: Machine, seconds: float, motion_at: float | None = None,
                 ring_at: float = 1.0) -> tuple[list[tuple[float, MoveCommand]], list[float]]:
    """Scan every 10 ms; ring I0 for 0.5 s at ``ring_at``; motion on I2 at ``motion_at``.
    Returns the MOVEs and the times Y3 rose, in seconds after the ring."""
    moves, y3_rises = [], []
    for t in range(int(seconds * 100)):
        now = t / 100
        ring = ring_at <= now < ring_at + 0.5
        motion = motion_at is not None and motion_at <= now < motion_at + 0.3
        m.set_inputs(int(ring) | int(motion) << 2)
        result = m.scan()
        moves += [(round(now - ring_at, 2), mv) for mv in result.moves]
        if m.edge("Y3") == 1:
            y3_rises.append(round(now - ring_at, 2))
        m.tick()
    return moves, y3_rises


@pytest.mark.parametrize("compat", COMPATS)
def test_fig_4_5_no_motion_drives_to_the_door(make, compat):
    m = make(*DOORBELL, compat=compat)
    moves, y3_rises = run_doorbell(m, 20.0)
    # rung at 1.00 s, just after a 1 s boundary: YTMR16 lasts exactly 15 s; its fall
    # triggers the 100 ms one-shot, which with Y2 still set raises Y3 once.
    assert moves == [(15.0, MoveCommand(5000, 3500, 45))]
    assert y3_rises == [15.0]
    assert not m.level("Y3")                   # the 100 ms pulse is over


@pytest.mark.parametrize("motion_at", [1.2, 8.0, 15.8])
def test_fig_4_5_motion_within_15_s_cancels(make, motion_at):
    m = make(*DOORBELL)
    moves, y3_rises = run_doorbell(m, 20.0, motion_at=motion_at)
    assert moves == [] and y3_rises == []


def test_fig_4_5_motion_after_the_move(make):
    m = make(*DOORBELL)
    moves, _ = run_doorbell(m, 20.0, motion_at=16.2)
    assert len(moves) == 1


def test_fig_4_5_unaligned_ring_one_shot(make):
    # rung at 1.95 s, 5 ticks before a 1 s boundary: the first 1 s quantum is short.
    m = make(*DOORBELL)
    moves, _ = run_doorbell(m, 20.0, ring_at=1.95)
    assert len(moves) == 1 and 14.0 < moves[0][0] <= 15.0


# --- malformed images --------------------------------------------------------------------

@pytest.mark.parametrize("image, offset", [
    (b"", 0),
    (b"\x0f", 0),                              # no read-inputs opcode
    (b"\x00", 1),                              # no end
    (b"\x00\x04\x40\x00\x00", 1),              # truncated AND
    (b"\x00\x14\x0f", 1),                      # unknown opcode
    (b"\x00\x04\x00\x00\x00\x00\x00\x0f", 2),  # AND into I0: read-only
    (b"\x00\x0f\x00", 2),                      # bytes after the end
    (b"\x00\x0a\x00\x01\x00\x01\x05\x0f", 5),  # OSC with EDGE = RISE
])
def test_malformed_images_refused(engine, image, offset):
    with pytest.raises(ProgramError) as err:
        Machine(image, engine=engine)
    assert err.value.offset == offset and err.value.reason


def test_bad_options():
    with pytest.raises(ValueError):
        Machine(program(), compat="literal")
    with pytest.raises(ValueError):
        Machine(program(), engine="jit")
    m = Machine(program())
    for call in (lambda: m.set_input(16, True), lambda: m.set_analog(8, 0),
                 lambda: m.set_analog(0, 256), lambda: m.set_inputs(0x10000)):
        with pytest.raises(ValueError):
            call()
    with pytest.raises(KeyError):
        m.value("Y96")


def exercise(m: Machine) -> None:
    for mask in (0, 0xFFFF, 0x5555, 0):
        m.set_inputs(mask)
        m.set_analog(0, mask & 0xFF)
        m.scan()
        m.tick(37)


@given(data=st.binary(max_size=64), compat=st.sampled_from(COMPATS),
       engine=st.sampled_from(ENGINES))
@settings(max_examples=300, deadline=None)
def test_fuzz_arbitrary_bytes(data, compat, engine):
    for image in (data, b"\x00" + data + b"\x0f"):
        try:
            m = Machine(image, compat=compat, engine=engine)
        except ProgramError as err:
            assert 0 <= err.offset <= max(len(image), isa.EEPROM_SIZE)
            continue
        exercise(m)


# --- compiled == interpreted --------------------------------------------------------------

POOL = ["I0", "I1", "I2", "NI0", "O0", "O1", "A0", "A1", "M0", "M1", "Y0", "Y1", "Y2",
        "YTMR0", "YTMR1", "YTMR8", "STATUS", "S0", "S1", "S3", "0L", "1L", "QRUN"]
IMMEDIATE = {
    isa.Kind.TIMER: st.sampled_from([0, 1, 8, 16]),
    isa.Kind.MODE: st.integers(0, 1),
    isa.Kind.EDGE: st.integers(0, 3),
    isa.Kind.PRIORITY: st.integers(0, 1),
    isa.Kind.EVENT: st.integers(0, 15),
    isa.Kind.IMM8: st.one_of(st.sampled_from([0, 1, 127, 128, 254, 255]), st.integers(0, 255)),
}
BYTE = st.one_of(st.sampled_from([0, 1, 127, 128, 254, 255]), st.integers(0, 255))


SPECS = sorted(isa.INSTRUCTIONS.values(), key=lambda s: s.opcode)


def fitting(names: list[str], slot: isa.OperandSpec) -> list[str]:
    return [n for n in names if slot.kind.accepts(RESOURCE_BY_NAME[n].kind)
            and (RESOURCE_BY_NAME[n].writable or not slot.writes)]


@st.composite
def instructions(draw, pool: list[str]) -> bytes:
    spec = draw(st.sampled_from(SPECS))
    values: list[int] = []
    for slot in spec.operands:
        if slot.kind.is_resource:
            names = fitting(pool, slot) or fitting(POOL, slot)
            values.append(RESOURCE_BY_NAME[draw(st.sampled_from(names))].index)
        elif spec.mnemonic == "TIMER" and slot.role == "K":
            values.append(draw(st.integers(1, 6)))
        elif spec.mnemonic == "TIMER" and slot.role == "EDGE" and values[1] == 1:
            values.append(draw(st.sampled_from([0, 3])))
        elif slot.role == "EDGE":
            values.append(draw(st.integers(slot.low, slot.high)))
        elif slot.kind in IMMEDIATE:
            values.append(draw(IMMEDIATE[slot.kind]))
        else:
            values.append(draw(st.integers(slot.low, slot.high)))
    return isa.encode_instruction(spec, values)


STEP = st.tuples(st.integers(0, 7), BYTE, BYTE,
                 st.sampled_from([0, 0, 1, 1, 3, 10, 150]), st.booleans())


@st.composite
def bodies(draw) -> list[bytes]:
    """Programs over a few resources each (a small pool makes the functions interact)."""
    pool = draw(st.lists(st.sampled_from(POOL), min_size=3, max_size=12, unique=True))
    return draw(st.lists(instructions(pool), min_size=1, max_size=24))


@given(body=bodies(),
       steps=st.lists(STEP, min_size=1, max_size=30), compat=st.sampled_from(COMPATS))
@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
def test_compiled_equals_interpreted(body, steps, compat):
    code = program(*body)
    compiled = Machine(code, compat=compat, engine="compiled")
    reference = Machine(code, compat=compat, engine="interpreted")
    for mask, a0, a1, ticks, stop in steps:
        for m in (compiled, reference):
            m.set_inputs(mask)
            m.set_analog(0, a0)
            m.set_analog(1, a1)
            m.running = not (stop and mask == 7)
            m.tick(ticks)
        assert compiled.scan() == reference.scan(), compiled.compiled.source
        assert compiled.snapshot() == reference.snapshot(), compiled.compiled.source


def test_compiled_source_is_readable():
    m = Machine(program(*DOORBELL))
    source = m.compiled.source
    assert source.startswith("def scan(")
    assert "# 0018 AND Y3,YTMR0,Y2,1L,1L" in source
    assert "r[210]" not in source              # 1L folded away
