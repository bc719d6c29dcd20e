"""The kinematic MCU's floor-tag readers: a host driver for one PN532 on a UART (HSU).

Sans-I/O, as :mod:`mcu.kin.link`: :meth:`TagReader.feed` takes the bytes the PN532 sent,
:meth:`TagReader.poll` runs the timers at the time it is given, and every frame goes out
through the ``send`` callable. Frames come from :mod:`wires.pn532`, the tag's user memory is
parsed by :func:`wires.floortag.parse_user_memory`. One :class:`TagReader` per reader: the
robot has two, at its sides (thesis 3.5.2 e).

Sequence (bytes for the default settings; every command is answered by an ACK
``00 00 FF 00 FF 00`` and then its response)::

    wake-up            55 55 00 00 00 00 00 00 00 00 00 00 00 00 00 00
    SAMConfiguration   00 00 FF 05 FB D4 14 01 14 01 02 00     -> D5 15
    RFConfiguration    00 00 FF 06 FA D4 32 05 FF 01 01 F4 00  -> D5 33
      (item 05 MaxRetries: MxRtyATR FF, MxRtyPSL 01, MxRtyPassiveActivation = max_retries)
    loop, one poll every poll_every s:
      InListPassiveTarget 00 00 FF 04 FC D4 4A 01 00 E1 00     -> D5 4B 00 (no tag) or
                          D5 4B 01 Tg SENS_RES(2) SEL_RES NFCIDLength NFCID1 (a tag)
      a new tag:  InDataExchange Tg READ 4   00 00 FF 05 FB D4 40 01 30 04 B7 00
                  InDataExchange Tg READ 8   00 00 FF 05 FB D4 40 01 30 08 B3 00
                  -> D5 41 00 <16 bytes: 4 pages> each; more READs (12, 16) while the NDEF
                  TLV runs past the pages read, up to ``max_reads``; then the memory from
                  page 4 on is parsed and a :class:`TagRead` is appended to ``reads``.

A small ``max_retries`` (MxRtyPassiveActivation) makes the PN532 answer ``D5 4B 00`` when no
tag is in the field instead of waiting for one (its power-on 0xFF means "retry forever":
an ACK and then silence), so the poll loop keeps its pace.

One report per passage: a tag is reported once, when it is first read; while the
same UID keeps answering the polls it is not read or reported again. The passage ends after
``gone_after`` consecutive "no tag" answers (default 2: one missed poll — a tag at the edge
of the field, or one still selected by the previous exchange — does not end it); a different
UID starts a new one at once. A read that fails (a READ status other than 0, the tag left
mid-read, or memory that does not parse) reports nothing and is retried at the next poll.

Timeouts: the ACK must come within ``response_timeout`` s of a command and the response
within ``response_timeout`` s of the ACK (a response without an ACK is taken too). A
timeout, or an error frame, sends a host ACK (the PN532's "abort the command") and then
repeats the set-up step that failed or, in the loop, goes back to polling;
``rewake_after`` consecutive failures start over from the wake-up.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from wires import floortag, pn532
from wires.base import FrameError
from wires.floortag import FloorTag, ndef_end, parse_user_memory

#: HSU wake-up: 55 55 and fourteen 00 (libnfc's ``pn532_uart_wakeup``); the PN532 does not
#: answer it. SAMConfiguration (normal mode) then takes it out of its power-on LowVbat state.
WAKE_UP = b"\x55\x55" + bytes(14)
SAM_PARAMS = b"\x01\x14\x01"       # mode 1 normal, timeout 0x14 × 50 ms, IRQ used
BR_TY_106A = 0x00                   # InListPassiveTarget: 106 kbps type A (NTAG21x)
FIRST_USER_PAGE = 4                 # NTAG21x: user memory (the TLVs) starts at page 4
READ_BYTES = 16                     # one READ returns 4 pages


@dataclass(frozen=True)
class ReaderSettings:
    max_retries: int = 1             # MxRtyPassiveActivation: small → "no tag" comes quickly
    response_timeout: float = 0.1    # s: command → ACK, and ACK → response
    poll_every: float = 0.02         # s between the starts of InListPassiveTarget polls
    pages: tuple[int, ...] = (4, 8)  # the READs of every new tag (4 pages each, from page 4)
    max_reads: int = 4               # READs per tag when the NDEF TLV runs past ``pages``
    gone_after: int = 2              # consecutive "no tag" answers that end a passage
    rewake_after: int = 3            # consecutive timeouts / error frames → wake-up again
    record_type: bytes = floortag.TYPE  # the NDEF external type holding the tag's data

    def __post_init__(self) -> None:
        if not 0 <= self.max_retries <= 0xFE:
            raise ValueError("max_retries must be 0..254 (255 means retry forever)")
        if self.response_timeout <= 0.0:
            raise ValueError("response_timeout must be > 0")
        if self.poll_every < 0.0:
            raise ValueError("poll_every must be >= 0")
        pages = tuple(self.pages)
        object.__setattr__(self, "pages", pages)
        expected = tuple(FIRST_USER_PAGE + 4 * k for k in range(len(pages)))
        if not pages or pages != expected:
            raise ValueError("pages must be consecutive READs from page 4: (4,), (4, 8), …")
        if self.max_reads < len(pages):
            raise ValueError("max_reads must be >= len(pages)")
        if self.gone_after < 1 or self.rewake_after < 1:
            raise ValueError("gone_after and rewake_after must be >= 1")


@dataclass(frozen=True)
class TagRead:
    """One tag reported by the reader on ``side``: its ``uid`` (NFCID1), the parsed
    ``tag`` and ``t``, the time (s, the clock given to :meth:`TagReader.feed`) of the poll
    answer that found it — when the tag was under the reader."""

    side: str
    uid: bytes
    tag: FloorTag
    t: float


@dataclass
class ReaderStats:
    sent: int = 0           # frames and wake-ups sent
    wakes: int = 0          # wake-up sequences begun (the first one included)
    rewakes: int = 0        # wake-ups after rewake_after consecutive failures
    polls: int = 0          # InListPassiveTarget sent
    detections: int = 0     # poll answers with a tag
    tags: int = 0           # TagReads reported (one per passage)
    reads_ok: int = 0       # READ answered with status 0 and 16 bytes
    read_errors: int = 0    # READ answered with another status (the tag left, …)
    parse_errors: int = 0   # memory read that wires.floortag rejected
    timeouts: int = 0       # no ACK or no response in time
    error_frames: int = 0   # the PN532's syntax-error frame
    bad_responses: int = 0  # a response too short to hold what it announces
    unexpected: int = 0     # frames that answer nothing pending


# states
IDLE, SAM, RFCONFIG, READY, LISTING, READING = (
    "idle", "sam", "rfconfig", "ready", "listing", "reading")


class TagReader:
    """The host side of one PN532 floor-tag reader."""

    def __init__(self, send: Callable[[bytes], None], side: str,
                 settings: ReaderSettings | None = None) -> None:
        if not side:
            raise ValueError("side must be a non-empty name ('left', 'right')")
        self._send = send
        self.side = side
        self.settings = settings or ReaderSettings()
        self.decoder = pn532.Pn532Decoder()
        self.stats = ReaderStats()
        self.reads: list[TagRead] = []   # reports for the caller to drain
        self.state = IDLE
        self.present: bytes | None = None  # UID reported in this passage
        self._cmd: int | None = None       # command waiting for its answer
        self._acked = False
        self._deadline = 0.0
        self._failures = 0
        self._absent = 0
        self._next_poll = 0.0
        self._tg = 1
        self._uid = b""
        self._found_at = 0.0
        self._memory = bytearray()

    @property
    def ready(self) -> bool:
        """Set up: the poll loop is running."""
        return self.state in (READY, LISTING, READING)

    # --- bytes out ---
    def _raw(self, data: bytes) -> None:
        self._send(data)
        self.stats.sent += 1

    def _command(self, code: int, params: bytes, now: float) -> None:
        self._cmd, self._acked = code, False
        self._deadline = now + self.settings.response_timeout
        self._raw(pn532.host_command(code, params))

    def start(self, now: float) -> None:
        """(Re)start from the wake-up."""
        self.stats.wakes += 1
        self._failures = 0
        self.state = SAM
        self._raw(WAKE_UP)
        self._command(pn532.SAM_CONFIGURATION, SAM_PARAMS, now)

    def _rf_configuration(self, now: float) -> None:
        self.state = RFCONFIG
        self._command(pn532.RF_CONFIGURATION,
                      bytes([0x05, 0xFF, 0x01, self.settings.max_retries]), now)

    def _list(self, now: float) -> None:
        self.state = LISTING
        self.stats.polls += 1
        self._next_poll = now + self.settings.poll_every
        self._command(pn532.IN_LIST_PASSIVE_TARGET, bytes([1, BR_TY_106A]), now)

    def _read(self, page: int, now: float) -> None:
        self.state = READING
        self._command(pn532.IN_DATA_EXCHANGE, bytes([self._tg, pn532.NTAG_READ, page]), now)

    def _idle_loop(self) -> None:
        self.state = READY
        self._cmd = None

    # --- bytes in ---
    def feed(self, data: bytes, now: float) -> None:
        """Take bytes from the PN532; completed reads are appended to :attr:`reads`."""
        self.decoder.feed(data)
        for frame in self.decoder.frames():
            if isinstance(frame, pn532.Ack):
                if self._cmd is not None and not self._acked:
                    self._acked = True
                    self._deadline = now + self.settings.response_timeout
                else:
                    self.stats.unexpected += 1
            elif isinstance(frame, pn532.ErrorFrame):
                if self._cmd is None:
                    self.stats.unexpected += 1
                else:
                    self.stats.error_frames += 1
                    self._fail(now)
            elif (isinstance(frame, pn532.InfoFrame) and frame.tfi == pn532.TFI_CHIP
                  and self._cmd is not None and frame.code == self._cmd + 1):
                self._failures = 0
                self._on_response(frame.params, now)
            else:   # a NACK, a host frame, an answer to nothing pending
                self.stats.unexpected += 1

    def _on_response(self, params: bytes, now: float) -> None:
        cmd, self._cmd = self._cmd, None
        if cmd == pn532.SAM_CONFIGURATION:
            self._rf_configuration(now)
        elif cmd == pn532.RF_CONFIGURATION:
            self._idle_loop()
            self._next_poll = now
        elif cmd == pn532.IN_LIST_PASSIVE_TARGET:
            self._on_list(params, now)
        elif cmd == pn532.IN_DATA_EXCHANGE:
            self._on_read(params, now)

    def _on_list(self, params: bytes, now: float) -> None:
        self._idle_loop()
        if not params or params[0] == 0:
            self._absent += 1
            if self._absent >= self.settings.gone_after:
                self.present = None
            return
        # NbTg, Tg, SENS_RES (2), SEL_RES, NFCIDLength, NFCID1
        if len(params) < 6 or len(params) < 6 + params[5]:
            self.stats.bad_responses += 1
            return
        self.stats.detections += 1
        self._absent = 0
        uid = bytes(params[6:6 + params[5]])
        if uid == self.present:
            return
        self._tg, self._uid, self._found_at = params[1], uid, now
        self._memory = bytearray()
        self._read(self.settings.pages[0], now)

    def _on_read(self, params: bytes, now: float) -> None:
        if not params or params[0] & pn532.STATUS_ERROR_MASK != pn532.STATUS_OK:
            self.stats.read_errors += 1
            self._idle_loop()
            return
        if len(params) < 1 + READ_BYTES:
            self.stats.bad_responses += 1
            self._idle_loop()
            return
        self.stats.reads_ok += 1
        self._memory += params[1:1 + READ_BYTES]
        done = len(self._memory) // READ_BYTES
        if done < len(self.settings.pages):
            self._read(self.settings.pages[done], now)
            return
        end = ndef_end(bytes(self._memory))
        if (end is None or end > len(self._memory)) and done < self.settings.max_reads:
            self._read(FIRST_USER_PAGE + 4 * done, now)
            return
        self._idle_loop()
        try:
            tag = parse_user_memory(bytes(self._memory), self.settings.record_type)
        except FrameError:
            self.stats.parse_errors += 1
            return
        self.present = self._uid
        self.stats.tags += 1
        self.reads.append(TagRead(self.side, self._uid, tag, self._found_at))

    # --- timers ---
    def _fail(self, now: float) -> None:
        """A timeout or an error frame: abort, then repeat the step or start over."""
        self._raw(pn532.ACK)
        self._failures += 1
        if self._failures >= self.settings.rewake_after:
            self.stats.rewakes += 1
            self.start(now)
        elif self.state == SAM:
            self._command(pn532.SAM_CONFIGURATION, SAM_PARAMS, now)
        elif self.state == RFCONFIG:
            self._rf_configuration(now)
        else:
            self._idle_loop()

    def poll(self, now: float) -> None:
        """Start the reader, run the timeouts and pace the polls."""
        if self.state == IDLE:
            self.start(now)
            return
        if self._cmd is not None:
            if now < self._deadline:
                return
            self.stats.timeouts += 1
            self._fail(now)
        if self.state == READY and now >= self._next_poll:
            self._list(now)


__all__ = ["WAKE_UP", "ReaderSettings", "TagRead", "ReaderStats", "TagReader"]
