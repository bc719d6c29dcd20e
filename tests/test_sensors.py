"""World-driven signals: each sensor kind, the ``sensors:`` schema, and a module on a pty."""

import time

import numpy as np
import pytest

from emulators.sensors import (
    ActuatorSensor,
    AnalogSensor,
    ContactSensor,
    MotionSensor,
    Sensors,
    actuator,
    analog,
    contact,
    motion,
)
from emulators.world import Person, Polygon, Segment, World, WorldError, parse_world

pytestmark = pytest.mark.timeout(60)

SQUARE = Polygon(((0, -500), (1000, -500), (1000, 500), (0, 500)))  # x 0..1000, y ±500


def world_with(*people):
    return World(people=people)


def at(world, t):
    world.t = t
    return world


# A person walks x = -2000 -> 3000 along y = 0 at 1000 mm/s: inside the square for t in
# [2, 3], so with hold 2 s the motion input is 1 for t in [2, 5].
WALKER = Person("w", ((-2000, 0), (3000, 0)), speed=1000)


@pytest.mark.parametrize("t, expect", [(0, 0), (1.9, 0), (2.1, 1), (2.9, 1), (3.5, 1),
                                       (4.9, 1), (5.1, 0), (9, 0)])
def test_motion_walk_through(t, expect):
    assert motion(at(world_with(WALKER), t), t, MotionSensor("m", SQUARE)) == expect


def test_motion_fast_crossing_between_samples():
    # 10 m/s through a 1 m area: inside only for 0.1 s, between samples 0.25 s apart.
    fast = Person("f", ((-2000, 0), (3000, 0)), speed=10000)  # inside for t in [0.2, 0.3]
    sensor = MotionSensor("m", SQUARE, hold=0.0)
    assert motion(world_with(fast), 0.25, sensor) == 1
    assert motion(world_with(fast), 0.35, sensor) == 0
    assert motion(world_with(fast), 0.35, MotionSensor("m", SQUARE, hold=0.1)) == 1


def test_motion_through_a_corner_of_the_route():
    # Corner at (500, 0) inside; both neighbouring waypoints outside the area.
    p = Person("c", ((500, -2000), (500, 0), (3000, 0)), speed=1000)  # inside t in [1.5, 2.5]
    sensor = MotionSensor("m", SQUARE, hold=0.5)
    assert [motion(world_with(p), t, sensor) for t in (1.4, 1.6, 2.9, 3.1)] == [0, 1, 1, 0]


@pytest.mark.parametrize("t, expect", [(0.9, 0), (1.2, 1), (3.4, 1), (3.6, 0), (60, 0)])
def test_motion_standing_still_inside(t, expect):
    # Walks in from x = -1000, stops at (500, 0) at t = 1.5: seen from t = 1 until 3.5.
    p = Person("s", ((-1000, 0), (500, 0)), speed=1000)
    assert motion(world_with(p), t, MotionSensor("m", SQUARE)) == expect


def test_motion_never_walking_and_looping():
    still = Person("s", ((500, 0),))
    assert motion(world_with(still), 0.0, MotionSensor("m", SQUARE)) == 0
    assert motion(world_with(still), 10.0, MotionSensor("m", SQUARE)) == 0
    # A 8 m loop x -2000..2000 (4 s out, 4 s back): inside for t in [2, 3] and [5, 6], +8k.
    loop = Person("l", ((-2000, 0), (2000, 0)), speed=1000, loop=True)
    sensor = MotionSensor("m", SQUARE, hold=0.0)
    got = [motion(world_with(loop), t, sensor) for t in (1.5, 2.5, 4.0, 5.5, 10.5, 12.0)]
    assert got == [0, 1, 0, 1, 1, 0]


def test_contact():
    door = ContactSensor("d", Segment(2000, -500, 2000, 500), r=300)
    # WALKER is at x = -2000 + 1000 t: within 300 of the door segment for t in [3.7, 4.3].
    assert [contact(world_with(WALKER), t, door) for t in (3.6, 3.8, 4.0, 4.2, 4.4)] == \
        [1, 0, 0, 0, 1]
    assert contact(world_with(), 0.0, door) == 1
    beside = Person("b", ((2000, 700),))  # 200 mm past the door's end
    assert contact(world_with(beside), 0.0, door) == 0
    assert contact(world_with(beside), 0.0, ContactSensor("d", door.door, r=100)) == 1


def test_analog_noise_is_seeded_and_clamped():
    sensor = AnalogSensor("a", 120, noise=2.0)
    w = World()
    a = [analog(w, 0, sensor, np.random.default_rng(7)) for _ in range(1)]
    b = [analog(w, 0, sensor, np.random.default_rng(7)) for _ in range(1)]
    assert a == b
    rng = np.random.default_rng(7)
    expect = np.clip(np.round(120 + np.random.default_rng(7).normal(0, 2.0, 500)), 0, 255)
    values = [analog(w, 0, sensor, rng) for _ in range(500)]
    assert values == expect.astype(int).tolist()
    assert 119 < np.mean(values) < 121 and 1.5 < np.std(values) < 2.5
    assert analog(w, 0, AnalogSensor("a", 120)) == 120
    loud = np.random.default_rng(1)
    assert {analog(w, 0, AnalogSensor("a", 254, noise=50), loud) for _ in range(50)} <= \
        set(range(256))
    assert analog(w, 0, AnalogSensor("a", 0, noise=50), np.random.default_rng(2)) >= 0


def test_actuator_copies_a_signal():
    w = World()
    lamp = ActuatorSensor("lamp", "io1.do1")
    assert actuator(w, 0, lamp) == 0
    w.signals["io1.do1"] = 1
    assert actuator(w, 0, lamp) == 1


def test_sensors_object_updates_signals():
    w = parse_world("""
people: [{waypoints: [[-2000, 0], [3000, 0]], speed: 1000}]
sensors:
  - {name: io1.di1, kind: motion, area: [[0, -500], [1000, -500], [1000, 500], [0, 500]]}
  - {name: io1.di4, kind: contact, door: [2000, -500, 2000, 500]}
  - {name: io2.ai0, kind: analog, value: 120, noise: 2.0}
  - {name: lamp, kind: actuator, from: io1.do1}
""")
    sensors = Sensors(w, seed=3)
    assert {k: w.signals[k] for k in ("io1.di1", "io1.di4", "lamp")} == \
        {"io1.di1": 0, "io1.di4": 1, "lamp": 0}
    assert 100 < w.signals["io2.ai0"] < 140
    w.signals["io1.do1"] = 1
    w.advance(2.5)
    sensors.tick(w.dt)
    assert (w.signals["io1.di1"], w.signals["lamp"]) == (1, 1)
    w.advance(1.5)  # t = 4: within 500 mm of the door
    sensors.tick(w.dt)
    assert w.signals["io1.di4"] == 0
    again = Sensors(parse_world("sensors: [{name: a, kind: analog, value: 9, noise: 3}]"),
                    seed=3)
    first = Sensors(parse_world("sensors: [{name: a, kind: analog, value: 9, noise: 3}]"),
                    seed=3)
    assert again.world.signals == first.world.signals


def test_sensors_loaded_defaults():
    w = parse_world("""
sensors:
  - {name: m, kind: motion, area: [[0, 0], [100, 0], [0, 100]]}
  - {name: c, kind: contact, door: [0, 0, 1, 0]}
  - {name: a, kind: analog, value: 7}
""")
    assert [(s.kind, getattr(s, "hold", None)) for s in w.sensors] == \
        [("motion", 2.0), ("contact", None), ("analog", None)]
    assert w.sensors[1].r == 500.0 and w.sensors[2].noise == 0.0
    assert parse_world("").sensors == () and World().sensors == ()


ERRORS = {
    "not a list": ("sensors: 3", "w.yaml:1: sensors: expected a list, got 3"),
    "not a mapping": ("sensors: [3]", "w.yaml:1: sensors[0]: expected a mapping, got 3"),
    "no kind": ("sensors:\n  - {name: a, value: 1}",
                "w.yaml:2: sensors[0]: missing required key 'kind'"),
    "bad kind": ("sensors:\n  - {name: a, kind: sonar}",
                 "w.yaml:2: sensors[0].kind: unknown sensor kind 'sonar' "
                 "(expected one of: motion, contact, analog, actuator)"),
    "no name": ("sensors:\n  - {kind: analog, value: 1}",
                "w.yaml:2: sensors[0]: missing required key 'name'"),
    "bad name": ("sensors:\n  - {name: 'a b', kind: analog, value: 1}",
                 "w.yaml:2: sensors[0].name: invalid signal name 'a b' "
                 "(letters, digits, '_', '-' and '.' only)"),
    "unknown key": ("sensors:\n  - {name: a, kind: analog, value: 1, hold: 2}",
                    "w.yaml:2: sensors[0].hold: unknown key "
                    "(expected one of: name, kind, value, noise)"),
    "missing area": ("sensors:\n  - {name: a, kind: motion}",
                     "w.yaml:2: sensors[0]: missing required key 'area'"),
    "flat area": ("sensors:\n  - {name: a, kind: motion, area: [[0, 0], [1, 1], [2, 2]]}",
                  "w.yaml:2: sensors[0].area: polygon has zero area"),
    "negative hold": ("sensors:\n  - {name: a, kind: motion, hold: -1,\n"
                      "     area: [[0, 0], [100, 0], [0, 100]]}",
                      "w.yaml:2: sensors[0].hold: must be between 0 and 3600, got -1"),
    "short door": ("sensors:\n  - {name: d, kind: contact, door: [0, 0, 1]}",
                   "w.yaml:2: sensors[0].door: expected [x1, y1, x2, y2], got a list of 3"),
    "zero door": ("sensors:\n  - {name: d, kind: contact, door: [5, 5, 5, 5]}",
                  "w.yaml:2: sensors[0].door: door has zero length"),
    "zero r": ("sensors:\n  - {name: d, kind: contact, door: [0, 0, 1, 0], r: 0}",
               "w.yaml:2: sensors[0].r: must be > 0 and <= 1000000, got 0"),
    "value range": ("sensors:\n  - {name: a, kind: analog, value: 300}",
                    "w.yaml:2: sensors[0].value: must be between 0 and 255, got 300"),
    "noise type": ("sensors:\n  - {name: a, kind: analog, value: 1, noise: loud}",
                   "w.yaml:2: sensors[0].noise: expected a number, got 'loud'"),
    "self copy": ("sensors:\n  - {name: a, kind: actuator, from: a}",
                  "w.yaml:2: sensors[0].from: an actuator cannot copy its own signal 'a'"),
    "from type": ("sensors:\n  - {name: a, kind: actuator, from: 1}",
                  "w.yaml:2: sensors[0].from: expected a signal name, got 1"),
    "duplicate": ("sensors:\n  - {name: a, kind: analog, value: 1}\n"
                  "  - {name: a, kind: actuator, from: b}",
                  "w.yaml:3: sensors[1].name: duplicate sensor name 'a' (first at sensors[0])"),
}


@pytest.mark.parametrize("case", ERRORS, ids=list(ERRORS))
def test_loader_errors(case):
    text, message = ERRORS[case]
    with pytest.raises(WorldError) as e:
        parse_world(text, "w.yaml")
    assert str(e.value) == message


def test_loader_error_in_a_wiring_section():
    with pytest.raises(WorldError) as e:
        World.from_config({"sensors": [{"name": "a", "kind": "analog", "value": -1}]},
                          "wiring.yaml", {"world.sensors[0]": 7})
    assert str(e.value) == \
        "wiring.yaml:7: world.sensors[0].value: must be between 0 and 255, got -1"


WIRING = """
wires:
  bus:
    pacing: off
    protocol: modbus
    ends:
      io: {kind: internal}
      master: {kind: pty}
emulators:
  io:
    kind: modbus_io
    port: bus.io
world:
  people:
    - {name: visitor, waypoints: [[-1000, 0], [3000, 0]], speed: 1000}
  sensors:
    - {name: io1.di1, kind: motion, hold: 0.5,
       area: [[0, -500], [1000, -500], [1000, 500], [0, 500]]}
"""


def test_motion_input_read_by_pymodbus(bench_panel):
    """The visitor enters the area at t = 1 s and leaves at 2 s; hold 0.5 s."""
    from pymodbus.client import ModbusSerialClient

    tp = bench_panel(WIRING)
    assert tp.panel.simulation is not None
    client = ModbusSerialClient(tp.port("bus.master"), baudrate=9600, timeout=1, retries=0)
    assert client.connect()

    def di1():
        reply = client.read_discrete_inputs(0, count=16, device_id=1)
        assert not reply.isError()
        return reply.bits[1], tp.panel.world.t

    try:
        seen = [di1()]
        assert seen[0] == (False, pytest.approx(seen[0][1])) and seen[0][1] < 0.9
        deadline = time.monotonic() + 5
        while not seen[-1][0]:
            assert time.monotonic() < deadline, f"motion never seen: {seen[-3:]}"
            time.sleep(0.05)
            seen.append(di1())
        assert seen[-1][1] >= 0.99
        while seen[-1][0]:
            assert time.monotonic() < deadline, f"motion never cleared: {seen[-3:]}"
            time.sleep(0.05)
            seen.append(di1())
        assert seen[-1][1] >= 2.49
    finally:
        client.close()
