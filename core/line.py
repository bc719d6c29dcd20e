"""Serial line settings shared by the whole bench: baud, frame shape, character time.

A character on an asynchronous serial line is one start bit, ``bytesize`` data bits
(LSB first), an optional parity bit and ``stopbits`` stop bits; its duration is that many
bit times (the rule pyserial's ``loop://`` and pymodbus' inter-frame gap both use).
"""

from __future__ import annotations

from dataclasses import dataclass

PARITIES = ("N", "E", "O", "M", "S")
BYTESIZES = (5, 6, 7, 8)
STOPBITS = (1, 1.5, 2)


@dataclass(frozen=True, slots=True)
class LineSettings:
    """Baud rate and frame shape of one serial line (default 9600 8N1)."""

    baud: int = 9600
    bytesize: int = 8
    parity: str = "N"
    stopbits: float = 1

    def __post_init__(self) -> None:
        if self.baud <= 0:
            raise ValueError(f"baud must be positive, not {self.baud}")
        if self.bytesize not in BYTESIZES:
            raise ValueError(f"bytesize must be one of {BYTESIZES}, not {self.bytesize}")
        if self.parity not in PARITIES:
            raise ValueError(f"parity must be one of {PARITIES}, not {self.parity!r}")
        if self.stopbits not in STOPBITS:
            raise ValueError(f"stopbits must be one of {STOPBITS}, not {self.stopbits}")

    @property
    def bits_per_char(self) -> float:
        """Start + data + parity + stop bits."""
        return 1 + self.bytesize + (self.parity != "N") + self.stopbits

    @property
    def char_time(self) -> float:
        """Seconds one character occupies the line."""
        return self.bits_per_char / self.baud

    def __str__(self) -> str:
        stop = int(self.stopbits) if self.stopbits != 1.5 else 1.5
        return f"{self.baud} {self.bytesize}{self.parity}{stop}"
