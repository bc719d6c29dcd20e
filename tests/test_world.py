"""The world model: people's routes, robot motion with collision, the loader and its errors."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.errors import BenchError
from emulators.physics import Pose
from emulators.robots import P3DX, PEOPLEBOT
from emulators.world import (Person, Polygon, Room, Segment, World, WorldError,
                             load_world_file, parse_world, yaml_lines)

pytestmark = pytest.mark.timeout(60)


def error_of(data, **kw) -> str:
    with pytest.raises(WorldError) as e:
        World.from_config(data, **kw)
    return str(e.value)


def wall_world(*walls: tuple[float, float, float, float], people=()) -> World:
    return World(Room(tuple(Segment(*w) for w in walls)), people)


# --- people ------------------------------------------------------------------------------

def test_person_walks_the_waypoints_and_loops():
    # Legs: (0,0)->(1000,0) 1000 mm, ->(1000,1000) 1000 mm, back to (0,0) 1414.21 mm.
    p = Person("p1", ((0, 0), (1000, 0), (1000, 1000)), speed=500, loop=True)
    assert p.path_length == pytest.approx(2000 + 1000 * math.sqrt(2))
    assert p.position(0) == (0, 0)
    assert p.position(1) == pytest.approx((500, 0))
    assert p.position(3) == pytest.approx((1000, 500))
    assert p.position(4) == pytest.approx((1000, 1000))
    # t = 5: 500 mm down the diagonal back home, 500/√2 = 353.55 on each axis.
    assert p.position(5) == pytest.approx((1000 - 353.5534, 1000 - 353.5534))
    # One lap takes 3414.21 / 500 = 6.828 s; a second later it is 500 mm into lap two.
    lap = p.path_length / 500
    assert p.position(lap + 1) == pytest.approx((500, 0))


def test_person_without_loop_stays_at_the_end():
    p = Person("p1", ((0, 0), (1000, 0), (1000, 1000)), speed=500)
    assert p.position(100) == (1000, 1000)
    assert Person("s", ((7, 8),)).position(50) == (7, 8)  # one waypoint: standing
    assert Person("z", ((0, 0), (10, 0)), speed=0).position(50) == (0, 0)


def test_world_steps_people_and_time():
    w = World(Room(), [Person("p1", ((0, 0), (1000, 0)), speed=500)], dt=0.1)
    w.advance(1.0)
    assert w.t == pytest.approx(1.0)
    assert w.person_positions()["p1"] == pytest.approx((500, 0))
    segs, circles = w.obstacle_arrays()
    assert segs.shape == (0, 4) and circles == pytest.approx(np.array([[500, 0, 250]]))


# --- robots ------------------------------------------------------------------------------

def test_free_motion_and_wheel_travel():
    w = wall_world()
    r = w.add_robot("r", P3DX, Pose(0, 0, 0))
    r.v_left = r.v_right = 500.0
    w.advance(1.0)
    assert (r.pose.x, r.pose.y) == pytest.approx((500, 0))
    assert r.wheel_travel == pytest.approx((500, 500))
    assert r.contact == frozenset()


def test_wall_ahead_stops_the_robot_front_contact():
    # Wall at x = 400, body radius 250: the front touches when x = 150. At 5 mm a step the
    # robot stops at the last pose clear of the wall, 145 < x <= 150.
    w = wall_world((400, -2000, 400, 2000))
    r = w.add_robot("r", P3DX, Pose(0, 0, 0))
    r.v_left = r.v_right = 500.0
    w.advance(1.0)
    assert 145 - 1e-6 <= r.pose.x <= 150 + 1e-6 and r.pose.y == 0
    assert r.contact == {"front"} and r.contact_bearings == pytest.approx((0.0,))
    assert r.wheel_travel[0] == pytest.approx(r.pose.x)  # blocked steps roll nothing
    stopped = r.pose.x
    r.v_left = r.v_right = -500.0  # back away: free again
    w.step()
    assert r.contact == frozenset() and r.pose.x == pytest.approx(stopped - 5)


@pytest.mark.parametrize("heading_deg, v, sides", [
    (180, -500, {"rear"}),  # reversing into the wall behind
    (45, 500, {"front", "right"}),  # wall ahead-right: bearing -45°
    (135, -500, {"rear", "right"}),  # reversing: wall at bearing -135°
    (-45, 500, {"front", "left"}),
])
def test_contact_side(heading_deg, v, sides):
    w = wall_world((400, -2000, 400, 2000))
    r = w.add_robot("r", P3DX, Pose(0, 0, math.radians(heading_deg)))
    r.v_left = r.v_right = v
    w.advance(2.0)
    assert r.contact == sides
    assert r.pose.x <= 150 + 1e-6


def test_person_and_robot_block():
    # A person standing at (600, 0), radius 250: contact when the centres are 500 apart.
    w = wall_world(people=[Person("p1", ((600, 0),))])
    r = w.add_robot("r", P3DX, Pose(0, 0, 0))
    r.v_left = r.v_right = 500.0
    w.advance(1.0)
    assert 95 - 1e-6 <= r.pose.x <= 100 + 1e-6 and r.contact == {"front"}
    # Another robot (PeopleBot, radius 340) at (1000, 0) seen from a second P3-DX.
    w2 = wall_world()
    a = w2.add_robot("a", P3DX, Pose(0, 0, 0))
    b = w2.add_robot("b", PEOPLEBOT, Pose(1000, 0, math.pi))
    a.v_left = a.v_right = 500.0
    w2.advance(1.0)
    assert 405 - 1e-6 <= a.pose.x <= 410 + 1e-6 and a.contact == {"front"}
    assert b.contact == frozenset() and b.pose == Pose(1000, 0, math.pi)
    _, circles = w2.obstacle_arrays(exclude_robot="a")
    assert circles.tolist() == [[1000, 0, 340]]


def test_fast_robot_does_not_tunnel_through_a_wall():
    # 2000 mm in one 1 s step toward a wall 1000 mm away: the step is cut into pieces of at
    # most 62.5 mm (r/4), so the robot stops within one piece of contact (x = 750).
    w = wall_world((1000, -2000, 1000, 2000))
    r = w.add_robot("r", P3DX, Pose(0, 0, 0))
    r.v_left = r.v_right = 2000.0
    w.step(1.0)
    assert 750 - 62.5 <= r.pose.x <= 750 + 1e-6 and r.contact == {"front"}


def test_spinning_against_a_wall_is_allowed():
    w = wall_world((250, -2000, 250, 2000))  # touching: 250 from the centre, not inside
    r = w.add_robot("r", P3DX, Pose(0, 0, 0))
    r.v_left, r.v_right = -100.0, 100.0
    w.advance(1.0)
    assert r.pose.th == pytest.approx(200 / P3DX.wheel_base)


def test_world_uses_the_true_wheel_base():
    from emulators.physics import OdometryModel
    w = wall_world()
    r = w.add_robot("r", P3DX, Pose(0, 0, 0), OdometryModel(P3DX.wheel_base, 0.0, 0.1))
    r.v_left, r.v_right = -100.0, 100.0
    w.advance(1.0)
    assert r.pose.th == pytest.approx(200 / (1.1 * P3DX.wheel_base))


def test_duplicate_robot_and_bad_dt():
    w = wall_world()
    w.add_robot("r", P3DX, Pose(0, 0, 0))
    with pytest.raises(WorldError):
        w.add_robot("r", P3DX, Pose(0, 0, 0))
    with pytest.raises(ValueError):
        w.step(-1.0)


# --- loader: valid -----------------------------------------------------------------------

def test_default_world():
    w = World.from_config({})
    assert w.room.walls == (Segment(-5000, -5000, 5000, -5000), Segment(5000, -5000, 5000, 5000),
                            Segment(5000, 5000, -5000, 5000), Segment(-5000, 5000, -5000, -5000))
    assert list(w.robots) == ["robot"]
    r = w.robots["robot"]
    assert r.body is P3DX and r.pose == Pose(0, 0, 0) and (r.v_left, r.v_right) == (0, 0)
    assert w.dt == 0.01 and w.t == 0 and w.people == ()
    assert (w.beacons, w.tags, w.signals) == ({}, {}, {})
    assert World.default().room == w.room
    assert World.from_config(None).robots.keys() == {"robot"}


def test_full_config():
    w = World.from_config({
        "room": {"width": 6000, "height": 4000},
        "walls": [[0, 1000, 2000, 1000]],
        "obstacles": [[[1000, -1500], [1500, -1500], [1500, -1000]]],
        "people": [{"name": "p1", "waypoints": [[-2000, 0], [2000, 0]], "speed": 600,
                    "radius": 200, "loop": True}],
        "robots": {"pb": {"body": "peoplebot-sh", "pose": [-1000, -1000, 90],
                          "odometry": {"wheel_diameter_error": 0.01, "noise": 0.1}},
                   "dx": {"pose": [2000, -1000, -180.0]}},
        "step": 0.02,
    })
    assert len(w.room.walls) == 5 and w.room.walls[1] == Segment(3000, -2000, 3000, 2000)
    assert w.room.obstacles == (Polygon(((1000, -1500), (1500, -1500), (1500, -1000))),)
    assert w.room.segments().shape == (8, 4)
    assert w.people == (Person("p1", ((-2000, 0), (2000, 0)), 600, 200, True),)
    pb, dx = w.robots["pb"], w.robots["dx"]
    assert pb.body is PEOPLEBOT and pb.pose == Pose(-1000, -1000, math.pi / 2)
    assert pb.odometry.wheel_diameter_error == 0.01 and pb.odometry.noise == 0.1
    assert pb.odometry.wheel_base == PEOPLEBOT.wheel_base
    assert dx.body is P3DX and dx.pose.th == pytest.approx(math.pi)
    assert w.dt == 0.02


def test_room_null_and_no_robots():
    w = World.from_config({"room": None, "robots": {}})
    assert w.room.walls == () and w.robots == {}


# --- loader: errors ----------------------------------------------------------------------

ALLOWED = "room, walls, obstacles, people, robots, step, sensors, beacons, tags"


@pytest.mark.parametrize("data, message", [
    ({"wals": []}, f"world: world.wals: unknown key (expected one of: {ALLOWED})"),
    ({"room": {"depth": 3}},
     "world: world.room.depth: unknown key (expected one of: width, height)"),
    ({"robots": {"r": {"bdy": "p3dx"}}},
     "world: world.robots.r.bdy: unknown key (expected one of: body, pose, odometry)"),
    ({"step": "fast"}, "world: world.step: expected a number, got 'fast'"),
    ({"step": 0}, "world: world.step: must be > 0 and <= 1, got 0"),
    ({"room": {"width": True}}, "world: world.room.width: expected a number, got true"),
    ({"walls": {"a": 1}}, "world: world.walls: expected a list, got a mapping"),
    ({"walls": [[0, 0, "a", 1]]}, "world: world.walls[0][2]: expected a number, got 'a'"),
    ({"walls": [[0, 0, 1]]}, "world: world.walls[0]: expected [x1, y1, x2, y2], got a list of 3"),
    ({"walls": [[1000, 1000, 1000, 1000]]}, "world: world.walls[0]: wall has zero length"),
    ({"walls": [[0, 2e6, 1, 1]]},
     "world: world.walls[0][1]: must be between -1000000 and 1000000, got 2000000.0"),
    ({"obstacles": [[[0, 0], [1, 1]]]},
     "world: world.obstacles[0]: a polygon needs at least 3 points, got 2"),
    ({"obstacles": [[[3000, 0], [3100, 0], [3200, 0]]]},
     "world: world.obstacles[0]: polygon has zero area"),
    ({"obstacles": [5]}, "world: world.obstacles[0]: expected a list of [x, y] points, got 5"),
    ({"obstacles": [[[0, 0], [1, 1], [2]]]},
     "world: world.obstacles[0][2]: expected [x, y], got a list of 1"),
    ({"robots": {"r": {"body": "p4dx"}}}, ("world: world.robots.r.body: unknown robot body "
                                           "'p4dx' (expected one of: p3dx, p3dx-sh, "
                                           "peoplebot, peoplebot-sh)")),
    ({"robots": {"r": {"pose": [0, 0, 400]}}},
     "world: world.robots.r.pose[2]: must be between -360 and 360, got 400"),
    ({"robots": {"a b": {}}},
     "world: world.robots.a b: invalid robot name 'a b' (letters, digits, '_' and '-' only)"),
    ({"robots": [1]}, "world: world.robots: expected a mapping of robot names, got a list"),
    ({"robots": {"r": {"odometry": {"noise": -1}}}},
     "world: world.robots.r.odometry.noise: must be between 0 and 10, got -1"),
    ({"robots": {"r": {"pose": [4900, 0, 0]}}}, ("world: world.robots.r.pose: robot "
                                                 "(radius 250) overlaps a wall or obstacle "
                                                 "at (5000, 0)")),
    ({"obstacles": [[[-1000, -1000], [1000, -1000], [0, 1000]]]},
     "world: world.robots.robot.pose: robot is inside obstacles[0]"),
    ({"robots": {"a": {}, "b": {"pose": [300, 0, 0]}}},
     "world: world.robots.b.pose: robot overlaps robot 'a'"),
    ({"people": [{"name": "p1"}]}, "world: world.people[0]: missing required key 'waypoints'"),
    ({"people": [{"waypoints": []}]}, "world: world.people[0].waypoints: must not be empty"),
    ({"people": [{"waypoints": [[0, 0]], "loop": "yes"}]},
     "world: world.people[0].loop: expected true or false, got 'yes'"),
    ({"people": [{"name": "a", "waypoints": [[0, 0]]}, {"name": "a", "waypoints": [[1, 1]]}]},
     "world: world.people[1].name: duplicate person name 'a' (first at people[0])"),
    ([1, 2], "world: world: expected a mapping, got a list"),
])
def test_loader_errors(data, message):
    assert error_of(data) == message


def test_every_problem_is_listed_with_its_line():
    lines = {"world": 20, "world.step": 21, "world.people": 22, "world.people[0]": 23}
    text = error_of({"step": 0, "people": [{"name": "p1", "speed": -5}], "wals": 1},
                    source="wiring.yaml", lines=lines)
    assert text.splitlines() == [
        "wiring.yaml:20: world.wals: unknown key (expected one of: " + ALLOWED + ")",
        "wiring.yaml:21: world.step: must be > 0 and <= 1, got 0",
        "wiring.yaml:23: world.people[0]: missing required key 'waypoints'",
        "wiring.yaml:23: world.people[0].speed: must be between 0 and 10000, got -5",
    ]


def test_world_error_is_a_bench_error_and_pickles():
    with pytest.raises(BenchError) as e:
        World.from_config({"step": "x"})
    again = pickle.loads(pickle.dumps(e.value))
    assert str(again) == str(e.value) and again.problems == e.value.problems


# --- world files -------------------------------------------------------------------------

def test_world_file_loads(tmp_path):
    path = tmp_path / "w.yaml"
    path.write_text("room: {width: 8000, height: 6000}\n"
                    "people:\n  - {name: p1, waypoints: [[0, 2000], [1000, 2000]]}\n"
                    "robots:\n  r: {pose: [0, 0, 90]}\n")
    w = load_world_file(path)
    assert w.room.walls[0] == Segment(-4000, -3000, 4000, -3000)
    assert w.robots["r"].pose.th == pytest.approx(math.pi / 2)
    assert w.people[0].name == "p1"


def test_world_file_yaml_error_reports_its_line(tmp_path):
    path = tmp_path / "w.yaml"
    path.write_text("room: {width: 8000}\nwalls:\n  - [0, 0, 1, 1\npeople: []\n")
    with pytest.raises(WorldError) as e:
        load_world_file(path)
    assert str(e.value) == (f"{path}:4: (document): invalid YAML: while parsing a flow "
                            "sequence, expected ',' or ']', but got ':'")


def test_world_file_validation_errors_have_lines(tmp_path):
    path = tmp_path / "w.yaml"
    path.write_text("step: 0.1\n"
                    "walls:\n"
                    "  - [10, 1000, 100, 1000]\n"
                    "  - [0, 0, 0, 0]\n"
                    "wals: 1\n"
                    "robots:\n"
                    "  r:\n"
                    "    body: p4dx\n"
                    "step: 2\n")
    with pytest.raises(WorldError) as e:
        load_world_file(path)
    assert str(e.value).splitlines() == [
        f"{path}:4: walls[1]: wall has zero length",
        f"{path}:5: wals: unknown key (expected one of: {ALLOWED})",
        (f"{path}:8: robots.r.body: unknown robot body 'p4dx' (expected one of: p3dx, "
         "p3dx-sh, peoplebot, peoplebot-sh)"),
        f"{path}:9: step: duplicate key 'step' (first at line 1)",
        f"{path}:9: step: must be > 0 and <= 1, got 2",
    ]


def test_world_file_edge_cases(tmp_path):
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    assert load_world_file(empty).robots.keys() == {"robot"}  # the default world
    listy = tmp_path / "list.yaml"
    listy.write_text("- 1\n")
    with pytest.raises(WorldError, match=r"list.yaml:1: \(document\): expected a mapping"):
        load_world_file(listy)
    with pytest.raises(WorldError, match=r"missing.yaml: \(document\): cannot read file"):
        load_world_file(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_bytes(b"step: 0.1\nwalls: \xe9\n")
    with pytest.raises(WorldError, match=r"bad.yaml:2: \(document\): not valid UTF-8"):
        load_world_file(bad)
    with pytest.raises(WorldError, match=r"w.yaml:1: \(document\): invalid YAML: unacceptable"):
        parse_world("a: [\x07]", "w.yaml")


def test_yaml_lines_for_a_wiring_world_section():
    import yaml
    node = yaml.compose("bench: {}\nworld:\n  walls:\n    - [900, 0, 901, 1]\n    - [0, 0]\n")
    world_node = next(v for k, v in node.value if k.value == "world")
    lines = yaml_lines(world_node, "world")
    assert lines["world.walls"] == 3 and lines["world.walls[1]"] == 5
    data = yaml.safe_load("walls:\n  - [900, 0, 901, 1]\n  - [0, 0]\n")["walls"]
    assert error_of({"walls": data}, source="wiring.yaml", lines=lines) == \
        "wiring.yaml:5: world.walls[1]: expected [x1, y1, x2, y2], got a list of 2"


# --- fuzz --------------------------------------------------------------------------------

_KEYS = st.sampled_from(["room", "walls", "obstacles", "people", "robots", "step", "width",
                         "height", "name", "waypoints", "speed", "radius", "loop", "body",
                         "pose", "odometry", "noise", "wheel_diameter_error", "robot",
                         "p3dx", "x"])
_SCALARS = (st.none() | st.booleans() | st.integers(-10**30, 10**30)
            | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=5)
            | st.sampled_from(["p3dx", "peoplebot", "p4dx"]))
_DATA = st.recursive(_SCALARS, lambda inner: st.lists(inner, max_size=5)
                     | st.dictionaries(_KEYS | st.text(max_size=3), inner, max_size=5),
                     max_leaves=30)


_NUM = st.integers(-6000, 6000) | st.floats(-6000, 6000)
_PT = st.lists(_NUM, min_size=2, max_size=2)
# Close to the schema, so that many examples get through and the world is stepped.
_CONFIG = st.fixed_dictionaries({}, optional={
    "room": st.none() | st.fixed_dictionaries({}, optional={"width": _NUM, "height": _NUM}),
    "walls": st.lists(st.lists(_NUM, min_size=4, max_size=4), max_size=4),
    "obstacles": st.lists(st.lists(_PT, min_size=2, max_size=5), max_size=3),
    "people": st.lists(st.fixed_dictionaries(
        {"waypoints": st.lists(_PT, max_size=4)},
        optional={"speed": _NUM, "radius": _NUM, "loop": st.booleans()}), max_size=3),
    "robots": st.dictionaries(st.sampled_from(["a", "b", "c"]), st.fixed_dictionaries(
        {}, optional={"body": st.sampled_from(["p3dx", "peoplebot"]),
                      "pose": st.lists(_NUM, min_size=3, max_size=3)}), max_size=3),
    "step": st.floats(0, 2),
})


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_CONFIG | st.dictionaries(_KEYS, _DATA, max_size=6) | _DATA)
def test_from_config_fuzz(data):
    """Whatever the data: a World, or a WorldError whose every line names the source."""
    try:
        w = World.from_config(data)
    except WorldError as e:
        assert e.problems and all(str(p).startswith("world") for p in e.problems)
    else:
        for r in w.robots.values():
            r.v_left, r.v_right = 1000.0, 900.0
        for _ in range(3):
            w.step()
        for name in w.robots:
            segs, circles = w.obstacle_arrays(name)
            assert segs.shape[1] == 4 and circles.shape[1] == 3
