"""The shared world model: a room, people walking their routes, robots' true poses, time.

Every device emulator of the bench works over one :class:`World`. It is plain data plus one
method that moves it, :meth:`World.step`; the simulation owns time (the bench calls
``step(dt)``), the physics are the pure functions of :mod:`emulators.physics`.

Units: mm, mm/s, seconds and radians inside; degrees only where a user writes a heading
(``pose: [x, y, heading_deg]``). World frame: x right, y up, heading 0 = +x, CCW positive.

Loading: :meth:`World.from_config` validates the plain data of the ``world:`` section of a
wiring; :func:`load_world_file` reads a YAML file with the same keys at its top level. Both
return a :class:`World` or raise :class:`WorldError`, whose lines read
``SOURCE:LINE: path: message`` (``SOURCE: path: message`` when the line is unknown). The
schema is in ``docs/world.md``.
"""

from __future__ import annotations

import itertools
import math
import os
import re
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from core.errors import Problem, ProblemsError
from core.files import load_file, read_yaml, yaml_lines  # re-exported: the loaders' names
from core.numbers import NumberError, Range, shown
from emulators import physics
from emulators.physics import OdometryModel, Pose
from emulators.robots import BODIES, RobotBody

__all__ = ["Pose", "Segment", "Polygon", "Room", "Person", "RobotState", "World",
           "WorldError", "WorldProblem", "load_world_file", "parse_world", "read_yaml",
           "yaml_lines"]

Point = tuple[float, float]

DEFAULT_ROOM = 10000.0  # mm, side of the default square room
DEFAULT_STEP = 0.01  # s
COORD_LIMIT = 1e6  # mm: every coordinate of a world file lies within ±1 km


# --- The data model ----------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class Segment:
    """A wall segment from (x1, y1) to (x2, y2), mm."""

    x1: float
    y1: float
    x2: float
    y2: float


@dataclass(frozen=True, slots=True)
class Polygon:
    """A closed polygon (an obstacle): the last point joins the first."""

    points: tuple[Point, ...]

    def edges(self) -> tuple[Segment, ...]:
        pts = self.points
        return tuple(Segment(*a, *b) for a, b in zip(pts, (*pts[1:], pts[0])) if a != b)


@dataclass(frozen=True)
class Room:
    """The static geometry: walls and obstacles."""

    walls: tuple[Segment, ...] = ()
    obstacles: tuple[Polygon, ...] = ()
    _segments: np.ndarray | None = field(default=None, init=False, repr=False, compare=False)

    @staticmethod
    def rectangle(width: float, height: float) -> tuple[Segment, ...]:
        """The 4 walls of a ``width × height`` room centred on the origin."""
        w, h = width / 2, height / 2
        return (Segment(-w, -h, w, -h), Segment(w, -h, w, h), Segment(w, h, -w, h),
                Segment(-w, h, -w, -h))

    def segments(self) -> np.ndarray:
        """Walls and obstacle edges as an ``(N, 4)`` array of ``x1 y1 x2 y2`` (cached)."""
        if self._segments is None:
            segs = [*self.walls, *(e for p in self.obstacles for e in p.edges())]
            rows = np.array([(s.x1, s.y1, s.x2, s.y2) for s in segs], dtype=float)
            rows = rows.reshape(-1, 4)
            rows.setflags(write=False)
            object.__setattr__(self, "_segments", rows)
        return self._segments


@dataclass(frozen=True)
class Person:
    """Someone walking ``waypoints`` at a constant ``speed`` (mm/s), seen as a circle.

    At the last waypoint a person with ``loop`` walks back to the first and starts over;
    without it they stay there."""

    name: str
    waypoints: tuple[Point, ...]
    speed: float = 800.0
    radius: float = 250.0
    loop: bool = False
    _legs: tuple[tuple[Point, Point, float, float], ...] = field(
        default=(), init=False, repr=False, compare=False)  # (start, end, length, cum. start)

    def __post_init__(self) -> None:
        if not self.waypoints:
            raise ValueError(f"person {self.name!r} needs at least one waypoint")
        pts = list(self.waypoints) + ([self.waypoints[0]] if self.loop else [])
        legs, total = [], 0.0
        for a, b in itertools.pairwise(pts):
            length = math.dist(a, b)
            if length > 0:
                legs.append((a, b, length, total))
                total += length
        object.__setattr__(self, "_legs", tuple(legs))

    @property
    def path_length(self) -> float:
        """Length of one pass along the route (back to the start included for a loop)."""
        return self._legs[-1][2] + self._legs[-1][3] if self._legs else 0.0

    def position(self, t: float) -> Point:
        """Where the person is ``t`` seconds after the start (piecewise linear)."""
        total = self.path_length
        if total == 0 or self.speed <= 0 or t <= 0:
            return self.waypoints[0]
        s = self.speed * t
        s = math.fmod(s, total) if self.loop else min(s, total)
        for a, b, length, start in self._legs:
            if s <= start + length:
                f = (s - start) / length
                return (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]))
        return self._legs[-1][1]


@dataclass(slots=True)
class RobotState:
    """One robot's ground truth. ``v_left`` / ``v_right`` are true wheel ground speeds
    (mm/s) set by the robot's emulator; :meth:`World.step` moves ``pose`` with them.

    ``contact`` holds the sides ("front", "rear", "left", "right") the last step's move ran
    into (or touches), ``contact_bearings`` the direction of each contact relative to the
    heading (rad); both are empty when the body touches nothing. ``wheel_travel`` is the
    cumulative distance each wheel truly rolled (mm), the encoder's view of the truth.
    ``odometry`` describes how the real wheels differ from the nominal ones.
    """

    name: str
    body: RobotBody
    pose: Pose
    v_left: float = 0.0
    v_right: float = 0.0
    odometry: OdometryModel | None = None
    contact: frozenset[str] = frozenset()
    contact_bearings: tuple[float, ...] = ()
    wheel_travel: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        if self.odometry is None:
            self.odometry = OdometryModel(self.body.wheel_base)


class World:
    """The room, the people, the robots (``name -> RobotState``) and simulated time ``t``."""

    def __init__(self, room: Room | None = None, people: Sequence[Person] = (),
                 dt: float = DEFAULT_STEP) -> None:
        self.room = room if room is not None else Room()
        self.people = tuple(people)
        self.robots: dict[str, RobotState] = {}
        self.dt = dt  # the simulation step (s) the bench advances the world by
        self.t = 0.0
        # Extension points, filled by later components; the world itself never reads them.
        self.beacons: dict[str, Any] = {}  # ultrasonic DTMF beacons (thesis §3.5.1)
        self.ultrasound: list[Any] = []  # receivers that hear beacon bursts (dtmf_beacons)
        self.tags: dict[str, Any] = {}  # floor RFID tags (thesis §3.5.2)
        self.signals: dict[str, Any] = {}  # named values shared between emulators
        self.sensors: tuple[Any, ...] = ()  # what drives signals (emulators.sensors)

    @classmethod
    def default(cls) -> World:
        """An empty 10 × 10 m room centred on the origin, a P3-DX at the origin facing +x."""
        return cls.from_config({})

    @classmethod
    def from_config(cls, data: Mapping[str, Any] | None, source: str = "world",
                    lines: Mapping[str, int] | None = None, *, prefix: str = "world") -> World:
        """Validate plain data (the ``world:`` section of a wiring) into a World.

        ``lines`` maps paths (``world.walls[2]``) to source lines; ``prefix`` starts every
        path. Raises :class:`WorldError` listing every problem."""
        return _load(data, _Checker(source, lines or {}, prefix))

    def add_robot(self, name: str, body: RobotBody, pose: Pose,
                  odometry: OdometryModel | None = None) -> RobotState:
        if name in self.robots:
            raise WorldError([WorldProblem("world", None, f"robots.{name}",
                                           "duplicate robot name")])
        state = RobotState(name, body, pose, odometry=odometry)
        self.robots[name] = state
        return state

    def person_positions(self) -> dict[str, Point]:
        return {p.name: p.position(self.t) for p in self.people}

    def obstacle_arrays(self, exclude_robot: str | None = None
                        ) -> tuple[np.ndarray, np.ndarray]:
        """What a sensor sees now: wall/obstacle segments ``(N, 4)`` and circles ``(M, 3)``
        (``cx cy r``) for the people and every robot but ``exclude_robot``."""
        rows = [(*p.position(self.t), p.radius) for p in self.people]
        rows += [(s.pose.x, s.pose.y, s.body.radius) for n, s in self.robots.items()
                 if n != exclude_robot]
        return self.room.segments(), np.array(rows, dtype=float).reshape(-1, 3)

    def step(self, dt: float | None = None) -> None:
        """Advance time by ``dt`` (default ``self.dt``): people walk, then each robot moves
        by its wheel speeds unless the move runs into something (see :func:`_move`)."""
        dt = self.dt if dt is None else dt
        if not dt >= 0:
            raise ValueError(f"dt must be >= 0, got {dt!r}")
        self.t += dt
        for name, state in self.robots.items():
            segments, circles = self.obstacle_arrays(exclude_robot=name)
            _move(state, segments, circles, dt)

    def advance(self, duration: float) -> None:
        """Advance by ``duration`` seconds in steps of ``self.dt`` (the last one shorter)."""
        n = math.floor(duration / self.dt + 1e-9)
        for _ in range(n):
            self.step()
        if (rest := duration - n * self.dt) > 1e-12:
            self.step(rest)


def _move(state: RobotState, segments: np.ndarray, circles: np.ndarray, dt: float) -> None:
    """Move one robot for ``dt`` with collision.

    The step is cut into pieces of at most a quarter of the body radius, so a robot cannot
    pass through a thin wall. A piece that would bring the body (a circle) into a wall,
    obstacle, person or robot it is moving toward is refused: the robot keeps its previous
    pose for the rest of the step and ``contact`` records the sides hit. Moving away from
    something already touching (a person who walked into the robot) is allowed.
    """
    r = state.body.radius
    b = state.odometry.true_wheel_base
    speed = max(abs(state.v_left), abs(state.v_right))
    pieces = max(1, math.ceil(speed * dt / (r / 4)))
    h = dt / pieces
    bearings: list[float] = []
    for _ in range(pieces):
        new = physics.diff_drive(state.pose, state.v_left, state.v_right, b, h)
        points = (physics.circle_hits_segments(new.x, new.y, r, segments)
                  + physics.circle_hits_circles(new.x, new.y, r, circles))
        bearings = [physics.contact_bearing(new, p) for p in points]
        dx, dy = new.x - state.pose.x, new.y - state.pose.y
        if any(dx * (px - new.x) + dy * (py - new.y) > 0 for px, py in points):
            break
        state.pose = new
        left, right = state.wheel_travel
        state.wheel_travel = (left + state.v_left * h, right + state.v_right * h)
    state.contact = physics.contact_sides(bearings)
    state.contact_bearings = tuple(bearings)


# --- Errors ------------------------------------------------------------------------------

WorldProblem = Problem


class WorldError(ProblemsError):
    """A world description is unreadable or invalid; ``str()`` lists every problem."""


# --- Loader: plain data -> World ---------------------------------------------------------

TOP_KEYS = ("room", "walls", "obstacles", "people", "robots", "step", "sensors", "beacons",
            "tags")
ROOM_KEYS = ("width", "height")
PERSON_KEYS = ("name", "waypoints", "speed", "radius", "loop")
ROBOT_KEYS = ("body", "pose", "odometry")
ODOMETRY_KEYS = ("wheel_diameter_error", "wheel_base_error", "noise")
DEFAULT_ROBOTS: Mapping[str, Any] = {"robot": {}}

_NAME_RE = re.compile(r"[A-Za-z0-9_-]+")
_BAD = object()  # a check failed and has reported why
_LAST_PART = re.compile(r"(\.[^.\[]*|\[\d+\])$")


class _Checker:
    """Where problems go, and how a path finds its line."""

    def __init__(self, source: str, lines: Mapping[str, int], prefix: str) -> None:
        self.source, self.lines, self.prefix = source, lines, prefix
        self.problems: list[WorldProblem] = []

    def path(self, *parts: str) -> str:
        return ".".join(p for p in (self.prefix, *parts) if p).replace(".[", "[")

    def err(self, path: str, message: str) -> None:
        line, probe = None, path
        while line is None:
            line = self.lines.get(probe)
            if not probe:
                break
            probe = _LAST_PART.sub("", probe) if _LAST_PART.search(probe) else ""
        self.problems.append(WorldProblem(self.source, line, path or "(document)", message))


def _describe(v: Any) -> str:
    if isinstance(v, Mapping):
        return "a mapping"
    if isinstance(v, (list, tuple)):
        return "a list"
    if v is None or isinstance(v, bool):
        return {None: "null", True: "true", False: "false"}[v]
    if type(v) is int:  # repr() refuses an integer of thousands of digits
        return shown(v)
    text = repr(v)
    return text if len(text) <= 40 else text[:37] + "..."


def _fmt(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else repr(x)


def _number(ck: _Checker, v: Any, path: str, lo: float, hi: float,
            lo_open: bool = False) -> Any:
    """A finite int or float in the range, as a float (YAML's true is no number): the rule
    of :mod:`core.numbers`."""
    rule = Range(lo, hi, low_open=lo_open)
    try:
        return rule.check(v)
    except NumberError as e:
        ck.err(path, e.refusal(_describe(v)))
        return _BAD


def _coord(ck: _Checker, v: Any, path: str) -> Any:
    return _number(ck, v, path, -COORD_LIMIT, COORD_LIMIT)


def _tuple(ck: _Checker, v: Any, path: str, names: Sequence[str],
           checks: Sequence[Callable[[_Checker, Any, str], Any]]) -> Any:
    """A fixed-length list such as ``[x, y]``: a tuple of checked values, or _BAD."""
    shape = f"[{', '.join(names)}]"
    if not isinstance(v, (list, tuple)):
        ck.err(path, f"expected {shape}, got {_describe(v)}")
        return _BAD
    if len(v) != len(names):
        ck.err(path, f"expected {shape}, got a list of {len(v)}")
        return _BAD
    out = tuple(check(ck, x, f"{path}[{i}]") for i, (x, check) in enumerate(zip(v, checks)))
    return _BAD if _BAD in out else out


def _heading(ck: _Checker, v: Any, path: str) -> Any:
    return _number(ck, v, path, -360, 360)


def _point(ck: _Checker, v: Any, path: str) -> Any:
    return _tuple(ck, v, path, ("x", "y"), (_coord, _coord))


def _list(ck: _Checker, v: Any, path: str) -> list[Any] | None:
    """A list (null: empty), or None after reporting."""
    if v is None:
        return []
    if not isinstance(v, (list, tuple)):
        ck.err(path, f"expected a list, got {_describe(v)}")
        return None
    return list(v)


def _mapping(ck: _Checker, v: Any, path: str, allowed: Sequence[str],
             required: Sequence[str] = ()) -> dict[Any, Any] | None:
    """A mapping (null: empty) with only ``allowed`` keys, or None after reporting."""
    if v is None:
        v = {}
    if not isinstance(v, Mapping):
        ck.err(path, f"expected a mapping, got {_describe(v)}")
        return None
    for key in v:
        if key not in allowed:
            ck.err(f"{path}.{key}" if path else str(key),
                   f"unknown key (expected one of: {', '.join(allowed)})")
    for key in required:
        if key not in v:
            ck.err(path, f"missing required key {key!r}")
    return {k: x for k, x in v.items() if k in allowed}


def _name(ck: _Checker, v: Any, path: str, noun: str) -> Any:
    if not isinstance(v, str) or not v:
        ck.err(path, f"expected a {noun} name, got {_describe(v)}")
        return _BAD
    if not _NAME_RE.fullmatch(v):
        ck.err(path, f"invalid {noun} name {v!r} (letters, digits, '_' and '-' only)")
        return _BAD
    return v


def _walls(ck: _Checker, data: Any) -> list[Segment]:
    out = []
    names, checks = ("x1", "y1", "x2", "y2"), (_coord,) * 4
    for i, item in enumerate(_list(ck, data, ck.path("walls")) or []):
        path = ck.path(f"walls[{i}]")
        if (w := _tuple(ck, item, path, names, checks)) is _BAD:
            continue
        if w[:2] == w[2:]:
            ck.err(path, "wall has zero length")
        else:
            out.append(Segment(*w))
    return out


def _polygon(ck: _Checker, item: Any, path: str) -> Polygon | None:
    if not isinstance(item, (list, tuple)):
        ck.err(path, f"expected a list of [x, y] points, got {_describe(item)}")
        return None
    if len(item) < 3:
        ck.err(path, f"a polygon needs at least 3 points, got {len(item)}")
        return None
    pts = [_point(ck, p, f"{path}[{j}]") for j, p in enumerate(item)]
    if _BAD in pts:
        return None
    area = sum(x1 * y2 - x2 * y1 for (x1, y1), (x2, y2) in zip(pts, pts[1:] + pts[:1])) / 2
    if abs(area) < 1.0:  # mm²: all points on one line
        ck.err(path, "polygon has zero area")
        return None
    return Polygon(tuple(pts))


def _obstacles(ck: _Checker, data: Any) -> list[Polygon]:
    items = _list(ck, data, ck.path("obstacles")) or []
    polys = [_polygon(ck, item, ck.path(f"obstacles[{i}]")) for i, item in enumerate(items)]
    return [p for p in polys if p is not None]


def _room(ck: _Checker, data: Any, present: bool) -> list[Segment]:
    if present and data is None:  # 'room: null': no enclosing walls
        return []
    path = ck.path("room")
    got = _mapping(ck, data, path, ROOM_KEYS)
    if got is None:
        return []
    size = [_number(ck, got.get(k, DEFAULT_ROOM), f"{path}.{k}", 0, 2 * COORD_LIMIT,
                    lo_open=True) for k in ROOM_KEYS]
    return [] if _BAD in size else list(Room.rectangle(*size))


def _people(ck: _Checker, data: Any) -> list[Person]:
    out, seen = [], {}
    for i, item in enumerate(_list(ck, data, ck.path("people")) or []):
        path = ck.path(f"people[{i}]")
        if (got := _mapping(ck, item, path, PERSON_KEYS, ("waypoints",))) is None:
            continue
        name = _name(ck, got.get("name", f"p{i + 1}"), f"{path}.name", "person")
        if name is not _BAD and name in seen:
            ck.err(f"{path}.name",
                   f"duplicate person name {name!r} (first at people[{seen[name]}])")
            name = _BAD
        elif name is not _BAD:
            seen[name] = i
        wp_path = f"{path}.waypoints"
        wps = _list(ck, got.get("waypoints", []), wp_path) if "waypoints" in got else None
        if wps is not None and not wps:
            ck.err(wp_path, "must not be empty")
        points = [_point(ck, p, f"{wp_path}[{j}]") for j, p in enumerate(wps or [])]
        speed = _number(ck, got.get("speed", 800.0), f"{path}.speed", 0, 10000)
        radius = _number(ck, got.get("radius", 250.0), f"{path}.radius", 0, 5000, lo_open=True)
        loop = got.get("loop", False)
        if type(loop) is not bool:
            ck.err(f"{path}.loop", f"expected true or false, got {_describe(loop)}")
            loop = _BAD
        if points and _BAD not in (name, speed, radius, loop, *points):
            out.append(Person(name, tuple(points), speed, radius, loop))
    return out


@dataclass(frozen=True)
class _RobotSpec:
    name: str
    body: RobotBody
    pose: Pose
    odometry: OdometryModel


def _odometry(ck: _Checker, data: Any, path: str, body: Any) -> Any:
    if (got := _mapping(ck, data, path, ODOMETRY_KEYS)) is None:
        return _BAD
    limits = {"wheel_diameter_error": (-0.5, 0.5), "wheel_base_error": (-0.5, 0.5),
              "noise": (0, 10)}
    vals = {k: _number(ck, got.get(k, 0.0), f"{path}.{k}", *limits[k]) for k in ODOMETRY_KEYS}
    if _BAD in vals.values() or body is _BAD:
        return _BAD
    return OdometryModel(body.wheel_base, **vals)


def _robots(ck: _Checker, data: Any) -> list[_RobotSpec]:
    out = []
    top = ck.path("robots")
    if data is None:
        return out
    if not isinstance(data, Mapping):
        ck.err(top, f"expected a mapping of robot names, got {_describe(data)}")
        return out
    for key, entry in data.items():
        path = f"{top}.{key}"
        name = _name(ck, key, path, "robot")
        if (got := _mapping(ck, entry, path, ROBOT_KEYS)) is None:
            continue
        body_name = got.get("body", "p3dx")
        body: Any = BODIES.get(body_name) if isinstance(body_name, str) else None
        if body is None:
            ck.err(f"{path}.body", f"unknown robot body {_describe(body_name)} "
                                   f"(expected one of: {', '.join(BODIES)})")
            body = _BAD
        pose = _tuple(ck, got.get("pose", [0, 0, 0]), f"{path}.pose",
                      ("x", "y", "heading_deg"), (_coord, _coord, _heading))
        odo = _odometry(ck, got.get("odometry"), f"{path}.odometry", body)
        if _BAD not in (name, body, pose, odo):
            out.append(_RobotSpec(name, body, Pose(pose[0], pose[1],
                                                   physics.wrap_angle(math.radians(pose[2]))),
                                  odo))
    return out


def _check_placement(ck: _Checker, room: Room, robots: Sequence[_RobotSpec]) -> None:
    """Robots must start clear of walls, obstacles and one another."""
    segs = room.segments()
    for i, r in enumerate(robots):
        path = ck.path(f"robots.{r.name}.pose")
        x, y, radius = r.pose.x, r.pose.y, r.body.radius
        if hits := physics.circle_hits_segments(x, y, radius, segs):
            hx, hy = hits[0]
            ck.err(path, f"robot (radius {_fmt(radius)}) overlaps a wall or obstacle "
                         f"at ({hx:.0f}, {hy:.0f})")
        for j, poly in enumerate(room.obstacles):
            if physics.point_in_polygon(x, y, poly.points):
                ck.err(path, f"robot is inside obstacles[{j}]")
        for other in robots[:i]:
            if math.hypot(x - other.pose.x, y - other.pose.y) < radius + other.body.radius:
                ck.err(path, f"robot overlaps robot {other.name!r}")


def _load(data: Any, ck: _Checker) -> World:
    got = _mapping(ck, data, ck.path(), TOP_KEYS)
    world = None
    if got is not None:
        walls = _room(ck, got.get("room"), "room" in got) + _walls(ck, got.get("walls"))
        room = Room(tuple(walls), tuple(_obstacles(ck, got.get("obstacles"))))
        people = _people(ck, got.get("people"))
        robots = _robots(ck, got.get("robots", DEFAULT_ROBOTS))
        dt = _number(ck, got.get("step", DEFAULT_STEP), ck.path("step"), 0, 1, lo_open=True)
        from emulators.sensors import check_sensors  # it builds on this module
        sensors = check_sensors(ck, got.get("sensors"))
        from emulators.beacon_world import check_beacons  # it builds on this module
        beacons = check_beacons(ck, got.get("beacons"))
        from emulators.tag_world import TagMap, check_tags  # it builds on this module
        tags = check_tags(ck, got.get("tags"))
        _check_placement(ck, room, robots)
        world = World(room, people, DEFAULT_STEP if dt is _BAD else dt)
        world.sensors = tuple(sensors)
        world.beacons = {b.name: b for b in beacons}
        world.tags, world.tag_file = TagMap(tags, tags.file), tags.file
        for r in robots:
            world.add_robot(r.name, r.body, r.pose, r.odometry)
    if ck.problems or world is None:
        raise WorldError(sorted(ck.problems, key=lambda p: p.line or 0))
    return world


# --- Loader: YAML file -> World --------------------------------------------------------

def parse_world(text: str, source: str = "world.yaml") -> World:
    """A World from YAML ``text`` whose top-level keys are those of ``world:``."""
    data, lines, problems = read_yaml(text, source)
    if data is None and problems:
        raise WorldError(problems)
    ck = _Checker(source, lines, "")
    ck.problems.extend(problems)
    return _load(data, ck)


def load_world_file(path: str | os.PathLike) -> World:
    """Read and validate the UTF-8 YAML world file at ``path``. Raises WorldError."""
    return load_file(path, parse_world, WorldError)
