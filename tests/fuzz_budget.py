"""How many examples the heavy property tests draw.

Each heavy test names its full count (``examples(10_000)``); a run draws that times
``PRA_FUZZ_SCALE`` (default 0.3, so ``make test`` stays inside its time budget). A deep run:
``PRA_FUZZ_SCALE=1 make test``, or ``=10`` for ten times the full count.
"""

from __future__ import annotations

import os

SCALE = float(os.environ.get("PRA_FUZZ_SCALE", "0.3"))


def examples(full: int) -> int:
    """``full`` scaled by PRA_FUZZ_SCALE, at least 100."""
    return max(100, round(full * SCALE))
