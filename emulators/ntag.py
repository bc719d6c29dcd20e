"""An NXP NTAG213/215/216 tag's memory and its Type 2 commands (READ, WRITE, GET_VERSION).

Memory map (NTAG213/215/216 datasheet, memory organisation; NFC Forum Type 2 tag)::

    page 0       UID0 UID1 UID2 BCC0     BCC0 = 0x88 ^ UID0 ^ UID1 ^ UID2
    page 1       UID3 UID4 UID5 UID6
    page 2       BCC1 INT  LOCK0 LOCK1   BCC1 = UID3 ^ UID4 ^ UID5 ^ UID6, INT = 0x48
    page 3       CC (E1 10 <size/8> 00)
    page 4 …     user memory (NDEF TLVs)
    last 5       dynamic lock, CFG0, CFG1, PWD, PACK

The configuration pages hold the typical factory values (dynamic lock ``00 00 00 BD``,
CFG0 ``04 00 00 FF`` = mirror off, AUTH0 FF: no password protection, CFG1 ``00 05 00 00``);
PWD and PACK read back as zeros, as on a real tag. These values are the commonly dumped
factory state, not guaranteed bit-exact for every production lot.

Behaviour (as in the tag's datasheet command set; ChameleonMini ``NTAG21x.c`` behaves alike):
READ of a page past the last one is a NAK; a READ near the end wraps around to page 0. WRITE
is accepted for user memory only (page 4 to the last user page): this emulator refuses
pages 2 and 3 (lock bytes, one-time-programmable CC) and the configuration pages with a NAK,
so a client cannot brick or lock a world's tag by accident.
"""

from __future__ import annotations

from typing import Any

from wires.pn532 import NTAG_CC, NTAG_PAGES, NTAG_VERSIONS

MODELS = ("ntag213", "ntag215", "ntag216")
# Typical factory content of the last five pages (dynamic lock, CFG0, CFG1, PWD, PACK)
CONFIG_PAGES = (b"\x00\x00\x00\xbd", b"\x04\x00\x00\xff", b"\x00\x05\x00\x00",
                b"\x00\x00\x00\x00", b"\x00\x00\x00\x00")
# Factory user memory start (NTAG213: Lock-Control TLV + empty NDEF TLV; 215/216: empty NDEF)
FACTORY_MEMORY = {"ntag213": bytes.fromhex("0103A00C340300FE"),
                  "ntag215": bytes.fromhex("0300FE00"),
                  "ntag216": bytes.fromhex("0300FE00")}


def parse_uid(text: str) -> bytes:
    """A 7-byte NFCID1 (the NTAG21x's UID) from 14 hex digits; ValueError otherwise."""
    try:
        raw = bytes.fromhex(text)
    except ValueError:
        raw = b""
    if len(raw) != 7:
        raise ValueError(f"{text!r} is not a 7-byte uid (14 hex digits)")
    return raw


def check_model(model: Any) -> str:
    if model not in MODELS:
        raise ValueError(f"unknown tag model {model!r} (expected one of {', '.join(MODELS)})")
    return model


def user_pages(model: str) -> int:
    """How many pages of user memory (from page 4) the model has."""
    return NTAG_PAGES[check_model(model)] - 4 - len(CONFIG_PAGES)


class Ntag:
    """One tag: ``model``, 7-byte ``uid`` (UID0 0x04 for NXP), ``pages`` (the whole memory).

    ``memory`` (optional) is the user memory from page 4 (shorter: the rest is zeros)."""

    def __init__(self, uid: bytes, model: str = "ntag213", memory: bytes | None = None) -> None:
        self.model = check_model(model)
        uid = bytes(uid)
        if len(uid) != 7:
            raise ValueError(f"an NTAG UID has 7 bytes, got {len(uid)}")
        self.uid = uid
        self.count = NTAG_PAGES[model]
        self.last_user = self.count - len(CONFIG_PAGES) - 1
        p = bytearray(self.count * 4)
        u = uid
        p[0:4] = bytes((u[0], u[1], u[2], 0x88 ^ u[0] ^ u[1] ^ u[2]))
        p[4:8] = u[3:7]
        p[8:12] = bytes((u[3] ^ u[4] ^ u[5] ^ u[6], 0x48, 0x00, 0x00))
        p[12:16] = bytes(NTAG_CC[model])
        for i, cfg in enumerate(CONFIG_PAGES):
            at = (self.last_user + 1 + i) * 4
            p[at:at + 4] = cfg
        self.pages = p
        self.dirty = False
        self.user_memory = FACTORY_MEMORY[model] if memory is None else memory

    @classmethod
    def from_floor_tag(cls, tag: Any, uid: bytes, model: str = "ntag213") -> Ntag:
        """A tag whose user memory holds a :class:`wires.floortag.FloorTag`'s record."""
        from wires.floortag import user_memory
        return cls(uid, model, user_memory(tag, model))

    @property
    def user_memory(self) -> bytes:
        """Pages 4 … last user page."""
        return bytes(self.pages[16:(self.last_user + 1) * 4])

    @user_memory.setter
    def user_memory(self, data: bytes) -> None:
        size = (self.last_user - 3) * 4
        data = bytes(data)
        if len(data) > size:
            raise ValueError(f"{self.model} has {size} bytes of user memory, got {len(data)}")
        self.pages[16:16 + size] = data + bytes(size - len(data))

    def read(self, page: int) -> bytes | None:
        """READ (0x30): 16 bytes from ``page`` (wrapping past the last page); None = NAK."""
        if not 0 <= page < self.count:
            return None
        out = bytearray()
        for i in range(4):
            at = (page + i) % self.count * 4
            out += self.pages[at:at + 4]
        return bytes(out)

    def write(self, page: int, data: bytes) -> bool:
        """WRITE (0xA2) of one 4-byte page; False = NAK (read-only or no such page)."""
        if len(data) != 4 or not 4 <= page <= self.last_user:
            return False
        self.pages[page * 4:page * 4 + 4] = data
        self.dirty = True
        return True

    def get_version(self) -> bytes:
        """GET_VERSION (0x60): the 8 bytes identifying the model."""
        return bytes(NTAG_VERSIONS[self.model])

    def __repr__(self) -> str:
        return f"Ntag({self.uid.hex().upper()}, {self.model})"
