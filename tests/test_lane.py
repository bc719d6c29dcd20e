"""Pacing and faults of one lane, in pure time (no clock, no ports)."""

import pytest

from bench.config import FaultSettings
from bench.lane import Lane

pytestmark = pytest.mark.timeout(60)

C9600 = 10 / 9600  # 8N1 character time at 9600 baud


def drain(lane: Lane, until: float = 1e9) -> list[tuple[float, bytes]]:
    """Serve the lane at each due time, as the scheduler would, up to ``until``."""
    out = []
    while (due := lane.next_due()) is not None and due <= until:
        data = lane.take_due(due)
        out.append((due, data))
    return out


def test_bytes_are_due_one_character_time_apart():
    lane = Lane("a", "b", C9600)
    lane.accept(1.0, b"abc")
    assert drain(lane) == [(1.0 + C9600, b"a"), (1.0 + 2 * C9600, b"b"),
                           (1.0 + 3 * C9600, b"c")]


def test_a_late_service_delivers_everything_due_at_once():
    lane = Lane("a", "b", C9600)
    lane.accept(0.0, b"hello")
    assert lane.take_due(3.5 * C9600) == b"hel"
    assert lane.pending == 2
    assert lane.take_due(10.0) == b"lo"
    assert lane.next_due() is None


def test_a_burst_waits_for_the_line_to_be_free():
    lane = Lane("a", "b", C9600)
    lane.accept(0.0, b"xx")
    lane.accept(C9600 / 2, b"y")  # arrives while the line is busy
    times = [t for t, _ in drain(lane)]
    assert times == pytest.approx([C9600, 2 * C9600, 3 * C9600])


def test_4096_bytes_take_4_2667_s_at_9600_8n1():
    lane = Lane("a", "b", C9600)
    lane.accept(0.0, bytes(4096))
    assert lane.take_due(4.26) == bytes(4089)
    assert lane.take_due(4.2666) == bytes(6)
    assert lane.take_due(4096 * 10 / 9600) == bytes(1)
    assert lane.next_due() is None


def test_pacing_off_delivers_at_arrival():
    lane = Lane("a", "b", 0.0)
    lane.accept(2.0, b"abc")
    assert lane.next_due() == 2.0
    assert lane.take_due(2.0) == b"abc"


def test_latency_shifts_delivery_not_the_line():
    lane = Lane("a", "b", C9600, faults=FaultSettings(latency=0.5))
    lane.accept(0.0, b"a")
    assert lane.next_due() == pytest.approx(0.5 + C9600)


def test_jitter_never_reorders_bytes():
    lane = Lane("a", "b", C9600, seed=3, faults=FaultSettings(jitter=0.05))
    for i in range(200):
        lane.accept(i * C9600 / 3, bytes([i]))
    got = drain(lane)
    times = [t for t, _ in got]
    assert times == sorted(times)
    assert b"".join(d for _, d in got) == bytes(range(200))


def test_drop_rate_one_percent_over_100_kb_within_0_3_percent():
    lane = Lane("a", "b", 0.0, seed=7, faults=FaultSettings(drop=0.01))
    sent = bytes(i % 251 for i in range(100_000))
    for i in range(0, len(sent), 1000):
        lane.accept(0.0, sent[i:i + 1000])
    got = lane.take_due(0.0)
    rate = 1 - len(got) / len(sent)
    assert 0.007 <= rate <= 0.013
    assert lane.stats.dropped == len(sent) - len(got)


def _faulted_output(seed: int, burst: int) -> bytes:
    lane = Lane("a", "b", 0.0, seed=seed, faults=FaultSettings(drop=0.05, flip=0.01))
    data = bytes(range(256)) * 40
    out = bytearray()
    for i in range(0, len(data), burst):
        lane.accept(0.0, data[i:i + burst])
        out += lane.take_due(0.0)
    return bytes(out)


def test_same_seed_same_faults_whatever_the_bursts():
    a = _faulted_output(seed=11, burst=1)
    b = _faulted_output(seed=11, burst=333)
    c = _faulted_output(seed=12, burst=1)
    assert a == b
    assert a != c
    assert len(a) < 10240  # some bytes were dropped


def test_flip_inverts_only_data_bits():
    lane = Lane("a", "b", 0.0, seed=1, faults=FaultSettings(flip=0.5), data_bits=7)
    lane.accept(0.0, bytes(1000))
    got = lane.take_due(0.0)
    assert max(got) <= 0x7F
    assert lane.stats.flipped_bits == sum(bin(b).count("1") for b in got)


def test_unplugged_lane_loses_bytes_in_and_out():
    lane = Lane("a", "b", C9600)
    lane.accept(0.0, b"abcd")
    lane.cut_until = 2 * C9600 + 1e-6  # cut while "ab" are still on the line... until c
    lane.accept(0.001, b"zz")  # arrives while cut: lost
    out = drain(lane)
    assert b"".join(d for _, d in out) == b"cd"
    assert lane.stats.lost_unplugged == 4


def test_corrupt_replaces_only_bytes_on_the_line_in_the_window():
    lane = Lane("a", "b", C9600)
    lane.accept(0.0, b"abcdef")
    hit = lane.corrupt(2 * C9600, 4 * C9600, lambda b: b"?" * len(b))
    assert hit == 2
    assert b"".join(d for _, d in drain(lane)) == b"ab??ef"
    assert lane.stats.collided == 2


# --- a fault change applies to the bytes already queued -----------------------------------

def test_clearing_a_huge_latency_delivers_the_queued_bytes_at_once():
    lane = Lane("a", "b", C9600, faults=FaultSettings(latency=1e308))
    lane.accept(0.0, b"ab")
    assert lane.next_due() == pytest.approx(1e308)
    lane.set_faults(FaultSettings())  # at t = 5 s, say: both bytes are long past due
    assert lane.next_due() == pytest.approx(C9600)
    assert lane.take_due(5.0) == b"ab" and lane.pending == 0
    lane.accept(6.0, b"c")  # and the next burst is on time, not behind the old latency
    assert drain(lane) == [(pytest.approx(6.0 + C9600), b"c")]


def test_raising_the_latency_delays_the_queued_bytes_too():
    lane = Lane("a", "b", C9600)
    lane.accept(0.0, b"abc")
    assert lane.take_due(C9600) == b"a"
    lane.set_faults(FaultSettings(latency=2.0))
    assert [t for t, _ in drain(lane)] == pytest.approx([2 + 2 * C9600, 2 + 3 * C9600])


def _jittery_lane(*changes: FaultSettings) -> list[tuple[float, bytes]]:
    """20 one-byte bursts 10 ms apart on a lane with 60 s of jitter, then the fault
    ``changes`` (each applied to the queued bytes), then everything delivered."""
    lane = Lane("a", "b", C9600, seed=9, faults=FaultSettings(jitter=60.0))
    for i in range(20):
        lane.accept(i * 0.01, bytes([i]))
    for faults in changes:
        lane.set_faults(faults)
    return drain(lane)


def test_a_fault_change_keeps_each_bursts_jitter_draw_and_the_byte_order():
    jittered = _jittery_lane()
    assert [t for t, _ in jittered] == sorted(t for t, _ in jittered)
    assert b"".join(d for _, d in jittered) == bytes(range(20))
    assert 1 < jittered[-1][0] < 61
    cleared = _jittery_lane(FaultSettings())  # every burst at its line time
    assert cleared == [(pytest.approx(i * 0.01 + C9600), bytes([i])) for i in range(20)]
    # cleared and set again: the same draws, so a change adds no randomness of its own
    assert _jittery_lane(FaultSettings(), FaultSettings(jitter=60.0)) == jittered


def test_unplug_loses_what_is_in_flight_at_once_and_ends_on_time():
    lane = Lane("a", "b", C9600, faults=FaultSettings(latency=60.0))
    lane.accept(0.0, b"in flight")
    assert lane.unplug(0.5, 2.0) == 9
    assert lane.pending == 0 and lane.next_due() is None
    lane.set_faults(FaultSettings())
    lane.accept(2.49, b"x")  # still cut
    lane.accept(2.5, b"y")  # the cut is over
    assert drain(lane) == [(pytest.approx(2.5 + C9600), b"y")]
    assert lane.stats.lost_unplugged == 10


# --- silences: runs of back-to-back bytes with their line times (take_runs) -----------------
# Golden times from the line's definition: at 9600 8N1 a character is 10 bits, 1/960 s
# (1.0417 ms); nothing below is computed with the lane's own arithmetic.

MS_PER_CHAR = 1000 / 960


def runs_ms(runs):
    return [(r.data, round(r.start * 1e3, 6), round(r.end * 1e3, 6)) for r in runs]


def test_runs_at_9600_8n1_bytes_complete_every_1_0417_ms():
    lane = Lane("a", "b", C9600)
    lane.accept(0.0, b"abc")
    got = []
    while (due := lane.next_due()) is not None:
        got += lane.take_runs(due)
    assert runs_ms(got) == [(b"a", 0.0, 1.041667), (b"b", 1.041667, 2.083333),
                            (b"c", 2.083333, 3.125)]


def test_the_silence_between_two_bursts_is_next_start_minus_previous_end():
    lane = Lane("a", "b", C9600)
    lane.accept(0.0, bytes(8))
    lane.accept(0.020, bytes(8))
    first, second = lane.take_runs(1.0)     # served late: both, still apart
    assert (first.start, second.start) == (0.0, 0.020)
    assert first.end == pytest.approx(8 / 960, abs=1e-12)
    assert second.end == pytest.approx(0.020 + 8 / 960, abs=1e-12)
    assert second.start - first.end == pytest.approx(0.020 - 8 / 960, abs=1e-12)  # 11.667 ms


def test_a_burst_arriving_while_the_line_is_busy_is_the_same_run():
    lane = Lane("a", "b", C9600)
    lane.accept(0.0, b"ab")
    lane.accept(0.001, b"cd")    # the line is busy until 2.083 ms
    assert runs_ms(lane.take_runs(1.0)) == [(b"abcd", 0.0, round(4 * MS_PER_CHAR, 6))]


def test_a_run_taken_in_parts_continues_where_the_last_part_ended():
    lane = Lane("a", "b", C9600)
    lane.accept(0.0, b"hello")
    first = lane.take_runs(3.5 / 960)
    second = lane.take_runs(1.0)
    assert runs_ms(first) == [(b"hel", 0.0, 3.125)]
    assert runs_ms(second) == [(b"lo", 3.125, round(5 * MS_PER_CHAR, 6))]
    assert lane.take_runs(2.0) == []


def test_runs_and_take_due_hand_over_the_same_bytes():
    bursts = [(0.0, b"abc"), (0.0005, b"de"), (0.010, b"fgh"), (0.0101, b"i"), (0.5, b"j")]
    a, b = Lane("a", "b", C9600, seed=5), Lane("a", "b", C9600, seed=5)
    for lane in (a, b):
        lane.set_faults(FaultSettings(flip=0.05, drop=0.2))
        for t, data in bursts:
            lane.accept(t, data)
    at = [0.002, 0.004, 0.0125, 1.0]
    assert b"".join(a.take_due(t) for t in at) == \
        b"".join(r.data for t in at for r in b.take_runs(t))
    assert a.stats == b.stats


def test_latency_shifts_the_runs_line_times():
    lane = Lane("a", "b", C9600, faults=FaultSettings(latency=0.5))
    lane.accept(0.0, b"ab")
    lane.accept(0.1, b"c")
    assert runs_ms(lane.take_runs(1.0)) == [(b"ab", 500.0, round(500 + 2 * MS_PER_CHAR, 6)),
                                            (b"c", 600.0, round(600 + MS_PER_CHAR, 6))]


def test_a_dropped_byte_keeps_its_line_time():
    lane = Lane("a", "b", C9600, faults=FaultSettings(drop=1.0))
    lane.accept(0.0, b"lost")
    assert lane.take_runs(1.0) == []          # nothing heard: no run
    lane.set_faults(FaultSettings())
    lane.accept(1.0, b"x")
    assert runs_ms(lane.take_runs(2.0)) == [(b"x", 1000.0, round(1000 + MS_PER_CHAR, 6))]


def test_pacing_off_each_burst_is_a_run_at_its_arrival():
    lane = Lane("a", "b", 0.0)
    lane.accept(2.0, b"abc")
    lane.accept(2.0, b"d")       # the same instant: back to back
    lane.accept(2.003, b"ef")
    assert runs_ms(lane.take_runs(3.0)) == [(b"abcd", 2000.0, 2000.0), (b"ef", 2003.0, 2003.0)]
