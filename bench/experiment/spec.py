"""Scenario files (``scenarios/*.yaml``): one thesis experiment each, run on the virtual rig.

A scenario names its world, the kinematic MCU's settings, what the pheromone server serves
(trail mode), the goals the ground station sends one after another, and the expectations
the test suite checks. Reference: ``docs/experiments.md``. Errors read
``file:line: path: message``, every problem at once.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.errors import Problem, ProblemsError
from core.files import find_data, line_of, load_file, read_yaml
from core.numbers import NumberError, Range, shown
from emulators.world import World, WorldError
from ground import map_editor, trails
from ground.pheromap import CELL_MM, MAX_CELL_MM
from mcu.kin.config import ConfigError, KinConfig, from_mapping

KEYS = ("title", "figure", "map", "trail", "server", "world", "wiring", "kinematic", "goals",
        "timeout", "band", "short", "expect", "notes")
SERVER_KEYS = ("sigma", "aperture", "scale", "cell")
#: The numbers each setting takes (core.numbers): robot seconds, mm, the server's
#: parameters (docs/pheromone_server.md), a goal as a radio DefineTarget carries it.
TIMEOUT = Range(0, 3600, low_open=True)
BAND = Range(0, 10000, low_open=True)
SERVER = {"sigma": Range(0, 10000, low_open=True), "aperture": Range(0, 10000),
          "scale": Range(0, 1e6, low_open=True), "cell": Range(100, MAX_CELL_MM, integer=True)}
GOAL_XY = Range(-32768, 32767)  # mm, int16 on the radio
GOAL_HEADING = Range(-360, 360, integer=True)
TRAIL_PIECES = {"polyline": map_editor.points_arg, "arc": map_editor.arc_arg,
                "s_curve": map_editor.s_curve_arg}
METRIC_BOUNDS = ("min", "max")


class SpecError(ProblemsError):
    """A scenario file is unreadable or invalid."""


@dataclass
class Scenario:
    name: str
    source: str
    title: str
    figure: str
    world: World
    kinematic: KinConfig
    goals: list[tuple[float, float, int]]
    timeout: float
    map: str | None = None
    trail: np.ndarray | None = None
    server: dict[str, float] = field(default_factory=dict)
    band: float = 150.0
    short: bool = False
    expect: dict[str, Any] = field(default_factory=dict)
    notes: str = ""
    world_data: Mapping[str, Any] = field(default_factory=dict)


def trail_path(pieces: list[Mapping[str, str]], cell: float = CELL_MM) -> np.ndarray:
    """The trail's centre line from map-editor pieces (``polyline``/``arc``/``s_curve``,
    same text as the ``draw`` options), joined in order."""
    parts = []
    for piece in pieces:
        (kind, text), = piece.items()
        value = TRAIL_PIECES[kind](text)
        if kind == "polyline":
            parts.append(trails.polyline(value))
        elif kind == "arc":
            parts.append(trails.arc(*value, cell=cell))
        else:
            parts.append(trails.s_curve(*value, cell=cell))
    path = np.concatenate(parts)
    keep = np.ones(len(path), bool)
    keep[1:] = np.any(np.diff(path, axis=0) != 0, axis=1)  # joints repeat a point
    return path[keep]


class Checker:
    """Collects ``file:line: path: message`` problems of one file."""

    def __init__(self, source: str, lines: Mapping[str, int]) -> None:
        self.source, self.lines = source, lines
        self.problems: list[Problem] = []

    def err(self, path: str, message: str) -> None:
        self.problems.append(Problem(self.source, line_of(self.lines, path), path, message))

    def number(self, data: Mapping, key: str, default: float, rule: Range) -> float:
        """``data[key]`` (``default`` when absent) if ``rule`` takes it; else reported."""
        v = data.get(key, default)
        try:
            return float(rule.check(v))
        except NumberError:
            self.err(key, f"expected a number {rule.describe()}, got {shown(v)}")
            return default


def parse_scenario(text: str, source: str) -> Scenario:
    data, lines, problems = read_yaml(text, source)
    if data is None and problems:  # refused as a whole: nothing more to say
        raise SpecError(problems)
    ck = Checker(source, lines)
    ck.problems.extend(problems)
    if not isinstance(data, dict):
        ck.err("(document)", "expected a mapping")
        raise SpecError(ck.problems)
    for key in data:
        if key not in KEYS:
            ck.err(str(key), f"unknown key (expected one of: {', '.join(KEYS)})")
    base = os.path.dirname(os.path.abspath(source))
    if "wiring" in data:  # the world of a bench's wiring file, e.g. the default bench's
        world_data, world_source, world_lines = _wiring_world(data["wiring"], base, ck)
    else:
        world_data, world_source, world_lines = data.get("world"), source, lines
    world = _world(world_data, world_source, world_lines, ck)
    kin = _kinematic(data.get("kinematic"), source, lines, ck, world)
    goals = _goals(data.get("goals"), ck)
    map_path = data.get("map")
    if map_path is not None and not isinstance(map_path, str):
        ck.err("map", f"expected a file name, got {shown(map_path)}")
        map_path = None
    if map_path is not None:
        map_path = os.path.normpath(find_data(map_path, base))
    if kin is not None and kin.mode == "trail" and map_path is None:
        ck.err("map", "trail mode needs a pheromone map")
    trail = parse_trail(data.get("trail"), ck)
    server = data.get("server") or {}
    if not isinstance(server, dict) or set(server) - set(SERVER_KEYS):
        ck.err("server", f"expected a mapping with keys from {', '.join(SERVER_KEYS)}")
        server = {}
    sub = Checker(source, {k[len("server."):]: v for k, v in lines.items()
                           if k.startswith("server.")})
    server = {k: None if k == "scale" and v is None  # null: fitted to the map (auto)
              else sub.number(server, k, 0.0, SERVER[k]) for k, v in server.items()}
    ck.problems += [Problem(p.source, p.line or lines.get("server"), f"server.{p.path}",
                            p.message) for p in sub.problems]
    expect = data.get("expect") or {}
    if not isinstance(expect, dict):
        ck.err("expect", "expected a mapping of metric: {min|max: number} or value")
        expect = {}
    for key, want in expect.items():
        if isinstance(want, dict) and (not want or set(want) - set(METRIC_BOUNDS) or not all(
                Range().takes(v) for v in want.values())):
            ck.err(f"expect.{key}", f"expected {{min: number, max: number}} (either or both), "
                                    f"got {shown(want)}")
    timeout = ck.number(data, "timeout", 120.0, TIMEOUT)
    band = ck.number(data, "band", 150.0, BAND)
    if ck.problems or world is None or kin is None:
        raise SpecError(sorted(ck.problems, key=lambda p: p.line or 0))
    name = os.path.splitext(os.path.basename(source))[0]
    return Scenario(name, source, str(data.get("title", name)), str(data.get("figure", "")),
                    world, kin, goals, timeout, map_path, trail, dict(server), band,
                    bool(data.get("short", False)), dict(expect), str(data.get("notes", "")),
                    world_data or {})


def _wiring_world(name: Any, base: str, ck: Checker) -> tuple[Any, str, Mapping[str, int]]:
    from bench.wiring import WiringError, load_wiring
    if not isinstance(name, str):
        ck.err("wiring", f"expected a wiring file name, got {shown(name)}")
        return None, "", {}
    path = os.path.normpath(find_data(name, base))
    try:
        wiring = load_wiring(path)
    except WiringError as e:
        ck.problems.extend(e.problems)
        return None, path, {}
    return dict(wiring.world), path, wiring.world_lines


def _world(raw: Any, source: str, lines: Mapping[str, int], ck: Checker) -> World | None:
    try:
        return World.from_config(raw, source, lines, prefix="world")
    except WorldError as e:
        ck.problems.extend(e.problems)
        return None


def _kinematic(raw: Any, source: str, lines: Mapping[str, int], ck: Checker,
               world: World | None) -> KinConfig | None:
    raw = dict(raw or {}) if raw is None or isinstance(raw, dict) else raw
    if isinstance(raw, dict) and "start" not in raw and world is not None and world.robots:
        # the odometry origin is where the robot starts in the world
        pose = next(iter(world.robots.values())).pose
        raw["start"] = [pose.x, pose.y, float(np.degrees(pose.th))]
    sub = {k[len("kinematic."):]: v for k, v in lines.items() if k.startswith("kinematic.")}
    if "kinematic" in lines:  # the section's own line, for a problem about all of it
        sub[""] = lines["kinematic"]
    try:
        return from_mapping(raw, source, sub)
    except ConfigError as e:
        ck.problems.extend(Problem(p.source, p.line, f"kinematic.{p.path}", p.message)
                           for p in e.problems)
        return None


def _goals(raw: Any, ck: Checker) -> list[tuple[float, float, int]]:
    goals = []
    if not isinstance(raw, list) or not raw:
        ck.err("goals", "expected a list of [x, y] or [x, y, heading] goals")
        return goals
    for i, g in enumerate(raw):
        if not (isinstance(g, list) and len(g) in (2, 3)):
            ck.err(f"goals[{i}]", f"expected [x, y] or [x, y, heading], got {shown(g)}")
            continue
        try:
            x, y = (float(GOAL_XY.check(v)) for v in g[:2])
            heading = int(GOAL_HEADING.check(g[2])) if len(g) == 3 else 0
        except NumberError:
            ck.err(f"goals[{i}]", f"expected [x, y] or [x, y, heading] (x, y: mm, "
                                  f"{GOAL_XY.describe()}; heading: degrees, "
                                  f"{GOAL_HEADING.describe()}), got {shown(g)}")
            continue
        goals.append((x, y, heading))
    return goals


def parse_trail(raw: Any, ck: Checker) -> np.ndarray | None:
    if raw is None:
        return None
    pieces = raw if isinstance(raw, list) else []
    for i, piece in enumerate(pieces):
        if not (isinstance(piece, dict) and len(piece) == 1 and set(piece) <= set(TRAIL_PIECES)
                and isinstance(next(iter(piece.values())), str)):
            ck.err(f"trail[{i}]", "expected one of {polyline|arc|s_curve: \"...\"} (the map "
                                  "editor's draw options)")
            return None
        try:
            kind, text = next(iter(piece.items()))
            TRAIL_PIECES[kind](text)
        except argparse.ArgumentTypeError as e:
            ck.err(f"trail[{i}]", str(e))
            return None
    if not pieces:
        ck.err("trail", "expected a list of trail pieces")
        return None
    return trail_path(pieces)


def load_scenario(path: str | os.PathLike) -> Scenario:
    return load_file(path, parse_scenario, SpecError)


def check_expectations(expect: Mapping[str, Any], metrics: Mapping[str, Any]) -> list[str]:
    """Failed expectations, one line each (empty: all met). ``metric: value`` must equal;
    ``metric: {min: a, max: b}`` bounds a number."""
    failed = []
    for key, want in expect.items():
        got = metrics.get(key)
        if isinstance(want, dict):
            if not isinstance(got, (int, float)) or isinstance(got, bool):
                failed.append(f"{key}: expected a number within {want}, got {got!r}")
                continue
            if "min" in want and got < want["min"] or "max" in want and got > want["max"]:
                failed.append(f"{key} = {got} outside {want}")
        elif got != want:
            failed.append(f"{key} = {got!r}, expected {want!r}")
    return failed
