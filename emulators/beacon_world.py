"""The world's ``beacons:`` list (thesis 3.5.1): ultrasonic beacons, each with a DTMF key.

    beacons:
      - {name: b1, key: "1", at: [-2500, -2500], address: 1}
      - {name: b2, key: "5", at: [2500, -2500], address: 2, level: 100, heading: 135, beam: 85}

``at`` mm; ``address`` 1..30 on the strobe bus (default: its place in the list, from 1);
``level`` dB SPL at 1 m on axis (100); ``heading`` degrees the transducer faces (omitted:
omnidirectional in the plane); ``beam`` the total −6 dB angle (85°). Names, keys and
addresses are unique. Checked like the rest of the world (``file:line: path: message``).
"""

from __future__ import annotations

from typing import Any

from core.checks import (BAD, COORD_LIMIT, Checker, as_list, describe, identifier, mapping,
                         number, point)
from core.numbers import Range
from emulators.acoustics import BeaconSpec
from wires.dtmf import MAX_ADDR, TONES

BEACON_KEYS = ("name", "key", "at", "address", "level", "heading", "beam")
ADDRESS = Range(1, MAX_ADDR, integer=True)  # on the strobe bus


def check_beacons(ck: Checker, data: Any) -> list[BeaconSpec]:
    out: list[BeaconSpec] = []
    seen: dict[str, dict[Any, int]] = {"name": {}, "key": {}, "address": {}}
    for i, item in enumerate(as_list(ck, data, ck.path("beacons")) or []):
        path = ck.path(f"beacons[{i}]")
        got = mapping(ck, item, path, BEACON_KEYS, ("name", "key", "at"))
        if got is None or any(k not in got for k in ("name", "key", "at")):
            continue
        name = identifier(ck, got["name"], f"{path}.name", "beacon")
        key = got["key"]
        if not isinstance(key, str) or key not in TONES:
            ck.err(f"{path}.key", f"expected a DTMF key (one of {''.join(TONES)}), got "
                                  f"{describe(key)}")
            key = BAD
        at = point(ck, got["at"], f"{path}.at")
        address = got.get("address", i + 1)
        if ADDRESS.takes(address):
            address = ADDRESS.check(address)  # 3.0 is 3
        else:
            ck.err(f"{path}.address", f"expected an address 1..{MAX_ADDR}, got "
                                      f"{describe(address)}")
            address = BAD
        level = number(ck, got.get("level", 100.0), f"{path}.level", 0, 200)
        heading = got.get("heading")
        if heading is not None:
            heading = number(ck, heading, f"{path}.heading", -360, 360)
        beam = number(ck, got.get("beam", 85.0), f"{path}.beam", 0, 360, lo_open=True)
        if BAD in (name, key, at, address, level, heading, beam):
            continue
        clash = False
        for field, value in (("name", name), ("key", key), ("address", address)):
            if value in seen[field]:
                ck.err(f"{path}.{field}", f"duplicate beacon {field} {value!r} (first at "
                                          f"beacons[{seen[field][value]}])")
                clash = True
            seen[field].setdefault(value, i)
        if clash:
            continue
        if not all(abs(c) <= COORD_LIMIT for c in at):
            continue
        out.append(BeaconSpec(name=name, x=float(at[0]), y=float(at[1]), key=key,
                              level_db=float(level), heading_deg=heading, beam_deg=float(beam),
                              address=address))
    return out
