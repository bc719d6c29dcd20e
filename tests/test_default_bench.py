"""``make run``'s bench, whole: the doorbell rings, the robot drives to the door, it ends."""

from __future__ import annotations

import json

import pytest

from tests.conftest import ROOT, BenchProcess

pytestmark = pytest.mark.timeout(240)


def test_default_bench_runs_the_doorbell_story_to_the_door(tmp_path):
    bp = BenchProcess(ROOT / "wiring.yaml", tmp_path / "run")
    try:
        bp.wait_for("bench up")
        bp.wait_for("scenario: io1.di0 = 1", timeout=10)       # the doorbell at 2 s
        line = bp.wait_for("robot: drive (3)", timeout=40)     # the MOVE came 15 s later
        assert float(line[1:9]) >= 16.5
        bp.wait_for("goal: robot is within 400 mm of (5000, 3500)", timeout=180)
        assert bp.finish(timeout=40) == 0, "".join(bp.output)
    finally:
        if bp.proc.poll() is None:
            bp.proc.kill()
        bp.proc.stdout.close()
    out = "".join(bp.output)
    assert "run: goal REACHED" in out and "cross-track error vs the trail" in out
    # On the real-time bench the run's details vary with the host's timing (where the
    # visitor is when the robot meets it, how a detour ends), so contacts are only
    # reported here; the same run on the virtual rig, where it is deterministic, must be
    # free of them (scenarios/house.yaml, tests/test_experiments.py).
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())["summary"]
    assert summary["reached"] and "contacts" in summary and summary["distance_mm"] > 9000
    assert (tmp_path / "run" / "trajectory.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    decision = (tmp_path / "run" / "logs" / "decision.log").read_text()
    assert "move: target x=5000 y=3500 heading=45" in decision
