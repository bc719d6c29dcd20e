"""The protocols a wire may be decoded as: an explicit table, one row per codec module.

Adding a protocol means adding its row here (nothing registers itself on import), so the
table is the complete list the sniffer and the wiring checks can offer.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from wires import arcos, dle, dtmf, modbus_rtu, pn532, radio, raw
from wires.base import Decoder


@dataclass(frozen=True, slots=True)
class ProtocolInfo:
    """One codec: how to make its decoder and how to describe its frames."""

    name: str
    description: str
    decoder: Callable[[], Decoder[Any]]
    annotate: Callable[[Any], str]


PROTOCOLS: dict[str, ProtocolInfo] = {
    "raw": ProtocolInfo(
        name="raw",
        description="no known protocol: one chunk per burst, shown as hex and ASCII",
        decoder=raw.RawDecoder,
        annotate=raw.annotate,
    ),
    "arcos": ProtocolInfo(
        name="arcos",
        description="Pioneer ARCOS SIP protocol",
        decoder=arcos.PacketDecoder,
        annotate=arcos.annotate,
    ),
    "radio": ProtocolInfo(
        name="radio",
        description="PRA radio link: DLE frames (10 02 10 10 ... 10 03) carrying pheromone "
                    "queries and ground commands",
        decoder=dle.DleDecoder,
        annotate=radio.annotate,
    ),
    "modbus": ProtocolInfo(
        name="modbus",
        description="MODBUS RTU: CRC-16 frames found by the function code's length table",
        decoder=modbus_rtu.RtuDecoder,
        annotate=modbus_rtu.annotate,
    ),
    "strobe": ProtocolInfo(
        name="strobe",
        description="DTMF beacon strobe line: A5 (request) / 5A (reply) frames with CRC-8/MAXIM",
        decoder=dtmf.StrobeDecoder,
        annotate=dtmf.annotate,
    ),
    "dtmf": ProtocolInfo(
        name="dtmf",
        description="DTMF receiver board: 11-byte D7 detection frames (MT8870 code, ITD, dt)",
        decoder=dtmf.DetectionDecoder,
        annotate=dtmf.annotate,
    ),
    "pn532": ProtocolInfo(
        name="pn532",
        description="NXP PN532 NFC reader HSU link: 00 00 FF LEN LCS D4/D5 ... DCS 00 frames "
                    "(normal and extended), ACK/NACK and error frames, both directions",
        decoder=pn532.Pn532Decoder,
        annotate=pn532.annotate,
    ),
}


def get(name: str) -> ProtocolInfo:
    """The row for ``name``; ``KeyError`` naming the known protocols otherwise."""
    try:
        return PROTOCOLS[name]
    except KeyError:
        raise KeyError(f"unknown protocol {name!r} (known: {', '.join(sorted(PROTOCOLS))})") \
            from None
