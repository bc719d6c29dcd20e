"""The project's version, one source for every program's ``--version``: the installed
distribution's metadata (pyproject.toml's ``version``)."""

from __future__ import annotations

import argparse
import importlib.metadata

DISTRIBUTION = "prabench"


def version() -> str:
    """``0.1.0``; ``unknown`` when running from a source tree that was never installed."""
    try:
        return importlib.metadata.version(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        return "unknown"


def add_version(parser: argparse.ArgumentParser) -> None:
    """``--version``: print ``PROG (prabench X.Y.Z)`` and exit 0."""
    parser.add_argument("--version", action="version",
                        version=f"%(prog)s ({DISTRIBUTION} {version()})",
                        help="print the version and exit")
