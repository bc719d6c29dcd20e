"""The virtual clock (core.clock.VirtualClock): timers in time order, deterministic."""

from __future__ import annotations

import pytest

from core.clock import VirtualClock

pytestmark = pytest.mark.timeout(60)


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
