"""The world's ``tags:``: NTAG floor tags on a grid (thesis 3.5.2), read by ``rfid_reader``.

Either an inline list of tag entries or ``{file: PATH}`` naming a tag file (relative to the
current directory, or absolute). A tag file::

    model: ntag213                 # default model of the entries (ntag213, ntag215, ntag216)
    tags:
      - {uid: 04A1B2C3D4E5F6, at: [1200, -350], x: 1200, y: -350, look: [1500, -350],
         pheromone: 200}
      - {uid: 04A1B2C3D4E5F7, at: [1500, -350]}
      - {uid: 04A1B2C3D4E5F8, at: [1800, -350], memory: "0103A00C3403..."}

``uid`` 14 hex digits, first byte 04, unique (quote it when it is all digits); ``at`` where
the tag lies (mm, world frame); the content is a :class:`wires.floortag.FloorTag` with
``x``, ``y`` (default: ``at``), ``look`` and ``pheromone`` (default: none), unless
``memory`` gives the raw user memory from page 4 (hex), as :func:`save_tags` writes it after
a client wrote to the tag. ``model`` in an entry overrides the file's. Inline entries have
the same keys. Problems read ``file:line: path: message`` like the rest of the world.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from typing import Any, Iterator

from core.checks import BAD, COORD_LIMIT, Checker, as_list, describe, mapping, number, point
from core.errors import Problem
from core.files import MAX_YAML_BYTES, UnreadableFile, read_text, read_yaml
from core.numbers import Range

MODELS = ("ntag213", "ntag215", "ntag216")  # as emulators.ntag (imported when tags exist)
TAG_KEYS = ("uid", "at", "x", "y", "look", "pheromone", "memory", "model")
FILE_KEYS = ("model", "tags")
INT16 = 32767
PHEROMONE = Range(0, 255, integer=True)  # a tag's pheromone byte
CELL = 100.0  # mm: side of a spatial index cell (a reader's field radius is ~30 mm)
_UID_RE = re.compile(r"04[0-9A-Fa-f]{12}")
_HEX_RE = re.compile(r"([0-9A-Fa-f]{2})*")


@dataclass
class PlacedTag:
    """A tag lying at ``(x, y)`` (mm, world frame) with its memory ``ntag``."""

    uid: bytes
    x: float
    y: float
    ntag: Any  # emulators.ntag.Ntag
    entry: int = -1  # its index in the tag file's ``tags:`` list (-1: inline)


class TagMap(dict):
    """``uid hex -> PlacedTag`` with a grid index for :meth:`tags_near` (rebuilt on change)."""

    file: str | None = None

    def __init__(self, tags: Any = (), file: str | None = None) -> None:
        super().__init__((t.uid.hex().upper(), t) for t in tags)
        self.file = file
        self._grid: dict[tuple[int, int], list[PlacedTag]] | None = None

    def __setitem__(self, key: str, value: PlacedTag) -> None:
        super().__setitem__(key, value)
        self._grid = None

    def __delitem__(self, key: str) -> None:
        super().__delitem__(key)
        self._grid = None

    def _cells(self) -> dict[tuple[int, int], list[PlacedTag]]:
        if self._grid is None:
            grid: dict[tuple[int, int], list[PlacedTag]] = {}
            for t in self.values():
                grid.setdefault((math.floor(t.x / CELL), math.floor(t.y / CELL)), []).append(t)
            self._grid = grid
        return self._grid

    def tags_near(self, x: float, y: float, r: float) -> list[tuple[float, PlacedTag]]:
        """``(distance, tag)`` of every tag whose centre is within ``r`` of ``(x, y)``,
        nearest first."""
        grid = self._cells()
        out = []
        for cx in range(math.floor((x - r) / CELL), math.floor((x + r) / CELL) + 1):
            for cy in range(math.floor((y - r) / CELL), math.floor((y + r) / CELL) + 1):
                for t in grid.get((cx, cy), ()):
                    d = math.hypot(t.x - x, t.y - y)
                    if d <= r:
                        out.append((d, t))
        out.sort(key=lambda dt: (dt[0], dt[1].uid))
        return out


def tags_near(world: Any, x: float, y: float, r: float) -> list[tuple[float, PlacedTag]]:
    """The world's tags within ``r`` of ``(x, y)``, nearest first."""
    tags = world.tags
    if not isinstance(tags, TagMap):
        tags = world.tags = TagMap(tags.values(), getattr(world, "tag_file", None))
    return tags.tags_near(x, y, r)


class TagList(list):
    """What :func:`check_tags` returns: the tags, and the tag file they came from."""

    file: str | None = None


def check_tags(ck: Checker, data: Any) -> TagList:
    out = TagList()
    path = ck.path("tags")
    if data is None:
        return out
    if isinstance(data, dict):
        got = mapping(ck, data, path, ("file",), ("file",))
        if got is None or "file" not in got:
            return out
        name = got["file"]
        if not isinstance(name, str) or not name:
            ck.err(f"{path}.file", f"expected a file path, got {describe(name)}")
            return out
        out.extend(_check_file(ck, name, f"{path}.file"))
        out.file = os.path.abspath(name)
        return out
    out.extend(_check_entries(ck, data, path, "ntag213", lambda i: ck.path(f"tags[{i}]")))
    return out


def _check_file(ck: Checker, name: str, where: str) -> list[PlacedTag]:
    try:
        text = read_text(name, MAX_YAML_BYTES)
    except UnreadableFile as e:
        if e.line is None:  # not there: said where the world names it
            reason = e.message.removeprefix("cannot read file: ")
            ck.err(where, f"cannot read tag file {name!r}: {reason}")
        else:  # there, but not a text file the bench reads: said at its line
            ck.problems.append(Problem(name, e.line, "(document)", e.message))
        return []
    data, lines, problems = read_yaml(text, name)
    fck = Checker(name, lines, "")
    fck.problems.extend(problems)
    out: list[PlacedTag] = []
    if data is not None or not problems:
        got = mapping(fck, data, "", FILE_KEYS, ("tags",))
        if got is not None:
            model = got.get("model", "ntag213")
            if model not in MODELS:
                fck.err("model", f"expected one of {', '.join(MODELS)}, got "
                                 f"{describe(model)}")
                model = "ntag213"
            out = _check_entries(fck, got.get("tags"), "tags", model, lambda i: f"tags[{i}]")
    ck.problems.extend(fck.problems)
    return out


def _check_entries(ck: Checker, data: Any, path: str, model: str,
                   item_path: Any) -> list[PlacedTag]:
    from emulators.ntag import Ntag, user_pages
    out: list[PlacedTag] = []
    seen: dict[bytes, int] = {}
    for i, item in enumerate(as_list(ck, data, path) or []):
        p = item_path(i)
        got = mapping(ck, item, p, TAG_KEYS, ("uid", "at"))
        if got is None or any(k not in got for k in ("uid", "at")):
            continue
        uid = got["uid"]
        if not isinstance(uid, str) or not _UID_RE.fullmatch(uid):
            ck.err(f"{p}.uid", f"expected 14 hex digits starting 04 (quoted if all digits), "
                               f"got {describe(uid)}")
            uid = BAD
        else:
            uid = bytes.fromhex(uid)
        at = point(ck, got["at"], f"{p}.at")
        m = got.get("model", model)
        if m not in MODELS:
            ck.err(f"{p}.model", f"expected one of {', '.join(MODELS)}, got {describe(m)}")
            m = BAD
        fields = [uid, at, m]
        memory = None
        if "memory" in got:
            memory = got["memory"]
            if not isinstance(memory, str) or not _HEX_RE.fullmatch(memory):
                ck.err(f"{p}.memory", f"expected hex bytes, got {describe(memory)}")
                memory = BAD
            else:
                memory = bytes.fromhex(memory)
                if m is not BAD and len(memory) > user_pages(m) * 4:
                    ck.err(f"{p}.memory", f"{len(memory)} bytes do not fit the "
                                          f"{user_pages(m) * 4} bytes of a {m}")
                    memory = BAD
            fields.append(memory)
        else:
            default = at if at is not BAD else (0.0, 0.0)
            cx = number(ck, got.get("x", default[0]), f"{p}.x", -INT16, INT16)
            cy = number(ck, got.get("y", default[1]), f"{p}.y", -INT16, INT16)
            look = got.get("look")
            if look is not None:
                look = point(ck, look, f"{p}.look")
                if look is not BAD and not all(abs(c) <= INT16 for c in look):
                    ck.err(f"{p}.look", f"coordinates must be between -{INT16} and {INT16}")
                    look = BAD
            pher = got.get("pheromone")
            if pher is not None and not PHEROMONE.takes(pher):
                ck.err(f"{p}.pheromone", f"expected an integer 0..255, got {describe(pher)}")
                pher = BAD
            elif pher is not None:
                pher = PHEROMONE.check(pher)  # 200.0 is 200
            fields += [cx, cy, look, pher]
        if BAD in fields:
            continue
        if uid in seen:
            ck.err(f"{p}.uid", f"duplicate tag uid {uid.hex().upper()} (first at "
                               f"tags[{seen[uid]}])")
            continue
        seen[uid] = i
        if not all(abs(c) <= COORD_LIMIT for c in at):
            continue
        if memory is not None:
            ntag = Ntag(uid, m, memory)
        else:
            from wires.floortag import FloorTag
            content = FloorTag(int(round(cx)), int(round(cy)),
                               None if look is None else (int(round(look[0])),
                                                          int(round(look[1]))),
                               pher)
            ntag = Ntag.from_floor_tag(content, uid, m)
        out.append(PlacedTag(uid, float(at[0]), float(at[1]), ntag, i))
    return out


# --- Saving what clients wrote -----------------------------------------------------------

def _flow(value: Any) -> str:
    if isinstance(value, bool) or value is None:
        return {None: "null", True: "true", False: "false"}[value]
    if isinstance(value, (int, float)):
        return str(int(value)) if float(value).is_integer() else repr(float(value))
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_flow(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {_flow(v)}" for k, v in value.items()) + "}"
    return '"' + str(value).replace("\\", "\\\\").replace('"', '\\"') + '"'


def _entry_lines(text: str) -> Iterator[tuple[int, int]]:
    """``(first, end)`` line ranges (0-based, end exclusive) of the ``tags:`` entries."""
    data, lines, _ = read_yaml(text, "tags")
    items = data.get("tags") if isinstance(data, dict) else None
    if not isinstance(items, list):
        return
    total = len(text.splitlines())
    starts = [lines.get(f"tags[{i}]", 0) - 1 for i in range(len(items))]
    for i, first in enumerate(starts):
        end = starts[i + 1] if i + 1 < len(starts) else total
        yield first, end


def save_tags(world: Any) -> int:
    """Rewrite the world's tag file with ``memory:`` for every tag a client wrote to
    (``ntag.dirty``); the other entries keep their text. Returns how many were saved."""
    name = getattr(world, "tag_file", None)
    dirty = [t for t in world.tags.values() if t.ntag.dirty and t.entry >= 0]
    if not name or not dirty:
        return 0
    try:
        text = read_text(name, MAX_YAML_BYTES)
    except UnreadableFile as e:
        raise ValueError(f"{name}: cannot save tags: {e.message}") from None
    data, _, _ = read_yaml(text, name)
    if data is None or not isinstance(data, dict) or not isinstance(data.get("tags"), list):
        raise ValueError(f"{name}: cannot save tags: the file is no longer a tag file")
    ranges = list(_entry_lines(text))
    src = text.splitlines(keepends=True)
    items = data["tags"]
    replace: dict[int, str] = {}
    for t in dirty:
        if t.entry >= len(items) or not isinstance(items[t.entry], dict):
            continue
        entry = dict(items[t.entry])
        for key in ("x", "y", "look", "pheromone"):  # the content is the memory now
            entry.pop(key, None)
        entry["memory"] = t.ntag.user_memory.hex().upper()
        first, end = ranges[t.entry]
        line = src[first]
        indent = line[:len(line) - len(line.lstrip())]
        if not line.lstrip().startswith("-"):
            indent = indent[:-2] if len(indent) >= 2 else ""
        replace[first] = f"{indent}- {_flow(entry)}\n"
        dash = len(line) - len(line.lstrip())
        for k in range(first + 1, end):
            stripped = src[k].strip()
            if stripped and len(src[k]) - len(src[k].lstrip()) <= dash:
                break  # past the entry (a key after the list)
            if stripped and not stripped.startswith("#"):
                replace[k] = ""  # the rest of a multi-line entry
    out = "".join(replace.get(k, line) for k, line in enumerate(src))
    tmp = f"{name}.tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(out)
    os.replace(tmp, name)
    for t in dirty:
        t.ntag.dirty = False
    return len(dirty)
