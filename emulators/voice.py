"""The voice-command gateway: a voice-recognition PC and its protocol converter.

The voice PC writes one identification string per recognised command on its own serial
line (``"STOP\\r\\n"``); a protocol-converter module reads that line and reports each
command as a pulse on a discrete input. Two devices model the pair:

* :class:`VoicePc` (kind ``voice``) writes ``<COMMAND><terminator>`` whenever it is told to
  :meth:`~VoicePc.say` a command; on a bench the scenario's ``say`` events do that.
* :class:`VoiceConverter` (kind ``voice_converter``) reads lines and, for each known
  command, sets ``world.signals["voice.<COMMAND>"]`` to 1 for ``pulse`` seconds, then back
  to 0. Unknown strings are counted and ignored; a line longer than ``max_line`` is
  discarded (counted) up to its terminator; a partial line waits for the rest.

Against a real voice PC: ``python -m emulators.voice_converter --port /dev/ttyUSB0``.
Reference: ``docs/voice.md``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from emulators.base import Device

DEFAULT_COMMANDS = ("STOP", "GO", "LEFT", "RIGHT", "BACK")
TERMINATORS = {"\r\n": b"\r\n", "\n": b"\n", "\r": b"\r"}
SIGNAL_PREFIX = "voice."


def _commands(owner: str, value: Any, allow_empty: bool) -> tuple[str, ...]:
    if not isinstance(value, (list, tuple)) or not (value or allow_empty):
        raise ValueError(f"{owner}: option commands: expected a "
                         f"{'' if allow_empty else 'non-empty '}list of strings, "
                         f"got {value!r}")
    for c in value:
        if not (isinstance(c, str) and c and c.isascii() and c.isprintable()
                and c == c.strip()):
            raise ValueError(f"{owner}: option commands: {c!r} is not a command "
                             "(printable ASCII, no surrounding spaces)")
    return tuple(value)


def signal_name(command: str) -> str:
    """The ``world.signals`` key a command pulses."""
    return SIGNAL_PREFIX + command


class VoicePc(Device):
    """The voice-recognition PC: says commands as ASCII lines on its wire.

    Options: ``commands`` — the vocabulary it recognises (empty: any command);
    ``terminator`` — ``"\\r\\n"`` (default), ``"\\n"`` or ``"\\r"``."""

    defaults: Mapping[str, Any] = {"commands": [], "terminator": "\r\n"}

    def __init__(self, options: Mapping[str, Any] | None = None, world: Any = None,
                 seed: int = 0) -> None:
        super().__init__(options, world, seed)
        self.commands = _commands("voice", self.options["commands"], allow_empty=True)
        term = self.options["terminator"]
        if term not in TERMINATORS:
            raise ValueError(f"voice: option terminator: expected one of "
                             f"{', '.join(map(repr, TERMINATORS))}, got {term!r}")
        self.terminator = TERMINATORS[term]
        self.stats = {"said": 0, "not_attached": 0, "bytes_received": 0}

    def knows(self, command: str) -> bool:
        return not self.commands or command in self.commands

    def say(self, command: str) -> None:
        """Write one recognised command (the way the voice PC reports it)."""
        if not self.knows(command):
            raise ValueError(f"voice: {command!r} is not one of its commands")
        if self.port is None:
            self.stats["not_attached"] += 1
            return
        self.port.write(command.encode("ascii") + self.terminator)
        self.stats["said"] += 1

    def receive(self, data: bytes) -> None:
        self.stats["bytes_received"] += len(data)  # the voice PC does not listen


class VoiceConverter(Device):
    """The protocol converter: command lines in, pulses on ``world.signals`` out.

    Options: ``commands`` — known commands (default ``DEFAULT_COMMANDS``); ``pulse`` — how
    long each signal stays 1, seconds (default 0.5); ``max_line`` — longest accepted line
    in bytes, terminator excluded (default 64). Lines end at CR, LF or CRLF; spaces around
    a command are ignored; empty lines are skipped. A command arriving while its own pulse
    is on restarts the pulse."""

    defaults: Mapping[str, Any] = {"commands": list(DEFAULT_COMMANDS), "pulse": 0.5,
                                   "max_line": 64}

    def __init__(self, options: Mapping[str, Any] | None = None, world: Any = None,
                 seed: int = 0) -> None:
        super().__init__(options, world, seed)
        self.commands = _commands("voice_converter", self.options["commands"],
                                  allow_empty=False)
        pulse, max_line = self.options["pulse"], self.options["max_line"]
        if type(pulse) not in (int, float) or not 0 < pulse <= 60:
            raise ValueError(f"voice_converter: option pulse: expected seconds, > 0 and "
                             f"<= 60, got {pulse!r}")
        if type(max_line) is not int or not 1 <= max_line <= 4096:
            raise ValueError(f"voice_converter: option max_line: expected an integer "
                             f"between 1 and 4096, got {max_line!r}")
        self.pulse, self.max_line = float(pulse), max_line
        self.signals: dict[str, Any] = world.signals if world is not None else {}
        self._buffer = bytearray()
        self._discarding = False  # inside an overlong line: drop bytes up to its end
        self._timers: dict[str, Any] = {}
        self.stats = {"lines": 0, "commands": 0, "unknown": 0, "overlong": 0}
        self.last_unknown: str | None = None

    def attach(self, port: Any, clock: Any) -> None:
        super().attach(port, clock)
        for command in self.commands:  # every input reads 0 until its first pulse
            self.signals.setdefault(signal_name(command), 0)

    def detach(self) -> None:
        for timer in self._timers.values():
            timer.cancel()
        self._timers.clear()
        super().detach()

    def receive(self, data: bytes) -> None:
        for byte in data:
            if byte in (0x0D, 0x0A):
                if self._discarding:
                    self._discarding = False
                elif self._buffer:
                    self._line(bytes(self._buffer))
                self._buffer.clear()
            elif self._discarding:
                continue
            elif len(self._buffer) >= self.max_line:
                self.stats["overlong"] += 1
                self._buffer.clear()
                self._discarding = True
            else:
                self._buffer.append(byte)

    def _line(self, raw: bytes) -> None:
        text = raw.decode("ascii", errors="replace").strip(" \t")
        if not text:
            return
        self.stats["lines"] += 1
        if text not in self.commands:
            self.stats["unknown"] += 1
            self.last_unknown = text[:40]
            return
        self.stats["commands"] += 1
        self._pulse(text)

    def _pulse(self, command: str) -> None:
        name = signal_name(command)
        if (timer := self._timers.pop(command, None)) is not None:
            timer.cancel()
        self.signals[name] = 1
        if self.clock is not None:
            self._timers[command] = self.clock.call_later(self.pulse, self._release, command)

    def _release(self, command: str) -> None:
        self._timers.pop(command, None)
        self.signals[signal_name(command)] = 0


if __name__ == "__main__":
    from bench.standalone import main

    main("voice")
