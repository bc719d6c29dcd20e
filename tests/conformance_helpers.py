"""What the conformance tests share: running a suite on a port as ``prabench conformance``
does, and reading its outcomes."""

from __future__ import annotations

import subprocess
from collections.abc import Mapping, Sequence
from typing import Any

from core.clock import MonotonicClock
from bench.conformance.core import RX, TX, Outcome, Suite, Verdict, run_suite
from bench.conformance.runner import open_link
from tests.processes import ROOT


def run_on(suite: Suite, url: str, options: Mapping[str, Any] | None = None,
           names: Sequence[str] | None = None, peer: Sequence[str] | None = None
           ) -> dict[str, Outcome]:
    """The suite's cases (or ``names``) on the port at ``url``, outcomes by case name.
    ``peer``: the command line of the program under test, started once the suite's port is
    open (so its first bytes are not lost) and ended after the run."""
    clock = MonotonicClock()
    link = open_link(suite, url, None, clock)
    program = subprocess.Popen(peer, cwd=ROOT, stdout=subprocess.DEVNULL,
                               stderr=subprocess.DEVNULL) if peer else None
    try:
        outcomes = run_suite(suite, link, clock, options, names)
    finally:
        if program is not None:
            program.terminate()
            program.wait(10)
        link.port.close()
    return {o.case: o for o in outcomes}


def verdicts(outcomes: Mapping[str, Outcome], verdict: Verdict) -> set[str]:
    return {name for name, o in outcomes.items() if o.verdict is verdict}


def failed(outcomes: Mapping[str, Outcome]) -> set[str]:
    return verdicts(outcomes, Verdict.FAIL)


def passed_all(outcomes: Mapping[str, Outcome]) -> None:
    """Assert every case passed; the others' messages and notes are the report."""
    bad = {n: (o.message, *o.notes) for n, o in outcomes.items()
           if o.verdict is not Verdict.PASS}
    assert not bad, bad


def sent(outcome: Outcome) -> list[bytes]:
    """What the suite wrote in a case, one item per write."""
    return [e.data for e in outcome.exchanges if e.direction == TX]


def received(outcome: Outcome) -> bytes:
    """Everything the peer sent during a case."""
    return b"".join(e.data for e in outcome.exchanges if e.direction == RX)
