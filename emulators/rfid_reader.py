"""An NXP PN532 NFC reader in HSU mode (115200 8N1) over NTAG21x floor tags (thesis 3.5.2).

Kind ``rfid_reader``: one reader antenna at ``offset`` (mm, robot frame, +y left) on the
robot ``robot``; the tags are the world's ``tags:`` (:mod:`emulators.tag_world`). The host
protocol follows NXP UM0701-02 (PN532 User Manual) as implemented by its clients (nfcpy
1.0.4 ``clf/pn53x.py``/``clf/pn532.py``, Adafruit_CircuitPython_PN532
``adafruit_pn532.py``/``uart.py``, libnfc ``chips/pn53x.c``/``drivers/pn532_uart.c``):

* bytes before a start code ``00 FF`` (wake-up 0x55s, long preambles) are ignored; replies
  carry exactly one 0x00 preamble;
* every well-framed command is acknowledged (``00 00 FF 00 FF 00``, after ``ack_delay``),
  then answered; a host ACK aborts a pending answer, and so does a new command; a NACK
  makes the reader send its last answer again;
* a frame with a bad LCS/DCS is ignored (``bad_frame: error`` answers it with the error
  frame instead); a well-framed command the reader does not know, or one with malformed
  parameters, is acknowledged and answered with the error frame ``00 00 FF 01 FF 7F 81 00``.

See ``docs/rfid_reader.md`` for the command set, the timing and what was chosen where the
manual's behaviour is not known.
"""

from __future__ import annotations

import math
from typing import Any

from emulators.base import Device, fault_switches
from wires import pn532 as p
from wires.pn532 import ErrorFrame, InfoFrame, crc_a, encode

#: Registers a fresh chip answers with something other than 00 (CIU_TxMode, CIU_RxMode:
#: CRC generation/check enabled; CIU_TxAuto 0x40 as nfcpy reads it back)
REGISTER_DEFAULTS = {0x6302: 0x80, 0x6303: 0x80, 0x6305: 0x40}
CIU_TX_MODE, CIU_RX_MODE, CIU_TX_CONTROL, CIU_FIFO_DATA = 0x6302, 0x6303, 0x6304, 0x6339
#: Fault switches (option ``fault``): a chip that breaks the rules, for the conformance
#: suite's own tests (docs/rfid_reader.md, "Fault switches")
FAULTS = {
    "no_abort": "a host ACK does not cancel the pending response",
    "keep_crc": "InCommunicateThru always returns the tag's CRC_A",
}
REQA = 0x26
FOREVER = 0xFF
SENS_RES, SEL_RES = b"\x00\x44", 0x00  # NTAG21x ATQA 0x0044 as the PN532 reports it, SAK 00
NTAG_FAST_READ, NTAG_HALT = 0x3A, 0x50


class Pn532Device(Device):
    defaults = {
        "robot": "robot",
        "offset": [0.0, 150.0],  # antenna in the robot frame, mm (+y left)
        "field_radius": 30.0,  # mm: a tag whose centre is this close is in the field
        "model": "ntag213",  # model of a ``fixed`` tag that is not in the world
        "ack_delay": 0.001,  # s from the command's end to the ACK
        "activation_delay": 0.02,  # s for a successful InListPassiveTarget
        "retry_cost": 0.01,  # s per passive activation attempt without a tag
        "exchange_delay": 0.003,  # s per tag command (InDataExchange, InCommunicateThru)
        "nak_status": p.STATUS_AUTHENTICATION,  # InDataExchange status for a tag's NAK
        "fixed": None,  # uid hex of a tag that is always in the field (standalone)
        "bad_frame": "ignore",  # ignore | error: what a bad checksum gets
        "save": True,  # rewrite the world's tag file with what clients wrote, at detach
        "fault": [],  # fault switches (FAULTS; docs/rfid_reader.md), none by default
    }

    def __init__(self, options=None, world=None, seed: int = 0) -> None:
        super().__init__(options, world, seed)
        o = self.options
        self.faults = fault_switches(o["fault"], FAULTS, "rfid_reader")
        off = o["offset"]
        if not (isinstance(off, (list, tuple)) and len(off) == 2
                and all(isinstance(v, (int, float)) for v in off)):
            raise ValueError(f"rfid_reader: offset must be [x, y] mm, got {off!r}")
        self.offset = (float(off[0]), float(off[1]))
        if o["bad_frame"] not in ("ignore", "error"):
            raise ValueError(f"rfid_reader: bad_frame must be ignore or error, got "
                             f"{o['bad_frame']!r}")
        for key in ("field_radius", "ack_delay", "activation_delay", "retry_cost",
                    "exchange_delay"):
            if not isinstance(o[key], (int, float)) or not o[key] >= 0:
                raise ValueError(f"rfid_reader: {key} must be a number >= 0, got {o[key]!r}")
        if type(o["nak_status"]) is not int or not 0 <= o["nak_status"] <= 0x3F:
            raise ValueError(f"rfid_reader: nak_status must be 0..63, got {o['nak_status']!r}")
        from emulators.ntag import Ntag, check_model, parse_uid
        check_model(o["model"])
        self.fixed = None
        if o["fixed"] is not None:
            uid = str(o["fixed"])
            try:
                raw = parse_uid(uid)
            except ValueError:
                raise ValueError(f"rfid_reader: fixed must be a 7-byte uid in hex, got {uid!r}"
                                 ) from None
            placed = (getattr(world, "tags", None) or {}).get(raw.hex().upper())
            self.fixed = placed.ntag if placed is not None else Ntag(raw, o["model"])
        self.decoder = p.Pn532Decoder()
        self.registers: dict[int, int] = dict(REGISTER_DEFAULTS)
        self.baud = p.HSU_BAUD  # the chip's notion of its baud rate (a pty's is fixed)
        self.rf_on = False
        self.max_retries = FOREVER  # MxRtyPassiveActivation (RFConfiguration item 05)
        self.asleep = False  # after PowerDown, until the next bytes wake it
        self.target: Any = None  # the activated tag (an Ntag), Tg 1
        self.last: bytes | None = None  # the last response, for a NACK
        self._timers: list[Any] = []
        self._pending_baud: int | None = None
        self._errors_seen = 0
        self.stats = {"commands": 0, "acks": 0, "responses": 0, "aborted": 0, "nacks": 0,
                      "bad_frames": 0, "error_frames": 0, "activations": 0, "reads": 0,
                      "writes": 0, "wakeups": 0, "saved": 0}

    # --- the field ------------------------------------------------------------------------

    def antenna(self) -> tuple[float, float] | None:
        """Where the antenna is now (world frame, mm); None without the robot."""
        robots = getattr(self.world, "robots", None) or {}
        state = robots.get(self.options["robot"])
        if state is None:
            return None
        pose = state.pose
        c, s = math.cos(pose.th), math.sin(pose.th)
        ox, oy = self.offset
        return pose.x + c * ox - s * oy, pose.y + s * ox + c * oy

    def in_field(self) -> list[Any]:
        """The tags (Ntag) in the field, nearest first (``fixed`` first of all)."""
        out = [self.fixed] if self.fixed is not None else []
        at = self.antenna()
        if at is not None and getattr(self.world, "tags", None):
            from emulators.tag_world import tags_near
            out += [t.ntag for _, t in tags_near(self.world, *at,
                                                 float(self.options["field_radius"]))
                    if t.ntag is not self.fixed]
        return out

    def _present(self, tag: Any) -> bool:
        return tag is not None and any(t is tag for t in self.in_field())

    # --- bytes in -------------------------------------------------------------------------

    def receive(self, data: bytes) -> None:
        if self.asleep and data:
            self.asleep = False
            self.stats["wakeups"] += 1
        self.decoder.feed(data)
        for frame in self.decoder.frames():
            self._frame(frame)
        errors = self.decoder.stats.errors
        if errors != self._errors_seen:
            self.stats["bad_frames"] += errors - self._errors_seen
            self._errors_seen = errors
            if self.options["bad_frame"] == "error":
                self._cancel()
                self._send(encode(ErrorFrame()))

    def _frame(self, frame: Any) -> None:
        if isinstance(frame, p.Ack):
            if self._timers and "no_abort" not in self.faults:
                self.stats["aborted"] += 1
                self._cancel()
            if self._pending_baud is not None:
                self.baud, self._pending_baud = self._pending_baud, None
            return
        if isinstance(frame, p.Nack):
            self.stats["nacks"] += 1
            if self.last is not None and not self._timers:
                self._send(self.last)
            return
        if not isinstance(frame, InfoFrame) or frame.tfi != p.TFI_HOST:
            return  # the chip's own frames (an echo) and error frames: not for the chip
        if self._timers:
            self.stats["aborted"] += 1
        self._cancel()
        self._pending_baud = None
        self.stats["commands"] += 1
        self._timers.append(self._later(float(self.options["ack_delay"]), self._acked, frame))

    def _acked(self, frame: InfoFrame) -> None:
        self._timers.clear()
        self._write(p.ACK)
        self.stats["acks"] += 1
        handler = HANDLERS.get(frame.code)
        try:
            if handler is None:
                raise _Syntax
            handler(self, frame.params)
        except (_Syntax, IndexError):
            self._reply_error()

    # --- bytes out ------------------------------------------------------------------------

    def _later(self, delay: float, fn: Any, *args: Any) -> Any:
        return self.clock.call_later(delay, fn, *args)

    def _cancel(self) -> None:
        for t in self._timers:
            t.cancel()
        self._timers.clear()

    def _write(self, data: bytes) -> None:
        if self.port is not None:
            self.port.write(data)

    def _send(self, data: bytes) -> None:
        self._timers.clear()
        self.last = data
        self.stats["responses"] += 1
        self._write(data)

    def _reply(self, code: int, params: bytes = b"", delay: float = 0.0) -> None:
        """Answer command ``code`` (the response code is code + 1) after ``delay``."""
        data = p.chip_response(code + 1, params)
        if delay > 0:
            self._timers.append(self._later(delay, self._send, data))
        else:
            self._send(data)

    def _reply_error(self) -> None:
        self.stats["error_frames"] += 1
        self._send(encode(ErrorFrame()))

    # --- commands -------------------------------------------------------------------------

    def _diagnose(self, params: bytes) -> None:
        if not params:
            raise _Syntax
        if params[0] == 0x00:  # communication line test: the data comes back
            self._reply(p.DIAGNOSE, params)
        else:  # ROM/RAM/self tests: all pass
            self._reply(p.DIAGNOSE, b"\x00")

    def _firmware(self, params: bytes) -> None:
        self._reply(p.GET_FIRMWARE_VERSION, p.FIRMWARE)

    def _status(self, params: bytes) -> None:
        # Err, Field, NbTg, [Tg BrRx BrTx Type], SAM status
        tg = b"\x01\x00\x00\x00" if self.target is not None else b""
        self._reply(p.GET_GENERAL_STATUS, bytes([0, int(self.rf_on),
                                                 1 if tg else 0]) + tg + b"\x00")

    def _read_register(self, params: bytes) -> None:
        if not params or len(params) % 2:
            raise _Syntax
        out = bytes(self.registers.get(int.from_bytes(params[i:i + 2], "big"), 0)
                    for i in range(0, len(params), 2))
        self._reply(p.READ_REGISTER, out)

    def _write_register(self, params: bytes) -> None:
        if not params or len(params) % 3:
            raise _Syntax
        for i in range(0, len(params), 3):
            self.registers[int.from_bytes(params[i:i + 2], "big")] = params[i + 2]
        self._reply(p.WRITE_REGISTER)

    def _set_baud(self, params: bytes) -> None:
        if len(params) != 1 or params[0] not in p.BAUD_RATES:
            raise _Syntax
        self._reply(p.SET_SERIAL_BAUDRATE)
        self._pending_baud = p.BAUD_RATES[params[0]]  # switches on the host's ACK

    def _power_down(self, params: bytes) -> None:
        if not params:
            raise _Syntax
        self._reply(p.POWER_DOWN, b"\x00")
        self.asleep, self.target, self.rf_on = True, None, False

    def _rf_configuration(self, params: bytes) -> None:
        if not params:
            raise _Syntax
        item, data = params[0], params[1:]
        if item == 0x01 and data:
            self.rf_on = bool(data[0] & 1)
            tx = self.registers.get(CIU_TX_CONTROL, 0) & ~0x03
            self.registers[CIU_TX_CONTROL] = tx | (0x03 if self.rf_on else 0)
            if not self.rf_on:
                self.target = None  # no field, no tag
        elif item == 0x05 and len(data) >= 3:
            self.max_retries = data[2]
        self._reply(p.RF_CONFIGURATION)

    def _list_passive(self, params: bytes) -> None:
        if len(params) < 2 or params[0] not in (1, 2):
            raise _Syntax
        brty, initiator = params[1], params[2:]
        if brty > 4:
            raise _Syntax
        self.target = None
        self.rf_on = True
        uid = _uid_from_initiator(initiator) if brty == 0 and initiator else None
        self._search(brty, uid, 0, self.clock.now())

    def _search(self, brty: int, uid: bytes | None, attempt: int, start: float) -> None:
        """One passive activation attempt (each costs ``retry_cost`` when it fails). The
        attempts keep the chip's own pace from the search's ``start``: a late timer delays
        one attempt, not all that follow."""
        self._timers.clear()
        tag = None
        if brty == 0:
            tag = next((t for t in self.in_field() if uid is None or t.uid == uid), None)
        if tag is not None:
            self.target = tag
            self.stats["activations"] += 1
            self._reply(p.IN_LIST_PASSIVE_TARGET,
                        b"\x01\x01" + SENS_RES + bytes([SEL_RES, len(tag.uid)]) + tag.uid,
                        float(self.options["activation_delay"]))
            return
        cost = float(self.options["retry_cost"])
        if self.max_retries == FOREVER or attempt < self.max_retries:
            # keep trying: the robot may bring a tag into the field
            due = start + (attempt + 1) * max(cost, 1e-3)
            self._timers.append(self.clock.call_at(due, self._search, brty, uid, attempt + 1,
                                                   start))
            return
        if brty == 0:
            self.registers[CIU_FIFO_DATA] = REQA  # the REQA is still in the FIFO
        self._reply(p.IN_LIST_PASSIVE_TARGET, b"\x00", cost)

    def _tag_command(self, cmd: bytes) -> tuple[str, bytes]:
        """Run a raw tag command on the target: ("data", bytes), ("ack", b""),
        ("nak", b"") or ("silent", b"") (no answer: the tag is gone, idle or halted)."""
        tag = self.target
        if not self._present(tag) or not self.rf_on or not cmd:
            self.target = None
            return "silent", b""
        op = cmd[0]
        if op == p.NTAG_READ and len(cmd) == 2:
            self.stats["reads"] += 1
            data = tag.read(cmd[1])
        elif op == NTAG_FAST_READ and len(cmd) == 3:
            start, end = cmd[1], cmd[2]
            data = None
            if start <= end < tag.count:
                data = bytes(tag.pages[start * 4:(end + 1) * 4])
        elif op == p.NTAG_GET_VERSION and len(cmd) == 1:
            data = tag.get_version()
        elif op == p.NTAG_WRITE and len(cmd) == 6:
            self.stats["writes"] += 1
            if tag.write(cmd[1], cmd[2:6]):
                return "ack", b""
            data = None
        else:  # unknown command, HALT, AUTHENTICATE (an NTAG has none): the tag goes quiet
            self.target = None
            return "silent", b""
        if data is None:
            self.target = None  # after a NAK the tag is back in IDLE
            return "nak", b""
        return "data", data

    def _data_exchange(self, params: bytes) -> None:
        if len(params) < 2:
            raise _Syntax
        delay = float(self.options["exchange_delay"])
        if params[0] & 0x3F != 1 or self.target is None:
            self._reply(p.IN_DATA_EXCHANGE, bytes([p.STATUS_TIMEOUT]), delay)
            return
        kind, data = self._tag_command(params[1:])
        status = {"data": p.STATUS_OK, "ack": p.STATUS_OK, "silent": p.STATUS_TIMEOUT,
                  "nak": int(self.options["nak_status"])}[kind]
        self._reply(p.IN_DATA_EXCHANGE, bytes([status]) + data, delay)

    def _communicate_thru(self, params: bytes) -> None:
        if not params:
            raise _Syntax
        delay = float(self.options["exchange_delay"])
        cmd = params
        if not self.registers.get(CIU_TX_MODE, 0) & 0x80:  # TxCRCEn off: the host adds it
            if len(cmd) < 3 or crc_a(cmd[:-2]) != cmd[-2:]:
                self.target = None
                self._reply(p.IN_COMMUNICATE_THRU, bytes([p.STATUS_TIMEOUT]), delay)
                return
            cmd = cmd[:-2]
        kind, data = self._tag_command(cmd) if self.target is not None else ("silent", b"")
        crc_check = (bool(self.registers.get(CIU_RX_MODE, 0) & 0x80)
                     and "keep_crc" not in self.faults)
        if kind == "silent":
            out = bytes([p.STATUS_TIMEOUT])
        elif kind in ("ack", "nak"):  # 4-bit frames: a CRC error while RxCRCEn is on
            nibble = p.NTAG_ACK if kind == "ack" else p.NTAG_NAK
            out = bytes([p.STATUS_CRC]) if crc_check else bytes([p.STATUS_OK, nibble])
        else:
            out = bytes([p.STATUS_OK]) + data + (b"" if crc_check else crc_a(data))
        self._reply(p.IN_COMMUNICATE_THRU, out, delay)

    def _auto_poll(self, params: bytes) -> None:
        if len(params) < 3:
            raise _Syntax
        self._reply(p.IN_AUTO_POLL, b"\x00")

    # --- life cycle -----------------------------------------------------------------------

    def detach(self) -> None:
        self._cancel()
        if self.options["save"] and getattr(self.world, "tag_file", None):
            from emulators.tag_world import save_tags
            self.stats["saved"] += save_tags(self.world)
        super().detach()


class _Syntax(Exception):
    """A well-framed command the chip cannot take: it answers with the error frame."""


def _plain(code: int) -> Any:
    """A command answered with its bare response code (SetParameters, SAMConfiguration)."""
    def handler(self: Pn532Device, params: bytes) -> None:
        if code == p.SAM_CONFIGURATION and not params:
            raise _Syntax
        self._reply(code)
    return handler


def _release(code: int) -> Any:
    """InRelease / InDeselect ``Tg`` (00: all): status 00; the target is dropped."""
    def handler(self: Pn532Device, params: bytes) -> None:
        if not params:
            raise _Syntax
        if params[0] in (0, 1):
            self.target = None
        self._reply(code, b"\x00")
    return handler


def _uid_from_initiator(data: bytes) -> bytes:
    """The UID a 106A InListPassiveTarget selects: cascade tags (0x88) removed."""
    if len(data) == 8 and data[0] == 0x88:
        return bytes(data[1:])
    if len(data) == 12 and data[0] == 0x88 and data[4] == 0x88:
        return bytes(data[1:4] + data[5:])
    return bytes(data)


HANDLERS = {
    p.DIAGNOSE: Pn532Device._diagnose,
    p.GET_FIRMWARE_VERSION: Pn532Device._firmware,
    p.GET_GENERAL_STATUS: Pn532Device._status,
    p.READ_REGISTER: Pn532Device._read_register,
    p.WRITE_REGISTER: Pn532Device._write_register,
    p.SET_SERIAL_BAUDRATE: Pn532Device._set_baud,
    p.SET_PARAMETERS: _plain(p.SET_PARAMETERS),
    p.SAM_CONFIGURATION: _plain(p.SAM_CONFIGURATION),
    p.POWER_DOWN: Pn532Device._power_down,
    p.RF_CONFIGURATION: Pn532Device._rf_configuration,
    p.IN_LIST_PASSIVE_TARGET: Pn532Device._list_passive,
    p.IN_DATA_EXCHANGE: Pn532Device._data_exchange,
    p.IN_COMMUNICATE_THRU: Pn532Device._communicate_thru,
    p.IN_DESELECT: _release(p.IN_DESELECT),
    p.IN_RELEASE: _release(p.IN_RELEASE),
    p.IN_AUTO_POLL: Pn532Device._auto_poll,
}


if __name__ == "__main__":  # the entry point: the bench's one-reader runner
    from bench.standalone import rfid_main

    rfid_main()
