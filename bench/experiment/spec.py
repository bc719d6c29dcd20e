"""Scenario files (``scenarios/*.yaml``): one thesis experiment each, a wiring run on the
panel in virtual time.

A scenario is a wiring (:mod:`bench.wiring`): usually an overlay on the shipped base
``scenarios/robot.yaml`` (``base: robot.yaml``), adding its ``world:``, the programs'
command lines (the kinematic MCU's settings as ``--set KEY=VALUE``, the pheromone server's
map and parameters) and an ``experiment:`` section: title, figure, the goals the ground
station sends one after another, the timeout, the trail the metrics measure against, and
the expectations the test suite checks. Reference: ``docs/experiments.md``. Errors read
``file:line: path: message``, every problem at once: the wiring's own (its loader), then
the experiment section's and the programs' command lines.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.errors import Problem, ProblemsError
from core.files import MAX_YAML_BYTES, UnreadableFile, find_data, line_of, read_text
from core.numbers import NumberError, Range, shown
from emulators.world import World, WorldError
from ground import map_editor, trails
from ground.pheromap import CELL_MM

KEYS = ("title", "figure", "trail", "goals", "timeout", "band", "short", "expect", "notes")
KINEMATIC = "mcu.kinematic"
SERVER = "ground.pheromone_server"
#: The numbers each setting takes (core.numbers): robot seconds, mm, a goal as a radio
#: DefineTarget carries it.
TIMEOUT = Range(0, 3600, low_open=True)
BAND = Range(0, 10000, low_open=True)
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
    kinematic: Any                  # mcu.kin.config.KinConfig, from the program's argv
    goals: list[tuple[float, float, int]]
    timeout: float
    wiring: Any = None              # bench.config.Wiring: what the panel runs
    map: str | None = None          # the pheromone server's --map (for the plot)
    trail: np.ndarray | None = None
    band: float = 150.0
    short: bool = False
    expect: dict[str, Any] = field(default_factory=dict)
    notes: str = ""
    program: str = "kinematic"      # the wiring's kinematic MCU program

    def with_settings(self, *items: str) -> "Scenario":
        """The same scenario with ``--set KEY=VALUE`` settings added to the kinematic
        MCU's command line (e.g. a fuzzy sweep's ``fuzzy.me=40``)."""
        from mcu.kin.config import with_settings
        spec = self.wiring.programs[self.program]
        cmd = (*spec.cmd, *(a for item in items for a in ("--set", item)))
        programs = {**self.wiring.programs, self.program: dataclasses.replace(spec, cmd=cmd)}
        wiring = dataclasses.replace(self.wiring, programs=programs)
        return dataclasses.replace(self, wiring=wiring,
                                   kinematic=with_settings(self.kinematic, list(items)))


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

    def __init__(self, source: str, lines: Mapping[str, int], prefix: str = "") -> None:
        self.source, self.lines, self.prefix = source, lines, prefix
        self.problems: list[Problem] = []

    def err(self, path: str, message: str) -> None:
        full = f"{self.prefix}{path}"
        self.problems.append(Problem(self.source, line_of(self.lines, full), full, message))

    def number(self, data: Mapping, key: str, default: float, rule: Range) -> float:
        """``data[key]`` (``default`` when absent) if ``rule`` takes it; else reported."""
        v = data.get(key, default)
        try:
            return float(rule.check(v))
        except NumberError:
            self.err(key, f"expected a number {rule.describe()}, got {shown(v)}")
            return default


def _emulator_kinds() -> Any:
    from emulators.registry import Kinds
    return Kinds.discover()


def parse_scenario(text: str, source: str) -> Scenario:
    from bench.wiring import WiringError, parse_wiring
    try:
        wiring = parse_wiring(text, source, emulator_kinds=_emulator_kinds())
    except WiringError as e:
        raise SpecError(e.problems) from None
    return from_wiring(wiring)


def from_wiring(wiring: Any) -> Scenario:
    """The scenario a loaded wiring describes (its ``experiment:`` section, its kinematic
    MCU's command line); :class:`SpecError` with every problem."""
    source = wiring.source
    ck = Checker(source, wiring.experiment_lines, "experiment.")
    data = wiring.experiment
    if not data:
        ck.problems.append(Problem(source, 1, "experiment", "a scenario needs an "
                                   "experiment: section (title, goals, timeout, ...)"))
        raise SpecError(ck.problems)
    for key in data:
        if key not in KEYS:
            ck.err(str(key), f"unknown key (expected one of: {', '.join(KEYS)})")
    world = _world(wiring, ck)
    kin, program = _kinematic(wiring, ck)
    map_path = _server_map(wiring, ck)
    if kin is not None and kin.mode == "trail" and map_path is None:
        ck.problems.append(Problem(source, line_of(wiring.experiment_lines, "experiment"),
                                   "programs", "trail mode needs a pheromone server "
                                   f"(python -m {SERVER} ... --map FILE)"))
    if kin is not None and world is not None:
        pose = next(iter(world.robots.values())).pose
        want = (pose.x, pose.y, float(np.degrees(pose.th)))
        if any(abs(a - b) > 1e-6 for a, b in zip(kin.start, want)):
            spec = wiring.programs[program]
            ck.problems.append(Problem(
                wiring.source, spec.line, f"programs.{program}.cmd",
                f"--start {','.join(f'{v:g}' for v in kin.start)} is not the robot's pose "
                f"in the world ({','.join(f'{v:g}' for v in want)}): odometry starts where "
                "the robot stands"))
    goals = _goals(data.get("goals"), ck)
    trail = parse_trail(data.get("trail"), ck)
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
                    world, kin, goals, timeout, wiring, map_path, trail, band,
                    bool(data.get("short", False)), dict(expect), str(data.get("notes", "")),
                    program)


def build_world(wiring: Any) -> World:
    """A fresh world of the wiring (a run moves its robots), its problems at the file the
    ``world:`` section comes from."""
    return World.from_config(wiring.world, wiring.world_source or wiring.source,
                             wiring.world_lines)


def _world(wiring: Any, ck: Checker) -> World | None:
    try:
        world = build_world(wiring)
    except WorldError as e:
        ck.problems.extend(e.problems)
        return None
    if not world.robots:
        ck.problems.append(Problem(wiring.world_source or wiring.source,
                                   line_of(wiring.world_lines, "world"), "world.robots",
                                   "an experiment needs a robot"))
        return None
    return world


def _program(wiring: Any, module: str) -> tuple[str, Any, list[str]] | None:
    """``(name, spec, argv)`` of the first program running ``python -m module``."""
    from bench.hosting import hosted_module
    for name, spec in wiring.programs.items():
        got = hosted_module(spec)
        if got is not None and got[0] == module:
            return name, spec, got[1]
    return None


def program_folder(wiring: Any, spec: Any) -> str:
    """The folder a program's relative file names are read from (hosted or not)."""
    return os.path.join(os.path.dirname(os.path.abspath(wiring.source)), spec.cwd or "")


def _kinematic(wiring: Any, ck: Checker) -> tuple[Any, str]:
    """The kinematic MCU's configuration, from its command line as the program reads it."""
    from core.hosting import HostError, parse_hosted
    from mcu import kinematic
    found = _program(wiring, KINEMATIC)
    if found is None:
        ck.problems.append(Problem(wiring.source, 1, "programs",
                                   f"an experiment needs the kinematic MCU (python -m "
                                   f"{KINEMATIC} ...)"))
        return None, ""
    name, spec, argv = found
    try:
        args = parse_hosted(kinematic.build_parser(), argv)
        with contextlib.chdir(program_folder(wiring, spec)):
            config, _ = kinematic.load(args)
        return config, name
    except (HostError, kinematic.StartError, OSError) as e:
        ck.problems.append(Problem(wiring.source, spec.line, f"programs.{name}.cmd", str(e)))
        return None, name


def _server_map(wiring: Any, ck: Checker) -> str | None:
    """The pheromone server's map file (``--map``), found as the server finds it."""
    found = _program(wiring, SERVER)
    if found is None:
        return None
    name, spec, argv = found
    ap = argparse.ArgumentParser(add_help=False)
    ap.add_argument("--map")
    got, _ = ap.parse_known_args(argv)
    if not got.map:
        return None
    path = os.path.normpath(find_data(got.map, program_folder(wiring, spec)))
    if not os.path.isfile(path):
        ck.problems.append(Problem(wiring.source, spec.line, f"programs.{name}.cmd",
                                   f"--map {got.map}: no such file"))
        return None
    return path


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
    source = os.fsdecode(path)
    try:
        text = read_text(path, MAX_YAML_BYTES)
    except UnreadableFile as e:
        raise SpecError([Problem(source, e.line or 1, "(document)", e.message)]) from None
    return parse_scenario(text, source)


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
