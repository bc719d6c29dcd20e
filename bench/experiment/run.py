"""Run a scenario on the virtual rig: metrics JSON and a trajectory PNG per run.

``prabench scenario NAME`` (or a file path) runs one; ``--list`` shows them all. The ground
station sends the scenario's goals one by one (the next once the robot reports arrival);
the run ends when the last is reached or at the scenario's timeout of robot time.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass

import numpy as np

from bench.experiment.metrics import as_dict, clearance, goal_metrics, track_metrics
from bench.experiment.spec import Scenario, check_expectations, load_scenario
from core.files import shipped_path
from bench.rig import Rig
from emulators.world import World
from ground.pheromap import CELL_MM, load_map
from ground.pheromone_server import PheromoneService, Settings
from wires import radio

SCENARIO_DIR = shipped_path("scenarios") or "scenarios"
SETTLE = 2.0  # s of robot time for the start-up before the first goal


@dataclass
class Outcome:
    scenario: Scenario
    metrics: dict
    failures: list[str]
    rig: Rig
    cpu_s: float
    png: str | None = None
    json: str | None = None


def find(name: str) -> str:
    """A scenario file: a path, or the name of one of the shipped ``scenarios/``."""
    if os.path.exists(name):
        return name
    return os.path.join(SCENARIO_DIR, name if name.endswith(".yaml") else f"{name}.yaml")


def names() -> list[str]:
    return sorted(f[:-5] for f in os.listdir(SCENARIO_DIR) if f.endswith(".yaml"))


def build_rig(sc: Scenario) -> Rig:
    service = None
    if sc.kinematic.mode == "trail":
        assert sc.map is not None
        s = sc.server
        pmap = load_map(sc.map, float(s.get("cell", CELL_MM)))
        service = PheromoneService(pmap, Settings(sigma=float(s.get("sigma", 600)),
                                                  aperture=float(s.get("aperture", 380)),
                                                  scale=s.get("scale")))
    world = World.from_config(sc.world_data)  # a fresh world: a run moves its robots
    return Rig(world, sc.kinematic, service, robot=next(iter(world.robots)))


def run(sc: Scenario, out_dir: str | None = None) -> Outcome:
    rig = build_rig(sc)
    cpu0 = time.process_time()
    rig.run_until(SETTLE)
    nav = rig.core.nav
    rid = sc.kinematic.rid
    for k, (x, y, heading) in enumerate(sc.goals):
        rig.send_ground(radio.DefineTarget(rid, round(x), round(y), heading))
        left = sc.timeout - rig.clock.now()
        if left <= 0 or not rig.run_while(lambda k=k: nav.stats.arrivals <= k, left):
            break
    rig.run_until(rig.clock.now() + 1.0)  # let it settle on its final heading
    cpu = time.process_time() - cpu0
    metrics = measure(sc, rig)
    metrics["cpu_s"] = round(cpu, 2)
    metrics["realtime_ratio"] = round(rig.clock.now() / cpu, 1) if cpu > 0 else None
    outcome = Outcome(sc, metrics, check_expectations(sc.expect, metrics), rig, cpu)
    if out_dir is not None:
        write(outcome, out_dir)
    return outcome


def measure(sc: Scenario, rig: Rig) -> dict:
    t, xy, _ = rig.arrays()
    start = np.searchsorted(t, SETTLE)  # from the first goal on
    t, xy = t[start:], xy[start:]
    world = rig.world
    last = sc.goals[-1]
    gm = goal_metrics(t, xy, last[:2], sc.kinematic.near)
    people = world.people

    def circles(at: float) -> np.ndarray:
        return np.array([(*p.position(at), p.radius) for p in people]).reshape(-1, 3)

    body = rig.truth.body
    parts: list = [gm]
    if sc.trail is not None:
        parts.append(track_metrics(t, xy, sc.trail, band=sc.band))
    else:
        parts.append({"distance_mm": float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))
                      if len(xy) > 1 else 0.0})
    n = rig.core.nav.stats
    parts.append({
        "clearance_mm": clearance(xy, body.radius, world.room.segments(),
                                  circles if people else None, t if people else None),
        "contacts": rig.contacts(), "stalls": n.stalls, "obstacles": n.obstacles,
        "rebounds": n.rebounds, "goals_reached": n.arrivals, "goals": len(sc.goals),
        "server_misses": rig.core.radio.misses, "robot_time_s": rig.clock.now()})
    return as_dict(*parts)


def write(outcome: Outcome, out_dir: str) -> None:
    from bench.experiment.plot import trajectory_png

    sc, rig = outcome.scenario, outcome.rig
    os.makedirs(out_dir, exist_ok=True)
    base = os.path.join(out_dir, sc.name)
    t, xy, _ = rig.arrays()
    people = []
    for p in rig.world.people:
        ts = np.linspace(0, rig.clock.now(), 200)
        people.append((p.name, np.array([p.position(float(v)) for v in ts])))
    pose = sc.kinematic.start
    trajectory_png(f"{base}.png", title=f"{sc.title}" + (f" (Fig {sc.figure})" if sc.figure
                                                             else ""),
                   pmap=load_map(sc.map) if sc.map else None,
                   segments=rig.world.room.segments(), runs=[("robot (truth)", xy)],
                   path=sc.trail, goals=[g[:2] for g in sc.goals], people=people,
                   start_pose=(pose[0], pose[1], pose[2]))
    with open(f"{base}.json", "w", encoding="utf-8") as f:
        json.dump({"scenario": sc.name, "title": sc.title, "figure": sc.figure,
                   "metrics": outcome.metrics, "failures": outcome.failures}, f, indent=1)
    outcome.png, outcome.json = f"{base}.png", f"{base}.json"


def table(outcomes: list[Outcome]) -> list[str]:
    """The metrics table the CLI and the benchmark print."""
    cols = ("reached", "time_to_goal_s", "distance_mm", "settle_distance_mm", "rms_xte_mm",
            "max_xte_mm", "clearance_mm", "contacts", "obstacles", "realtime_ratio")
    head = ("scenario", "reached", "t goal s", "dist mm", "settle mm", "rms xte", "max xte",
            "clear mm", "contacts", "obstacles", "x real")
    rows = [head]
    for o in outcomes:
        rows.append((o.scenario.name, *("-" if o.metrics.get(c) is None else str(o.metrics[c])
                                        for c in cols)))
    widths = [max(len(r[i]) for r in rows) for i in range(len(head))]
    return ["  ".join(v.ljust(w) for v, w in zip(r, widths)) for r in rows]


def main_scenario(name: str | None, out_dir: str, list_only: bool, check: bool,
                  short: bool) -> int:
    """``prabench scenario``: run one (or every short one, or all) and print the table."""
    if list_only:
        for n in names():
            sc = load_scenario(find(n))
            print(f"{n:<16} {'short' if sc.short else 'long ':<6} Fig {sc.figure or '-':<5} "
                  f"{sc.title}")
        return 0
    picked = [name] if name else [n for n in names()
                                  if not short or load_scenario(find(n)).short]
    outcomes = []
    for n in picked:
        sc = load_scenario(find(n))
        outcome = run(sc, out_dir)
        outcomes.append(outcome)
        print(f"{sc.name}: {outcome.png}, {outcome.json}")
        for line in outcome.failures:
            print(f"  FAIL {line}")
    print("\n".join(table(outcomes)))
    return 1 if check and any(o.failures for o in outcomes) else 0
