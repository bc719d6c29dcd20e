"""A loopback device: every byte it receives goes straight back.

Useful to check a bench wire (pacing, faults, captures) and a program's port handling
without any protocol. ``python -m emulators.echo --port PATH|URL`` runs it standalone.
"""

from __future__ import annotations

from emulators.base import Device


class EchoDevice(Device):
    defaults = {"upper": False}  # upper: echo ASCII letters in upper case (tells echo from loop)

    def receive(self, data: bytes) -> None:
        if self.port is not None:
            self.port.write(data.upper() if self.options["upper"] else data)


if __name__ == "__main__":
    from bench.standalone import main

    main("echo")
