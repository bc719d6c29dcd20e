"""Opening a serial port by path or pyserial URL, the one way every part of the bench does.

``serial.serial_for_url`` takes a device path and every URL pyserial knows
(``rfc2217://``, ``socket://``, ``loop://``, ``spy://``...), but not every URL handler takes
every setting: pyserial's RFC 2217 client refuses a write timeout (``NotImplementedError:
write_timeout is currently not supported``, raised by ``Serial.open``). A write timeout
matters on a local UART, whose driver can block a write when the line is flow-controlled
or gone; an RFC 2217 port writes to a TCP socket, which the OS buffers. So the write
timeout is set where the handler supports it and left out for ``rfc2217://``.
"""

from __future__ import annotations

from typing import Any

import serial

#: URL schemes whose pyserial handler has no write timeout (``spy://rfc2217://`` too).
NO_WRITE_TIMEOUT = ("rfc2217://",)


def open_port(url: str, baudrate: int, *, timeout: float | None,
              write_timeout: float | None = None, **settings: Any) -> serial.SerialBase:
    """``url`` (a path or a pyserial URL) opened at ``baudrate`` with the read
    ``timeout``, the ``write_timeout`` where the handler supports one, and any other
    pyserial ``settings`` (bytesize, parity, stopbits...)."""
    port = serial.serial_for_url(url, baudrate=baudrate, timeout=timeout, do_not_open=True,
                                 **settings)
    if write_timeout is not None and not any(s in url.lower() for s in NO_WRITE_TIMEOUT):
        port.write_timeout = write_timeout
    port.open()
    return port


__all__ = ["NO_WRITE_TIMEOUT", "open_port"]
