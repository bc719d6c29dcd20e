"""The ground floor every layer stands on: clock, errors, file and YAML loading with line
numbers, the number rule, port opening, line settings and byte time, the stop flag.

Imports run one way only: ``core`` <- ``wires`` <- ``emulators`` / ``mcu`` / ``ground`` <-
``bench`` (docs/architecture.md); nothing here imports any of the others.
"""
