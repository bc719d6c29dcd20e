"""Floor-tag localization (thesis 3.5.2): the odometry reset from a tag under a side reader,
against hand-computed numbers."""

from __future__ import annotations

import math

import pytest

from mcu.localization import (DEFAULT_READER_OFFSETS, BeaconLocalizer, BeaconMap, Motion,
                              TagLocalizer)
from wires.floortag import FloorTag

pytestmark = pytest.mark.timeout(30)


def _approx(p, q, tol=1e-9):
    return all(abs(a - b) < tol for a, b in zip(p, q, strict=True))


def test_default_offsets() -> None:
    assert DEFAULT_READER_OFFSETS == {"left": (0.0, 150.0), "right": (0.0, -150.0)}
    loc = TagLocalizer()
    assert loc.reader_offsets == {"left": (0.0, 150.0), "right": (0.0, -150.0)}
    assert loc.pose is None


def test_reset_heading_zero() -> None:
    # heading 0: the left reader is at (0, +150) from the centre → centre = tag − (0, 150)
    loc = TagLocalizer()
    assert _approx(loc.update("left", FloorTag(1000, 500), 0.0), (1000, 350))
    assert _approx(loc.pose, (1000, 350, 0.0))
    assert _approx(loc.update("right", FloorTag(1000, 500), 0.0), (1000, 650))
    assert loc.resets == 2


def test_reset_heading_90() -> None:
    # heading 90°: R(90°)·(0, 150) = (−150, 0): the left reader is 150 mm to the −x side of
    # the centre, so the centre is the tag + (150, 0)
    loc = TagLocalizer()
    x, y = loc.update("left", FloorTag(1000, 500), math.pi / 2)
    assert (x, y) == (pytest.approx(1150.0), pytest.approx(500.0))
    # the right reader (0, −150) → R·offset = (150, 0) → centre = tag − (150, 0)
    x, y = loc.update("right", FloorTag(1000, 500), math.pi / 2)
    assert (x, y) == (pytest.approx(850.0), pytest.approx(500.0))
    assert loc.pose[2] == pytest.approx(math.pi / 2)


def test_reset_offset_with_forward_part() -> None:
    # offset (100, 150) at heading 30°: R·d = (100·cos30 − 150·sin30, 100·sin30 + 150·cos30)
    # = (86.6025 − 75, 50 + 129.9038) = (11.6025, 179.9038)
    loc = TagLocalizer(reader_offsets={"left": (100, 150)})
    x, y = loc.update("left", FloorTag(0, 0), math.radians(30))
    assert (x, y) == (pytest.approx(-11.602540378), pytest.approx(-179.903810568))


def test_reset_not_a_blend() -> None:
    loc = TagLocalizer(start=(0.0, 0.0, 0.0))
    loc.update("left", FloorTag(5000, 5000), math.pi)
    # heading 180°: R·(0, 150) = (0, −150) → centre = (5000, 5150), whatever the estimate was
    assert _approx(loc.pose, (5000, 5150, math.pi))


def test_predict_between_tags() -> None:
    loc = TagLocalizer()
    loc.predict((0, 0, 0))                  # before any tag: only remembered
    loc.predict((100, 0, 0))
    assert loc.pose is None
    loc.update("left", FloorTag(1000, 1000), math.pi / 2)     # centre (1150, 1000, 90°)
    # odometry 100 mm forward along its +x: in the estimate's frame that is 100 mm along
    # the estimate's heading, +y
    loc.predict((200, 0, 0))
    assert _approx(loc.pose, (1150, 1100, math.pi / 2))
    # odometry turns +90° on the spot, then 100 mm along its +y (forward): estimate → −x
    loc.predict((200, 0, math.pi / 2))
    loc.predict((200, 100, math.pi / 2))
    assert _approx(loc.pose, (1050, 1100, math.pi))


def test_predict_matches_beacon_localizer() -> None:
    """The two localizers move their estimates by the same odometry increment."""
    tags = TagLocalizer(start=(300.0, -200.0, 0.7))
    beacons = BeaconLocalizer(BeaconMap(beacons={"1": (0, 0)}), start=(300.0, -200.0, 0.7))
    odo = [(0, 0, 0), (120, 30, 0.1), (250, 90, 0.4), (260, 300, 2.0), (-50, 310, -2.9),
           (-80, 250, 3.1)]
    for pose in odo:
        tags.predict(pose)
        beacons.predict(pose)
        assert _approx(tags.pose, beacons.pose, 1e-9)


def test_no_compass() -> None:
    loc = TagLocalizer()
    assert loc.update("left", FloorTag(0, 0), None) is None
    assert loc.no_heading == 1 and loc.pose is None
    loc = TagLocalizer(start=(0, 0, math.pi / 2))
    # the estimate's heading (90°) is used: centre = tag + (150, 0)
    assert _approx(loc.update("left", FloorTag(0, 0), None), (150, 0))
    assert _approx(loc.pose, (150, 0, math.pi / 2))


def test_heading_wrapped_and_unknown_side() -> None:
    loc = TagLocalizer()
    loc.update("left", FloorTag(0, 0), 3 * math.pi / 2)
    assert loc.pose[2] == pytest.approx(-math.pi / 2)
    with pytest.raises(KeyError):
        loc.update("front", FloorTag(0, 0), 0.0)
    assert loc.resets == 1


# --- the read's motion and the reader's field (docs/rfid_robot.md) ---

def test_the_reset_is_kept_as_of_the_last_sip_pose() -> None:
    # 300 mm/s along +x, the SIP's pose 0.1 s older than the read: the centre at the read
    # is (1000, 350); the estimate is 30 mm behind it, where the next increment starts
    loc = TagLocalizer(start=(0.0, 0.0, 0.0))
    assert _approx(loc.update("left", FloorTag(1000, 500), 0.0, Motion(300, 0, 0.1)),
                   (1000, 350))
    assert _approx(loc.pose, (970, 350, 0))


def test_a_turn_since_the_sip_is_taken_off_the_heading() -> None:
    # turning on the spot at 1 rad/s, the read 0.1 s after the SIP's pose: heading 0.5 at
    # the read is 0.4 at the pose; the position does not move (v 0)
    loc = TagLocalizer(start=(0.0, 0.0, 0.0))
    loc.update("left", FloorTag(0, 0), 0.5, Motion(0, 1.0, 0.1))
    c, s = math.cos(0.5), math.sin(0.5)
    assert _approx(loc.pose, (150 * s, -150 * c, 0.4))


def test_a_sip_newer_than_the_read_moves_the_estimate_forward() -> None:
    loc = TagLocalizer(start=(0.0, 0.0, 0.0))
    loc.update("left", FloorTag(1000, 500), 0.0, Motion(300, 0, -0.05))
    assert _approx(loc.pose, (1015, 350, 0))


def test_the_field_puts_the_antenna_on_the_disc_edge_it_came_in_by() -> None:
    # estimate (1000, 330): antenna (1000, 480), 20 mm right of the tag across the path;
    # moving +x it entered the r 30 disc at -sqrt(30² - 20²) = -22.36 mm along
    loc = TagLocalizer(start=(1000.0, 330.0, 0.0), field_radius=30.0)
    x, y = loc.update("left", FloorTag(1000, 500), 0.0, Motion(300, 0, 0.0))
    assert (x, y) == (pytest.approx(1000 - math.sqrt(500)), pytest.approx(330))


def test_an_estimate_off_the_disc_is_clipped_to_its_side() -> None:
    # antenna 100 mm across: clipped to 30, so it came in at the disc's side (along 0)
    loc = TagLocalizer(start=(1000.0, 250.0, 0.0), field_radius=30.0)
    assert _approx(loc.update("left", FloorTag(1000, 500), 0.0, Motion(300, 0, 0.0)),
                   (1000, 320))


def test_turning_on_the_spot_the_antenna_comes_in_sideways() -> None:
    # v 0, 1 rad/s left: the left antenna (0, 150) moves along -x; 20 mm right of the tag,
    # it entered at +22.36 mm in x
    loc = TagLocalizer(start=(0.0, -170.0, 0.0), field_radius=30.0)
    x, y = loc.update("left", FloorTag(0, 0), 0.0, Motion(0, 1.0, 0.0))
    assert (x, y) == (pytest.approx(math.sqrt(500)), pytest.approx(-170))


def test_standing_still_the_antenna_is_pulled_into_the_disc() -> None:
    inside = TagLocalizer(start=(10.0, -160.0, 0.0), field_radius=30.0)
    assert _approx(inside.update("left", FloorTag(0, 0), 0.0), (10, -160))
    outside = TagLocalizer(start=(100.0, -150.0, 0.0), field_radius=30.0)
    assert _approx(outside.update("left", FloorTag(0, 0), 0.0), (30, -150))


def test_no_field_radius_is_the_thesis_reset_onto_the_tag() -> None:
    loc = TagLocalizer(start=(1000.0, 330.0, 0.0))
    assert _approx(loc.update("left", FloorTag(1000, 500), 0.0, Motion(300, 0, 0.0)),
                   (1000, 350))
