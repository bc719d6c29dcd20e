"""The stop request every blocking program (``mcu/``, ``ground/``) honours."""

from __future__ import annotations

import signal
from types import FrameType


class StopFlag:
    """Set by SIGTERM/SIGINT (once :meth:`install` ran); loops look at it between steps."""

    def __init__(self) -> None:
        self.requested = False

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        self.requested = True

    def install(self) -> StopFlag:
        signal.signal(signal.SIGTERM, self)
        signal.signal(signal.SIGINT, self)
        return self
