"""``device`` and ``url`` endpoints: a real serial port, or any pyserial URL.

Both go through :func:`core.ports.open_port` (``serial.serial_for_url``, where a plain
path is a valid "URL"), so a wire can end at ``/dev/ttyUSB0``, ``rfc2217://host:4000`` or
``socket://host:port`` alike. A reader thread does the blocking reads (rfc2217 has no
pollable descriptor) and hands the bytes to the loop. When the port fails (a USB adapter
pulled out, a server gone) the endpoint reports it, counts what it could not send, and
reopens once a second.
"""

from __future__ import annotations

import threading

import serial

from bench.endpoints.base import Endpoint
from core.errors import EndpointError
from core.ports import open_port

_READ_TIMEOUT = 0.05  # s: how quickly the reader thread notices pause/close
_REOPEN_EVERY = 1.0  # s between reopen attempts after a failure

_PARITY = {"N": serial.PARITY_NONE, "E": serial.PARITY_EVEN, "O": serial.PARITY_ODD,
           "M": serial.PARITY_MARK, "S": serial.PARITY_SPACE}


class SerialEndpoint(Endpoint):
    kind = "device"

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._port: serial.SerialBase | None = None
        self._stop = threading.Event()
        self._may_read = threading.Event()
        self._may_read.set()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()

    @property
    def target(self) -> str:
        return self.spec.url if self.spec.kind == "url" else self.spec.path  # type: ignore[return-value]

    @property
    def published(self) -> str:
        return self.target

    def _open_port(self) -> serial.SerialBase:
        line = self.wire.line_settings
        try:
            return open_port(self.target, line.baud, bytesize=line.bytesize,
                             parity=_PARITY[line.parity], stopbits=line.stopbits,
                             timeout=_READ_TIMEOUT, write_timeout=1.0)
        except (serial.SerialException, ValueError, OSError) as e:
            raise EndpointError(f"{self.ref}: cannot open {self.target}: {e}") from e

    async def open(self) -> None:
        self._port = self._open_port()
        self._thread = threading.Thread(target=self._read_loop, name=f"serial-{self.ref}",
                                        daemon=True)
        self._thread.start()

    def _read_loop(self) -> None:
        loop = self.ctx.clock
        while not self._stop.is_set():
            if not self._may_read.wait(_READ_TIMEOUT):
                continue
            port = self._port
            if port is None:
                self._reopen()
                continue
            try:
                data = port.read(port.in_waiting or 1)
            except (serial.SerialException, OSError, TypeError, AttributeError) as e:
                # TypeError/AttributeError: pyserial's socket handler after close()
                if not self._stop.is_set():
                    loop.call_soon_threadsafe(self.ctx.report, f"{self.ref}: port failed: {e}")
                    self._drop_port()
                continue
            if data:
                loop.call_soon_threadsafe(self._received, data)

    def _reopen(self) -> None:
        if self._stop.wait(_REOPEN_EVERY):
            return
        try:
            port = self._open_port()
        except EndpointError:
            return
        with self._lock:
            self._port = port
        self.ctx.clock.call_soon_threadsafe(self.ctx.report, f"{self.ref}: port reopened")

    def _drop_port(self) -> None:
        with self._lock:
            port, self._port = self._port, None
        if port is not None:
            try:
                port.close()
            except (serial.SerialException, OSError):
                pass

    def write(self, data: bytes) -> None:
        port = self._port
        if port is None:
            self.stats.lost_disconnected += len(data)
            return
        try:
            n = port.write(data) or 0
        except serial.SerialTimeoutException:
            self.stats.overruns += len(data)
            return
        except (serial.SerialException, OSError):
            self.stats.lost_disconnected += len(data)
            return
        self.stats.bytes_written += n

    def pause_reading(self) -> None:
        self._may_read.clear()

    def resume_reading(self) -> None:
        self._may_read.set()

    def close(self) -> None:
        self._stop.set()
        self._may_read.set()
        if self._thread is not None:
            self._thread.join(timeout=2 * _REOPEN_EVERY)
        self._drop_port()


class UrlEndpoint(SerialEndpoint):
    kind = "url"
