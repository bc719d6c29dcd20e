"""The control socket: change a running bench from outside, over ``<run-dir>/control.sock``.

A Unix socket (never a network port), one JSON object per line each way::

    {"op": "status"}                  -> {"ok": true, "wires": {...}, "devices": {...}, ...}
    {"op": "fault", "wire": "w", "drop": 0.01, ...}    -> {"ok": true, "faults": {...}}
    {"op": "unplug", "wire": "w", "seconds": 2.0}      -> {"ok": true}
    {"op": "ports"}                                    -> {"ok": true, "ports": {...}}
    {"op": "io_set", "name": "doorbell", "value": 1}   -> {"ok": true, "signals": {...}}
    {"op": "io_get"} or {"op": "io_get", "name": "doorbell"} -> {"ok": true, "signals": {...}}

A failed request answers ``{"ok": false, "error": "..."}``.
"""

from __future__ import annotations

import asyncio
import dataclasses
import json
import os
import socket
from typing import Any, Callable

from bench.errors import BenchError, ControlError
from bench.panel import Panel

SOCKET_NAME = "control.sock"
MAX_SOCKET_PATH = 107  # sun_path holds 108 bytes with the terminating NUL (unix(7))
FAULT_FIELDS = ("drop", "flip", "latency", "jitter")


def socket_path(run_dir: str) -> str:
    path = os.path.join(os.path.abspath(run_dir), SOCKET_NAME)
    if len(os.fsencode(path)) > MAX_SOCKET_PATH:
        raise ControlError(f"run directory path too long for a Unix socket ({path}: "
                           f"{len(os.fsencode(path))} > {MAX_SOCKET_PATH} bytes); "
                           "choose a shorter --run-dir")
    return path


def handle(panel: Panel, request: dict[str, Any],
           programs: Callable[[], dict[str, Any]] | None = None) -> dict[str, Any]:
    """Answer one request (pure dispatch; the server only moves lines)."""
    op = request.get("op")
    if op == "status":
        return {"ok": True, "wires": panel.status(), "devices": panel.device_status(),
                "programs": programs() if programs else {}}
    if op == "ports":
        return {"ok": True, "ports": panel.ports}
    if op == "fault":
        changes = {k: float(request[k]) for k in FAULT_FIELDS if request.get(k) is not None}
        faults = panel.set_faults(str(request.get("wire")), **changes)
        if request.get("unplug") is not None:
            panel.unplug(str(request["wire"]), float(request["unplug"]))
        return {"ok": True, "faults": dataclasses.asdict(faults)}
    if op == "unplug":
        panel.unplug(str(request.get("wire")), float(request.get("seconds", 0)))
        return {"ok": True}
    if op == "io_set":
        panel.set_signal(request.get("name"), request.get("value"))  # type: ignore[arg-type]
        return {"ok": True, "signals": _plain(panel.signals())}
    if op == "io_get":
        signals = panel.signals()
        name = request.get("name")
        if name is not None and name not in signals:
            raise ControlError(f"no signal named {name!r} (signals: "
                               f"{', '.join(sorted(map(str, signals))) or 'none'})")
        return {"ok": True,
                "signals": _plain(signals if name is None else {name: signals[name]})}
    raise ControlError(f"unknown op {op!r} (expected status, ports, fault, unplug, io_set, "
                       "io_get)")


def _plain(signals: dict[str, Any]) -> dict[str, Any]:
    """Signals as JSON can carry them (anything else as its repr)."""
    return {str(k): v if v is None or type(v) in (int, float, bool, str) else repr(v)
            for k, v in sorted(signals.items(), key=lambda kv: str(kv[0]))}


class ControlServer:
    def __init__(self, panel: Panel) -> None:
        self._panel = panel
        self.path = socket_path(panel.run_dir)
        self._server: asyncio.AbstractServer | None = None
        self.extra_status: Callable[[], dict[str, Any]] | None = None

    async def start(self) -> None:
        if os.path.exists(self.path):
            os.unlink(self.path)
        self._server = await asyncio.start_unix_server(self._serve, path=self.path)
        os.chmod(self.path, 0o600)

    async def _serve(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            while line := await reader.readline():
                try:
                    reply = handle(self._panel, json.loads(line), self.extra_status)
                except (BenchError, ValueError, TypeError, AttributeError) as e:
                    reply = {"ok": False, "error": str(e)}
                writer.write(json.dumps(reply).encode() + b"\n")
                await writer.drain()
        except ConnectionError:
            pass
        finally:
            writer.close()

    async def stop(self) -> None:
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()
            self._server = None
        if os.path.exists(self.path):
            os.unlink(self.path)


def request(run_dir: str, message: dict[str, Any], timeout: float = 5.0) -> dict[str, Any]:
    """Send one request to the bench running in ``run_dir`` and return its reply."""
    path = socket_path(run_dir)
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
        sock.settimeout(timeout)
        try:
            sock.connect(path)
        except OSError as e:
            raise ControlError(f"no bench is running in {run_dir} ({path}: {e.strerror})") \
                from None
        sock.sendall(json.dumps(message).encode() + b"\n")
        data = b""
        while not data.endswith(b"\n"):
            chunk = sock.recv(65536)
            if not chunk:
                break
            data += chunk
    reply = json.loads(data or b"{}")
    if not reply.get("ok"):
        raise ControlError(reply.get("error", "the bench closed the connection"))
    return reply
