"""Endpoint kinds, one module each, chosen from an explicit table (no import side effects)."""

from __future__ import annotations

from bench.endpoints.base import Endpoint, EndpointContext, EndpointStats
from bench.endpoints.internal import InternalEndpoint
from bench.endpoints.pty import PtyEndpoint
from bench.endpoints.serial_port import SerialEndpoint, UrlEndpoint
from bench.endpoints.tcp import TcpListenEndpoint

KINDS: dict[str, type[Endpoint]] = {
    "pty": PtyEndpoint,
    "device": SerialEndpoint,
    "url": UrlEndpoint,
    "tcp-listen": TcpListenEndpoint,
    "internal": InternalEndpoint,
}

__all__ = ["KINDS", "Endpoint", "EndpointContext", "EndpointStats"]
