"""What a receiver whose UART is set differently from the line actually reads.

``garble(data, tx, rx)`` answers: the transmitter sends ``data`` back to back with ``tx``
settings; the receiving program configured its UART with ``rx``; which bytes does it read?
The answer is computed physically, from the line waveform, with integer time so it is exact
and platform independent (1.5 stop bits included).

Transmitter (the asynchronous character format of 16550-family UARTs): each character is
a start bit (0), ``bytesize`` data bits LSB first, a parity bit unless the parity is ``N``
(E: even count of ones over data and parity; O: odd; M: always 1; S: always 0) and
``stopbits`` stop bits (1). Before the first and after the last character the line idles
at 1, forever.

Receiver (the classic 16x-oversampling UART, idealised to exact sample points):

1. From the current time, hunt the next falling edge (1 -> 0). An edge exactly at the
   current time counts.
2. Half an rx bit after the edge the line must still be 0, otherwise the edge was a glitch:
   hunt again from that check point.
3. Sample data bit ``k`` at the centre of its cell, ``edge + (k + 1.5) / rx.baud``, then the
   parity bit (unless rx parity is ``N``), then the first stop bit at its centre. A stop bit
   sampled 0 is a framing error; a parity bit that differs from what rx parity expects is a
   parity error. A sample that falls exactly on a bit boundary reads the new bit.
4. Hunt the next edge from the first stop bit's centre, as real UARTs do (they do not wait
   out the stop period, which is what lets them track a slightly faster sender).

Each received character is delivered as its data value (``rx.bytesize`` bits), except that a
character with a framing or parity error is delivered as 0x00. That is what Linux's n_tty
delivers in raw mode with ``INPCK`` set and ``IGNPAR`` and ``PARMRK`` clear
(``n_tty_receive_parity_error`` in drivers/tty/n_tty.c: it queues ``'\\0'`` for a character
the driver flagged ``TTY_PARITY`` or ``TTY_FRAME``). With ``INPCK`` clear the serial
drivers do not flag these errors at all (8250 ``read_status_mask`` holds ``UART_LSR_PE |
UART_LSR_FE`` only under ``INPCK``) and the sampled data bits pass unchanged; pyserial clears
``INPCK`` when it opens a port, so ``inpck=False`` models a pyserial reader.
"""

from __future__ import annotations

from bisect import bisect_left, bisect_right
from dataclasses import dataclass
from math import lcm

from core.line import LineSettings


def garble(data: bytes, tx: LineSettings, rx: LineSettings, *, inpck: bool = True) -> bytes:
    """The bytes a receiver set to ``rx`` reads when ``data`` is sent with ``tx``.

    ``inpck`` selects what a character with a framing or parity error becomes: 0x00
    (``True``) or its sampled data bits (``False``); see the module docstring.
    """
    if tx == rx:
        return _masked(data, rx.bytesize)
    return _simulate(data, tx, rx, inpck=inpck)


def mismatch(a: LineSettings, b: LineSettings) -> list[str]:
    """Human-readable differences between two settings, e.g. ``["baud 19200 != 9600"]``."""
    diffs = []
    for name in ("baud", "bytesize", "parity", "stopbits"):
        x, y = getattr(a, name), getattr(b, name)
        if x != y:
            diffs.append(f"{name} {_show(x)} != {_show(y)}")
    return diffs


def _show(value: object) -> str:
    # stopbits may be 2.0 or 1.5: print them the way LineSettings.__str__ does
    return f"{value:g}" if isinstance(value, float) else str(value)


def _masked(data: bytes, bytesize: int) -> bytes:
    mask = (1 << bytesize) - 1
    return bytes(data) if mask == 0xFF else bytes(b & mask for b in data)


def _parity_bit(value: int, bytesize: int, parity: str) -> int:
    ones = bin(value & ((1 << bytesize) - 1)).count("1") & 1
    return {"E": ones, "O": ones ^ 1, "M": 1, "S": 0}[parity]


@dataclass(frozen=True, slots=True)
class _Wave:
    """A piecewise-constant line level over integer ticks.

    Run ``i`` has level ``levels[i]`` from ``starts[i]`` to the next start; the last run is
    the idle 1 and lasts forever; before tick 0 the line is idle. Adjacent runs differ, so
    every 0-run begins with a falling edge; ``falls`` lists those starts.
    """

    starts: tuple[int, ...]
    levels: tuple[int, ...]
    falls: tuple[int, ...]

    def level(self, t: int) -> int:
        i = bisect_right(self.starts, t) - 1
        return 1 if i < 0 else self.levels[i]

    def next_fall(self, t: int) -> int | None:
        i = bisect_left(self.falls, t)
        return self.falls[i] if i < len(self.falls) else None


def _transmit(data: bytes, tx: LineSettings, tx_half: int) -> _Wave:
    """The waveform of ``data`` sent back to back; ``tx_half`` is half a tx bit in ticks."""
    bit = 2 * tx_half
    stop = round(2 * tx.stopbits) * tx_half  # 1.5 stop bits = 3 half bits
    starts: list[int] = []
    levels: list[int] = []
    t = 0

    def run(level: int, length: int) -> None:
        nonlocal t
        if not levels or levels[-1] != level:
            starts.append(t)
            levels.append(level)
        t += length

    for byte in data:
        run(0, bit)
        for k in range(tx.bytesize):
            run((byte >> k) & 1, bit)
        if tx.parity != "N":
            run(_parity_bit(byte, tx.bytesize, tx.parity), bit)
        run(1, stop)
    falls = tuple(s for s, v in zip(starts, levels) if v == 0)
    return _Wave(tuple(starts), tuple(levels), falls)


def _receive(wave: _Wave, rx: LineSettings, rx_half: int, *, inpck: bool) -> bytes:
    """Run the receiver of the module docstring over ``wave``; ``rx_half`` in ticks."""
    out = bytearray()
    t = 0
    while (edge := wave.next_fall(t)) is not None:
        if wave.level(edge + rx_half) != 0:
            t = edge + rx_half  # glitch: shorter than half an rx bit
            continue

        def centre(k: int) -> int:
            return edge + (2 * k + 3) * rx_half  # (k + 1.5) rx bits after the edge

        value = sum(wave.level(centre(k)) << k for k in range(rx.bytesize))
        cell = rx.bytesize
        good = True
        if rx.parity != "N":
            good = wave.level(centre(cell)) == _parity_bit(value, rx.bytesize, rx.parity)
            cell += 1
        good = good and wave.level(centre(cell)) == 1
        out.append(value if good or not inpck else 0)
        t = centre(cell)
    return bytes(out)


def _simulate(data: bytes, tx: LineSettings, rx: LineSettings, *, inpck: bool = True) -> bytes:
    """``garble`` without its ``tx == rx`` shortcut."""
    # One tick = 1 / (2 * lcm(bauds)) s makes every half bit of both sides a whole number.
    ticks = lcm(tx.baud, rx.baud)
    wave = _transmit(data, tx, ticks // tx.baud)
    return _receive(wave, rx, ticks // rx.baud, inpck=inpck)
