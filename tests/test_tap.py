"""Captures: lines gathered in memory, written out on a timer, at a size and on close."""

from __future__ import annotations

import json

import pytest

from bench.safefiles import SafeDir
from bench.tap import FLUSH_EVERY, WRITE_AT, Capture
from core.clock import VirtualClock

pytestmark = pytest.mark.timeout(60)


@pytest.fixture
def capture_dir(tmp_path):
    directory = SafeDir.open(str(tmp_path))
    yield directory
    directory.close()


def lines(capture: Capture) -> list[dict]:
    with open(capture.path) as f:
        return [json.loads(line) for line in f]


def test_the_header_is_on_disk_at_once_and_an_idle_capture_sets_no_timer(capture_dir):
    clock = VirtualClock()
    cap = Capture(capture_dir, "w.jsonl", {"wire": "w"}, clock)
    assert lines(cap)[0]["wire"] == "w" and lines(cap)[0]["capture"] == 1
    assert clock.next_time() is None  # nothing waits to be written: no timer
    cap.close()


def test_bursts_are_written_together_flush_every_after_the_first(capture_dir):
    clock = VirtualClock()
    cap = Capture(capture_dir, "w.jsonl", {"wire": "w"}, clock)
    cap.record(clock.now(), b"\x01\x02", sender="a")
    clock.run_until(FLUSH_EVERY / 2)
    cap.record(clock.now(), b"ok", sender="b")
    assert len(lines(cap)) == 1  # gathered, not yet written
    clock.run_until(FLUSH_EVERY)
    assert [(r.get("from"), r["hex"]) for r in lines(cap)[1:]] == [("a", "0102"),
                                                                  ("b", "6f6b")]
    assert clock.next_time() is None  # written out: the timer is not set again
    cap.close()


def test_close_writes_what_was_gathered(capture_dir):
    clock = VirtualClock()
    cap = Capture(capture_dir, "w.jsonl", {"wire": "w"}, clock)
    cap.record(0.5, b"\xff", receiver="b")
    cap.close()
    assert lines(cap)[1] == {"t": 0.5, "to": "b", "hex": "ff"}
    cap.record(0.6, b"late", sender="a")  # after close: ignored, no error
    assert len(lines(cap)) == 2


def test_a_large_gathering_is_written_without_waiting_for_the_timer(capture_dir):
    clock = VirtualClock()
    cap = Capture(capture_dir, "w.jsonl", {"wire": "w"}, clock)
    burst = bytes(WRITE_AT // 2 + 1)  # its line is longer than WRITE_AT (hex doubles it)
    cap.record(0.0, burst, sender="a")
    assert lines(cap)[1]["hex"] == burst.hex()
    cap.close()


def test_a_bounded_capture_stays_within_its_bound_and_ends_with_the_truncated_line(
        capture_dir):
    clock = VirtualClock()
    told = []
    cap = Capture(capture_dir, "w.jsonl", {"wire": "w"}, clock, max_bytes=2000,
                  on_truncated=told.append)
    for i in range(100):
        cap.record(i * 0.01, bytes(20), sender="a")
    assert cap.truncated and len(told) == 1
    cap.close()
    with open(cap.path, "rb") as f:
        size = len(f.read())
    records = lines(cap)
    assert size <= 2000 and records[-1]["truncated"] is True and records[-1]["max_bytes"] == 2000
    assert all(r.get("from") == "a" for r in records[1:-1])
