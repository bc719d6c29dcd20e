"""Scenario timelines: timed events the bench plays on its own clock.

A wiring's ``scenario:`` section is a list of events, each at a time ``at`` (seconds since
the bench started) doing exactly one thing::

    scenario:
      - {at: 2.0, set: doorbell, value: 1, for: 0.3}    # world.signals; a pulse with 'for'
      - {at: 10.0, walk: visitor, to: [3000, 0], speed: 800}  # a person walks from here
      - {at: 30.0, say: STOP}                           # the voice emulator(s) say it
      - {at: 40.0, fault: base, unplug: 3}              # a wire cut for 3 s
      - {at: 50.0, fault: radio, drop: 0.2, for: 10}    # a wire's faults, for a while

Three layers, each testable alone:

* :func:`parse_scenario` validates the plain data into a :class:`Timeline` or raises
  :class:`ScenarioError` (``file:line: scenario[2].at: message`` lines);
  :func:`check_bindings` then checks names against the world and the voice devices.
* :class:`Timeline` is pure: its actions are sorted by time, :meth:`Timeline.due` hands out
  those due at a time ``t`` (each once), :meth:`Timeline.next_time` says when to look next.
* :class:`ScenarioRunner` schedules the timeline with the injected clock (``call_at``) and
  carries the actions out on the world and the sayers. Nothing here reads the time itself.

Full reference: ``docs/scenario.md``.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

from bench.config import FAULT_RANGES, UNPLUG_RANGE
from core.errors import Problem, ProblemsError
from core.numbers import NumberError
from core.numbers import Range
from core.checks import COORD_LIMIT, describe as _describe
from emulators.world import Person, World

ACTIONS = ("set", "walk", "say", "fault")
EVENT_FIELDS: Mapping[str, tuple[str, ...]] = {
    "set": ("at", "set", "value", "for"),
    "walk": ("at", "walk", "to", "speed"),
    "say": ("at", "say", "voice"),
    "fault": ("at", "fault", "unplug", *FAULT_RANGES, "for"),
}
MAX_SPEED = 10000.0  # mm/s, as for world people
MAX_TIME = 30 * 86400.0  # s: the latest event and the longest pulse (prabench up --for's most)
AT = Range(0, MAX_TIME)
DURATION = Range(0, MAX_TIME, low_open=True)
SPEED = Range(0, MAX_SPEED, low_open=True)
_SAY_RE = re.compile(r"[\x21-\x7e](?:[\x20-\x7e]*[\x21-\x7e])?")  # printable ASCII, trimmed
_LAST_PART = re.compile(r"(\.[^.\[]*|\[\d+\])$")

Point = tuple[float, float]


# --- Errors ------------------------------------------------------------------------------

ScenarioProblem = Problem


class ScenarioError(ProblemsError):
    """A scenario is invalid; ``str()`` lists every problem, one per line."""


class _Checker:
    def __init__(self, source: str, lines: Mapping[str, int]) -> None:
        self.source, self.lines = source, lines
        self.problems: list[ScenarioProblem] = []

    def line(self, path: str) -> int | None:
        probe = path
        while True:
            if (line := self.lines.get(probe)) is not None or not _LAST_PART.search(probe):
                return line
            probe = _LAST_PART.sub("", probe)

    def err(self, path: str, message: str) -> None:
        self.problems.append(ScenarioProblem(self.source, self.line(path), path, message))

    def raise_if_any(self) -> None:
        if self.problems:
            raise ScenarioError(sorted(self.problems, key=lambda p: p.line or 0))


def _is_number(v: Any) -> bool:
    """Whether ``v`` is a number the rule of :mod:`core.numbers` takes (finite)."""
    return Range().takes(v)


# --- The model ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Event:
    """One validated event of the ``scenario:`` list (``index`` is its place there)."""

    index: int
    at: float
    action: str  # "set", "walk" or "say"
    target: str  # signal name, person name or command
    value: Any = None  # set: the value
    duration: float | None = None  # set: pulse length ('for')
    to: tuple[Point, ...] = ()  # walk: the route from where the person is
    speed: float | None = None  # walk: mm/s (None: the person's own)
    voice: str | None = None  # say: one voice emulator (None: all of them)
    faults: tuple[tuple[str, float], ...] = ()  # fault: the settings it changes
    unplug: float | None = None  # fault: seconds the wire is cut
    line: int | None = None

    @property
    def path(self) -> str:
        return f"scenario[{self.index}]"


@dataclass(frozen=True)
class Action:
    """What happens at one instant: an event starting, or a pulse ending (``restore``)."""

    at: float
    kind: str  # "set", "restore", "walk" or "say"
    event: Event


@dataclass
class Timeline:
    """A scenario's actions in time order; :meth:`due` hands each one out once."""

    events: tuple[Event, ...] = ()
    actions: list[Action] = field(init=False)
    _cursor: int = field(default=0, init=False)

    def __post_init__(self) -> None:
        acts = [Action(e.at, e.action, e) for e in self.events]
        acts += [Action(e.at + e.duration, "restore", e) for e in self.events
                 if e.action in ("set", "fault") and e.duration is not None]
        # stable: same-time actions keep list order; a pulse's end never precedes its start
        self.actions = sorted(acts, key=lambda a: a.at)

    def next_time(self) -> float | None:
        """The time of the next action not yet handed out (None when all are)."""
        return self.actions[self._cursor].at if self._cursor < len(self.actions) else None

    def due(self, t: float) -> list[Action]:
        """Every action at or before ``t`` not handed out before, in time order."""
        start = self._cursor
        while self._cursor < len(self.actions) and self.actions[self._cursor].at <= t:
            self._cursor += 1
        return self.actions[start:self._cursor]

    def reset(self) -> None:
        self._cursor = 0


# --- Validation --------------------------------------------------------------------------

def _point(ck: _Checker, v: Any, path: str) -> Point | None:
    if not (isinstance(v, (list, tuple)) and len(v) == 2 and all(map(_is_number, v))):
        ck.err(path, f"expected a point [x, y] (mm), got {_describe(v)}")
        return None
    if any(abs(c) > COORD_LIMIT for c in v):
        ck.err(path, f"coordinates must lie within ±{COORD_LIMIT:g} mm, got {list(v)}")
        return None
    return (float(v[0]), float(v[1]))


def _route(ck: _Checker, v: Any, path: str) -> tuple[Point, ...] | None:
    """``[x, y]`` (one point) or ``[[x, y], ...]`` (a route)."""
    if isinstance(v, (list, tuple)) and v and all(isinstance(p, (list, tuple)) for p in v):
        points = [_point(ck, p, f"{path}[{i}]") for i, p in enumerate(v)]
        return None if None in points else tuple(points)  # type: ignore[arg-type]
    if isinstance(v, (list, tuple)) and len(v) == 2 and all(map(_is_number, v)):
        p = _point(ck, v, path)
        return None if p is None else (p,)
    ck.err(path, f"expected a point [x, y] or a list of points, got {_describe(v)}")
    return None


def _name(ck: _Checker, v: Any, path: str, what: str) -> str | None:
    if not isinstance(v, str) or not v:
        ck.err(path, f"expected {what}, got {_describe(v)}")
        return None
    return v


def _event(ck: _Checker, i: int, item: Any) -> Event | None:
    path = f"scenario[{i}]"
    if not isinstance(item, Mapping):
        ck.err(path, f"expected a mapping (an event), got {_describe(item)}")
        return None
    actions = [a for a in ACTIONS if a in item]
    if len(actions) != 1:
        ck.err(path, "expected exactly one of: set, walk, say, fault" + (
            f"; got {', '.join(actions)}" if actions else ""))
        return None
    action = actions[0]
    allowed = EVENT_FIELDS[action]
    ok = True
    for key in item:
        if key not in allowed:
            ck.err(f"{path}.{key}", f"unknown field for a '{action}' event "
                                    f"(expected one of: {', '.join(allowed)})")
            ok = False
    at = item.get("at")
    if "at" not in item:
        ck.err(path, "missing required field 'at'")
        ok = False
    elif not AT.takes(at):
        bound = f"<= {MAX_TIME:g}" if _is_number(at) and at > 0 else ">= 0"
        ck.err(f"{path}.at", f"expected a time in seconds {bound}, got {_describe(at)}")
        ok = False
    fields: dict[str, Any] = {}
    if action == "set":
        target = _name(ck, item["set"], f"{path}.set", "a signal name")
        if "value" not in item:
            ck.err(path, "missing required field 'value' for a 'set' event")
            ok = False
        elif not (type(item["value"]) in (bool, str) or _is_number(item["value"])):
            ck.err(f"{path}.value", "expected a number, a boolean or a string, "
                                    f"got {_describe(item['value'])}")
            ok = False
        if "for" in item:
            d = item["for"]
            if not DURATION.takes(d):
                bound = f"<= {MAX_TIME:g}" if _is_number(d) and d > 0 else "> 0"
                ck.err(f"{path}.for", f"expected a duration in seconds {bound}, got "
                                      f"{_describe(d)}")
                ok = False
            else:
                fields["duration"] = float(d)
        fields["value"] = item.get("value")
    elif action == "walk":
        target = _name(ck, item["walk"], f"{path}.walk", "a person's name")
        if "to" not in item:
            ck.err(path, "missing required field 'to' for a 'walk' event")
            ok = False
        elif (route := _route(ck, item["to"], f"{path}.to")) is None:
            ok = False
        else:
            fields["to"] = route
        if "speed" in item:
            s = item["speed"]
            if not SPEED.takes(s):
                ck.err(f"{path}.speed", f"expected a speed in mm/s, > 0 and <= "
                                        f"{MAX_SPEED:g}, got {_describe(s)}")
                ok = False
            else:
                fields["speed"] = float(s)
    elif action == "fault":
        target = _name(ck, item["fault"], f"{path}.fault", "a wire name")
        ok = _fault_fields(ck, item, path, fields) and ok
    else:
        target = item["say"]
        if not isinstance(target, str) or not _SAY_RE.fullmatch(target):
            ck.err(f"{path}.say", "expected a command: printable ASCII without line breaks "
                                  f"or surrounding spaces, got {_describe(target)}")
            target = None
        if "voice" in item:
            fields["voice"] = _name(ck, item["voice"], f"{path}.voice",
                                    "the name of a voice emulator")
            ok = ok and fields["voice"] is not None
    if not ok or target is None:
        return None
    return Event(i, float(at), action, target, line=ck.line(path), **fields)


def _fault_fields(ck: _Checker, item: Mapping[str, Any], path: str,
                  fields: dict[str, Any]) -> bool:
    """A ``fault`` event's settings (bench.config.FAULT_RANGES), or its ``unplug``."""
    ok = True
    changes = []
    for key, rule in (("unplug", UNPLUG_RANGE), *FAULT_RANGES.items()):
        if key not in item:
            continue
        try:
            value = float(rule.check(item[key]))
        except NumberError as e:
            ck.err(f"{path}.{key}", e.refusal(_describe(item[key])))
            ok = False
            continue
        if key == "unplug":
            fields["unplug"] = value
        else:
            changes.append((key, value))
    fields["faults"] = tuple(changes)
    if ok and ("unplug" in item) == bool(changes):
        ck.err(path, "a 'fault' event sets either 'unplug' (seconds) or some of: "
                     f"{', '.join(FAULT_RANGES)}")
        ok = False
    if "for" in item:
        if "unplug" in item:
            ck.err(f"{path}.for", "an unplug has its own length; 'for' is for fault settings")
            ok = False
        elif not DURATION.takes(item["for"]):
            ck.err(f"{path}.for", f"expected a duration in seconds > 0, got "
                                  f"{_describe(item['for'])}")
            ok = False
        else:
            fields["duration"] = float(item["for"])
    return ok


def parse_scenario(data: Any, source: str = "scenario",
                   lines: Mapping[str, int] | None = None) -> Timeline:
    """Validate the plain data of a ``scenario:`` section. Raises :class:`ScenarioError`."""
    ck = _Checker(source, lines or {})
    if data is None:
        data = []
    if not isinstance(data, (list, tuple)):
        ck.err("scenario", f"expected a list of events, got {_describe(data)}")
        ck.raise_if_any()
    events = [e for i, item in enumerate(data) if (e := _event(ck, i, item)) is not None]
    ck.raise_if_any()
    return Timeline(tuple(events))


def check_bindings(timeline: Timeline, world: World, sayers: Mapping[str, Any],
                   source: str = "scenario", lines: Mapping[str, int] | None = None,
                   wires: Sequence[str] | None = None) -> None:
    """Names the events use must exist: people in the world, voice emulators for 'say',
    wires for 'fault' (when ``wires`` is given)."""
    ck = _Checker(source, lines or {})
    people = [p.name for p in world.people]
    for e in timeline.events:
        if e.action == "fault" and wires is not None and e.target not in wires:
            ck.err(f"{e.path}.fault", f"no wire named {e.target!r} "
                                      f"(wires: {', '.join(wires) or 'none'})")
        elif e.action == "walk" and e.target not in people:
            ck.err(f"{e.path}.walk", f"no person named {e.target!r} in the world "
                                     f"(people: {', '.join(people) or 'none'})")
        elif e.action == "say" and e.voice is not None and e.voice not in sayers:
            ck.err(f"{e.path}.voice", f"no voice emulator named {e.voice!r} "
                                      f"(voice emulators: {', '.join(sayers) or 'none'})")
        elif e.action == "say" and not sayers:
            ck.err(f"{e.path}.say", "no voice emulator in this wiring to say it "
                                    "(add one of kind 'voice')")
        elif e.action == "say":
            for name in [e.voice] if e.voice else list(sayers):
                knows = getattr(sayers[name], "knows", None)
                if knows is not None and not knows(e.target):
                    ck.err(f"{e.path}.say", f"voice emulator {name!r} does not know the "
                                            f"command {e.target!r}")
    ck.raise_if_any()


# --- World helpers -----------------------------------------------------------------------

@dataclass(frozen=True)
class _Rerouted(Person):
    """A person on a new route that starts at world time ``start``."""

    start: float = 0.0

    def position(self, t: float) -> Point:
        return Person.position(self, t - self.start)


def reroute(world: World, name: str, to: Sequence[Point], speed: float | None = None) -> Person:
    """Send person ``name`` from where they are now along ``to`` (at ``speed``, or their
    own); they stop at the last point. Returns the person's new route."""
    for i, person in enumerate(world.people):
        if person.name == name:
            here = person.position(world.t)
            new = _Rerouted(name, (here, *to), person.speed if speed is None else speed,
                            person.radius, False, start=world.t)
            people = list(world.people)
            people[i] = new
            world.people = tuple(people)
            return new
    raise KeyError(f"no person named {name!r} in the world")


# --- The runner --------------------------------------------------------------------------

class Sayer(Protocol):
    def say(self, command: str) -> None: ...


class FaultPanel(Protocol):
    """Where ``fault`` events go (:class:`bench.panel.Panel`)."""

    def set_faults(self, name: str, **changes: Any) -> Any: ...

    def unplug(self, name: str, seconds: Any) -> None: ...

    def faults_of(self, name: str) -> Any: ...


_UNSET = object()


class ScenarioRunner:
    """Plays a :class:`Timeline` on ``clock`` (``now``/``call_at``), over ``world``."""

    def __init__(self, timeline: Timeline, world: World, clock: Any,
                 sayers: Mapping[str, Sayer] | None = None,
                 report: Callable[[str], None] | None = None,
                 panel: FaultPanel | None = None) -> None:
        self.timeline = timeline
        self.world = world
        self.sayers = dict(sayers or {})
        self.panel = panel
        self._clock = clock
        self._report = report or (lambda message: None)
        self._timer: Any = None
        self._saved: dict[int, Any] = {}  # event index -> the value a pulse replaced
        self.t0: float | None = None
        self.done: list[Action] = []

    def start(self, t0: float | None = None) -> None:
        """Play from ``t0`` (default: now) as time zero."""
        self.t0 = self._clock.now() if t0 is None else t0
        self._schedule()

    def _schedule(self) -> None:
        at = self.timeline.next_time()
        self._timer = None if at is None else self._clock.call_at(self.t0 + at, self._fire, at)

    def _fire(self, scheduled: float) -> None:
        # a loop may wake a hair early: never act before the scheduled time
        t = max(scheduled, self._clock.now() - self.t0)  # type: ignore[operator]
        for action in self.timeline.due(t):
            try:
                self.apply(action)
            except Exception as e:  # one failing action must not stop the rest
                self._report(f"scenario: {action.event.path}: {action.kind} failed: {e}")
            self.done.append(action)
        self._schedule()

    def apply(self, action: Action) -> None:
        e, signals = action.event, self.world.signals
        if action.kind == "set":
            if e.duration is not None:
                self._saved[e.index] = signals.get(e.target, _UNSET)
            signals[e.target] = e.value
            self._report(f"scenario: {e.target} = {e.value!r}"
                         + (f" for {e.duration:g} s" if e.duration is not None else ""))
        elif action.kind == "fault":
            assert self.panel is not None  # check_bindings: a wiring's wires
            if e.unplug is not None:
                self.panel.unplug(e.target, e.unplug)
            else:
                before = self.panel.faults_of(e.target)
                self._saved[e.index] = {k: getattr(before, k) for k, _ in e.faults}
                self.panel.set_faults(e.target, **dict(e.faults))
        elif action.kind == "restore" and e.action == "fault":
            self.panel.set_faults(e.target, **self._saved.pop(e.index))  # type: ignore[union-attr]
        elif action.kind == "restore":
            old = self._saved.pop(e.index, _UNSET)
            if old is _UNSET:
                signals.pop(e.target, None)
            else:
                signals[e.target] = old
            self._report(f"scenario: {e.target} back to "
                         + ("unset" if old is _UNSET else repr(old)))
        elif action.kind == "walk":
            reroute(self.world, e.target, e.to, e.speed)
            self._report(f"scenario: {e.target} walks to "
                         + " -> ".join(f"({x:g}, {y:g})" for x, y in e.to))
        elif action.kind == "say":
            for name in [e.voice] if e.voice else list(self.sayers):
                self.sayers[name].say(e.target)  # type: ignore[index]
            self._report(f"scenario: say {e.target}")

    def stop(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None

    def status(self) -> dict[str, Any]:
        return {"events": len(self.timeline.events), "actions": len(self.timeline.actions),
                "done": len(self.done), "next": self.timeline.next_time()}


def needs_simulation(timeline: Timeline) -> bool:
    """A walk needs world time to advance, i.e. the simulation loop to run."""
    return any(e.action == "walk" for e in timeline.events)


__all__ = ["Action", "Event", "ScenarioError", "ScenarioProblem", "ScenarioRunner",
           "Timeline", "check_bindings", "needs_simulation", "parse_scenario", "reroute"]
