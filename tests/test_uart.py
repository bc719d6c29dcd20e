"""bench.uart: garbling by mismatched line settings.

Every golden vector below is worked out by hand in its comment. Notation: time is counted
in tx bit times from the first start bit; "cell i" is tx bit i, covering [i, i+1); a sample
at a cell boundary reads the later cell. An 8N1 character occupies cells 0 (start),
1..8 (d0..d7) and 9 (stop); the next character starts at cell 10.
"""

from __future__ import annotations

from fractions import Fraction
from math import ceil

import pytest
from hypothesis import given, settings, strategies as st

from core.line import BYTESIZES, PARITIES, STOPBITS, LineSettings
from bench.uart import _simulate, garble, mismatch

pytestmark = pytest.mark.timeout(60)

L = LineSettings


# -- golden vectors ---------------------------------------------------------------------

def test_fast_sender_slow_receiver() -> None:
    # 0x00 at 19200 into a 9600 receiver: one rx bit = 2 tx bits.
    # Edge at 0; start check at 1 (cell 1 = d0 = 0): good.
    # Data samples at 3,5,7,9,11,13,15,17: cells 3,5,7 are data (0), cell 9 is the stop
    # bit (1), 11..17 are idle (1) -> bits 0,0,0,1,1,1,1,1 LSB first -> 0xF8.
    # Stop sample at 19: idle = 1, no framing error.
    assert garble(b"\x00", L(19200), L(9600)) == b"\xf8"


def test_slow_sender_fast_receiver_splits_a_character() -> None:
    # 0x7F at 9600 into a 19200 receiver: one rx bit = 0.5 tx bit.
    # Cells: 0 start=0, 1..7 = d0..d6 = 1, 8 = d7 = 0, 9 stop = 1. Falling edges at 0, 8.
    # rx char 1: edge 0, check 0.25 -> 0. Samples 0.75,1.25,...,4.25 -> cells 0,1,1,2,2,3,3,4
    #   -> 0,1,1,1,1,1,1,1 -> 0xFE. Stop at 4.75 -> cell 4 = 1: good. Hunt from 4.75.
    # rx char 2: edge 8, check 8.25 -> 0. Samples 8.75 -> cell 8 = 0, 9.25..12.25 -> 1
    #   -> 0xFE. Stop at 12.75 -> idle: good.
    assert garble(b"\x7f", L(9600), L(19200)) == b"\xfe\xfe"


def test_slow_sender_fast_receiver_with_framing_error() -> None:
    # 0x55 at 9600 into 19200. Cells: 0:0, 1:1, 2:0, 3:1, 4:0, 5:1, 6:0, 7:1, 8:0, 9:1
    # (d0..d7 = 1,0,1,0,1,0,1,0). Falling edges at 0, 2, 4, 6, 8.
    # rx char 1: edge 0; samples 0.75..4.25 -> cells 0,1,1,2,2,3,3,4 -> 0,1,1,0,0,1,1,0
    #   -> 0x66; stop at 4.75 -> cell 4 = 0: framing error -> 0x00. Hunt from 4.75.
    # rx char 2: edge 6; check 6.25 -> 0; samples 6.75..10.25 -> cells 6,7,7,8,8,9,9,idle
    #   -> 0,1,1,0,0,1,1,1 -> 0xE6; stop at 10.75 -> idle: good.
    assert garble(b"\x55", L(9600), L(19200)) == b"\x00\xe6"
    # Without INPCK the framing error is not flagged and the sampled bits pass.
    assert garble(b"\x55", L(9600), L(19200), inpck=False) == b"\x66\xe6"


def test_8n1_into_7e1_receiver() -> None:
    # Same baud. rx 7E1 reads d0..d6 from cells 1..7, its parity bit from cell 8 (= d7)
    # and its stop bit from cell 9 (the real stop, 1); hunts from 9.5, next edge is at 10.
    # 'A' 0x41: low 7 bits 0x41 have 2 ones, d7 = 0 -> even total: good -> 0x41.
    # 'C' 0x43: low 7 bits 0x43 have 3 ones, d7 = 0 -> odd total: parity error -> 0x00.
    # 0xC3: low 7 bits 0x43 have 3 ones, d7 = 1 -> even total: good -> 0x43 'C'.
    assert garble(b"AC\xc3", L(9600), L(9600, 7, "E")) == b"A\x00C"
    assert garble(b"AC\xc3", L(9600), L(9600, 7, "E"), inpck=False) == b"ACC"


def test_8n1_into_8e1_receiver_parity_error() -> None:
    # Same baud. rx 8E1 reads d0..d7 from cells 1..8, parity from cell 9 (tx stop = 1),
    # stop from cell 10 (idle = 1).
    # 0x03 has 2 ones, + parity 1 = odd: parity error -> 0x00.
    # 0x01 has 1 one, + parity 1 = even: good -> 0x01.
    assert garble(b"\x03", L(9600), L(9600, 8, "E")) == b"\x00"
    assert garble(b"\x01", L(9600), L(9600, 8, "E")) == b"\x01"


def test_mark_and_space_receivers() -> None:
    # Same baud, one 8N1 char: the rx parity sample lands on the tx stop bit (1), which
    # mark parity expects and space parity rejects.
    assert garble(b"\x5a", L(9600), L(9600, 8, "M")) == b"\x5a"
    assert garble(b"\x5a", L(9600), L(9600, 8, "S")) == b"\x00"


def test_7n1_into_8n1_framing_error_then_resync() -> None:
    # Same baud, 0x05 0x05 sent 7N1 (9 cells a char). Char 1: cell 0 start, cells 1..7 =
    # d0..d6 = 1,0,1,0,0,0,0, cell 8 stop. Char 2: cell 9 start, cells 10..16 = 1,0,1,0,0,0,0,
    # cell 17 stop, then idle. Falling edges at 0, 2, 4, 9, 11, 13.
    # rx char 1: cells 1..8 -> 1,0,1,0,0,0,0,1 -> 0x85; stop at 9.5 -> cell 9 = 0 (char 2's
    #   start bit): framing error -> 0x00. Hunt from 9.5: next edge is 11.
    # rx char 2: check 11.5 -> 0; cells 12..19 -> 1,0,0,0,0,1,1,1 -> 0xE1; stop at 20.5 ->
    #   idle: good.
    assert garble(b"\x05\x05", L(9600, 7), L(9600)) == b"\x00\xe1"
    assert garble(b"\x05\x05", L(9600, 7), L(9600), inpck=False) == b"\x85\xe1"


def test_two_bytes_collapse_into_one() -> None:
    # 0x00 0x00 at 19200 into 9600. Cells 0..8 = 0, 9 = 1 (stop), 10..18 = 0, 19 = 1, idle.
    # Edge 0, check 1 -> 0. Samples 3,5,7 -> 0; 9 -> 1; 11,13,15,17 -> 0 -> 0x08.
    # Stop at 19 -> cell 19 = 1: good. Hunt from 19: the edge at 10 is behind, none left.
    assert garble(b"\x00\x00", L(19200), L(9600)) == b"\x08"


def test_one_and_a_half_stop_bits() -> None:
    # As above, but sent 8N1.5: char 2's zeros now cover [10.5, 19.5).
    # Samples 3,5,7 -> 0; 9 -> 1 (stop, [9, 10.5)); 11..17 -> 0 -> 0x08; stop sample at 19
    # falls in [10.5, 19.5) -> 0: framing error -> 0x00. No edge at or after 19.
    assert garble(b"\x00\x00", L(19200, stopbits=1.5), L(9600)) == b"\x00"
    assert garble(b"\x00\x00", L(19200, stopbits=1.5), L(9600), inpck=False) == b"\x08"


def test_sample_on_an_edge_reads_the_new_bit_and_the_edge_still_counts() -> None:
    # "AA" at 20000 into 19000: one rx bit = 20/19 tx bit. Char 1: cell 0 start, cells 1..8
    # = d0..d7 of 0x41 = 1,0,0,0,0,0,1,0, cell 9 stop; char 2 the same from cell 10.
    # rx char 1: check at 10/19 -> cell 0. Data sample k at (k + 1.5) * 20/19 = 1.58, 2.63,
    #   3.68, 4.74, 5.79, 6.84, 7.89, 8.95 -> cells 1..8 -> 0x41. Stop at 9.5 * 20/19 = 10
    #   exactly: the boundary reads cell 10, char 2's start bit (0): framing error -> 0x00.
    # The hunt resumes at 10 and the falling edge at 10 counts: rx char 2 repeats the same
    #   arithmetic from 10 -> 0x41, stop at 20 -> idle: good.
    assert garble(b"AA", L(20000), L(19000)) == b"\x00A"
    assert garble(b"AA", L(20000), L(19000), inpck=False) == b"AA"


def test_short_pulse_is_a_glitch() -> None:
    # 0xFF at 19200 into 4800: the only low cell is the start bit [0, 1); the start check
    # half an rx bit (2 tx bits) later reads 1 -> glitch, and no edge follows.
    assert garble(b"\xff", L(19200), L(4800)) == b""


def test_receiver_checks_only_the_first_stop_bit() -> None:
    # 8N1 into 8N2 at the same baud: the stop sample at 9.5 reads the one stop bit, the
    # hunt from 9.5 finds the next start at 10: every byte survives.
    assert garble(b"\x12\x34\xff", L(9600), L(9600, stopbits=2)) == b"\x12\x34\xff"


def test_transmitter_parity_seen_as_stop_bit() -> None:
    # 8O1 into 8N1, same baud: rx takes cell 9 (the tx parity bit) as its stop bit.
    # 0x00: odd parity bit = 1 -> good -> 0x00. 0x01: parity bit = 0 -> framing error.
    assert garble(b"\x00", L(9600, 8, "O"), L(9600)) == b"\x00"
    assert garble(b"\x01", L(9600, 8, "O"), L(9600), inpck=False) == b"\x01"
    assert garble(b"\x01", L(9600, 8, "O"), L(9600)) == b"\x00"


def test_same_settings_mask_small_bytesizes() -> None:
    assert garble(b"\xff\x41", L(9600, 7), L(9600, 7)) == b"\x7f\x41"
    assert _simulate(b"\xff\x41", L(9600, 7), L(9600, 7)) == b"\x7f\x41"


def test_empty() -> None:
    assert garble(b"", L(19200), L(9600)) == b""


def test_mismatch() -> None:
    assert mismatch(L(), L()) == []
    assert mismatch(L(19200, 8, "E"), L(9600)) == ["baud 19200 != 9600", "parity E != N"]
    assert mismatch(L(9600, 7, stopbits=1.5), L(9600, 8, stopbits=2)) == [
        "bytesize 7 != 8", "stopbits 1.5 != 2"]


# -- properties -------------------------------------------------------------------------

bauds = st.sampled_from([110, 300, 1200, 2400, 4800, 9600, 19200, 38400, 57600, 115200,
                         1_000_000]) | st.integers(1, 5_000_000)
line_settings = st.builds(L, baud=bauds, bytesize=st.sampled_from(BYTESIZES),
                          parity=st.sampled_from(PARITIES), stopbits=st.sampled_from(STOPBITS))
payloads = st.binary(max_size=48)
PROPS = settings(max_examples=500, deadline=None)


def _bound(n: int, tx: LineSettings, rx: LineSettings) -> int:
    """An upper bound on ``len(garble(data, tx, rx))`` for ``len(data) == n``.

    Edges: every received character consumes its own falling edge (the hunt restarts after
    it). A tx character has its start edge plus at most one edge per disjoint (1, 0) pair
    among its ``m`` data and parity bits: at most ``1 + m // 2``.
    Time: successive received characters start at least one rx span apart (edge to first
    stop centre: ``bytesize + parity + 1.5`` rx bits) and every edge lies before the end
    ``D`` of the waveform, so there are at most ``ceil(D / span)``; this is never more than
    ``n * ceil(tx.char_time / span)``.
    """
    m = tx.bytesize + (tx.parity != "N")
    by_edges = n * (1 + m // 2)
    duration = n * Fraction(tx.bits_per_char) / tx.baud
    span = (rx.bytesize + (rx.parity != "N") + Fraction(3, 2)) / rx.baud
    return min(by_edges, ceil(duration / span))


@PROPS
@given(payloads, line_settings, line_settings)
def test_any_input_gives_bounded_valid_output(data: bytes, tx: LineSettings,
                                              rx: LineSettings) -> None:
    out = garble(data, tx, rx)
    assert isinstance(out, bytes)
    assert all(b < 1 << rx.bytesize for b in out)
    assert len(out) <= _bound(len(data), tx, rx)


@PROPS
@given(payloads, line_settings)
def test_identical_settings_round_trip_through_the_simulation(data: bytes,
                                                              s: LineSettings) -> None:
    mask = (1 << s.bytesize) - 1
    expected = bytes(b & mask for b in data)
    assert _simulate(data, s, s) == expected
    assert _simulate(data, s, s, inpck=False) == expected
    assert garble(data, s, s) == expected
    if s.bytesize == 8:
        assert garble(data, s, s) == data


@PROPS
@given(payloads, line_settings, line_settings)
def test_deterministic_and_inpck_only_zeroes(data: bytes, tx: LineSettings,
                                             rx: LineSettings) -> None:
    checked = garble(data, tx, rx)
    assert garble(data, tx, rx) == checked
    unchecked = garble(data, tx, rx, inpck=False)
    assert len(unchecked) == len(checked)
    assert all(c in (u, 0) for c, u in zip(checked, unchecked))


@PROPS
@given(payloads, line_settings)
def test_receiver_stop_bits_do_not_matter(data: bytes, s: LineSettings) -> None:
    # The receiver samples only the first stop bit.
    for stop in STOPBITS:
        rx = L(s.baud, s.bytesize, s.parity, stop)
        assert garble(data, s, rx) == garble(data, s, s)
