"""The virtual rig: simulated time, byte pipes with UART timing, and a whole robot run."""

from __future__ import annotations

import math

import pytest

from core.clock import VirtualClock
from bench.rig import Pipe, Rig
from emulators.world import World
from mcu.kin.config import KinConfig
from wires import radio

pytestmark = pytest.mark.timeout(60)

NEAR = 300  # mm: the arrival radius (KinConfig.near)


# --- VirtualClock ---------------------------------------------------------------------

def test_timers_fire_in_time_order_and_time_is_the_timer_s():
    clock = VirtualClock()
    fired = []
    for when in (3.0, 1.0, 2.0):
        clock.call_at(when, lambda w=when: fired.append((w, clock.now())))
    clock.run_until(5.0)
    assert fired == [(1.0, 1.0), (2.0, 2.0), (3.0, 3.0)]
    assert clock.now() == 5.0


def test_timers_due_at_the_same_instant_fire_in_insertion_order():
    clock = VirtualClock()
    fired = []
    for tag in "abcde":
        clock.call_at(1.0, fired.append, tag)
    clock.call_later(1.0, fired.append, "f")  # same instant through call_later
    clock.run_until(1.0)
    assert fired == list("abcdef")


def test_a_cancelled_timer_does_not_fire():
    clock = VirtualClock()
    fired = []
    keep = clock.call_at(1.0, fired.append, "keep")
    drop = clock.call_at(0.5, fired.append, "drop")
    drop.cancel()
    clock.run_until(2.0)
    assert fired == ["keep"]
    keep.cancel()  # cancelling a fired timer is harmless
    assert clock.next_time() is None


def test_a_timer_set_by_a_callback_fires_in_the_same_run_if_due():
    clock = VirtualClock()
    fired = []

    def first():
        fired.append(("first", clock.now()))
        clock.call_later(0.25, lambda: fired.append(("second", clock.now())))
        clock.call_later(5.0, lambda: fired.append(("late", clock.now())))

    clock.call_at(1.0, first)
    clock.run_until(2.0)
    assert fired == [("first", 1.0), ("second", 1.25)]
    assert clock.next_time() == 6.0  # the late one waits for a later run
    clock.run_until(6.0)
    assert fired[-1] == ("late", 6.0)


def test_run_until_never_moves_time_backwards():
    clock = VirtualClock(start=10.0)
    clock.run_until(4.0)
    assert clock.now() == 10.0
    fired = []
    clock.call_at(2.0, lambda: fired.append(clock.now()))  # in the past: due now, at 10
    clock.run_until(3.0)            # a target behind now: nothing happens
    assert fired == [] and clock.now() == 10.0
    assert clock.next_time() == 10.0
    clock.run_until(10.0)
    assert fired == [10.0]
    clock.run_until(12.5)
    assert clock.now() == 12.5


def test_next_time_skips_cancelled_timers():
    clock = VirtualClock()
    assert clock.next_time() is None
    a = clock.call_at(1.0, lambda: None)
    clock.call_at(2.0, lambda: None)
    assert clock.next_time() == 1.0
    a.cancel()
    assert clock.next_time() == 2.0


def test_wall_is_the_epoch_plus_simulated_time():
    clock = VirtualClock()
    assert clock.wall() == VirtualClock.EPOCH
    clock.run_until(42.5)
    assert clock.wall() == VirtualClock.EPOCH + 42.5


# --- Pipe -----------------------------------------------------------------------------

def _pipe(baud: int = 9600):
    clock = VirtualClock()
    got: list[tuple[float, bytes]] = []
    pipe = Pipe(clock, baud, lambda d: got.append((clock.now(), d)))
    return clock, pipe, got


def test_bytes_arrive_after_their_wire_time():
    clock, pipe, got = _pipe()
    pipe.write(bytes(96))  # 96 bytes × 10 bits / 9600 baud = 0.1 s
    clock.run_until(0.099)
    assert got == []
    clock.run_until(1.0)
    assert len(got) == 1
    assert got[0][0] == pytest.approx(0.1)
    assert got[0][1] == bytes(96)
    assert pipe.bytes == 96


def test_back_to_back_writes_queue_behind_each_other():
    clock, pipe, got = _pipe()
    pipe.write(b"\x01" * 96)   # on the wire 0.0 .. 0.1 s
    pipe.write(b"\x02" * 48)   # waits for the line: 0.1 .. 0.15 s (48 × 10 / 9600 = 0.05)
    clock.run_until(1.0)
    assert [d for _, d in got] == [b"\x01" * 96, b"\x02" * 48]
    assert got[0][0] == pytest.approx(0.1)
    assert got[1][0] == pytest.approx(0.15)


def test_a_write_after_the_line_went_idle_starts_at_once():
    clock, pipe, got = _pipe(baud=1000)
    pipe.write(b"ab")           # 2 × 10 / 1000 = 0.02 s
    clock.run_until(1.0)
    pipe.write(b"c")            # starts at 1.0, arrives at 1.01
    clock.run_until(2.0)
    assert [t for t, _ in got] == [pytest.approx(0.02), pytest.approx(1.01)]


def test_a_disconnected_pipe_drops_bytes():
    clock, pipe, got = _pipe()
    pipe.connected = False
    pipe.write(b"lost")
    clock.run_until(1.0)
    assert got == [] and pipe.bytes == 0
    pipe.connected = True
    pipe.write(b"x")
    pipe.connected = False      # cut while the byte is on the wire
    clock.run_until(2.0)
    assert got == []


# --- Rig ------------------------------------------------------------------------------

def _world() -> World:
    return World.from_config({"room": {"width": 10000, "height": 10000},
                              "robots": {"robot": {"body": "p3dx", "pose": [0, 0, 0]}}})


def _rig() -> Rig:
    return Rig(_world(), KinConfig(mode="goal", sync_step=0.2))


def _drive(rig: Rig) -> bool:
    rig.run_until(2.0)
    rig.send_ground(radio.DefineTarget(1, 2000, 0, 0))
    return rig.run_while(lambda: rig.core.nav.stats.arrivals == 0, 30)


def test_the_link_comes_up_and_sips_flow():
    rig = _rig()
    rig.run_until(2.0)
    assert rig.core.link.up
    assert rig.core.link.stats.syncs == 1
    assert rig.down.bytes > 200      # SIPs from the Pioneer, several per second
    assert rig.up.bytes > 0          # the MCU's commands
    down = rig.down.bytes
    rig.run_until(3.0)
    assert rig.down.bytes > down     # they keep coming


def test_a_target_is_reached():
    rig = _rig()
    assert _drive(rig)
    pose = rig.truth.pose
    assert math.hypot(pose.x - 2000, pose.y) < NEAR
    assert rig.core.nav.stats.arrivals == 1
    assert radio.StateReport(1, 1) in rig.heard  # aim, the DefineTarget's answer
    assert rig.contacts() == 0
    t, xy, th = rig.arrays()
    assert len(t) == len(xy) == len(th) == len(rig.samples)
    assert xy[-1][0] > 1500


def test_two_identical_rigs_give_identical_samples():
    a, b = _rig(), _rig()
    assert _drive(a) and _drive(b)
    assert len(a.samples) > 50
    assert a.samples == b.samples
    assert a.heard == b.heard
