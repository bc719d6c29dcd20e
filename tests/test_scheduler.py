"""The shared scheduler's coalescing (min_interval, batch), on a virtual clock: exact times."""

from __future__ import annotations

import pytest

from bench.lane import Lane
from bench.scheduler import DEFAULT_MIN_INTERVAL, Scheduler
from core.clock import LoopClock, VirtualClock

pytestmark = pytest.mark.timeout(60)

C9600 = 10 / 9600  # 8N1 character time at 9600 baud


class Item:
    """A lane served as the wire serves one: every delivery recorded with its time."""

    def __init__(self, scheduler: Scheduler, char_time: float = C9600) -> None:
        self.scheduler = scheduler
        self.lane = Lane("a", "b", char_time)
        self.exact = char_time <= 0
        self.got: list[tuple[float, bytes]] = []

    def next_due(self) -> float | None:
        return self.lane.next_due(self.scheduler.batch)

    def serve(self, now: float) -> float | None:
        if data := self.lane.take_due(now):
            self.got.append((now, data))
        return self.next_due()

    def send(self, data: bytes) -> None:
        self.lane.accept(self.scheduler.clock.now(), data)
        self.scheduler.kick(self)


def test_the_defaults_deliver_exactly_on_either_clock():
    class RealTime:  # a LoopClock needs a running loop; only its real_time flag matters
        real_time = LoopClock.real_time

    for clock in (VirtualClock(), RealTime()):
        scheduler = Scheduler(clock)
        assert (scheduler.min_interval, scheduler.batch) == (DEFAULT_MIN_INTERVAL, 1) \
            == (0.0, 1)


def test_without_coalescing_every_byte_comes_at_its_due_time():
    clock = VirtualClock()
    item = Item(Scheduler(clock))
    item.send(b"abc")
    clock.run_until(1.0)
    assert item.got == [(pytest.approx(C9600 * k), bytes([c])) for k, c in
                        zip((1, 2, 3), b"abc")]


def test_min_interval_holds_wake_ups_apart_and_serves_all_that_fell_due():
    clock = VirtualClock()
    scheduler = Scheduler(clock, min_interval=0.0025)
    items = [Item(scheduler) for _ in range(3)]
    for i, item in enumerate(items):  # three lanes, out of phase by a third of a character
        clock.run_until(i * C9600 / 3)
        item.send(bytes(range(20)))
    clock.run_until(1.0)
    times = sorted({t for item in items for t, _ in item.got})
    assert all(b - a >= 0.0025 - 1e-12 for a, b in zip(times, times[1:]))
    for i, item in enumerate(items):
        assert b"".join(data for _, data in item.got) == bytes(range(20))
        sent = i * C9600 / 3
        for t, data in item.got:  # never early, never later than the interval
            delivered = sum(len(d) for tt, d in item.got if tt <= t)
            due_last = sent + delivered * C9600
            assert due_last <= t + 1e-9
            assert t - (due_last - (len(data) - 1) * C9600) <= 0.0025 + 1e-9


def test_an_unpaced_lane_is_never_held_by_the_interval():
    clock = VirtualClock()
    scheduler = Scheduler(clock, min_interval=0.01)
    paced, unpaced = Item(scheduler), Item(scheduler, char_time=0.0)
    paced.send(b"x")
    clock.run_until(C9600)  # the scheduler just woke for the paced byte
    assert paced.got == [(pytest.approx(C9600), b"x")]
    clock.run_until(C9600 + 0.001)
    unpaced.send(b"now")  # within min_interval of that wake-up: served at once anyway
    paced.send(b"y")
    clock.run_until(C9600 + 0.0011)
    assert unpaced.got == [(pytest.approx(C9600 + 0.001), b"now")]
    assert paced.got == [(pytest.approx(C9600), b"x")]  # the paced byte waits its turn
    clock.run_until(1.0)
    # the next wake-up for paced lanes is min_interval after the last one (the unpaced
    # lane's): the byte is late, but by less than min_interval
    assert paced.got[1] == (pytest.approx(C9600 + 0.001 + 0.01), b"y")


def test_batch_gathers_bytes_but_never_holds_a_bursts_last_byte():
    clock = VirtualClock()
    item = Item(Scheduler(clock, batch=4))
    item.send(bytes(10))
    clock.run_until(1.0)
    assert [(round(t / C9600), len(d)) for t, d in item.got] == [(4, 4), (8, 4), (10, 2)]


def test_batch_does_not_hold_a_short_burst():
    clock = VirtualClock()
    item = Item(Scheduler(clock, batch=8))
    item.send(b"ok")
    clock.run_until(1.0)
    assert item.got == [(pytest.approx(2 * C9600), b"ok")]


def test_lane_next_due_with_a_batch():
    lane = Lane("a", "b", C9600)
    lane.accept(0.0, bytes(5))
    assert lane.next_due() == pytest.approx(C9600)
    assert lane.next_due(3) == pytest.approx(3 * C9600)
    assert lane.next_due(9) == pytest.approx(5 * C9600)  # the burst's end comes first
    lane.take_due(3 * C9600)
    assert lane.next_due(3) == pytest.approx(5 * C9600)


@pytest.mark.parametrize("changes", [{"min_interval": -0.001}, {"min_interval": float("nan")},
                                     {"min_interval": float("inf")}, {"batch": 0},
                                     {"batch": 2.5}, {"batch": True}])
def test_coalescing_settings_are_checked(changes):
    scheduler = Scheduler(VirtualClock())
    with pytest.raises(ValueError):
        scheduler.coalesce(**changes)
    assert (scheduler.min_interval, scheduler.batch) == (0.0, 1)


def test_a_served_item_due_again_is_rearmed_in_the_same_wake_up():
    clock = VirtualClock()
    scheduler = Scheduler(clock, min_interval=0.002)
    item = Item(scheduler)
    item.send(bytes(4))
    clock.run_until(0.1)
    assert sum(len(d) for _, d in item.got) == 4
    assert scheduler._heap == [] and scheduler._armed == {}
