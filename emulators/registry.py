"""The emulator kinds a wiring may name, as an explicit table of ``module:class`` rows.

Rows are imported only when a wiring uses them; an import error surfaces as is (it is never
mistaken for "unknown kind").
"""

from __future__ import annotations

import importlib

from emulators.base import Device

KINDS: dict[str, str] = {
    "dtmf_base": "emulators.dtmf_beacons:BaseStation",
    "dtmf_beacons": "emulators.dtmf_beacons:BeaconBus",
    "dtmf_receiver": "emulators.dtmf_beacons:ReceiverBoard",
    "echo": "emulators.echo:EchoDevice",
    "modbus_io": "emulators.modbus_io:ModbusIoDevice",
    "pioneer_sip": "emulators.pioneer_sip:PioneerDevice",
    "rfid_reader": "emulators.rfid_reader:Pn532Device",
    "voice": "emulators.voice:VoicePc",
    "voice_converter": "emulators.voice:VoiceConverter",
}


def device_class(kind: str) -> type[Device]:
    try:
        target = KINDS[kind]
    except KeyError:
        raise KeyError(f"unknown emulator kind {kind!r} (known: {', '.join(sorted(KINDS))})") \
            from None
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr)
