"""Conformance results for people (a summary table, failures with their bytes) and for CI
systems (JUnit XML, the schema Jenkins, GitLab and GitHub's test reporters read)."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence

from bench.conformance.core import RX, Outcome, Suite, Verdict, bursts, describe

MAX_SHOWN = 24  # bursts shown for a failure (the last ones: nearest the failure)


def transcript(suite: Suite, outcome: Outcome, limit: int = MAX_SHOWN) -> list[str]:
    """The case's exchanges, one burst a line (time from the case's first byte, direction,
    hex), each followed by its decoder's reading."""
    shown = bursts(outcome.exchanges)
    if not shown:
        return ["(nothing was exchanged)"]
    t0 = shown[0].t
    lines = []
    if len(shown) > limit:
        lines.append(f"... {len(shown) - limit} earlier burst(s) not shown")
        shown = shown[-limit:]
    for b in shown:
        who = "<-" if b.direction == RX else "->"
        proto = suite.rx_protocol if b.direction == RX else suite.tx_protocol
        lines.append(f"{b.t - t0:8.3f} s {who} {b.data.hex(' ')}")
        lines.extend(f"{'':13}{text}" for text in describe(proto, b.data))
    return lines


def summary(outcomes: Sequence[Outcome]) -> str:
    counts = {v: sum(o.verdict is v for o in outcomes) for v in Verdict}
    return (f"{counts[Verdict.PASS]} passed, {counts[Verdict.FAIL]} failed, "
            f"{counts[Verdict.SKIP]} skipped")


def text_report(suite: Suite, port: str, outcomes: Sequence[Outcome]) -> str:
    """The table of verdicts, then each failure's transcript, then the counts."""
    head = f"conformance {suite.wire} (the suite plays the {suite.role}) on {port}"
    width = max([len(o.case) for o in outcomes] + [4])
    rows = [head, "", f"{'case':<{width}}  verdict  time s  message"]
    for o in outcomes:
        rows.append(f"{o.case:<{width}}  {o.verdict.value:<7}  {o.seconds:6.2f}  "
                    f"{o.message}".rstrip())
        rows.extend(f"{'':<{width}}  note: {n}" for n in o.notes)
    for o in outcomes:
        if o.verdict is Verdict.FAIL:
            rows += ["", f"FAIL {o.case}: {o.message}", f"  {o.doc}".rstrip()]
            rows += [f"  {line}" for line in transcript(suite, o)]
    rows += ["", summary(outcomes)]
    return "\n".join(rows)


def junit_xml(suite: Suite, port: str, outcomes: Sequence[Outcome]) -> bytes:
    """One ``<testsuite>`` with a ``<testcase>`` per case; failures carry the transcript."""
    name = f"conformance.{suite.wire}.{suite.role}"
    ts = ET.Element("testsuite", {
        "name": name, "tests": str(len(outcomes)),
        "failures": str(sum(o.verdict is Verdict.FAIL for o in outcomes)),
        "skipped": str(sum(o.verdict is Verdict.SKIP for o in outcomes)),
        "errors": "0", "time": f"{sum(o.seconds for o in outcomes):.3f}"})
    props = ET.SubElement(ts, "properties")
    ET.SubElement(props, "property", {"name": "port", "value": port})
    for o in outcomes:
        tc = ET.SubElement(ts, "testcase", {"classname": name, "name": o.case,
                                            "time": f"{o.seconds:.3f}"})
        if o.verdict is Verdict.FAIL:
            f = ET.SubElement(tc, "failure", {"message": o.message})
            f.text = "\n".join([o.doc, *transcript(suite, o)])
        elif o.verdict is Verdict.SKIP:
            ET.SubElement(tc, "skipped", {"message": o.message})
        if o.notes:
            ET.SubElement(tc, "system-out").text = "\n".join(o.notes)
    root = ET.Element("testsuites")
    root.append(ts)
    ET.indent(root)
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)
