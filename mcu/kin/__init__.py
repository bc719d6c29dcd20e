"""The kinematic MCU's parts: pure algorithms and links (docs/kinematic.md)."""
