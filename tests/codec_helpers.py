"""Checks every codec test reuses: h11's ``tr()`` triple and a resync check.

``make`` builds a fresh decoder. ``canon`` turns a list of frames into what is compared:
the frames themselves by default (framed protocols); a stream-like codec whose chunking
depends on how bytes arrive passes e.g. ``lambda fs: b"".join(f.data for f in fs)``.
``finish`` (optional) is called once all input is fed, for codecs that need an outside
event such as an inter-frame gap before they complete a frame.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from wires.base import NEED_DATA, Decoder

Make = Callable[[], Decoder[Any]]
Canon = Callable[[list[Any]], Sequence[Any]]


def _drain(decoder: Decoder[Any], finish: Callable[[Decoder[Any]], None] | None) -> list[Any]:
    if finish is not None:
        finish(decoder)
    return list(decoder.frames())


def tr(make: Make, data: bytes, expected: list[Any], *, trailing: bytes = b"\xff\x00\xaa",
       canon: Canon | None = None, finish: Callable[[Decoder[Any]], None] | None = None,
       ) -> None:
    """Decode ``data`` whole, one byte at a time, and followed by ``trailing`` garbage."""
    exact = canon is None
    key: Canon = list if canon is None else canon
    want = key(expected)

    whole = make()
    whole.feed(data)
    assert key(_drain(whole, finish)) == want, "whole input"
    assert whole.next_frame() is NEED_DATA
    assert whole.stats.errors == 0

    split = make()
    got: list[Any] = []
    for i in range(len(data)):
        split.feed(data[i:i + 1])
        got += split.frames()
        if exact and expected and i < len(data) - 1:
            # h11's rule: the last frame cannot be complete before its last byte arrives
            assert len(got) < len(expected), f"frame complete after {i + 1} bytes"
    got += _drain(split, finish)
    assert key(got) == want, "fed one byte at a time"
    assert split.stats.errors == 0

    tail = make()
    tail.feed(data + trailing)
    head = key(_drain(tail, finish))
    assert head[:len(want)] == want, "followed by trailing garbage"


def check_resync(make: Make, garbage: bytes, data: bytes, expected: list[Any], *,
                 canon: Canon | None = None,
                 finish: Callable[[Decoder[Any]], None] | None = None) -> Decoder[Any]:
    """Garbage before ``data`` must not cost any of ``data``'s frames; returns the decoder."""
    key: Canon = list if canon is None else canon
    want = key(expected)
    decoder = make()
    decoder.feed(garbage + data)
    got = key(_drain(decoder, finish))
    assert got[len(got) - len(want):] == want, "after leading garbage"
    return decoder
