"""Experiment evaluation: trajectory metrics (:mod:`.metrics`) and figures (:mod:`.plot`).

See ``docs/experiments.md``.
"""
