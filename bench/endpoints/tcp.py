"""``tcp-listen`` endpoint: the bench listens on a TCP port, one client at a time.

This is how MobileSim offers a simulated robot on 8101, and how ARIA's ``-rrtp`` option
reaches one. A second client while one is connected is accepted and closed at once (the
wire is a point-to-point line). While no client is connected, bytes for it are lost and
counted, like bytes on an unplugged cable. Bound to 127.0.0.1 unless the wiring names a
host.

When the client goes away (end of file or a socket error), the devices on the wire's other
ends are told (:meth:`Endpoint._peer_gone`): a TCP robot server ends its session with its
client, as MobileSim does (``EmulatePioneer::endSession`` on a failed read), where a serial
line could not tell.
"""

from __future__ import annotations

import socket

from bench.endpoints.base import Endpoint, FdWriter
from core.errors import EndpointError


class TcpListenEndpoint(Endpoint):
    kind = "tcp-listen"

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._server: socket.socket | None = None
        self._client: socket.socket | None = None
        self._writer = FdWriter(self)
        self._reading = True

    @property
    def published(self) -> str:
        return f"tcp://{self.spec.host}:{self.spec.port}"

    async def open(self) -> None:
        srv = socket.socket(socket.AF_INET6 if ":" in self.spec.host else socket.AF_INET)
        srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            srv.bind((self.spec.host, self.spec.port))
        except OSError as e:
            srv.close()
            raise EndpointError(f"{self.ref}: cannot listen on {self.published}: "
                                f"{e.strerror}") from e
        srv.listen(1)
        srv.setblocking(False)
        self._server = srv
        self.ctx.clock.add_reader(srv.fileno(), self._on_accept)

    def _on_accept(self) -> None:
        try:
            conn, peer = self._server.accept()  # type: ignore[union-attr]
        except (BlockingIOError, InterruptedError):
            return
        if self._client is not None:
            conn.close()  # one client per line
            return
        conn.setblocking(False)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._client = conn
        self._writer.attach(conn.fileno())
        if self._reading:
            self.ctx.clock.add_reader(conn.fileno(), self._on_readable)
        self.ctx.report(f"{self.ref}: client {peer[0]}:{peer[1]} connected")

    def _on_readable(self) -> None:
        try:
            data = self._client.recv(65536)  # type: ignore[union-attr]
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if data:
            self._received(data)
        else:
            self._disconnect(peer_gone=True)

    def _disconnect(self, peer_gone: bool = False) -> None:
        """Drop the client; ``peer_gone``: it left on its own (not the bench closing)."""
        if self._client is None:
            return
        loop = self.ctx.clock
        loop.remove_reader(self._client.fileno())
        self._writer.attach(None)
        self._client.close()
        self._client = None
        self.ctx.report(f"{self.ref}: client disconnected")
        if peer_gone:
            self._peer_gone()

    def write(self, data: bytes) -> None:
        self._writer.write(data)

    def pause_reading(self) -> None:
        if self._reading and self._client is not None:
            self.ctx.clock.remove_reader(self._client.fileno())
        self._reading = False

    def resume_reading(self) -> None:
        if not self._reading and self._client is not None:
            self.ctx.clock.add_reader(self._client.fileno(), self._on_readable)
        self._reading = True

    def close(self) -> None:
        self._disconnect()
        if self._server is not None:
            self.ctx.clock.remove_reader(self._server.fileno())
            self._server.close()
            self._server = None
