"""Pure codecs for the robot's serial protocols: bytes in, frames out, no I/O.

The contract is in :mod:`wires.base`, the list of protocols in :mod:`wires.registry`.
"""
