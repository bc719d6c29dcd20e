"""Protocol conformance: run a wire's cases against whatever is on a port.

``prabench conformance WIRE --port PATH|URL`` plays the host against a device (a real
robot, a third-party simulator, this bench's emulator); ``--role device`` plays the device
against a program. The framework is :mod:`bench.conformance.core` (cases, the link and its
transcript, verdicts), :mod:`bench.conformance.table` (cases as YAML tables of expected
exchanges), :mod:`bench.conformance.report` (text and JUnit XML) and
:mod:`bench.conformance.registry` (the suites); one module per wire holds its cases.
"""
