"""The bench's exception family: every error the bench raises derives from BenchError."""

from __future__ import annotations


class BenchError(Exception):
    """Base of every error raised by the bench (config, endpoints, control)."""


class EndpointError(BenchError):
    """An endpoint could not be opened or used (missing device, refused URL, port in use)."""


class ControlError(BenchError):
    """A control-socket request failed (no bench running, unknown wire, bad value)."""
