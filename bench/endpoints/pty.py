"""``pty`` endpoint: a pseudo-terminal pair whose slave the bench publishes for a program.

The bench keeps the master and also holds one descriptor of the slave open itself, so a
program may close and reopen the published path at any time (unplug/replug) without the
master seeing a hang-up: the wire lives on. The slave starts raw, at the wire's line
settings, mode 0600, published as ``<run-dir>/ports/<wire>.<end>``: a symlink, which
replaces whatever is at that name without following it (:func:`bench.safefiles.publish_link`).

Line settings read back: on Linux the master shares the slave's termios, so the speed and
stop bits a program sets are visible here (``TCGETS2`` gives the numeric speed, even for
non-standard rates). The pty driver forces CS8 and clears PARENB, so data bits and parity
are not observable on a pty and are taken to be the wire's.
"""

from __future__ import annotations

import fcntl
import os
import struct
import termios
import tty

from bench.endpoints.base import Endpoint, FdWriter
from core.errors import EndpointError
from bench.safefiles import publish_link
from core.line import LineSettings

# struct termios2 (asm-generic/termbits.h): 4 tcflag_t, c_line, c_cc[19], c_ispeed, c_ospeed.
_TERMIOS2 = struct.Struct("4I B 19s 2I")
_TCGETS2 = 0x80000000 | (_TERMIOS2.size << 16) | (ord("T") << 8) | 0x2A  # _IOR('T', 0x2A, ..)
_SETTINGS_TTL = 0.05  # s a read-back stays fresh: cheap checks on busy wires


def _speed_constant(baud: int) -> int | None:
    return getattr(termios, f"B{baud}", None)


def read_termios(fd: int, wire: LineSettings) -> tuple[LineSettings, bool]:
    """Speed and stop bits of the pty that ``fd`` belongs to (the rest from ``wire``), and
    whether its receiver checks parity and framing (``INPCK``), from one ``TCGETS2`` ioctl
    (elsewhere, ``tcgetattr``). Settings equal to ``wire``'s are ``wire`` itself, so that a
    caller can tell them apart from a change by identity."""
    try:
        iflag, _o, cflag, _l, _line, _cc, _ispeed, speed = _TERMIOS2.unpack(
            fcntl.ioctl(fd, _TCGETS2, bytes(_TERMIOS2.size)))
    except OSError:  # no termios2 (non-Linux): map the Bxxx constant back
        attrs = termios.tcgetattr(fd)
        iflag, cflag, code = attrs[0], attrs[2], attrs[5]
        speed = next((b for b in (50, 75, 110, 134, 150, 200, 300, 600, 1200, 1800, 2400,
                                  4800, 9600, 19200, 38400, 57600, 115200, 230400)
                      if _speed_constant(b) == code), wire.baud)
    stopbits: float = 2 if cflag & termios.CSTOPB else 1
    if stopbits == 2 and wire.stopbits == 1.5:
        stopbits = 1.5  # CSTOPB means 1.5 stop bits with 5 data bits
    speed = speed or wire.baud
    inpck = bool(iflag & termios.INPCK)
    if speed == wire.baud and stopbits == wire.stopbits:
        return wire, inpck
    return LineSettings(speed, wire.bytesize, wire.parity, stopbits), inpck


def read_line_settings(fd: int, wire: LineSettings) -> LineSettings:
    """Speed and stop bits of the pty that ``fd`` belongs to; the rest from ``wire``."""
    return read_termios(fd, wire)[0]


def configure_raw(fd: int, line: LineSettings) -> None:
    """Raw mode at the wire's speed and stop bits (what a program would see on a fresh port)."""
    tty.setraw(fd)
    attrs = termios.tcgetattr(fd)
    const = _speed_constant(line.baud)
    if const is not None:
        attrs[4] = attrs[5] = const
    if line.stopbits != 1:
        attrs[2] |= termios.CSTOPB
    else:
        attrs[2] &= ~termios.CSTOPB
    attrs[2] |= termios.CLOCAL | termios.CREAD
    termios.tcsetattr(fd, termios.TCSANOW, attrs)


class PtyEndpoint(Endpoint):
    kind = "pty"

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._master: int | None = None
        self._slave: int | None = None
        self._slave_name = ""
        self._writer = FdWriter(self)
        # the writer's own method, one call less on a path taken once per delivery
        self.write = self._writer.write  # type: ignore[method-assign]
        self._reading = False
        self._settings: LineSettings | None = None
        self._inpck = False
        self._settings_at = float("-inf")

    @property
    def link(self) -> str:
        return os.path.join(self.ctx.run_dir, "ports", self.ref)

    @property
    def published(self) -> str:
        return self.link

    @property
    def device(self) -> str:
        """The ``/dev/pts/N`` behind the published link."""
        return self._slave_name

    async def open(self) -> None:
        master, slave = os.openpty()
        self._master, self._slave = master, slave
        self._slave_name = os.ttyname(slave)
        configure_raw(slave, self.wire.line_settings)
        os.set_blocking(master, False)
        os.chmod(self._slave_name, 0o600)
        link = self.link
        try:
            publish_link(self._slave_name, link)
        except OSError as e:
            raise EndpointError(f"{self.ref}: cannot publish {link}: {e.strerror}") from e
        self._writer.attach(master)
        self.resume_reading()

    def resume_reading(self) -> None:
        if self._master is not None and not self._reading:
            self.ctx.clock.add_reader(self._master, self._on_readable)
            self._reading = True

    def pause_reading(self) -> None:
        if self._master is not None and self._reading:
            self.ctx.clock.remove_reader(self._master)
            self._reading = False

    def _on_readable(self) -> None:
        try:
            data = os.read(self._master, 65536)  # type: ignore[arg-type]
        except (BlockingIOError, InterruptedError):
            return
        except OSError:  # EIO cannot happen while we hold the slave; be safe anyway
            return
        if data:
            self._received(data)

    def write(self, data: bytes) -> None:
        self._writer.write(data)

    def line_settings(self) -> LineSettings | None:
        if self._master is None:
            return None
        now = self.ctx.clock.now()
        if now - self._settings_at > _SETTINGS_TTL:  # one ioctl per end per TTL at most
            self._settings, self._inpck = read_termios(self._master, self.wire.line_settings)
            self._settings_at = now
        return self._settings

    def input_check(self) -> bool:
        self.line_settings()  # refresh the cached read-back
        return self._inpck

    def close(self) -> None:
        self.pause_reading()
        self._writer.attach(None)
        if os.path.islink(self.link) and os.readlink(self.link) == self._slave_name:
            os.unlink(self.link)
        for fd in (self._slave, self._master):
            if fd is not None:
                os.close(fd)
        self._master = self._slave = None
