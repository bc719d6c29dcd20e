"""Floor-tag experiments (thesis 3.5.2, 5.3.2): odometry resets, and the two tag trails.

``localization`` drives the robot on the panel in virtual time round a square loop over a tag grid with a
wheel-diameter error (the 1 % of thesis Fig 3.2): two PN532 readers at the robot's sides,
the kinematic MCU resetting its pose at each tag (``localization: tags``); it compares the
MCU's pose and odometry alone against the truth.

``trail`` follows a thesis trail with the tags alone: ``tags-gradient`` reads the pheromone
the tags hold (Fig 5.16: a trail of pheromone-carrying tags, the two side readers give PL,
PR) and ``tags-pursuit`` the look-ahead point (Fig 5.17: pure pursuit, one tag at a time).
The tag files are the map editor's (``ground.map_editor.build_tags``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bench.experiment.metrics import track_metrics
from core.files import find_data
from emulators.world import World
from ground import map_editor
from ground.pheromap import load_map

ROOM = (12000.0, 12000.0)


def tag_entries(tags: list[map_editor.Tag]) -> list[dict]:
    """The world's ``tags:`` entries for map-editor tags."""
    out = []
    for t in tags:
        entry: dict = {"uid": t.uid, "at": [t.at[0], t.at[1]]}
        if t.pheromone is not None:
            entry["pheromone"] = t.pheromone
        if t.look is not None:
            entry["look"] = [round(t.look[0]), round(t.look[1])]
        out.append(entry)
    return out


@dataclass(frozen=True)
class TagDrift:
    distance_mm: float
    robot_s: float
    tags_max_mm: float        # the MCU's pose (tag resets) against the truth
    tags_final_mm: float
    odometry_max_mm: float
    odometry_final_mm: float
    resets: int


def localization(laps: int = 3, side_mm: float = 4200.0, spacing: float = 300.0,
                 wheel_error: float = 0.01, seed: int = 1, field_radius: float = 30.0,
                 rfid_field: float | None = None) -> TagDrift:
    """A square loop (goal mode, corner after corner) over a tag grid of ``spacing``; the
    readers' field is ``field_radius``, and the MCU assumes ``rfid_field`` (default: the
    same; 0: the thesis's reset onto the tag)."""
    from bench.experiment.loop import drive_loop
    from bench.experiment.virtual import VirtualBench, goal_robot, temporary_run

    xs, ys = map_editor.tag_grid(*ROOM, spacing)
    x0 = y0 = -side_mm / 2
    world = World.from_config({
        "room": {"width": ROOM[0], "height": ROOM[1]},
        "tags": tag_entries(map_editor.build_tags(xs, ys)),
        "robots": {"robot": {"body": "p3dx", "pose": [x0, y0, 0],
                             "odometry": {"wheel_diameter_error": wheel_error}}}})
    assumed = field_radius if rfid_field is None else rfid_field
    with temporary_run("prabench-tags-") as folder:
        wiring = goal_robot(folder, ["mode=goal", "sync_step=0.2", "localization=tags",
                                     f"rfid_field={assumed}"], (x0, y0, 0.0),
                            rfid=("left", "right"), seed=seed,
                            reader_options={"field_radius": field_radius})
        vb = VirtualBench(wiring, folder, world)
        try:
            e = drive_loop(vb, side_mm, laps)
        finally:
            vb.stop()
    resets = vb.core.tags.resets if vb.core.tags is not None else 0
    return TagDrift(e.distance_mm, e.robot_s, e.fused_max_mm, e.fused_final_mm,
                    e.odometry_max_mm, e.odometry_final_mm, resets)


TRAILS = {
    # name: (map, centre-line pieces as the scenarios give them, start pose, goal)
    "right_angle": ("maps/right_angle.txt", "-4600,-2000 2000,-2000 2000,4400",
                    (-4000.0, -2000.0, 0.0), (2000.0, 4100.0)),
    "s_curve": ("maps/s_curve.txt", None, (-4000.0, -2100.0, 0.0), (4300.0, 1900.0)),
}


@dataclass(frozen=True)
class TagTrail:
    trail: str
    mode: str
    reached: bool
    robot_s: float
    rms_xte_mm: float | None
    max_xte_mm: float | None
    tags_read: int


def _trail_path(name: str) -> np.ndarray:
    from bench.experiment.spec import trail_path
    if name == "right_angle":
        return trail_path([{"polyline": TRAILS[name][1]}])
    return trail_path([{"polyline": "-4600,-2100 -4000,-2100"},
                       {"s_curve": "-4000,-2100,8000,4000,0"},
                       {"polyline": "4000,1900 4600,1900"}])


def trail(name: str, mode: str, spacing: float = 100.0, look_ahead: float = 600.0,
          scale: float = 2.0, root: str = ".", seed: int = 1, timeout: float = 90.0
          ) -> TagTrail:
    """Follow the thesis trail ``name`` by its tags (``mode`` tags-gradient|tags-pursuit)."""
    from bench.experiment.virtual import VirtualBench, goal_robot, temporary_run
    from wires import radio

    map_file, _, start, goal = TRAILS[name]
    path = _trail_path(name)
    xs, ys = map_editor.tag_grid(10000.0, 10000.0, spacing)
    if mode == "tags-gradient":
        tags = map_editor.build_tags(xs, ys, load_map(find_data(map_file, root)), scale)
    else:
        tags = map_editor.build_tags(xs, ys, path=path, look_ahead=look_ahead,
                                     reach=2 * spacing)
    world = World.from_config({
        "room": {"width": 10000, "height": 10000}, "tags": tag_entries(tags),
        "robots": {"robot": {"body": "p3dx", "pose": list(start)}}})
    with temporary_run("prabench-tags-") as folder:
        wiring = goal_robot(folder, [f"mode={mode}", "sync_step=0.2", "localization=tags"],
                            start, rfid=("left", "right"), seed=seed,
                            reader_options={"field_radius": spacing * 0.45})
        rig = VirtualBench(wiring, folder, world)
        try:
            rig.run_until(2.0)
            rig.send_ground(radio.DefineTarget(rig.config.rid, round(goal[0]), round(goal[1]),
                                               0))
            nav = rig.core.nav
            reached = rig.run_while(lambda: nav.stats.arrivals == 0, timeout)
        finally:
            rig.stop()
    t = np.array([s.t for s in rig.samples])
    xy = np.array([(s.x, s.y) for s in rig.samples])
    keep = t >= 2.0
    m = track_metrics(t[keep], xy[keep], path)
    reads = sum(r.stats.tags for r in rig.core.readers.values())
    return TagTrail(name, mode, reached, rig.clock.now(), m.rms_xte_mm, m.max_xte_mm, reads)
