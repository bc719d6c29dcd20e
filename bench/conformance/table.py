"""Data-driven cases: expected exchanges as a readable YAML table.

A table file holds ``cases:``, a list of entries::

    cases:
      - name: read_holding_registers
        doc: FC 03 of the first identity register is answered with its value
        for_each: id                      # optional: one case per value of option "id"
        steps:
          - send: "{id} 03 00 00 00 01 {crc}"
            expect: "{id} 03 02 ?? ?? {crc}"
            within: 0.2                   # s from the end of the send (default 0.5)
      - name: bad_crc_is_ignored
        send: "{id} 03 00 00 00 01 00 00"  # one step: send/expect/within at the top level
        expect: silence

Templates are hex bytes (spaces optional between bytes) with:

* ``??`` — (expect only) any byte;
* ``{name}`` or ``{name:04X}`` — the option ``name`` formatted (an int defaults to two hex
  digits); the text must be hex;
* ``{macro}`` — a suite macro applied to the bytes before it in the template (``{crc}``:
  the wire's checksum of the frame so far; in an expectation it is computed over the bytes
  received, so a wrong checksum fails);
* ``{macro(hex)}`` — a suite macro applied to the hex argument (``{frame(D4 02)}``: a whole
  PN532 frame around D4 02).

``send`` may be a list of parts, sent ``gap`` s apart (inter-character timing tests).
The seconds of ``within``, ``gap`` and ``then_silence`` may name an option: ``"{timeout}"``.
``expect: silence`` means no byte within ``within``. Unless ``valid: false``, an expected
reply must also decode as one clean frame with the suite's decoder (``frames: n``: as n
frames, e.g. a PN532's ACK and then its response). ``then_silence: s``
requires no further byte for that long after the reply.

Errors name the file and line (``file:line: path: message``).
"""

from __future__ import annotations

import os
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from bench.conformance.core import Case, Context
from core.errors import Problem, ProblemsError
from core.files import load_file, read_yaml
from core.numbers import NumberError, Range, shown

Macro = Callable[[bytes], bytes]
DEFAULT_WITHIN = 0.5
SECONDS = Range(0, 3600)  # within, gap, then_silence (core.numbers)
FRAMES = Range(1, 100, integer=True)  # the frames one reply holds
_TOKEN = re.compile(r"\{([A-Za-z_][A-Za-z0-9_]*)(?::([^}(]*))?(?:\(([^)]*)\))?\}|\?\?|[^{?]+")
_STEP_KEYS = {"send", "expect", "within", "gap", "valid", "then_silence", "frames"}
_CASE_KEYS = {"name", "doc", "steps", "for_each", "motion"} | _STEP_KEYS


class TableError(ProblemsError):
    """A conformance table that cannot be used; every problem with its line."""


class TemplateError(ValueError):
    pass


@dataclass(frozen=True)
class Pattern:
    """An expected reply: literal bytes, wildcards (None) and checksum points."""

    items: tuple[Any, ...]   # int (a byte), None (any byte) or (macro name, length)

    @property
    def length(self) -> int:
        return sum(it[1] if isinstance(it, tuple) else 1 for it in self.items)

    def mismatch(self, data: bytes, macros: Mapping[str, Macro]) -> str | None:
        """None if ``data`` matches, else where it does not."""
        if len(data) != self.length:
            return f"{len(data)} byte(s) came, {self.length} expected"
        i = 0
        for it in self.items:
            if isinstance(it, tuple):
                name, n = it
                want = macros[name](data[:i])
                if data[i:i + n] != want:
                    return (f"bytes {i}..{i + n - 1} are {data[i:i + n].hex(' ')}, "
                            f"the {name} of what precedes is {want.hex(' ')}")
                i += n
            else:
                if it is not None and data[i] != it:
                    return f"byte {i} is {data[i]:02x}, {it:02x} expected"
                i += 1
        return None


def _hex(text: str, where: str) -> bytes:
    cleaned = re.sub(r"\s+", "", text)
    if len(cleaned) % 2 or not re.fullmatch(r"[0-9A-Fa-f]*", cleaned):
        raise TemplateError(f"{where}: {shown(text.strip())} is not hex bytes")
    return bytes.fromhex(cleaned)


def _option(options: Mapping[str, Any], name: str, spec: str | None) -> str:
    if name not in options or options[name] is None:
        raise TemplateError(f"option {name!r} is not set")
    value = options[name]
    if spec:
        try:
            return format(value, spec)
        except (TypeError, ValueError) as e:  # a format the value has not: a table's error
            raise TemplateError(f"{{{name}:{shown(spec)[1:-1]}}}: {e}") from None
    return f"{value:02X}" if isinstance(value, int) else str(value)


def render(template: str, options: Mapping[str, Any], macros: Mapping[str, Macro],
           expect: bool = False) -> bytes | Pattern:
    """Bytes (a send) or a :class:`Pattern` (an expectation) from ``template``."""
    items: list[Any] = []
    pos = 0
    for m in _TOKEN.finditer(template):
        if m.start() != pos:
            raise TemplateError(f"cannot read {shown(template[pos:m.start()])}")
        pos = m.end()
        text = m.group(0)
        if text == "??":
            if not expect:
                raise TemplateError("?? (any byte) is for expectations only")
            items.append(None)
        elif m.group(1):
            name, spec, arg = m.group(1), m.group(2), m.group(3)
            if name in macros:
                if arg is not None:
                    items.extend(macros[name](_hex(arg, f"{{{name}(...)}}")))
                elif expect:
                    items.append((name, len(macros[name](b""))))
                else:
                    items.extend(macros[name](bytes(i for i in items)))
            else:
                items.extend(_hex(_option(options, name, spec), f"{{{name}}}"))
        else:
            items.extend(_hex(text, "template"))
    if pos != len(template):
        raise TemplateError(f"cannot read {template[pos:]!r}")
    if expect:
        return Pattern(tuple(items))
    return bytes(items)


Seconds = float | str   # a number, or "{option}" read when the step runs


def seconds(value: Seconds, options: Mapping[str, Any]) -> float:
    """``value`` as seconds: itself, or the number in the option it names."""
    if isinstance(value, str):
        name = value.strip("{}")
        v = options.get(name)
        try:
            return float(SECONDS.check(v))
        except NumberError:
            raise TemplateError(f"option {name!r} is not a number of seconds "
                                f"({SECONDS.describe()}): {shown(v)}") from None
    return value


@dataclass(frozen=True)
class Step:
    send: tuple[str, ...]
    expect: str | None          # a template, "silence", or None (nothing checked)
    within: Seconds
    gap: Seconds
    valid: bool
    then_silence: Seconds
    frames: int = 1             # frames the reply holds (a PN532's ACK then its response: 2)


def run_steps(ctx: Context, steps: tuple[Step, ...], macros: Mapping[str, Macro]) -> None:
    """Send each step's bytes and check what comes back."""
    link = ctx.link
    for n, step in enumerate(steps, 1):
        label = f"step {n}: " if len(steps) > 1 else ""
        try:
            parts = [render(p, ctx.options, macros) for p in step.send]
            pattern = (render(step.expect, ctx.options, macros, expect=True)
                       if step.expect not in (None, "silence") else None)
            within, gap = seconds(step.within, ctx.options), seconds(step.gap, ctx.options)
            settle = seconds(step.then_silence, ctx.options)
        except TemplateError as e:
            ctx.skip(f"{label}{e}")
        for i, part in enumerate(parts):
            if i:
                ctx.clock.sleep(gap)
            link.send(part)
        if step.expect == "silence":
            got = link.listen(within)
            ctx.check(not got, f"{label}expected silence for {within:g} s, "
                               f"got {got.hex(' ')}")
            continue
        if pattern is None:
            continue
        assert isinstance(pattern, Pattern)
        errors = link.decode_errors
        got = link.receive(pattern.length, within)
        if not got:
            ctx.fail(f"{label}no reply within {within:g} s")
        why = pattern.mismatch(got, macros)
        ctx.check(why is None, f"{label}reply {got.hex(' ')}: {why}")
        if step.valid and link.decoder is not None:
            frames = list(link.decoder.frames())
            ctx.check(link.decode_errors == errors and len(frames) == step.frames,
                      f"{label}reply {got.hex(' ')} does not decode as {step.frames} "
                      f"frame(s)")
        if settle:
            extra = link.listen(settle)
            ctx.check(not extra, f"{label}{extra.hex(' ')} after the reply")


# --- loading --------------------------------------------------------------------------------

class _Reader:
    def __init__(self, source: str, lines: dict[str, int]) -> None:
        self.source, self.lines, self.problems = source, lines, []

    def err(self, path: str, message: str) -> None:
        """A problem at ``path``, on the line of its nearest enclosing node that has one."""
        p = path
        while p and p not in self.lines:
            p = re.sub(r"(\.[^.\[]+|\[\d+\]|^[^.\[]+)$", "", p)  # one level up
        self.problems.append(Problem(self.source, self.lines.get(p), path or "(document)",
                                     message))


def _number(r: _Reader, entry: dict, key: str, path: str, default: float) -> Seconds:
    v = entry.get(key, default)
    if isinstance(v, str) and re.fullmatch(r"\{[A-Za-z_][A-Za-z0-9_]*\}", v.strip()):
        return v.strip()
    try:
        return float(SECONDS.check(v))
    except NumberError:
        r.err(f"{path}.{key}", f"{key} must be a number of seconds ({SECONDS.describe()}) or "
                               f"\"{{option}}\", not {shown(v)}")
        return default


def _step(r: _Reader, entry: dict, path: str, options: Mapping[str, Any],
          macros: Mapping[str, Macro]) -> Step | None:
    for key in entry:
        if key not in _STEP_KEYS:
            r.err(f"{path}.{key}", f"unknown key {key!r} (known: {', '.join(sorted(_STEP_KEYS))})")
    send = entry.get("send", [])
    parts = [send] if isinstance(send, str) else send
    if not isinstance(parts, list) or not all(isinstance(p, str) for p in parts):
        r.err(f"{path}.send", "send must be a hex template or a list of them")
        return None
    expect = entry.get("expect")
    if expect is not None and not isinstance(expect, str):
        r.err(f"{path}.expect", "expect must be a hex template or 'silence'")
        return None
    # templates are checked now with placeholder options, so a typo is a file:line error
    probe = {k: (v[0] if isinstance(v, list) and v else v) for k, v in options.items()}
    for i, p in enumerate(parts):
        try:
            render(p, probe, macros)
        except TemplateError as e:
            if "is not set" not in str(e):
                r.err(f"{path}.send", f"part {i + 1}: {e}")
    if expect not in (None, "silence"):
        try:
            render(expect, probe, macros, expect=True)
        except TemplateError as e:
            if "is not set" not in str(e):
                r.err(f"{path}.expect", str(e))
    if not parts and expect is None:
        r.err(path, "a step needs send or expect")
        return None
    valid = entry.get("valid", True)
    if not isinstance(valid, bool):
        r.err(f"{path}.valid", "valid must be true or false")
    frames = entry.get("frames", 1)
    try:
        frames = int(FRAMES.check(frames))
    except NumberError:
        r.err(f"{path}.frames", f"frames must be a whole number, {FRAMES.describe()}")
        frames = 1
    return Step(tuple(parts), expect, _number(r, entry, "within", path, DEFAULT_WITHIN),
                _number(r, entry, "gap", path, 0.0), bool(valid),
                _number(r, entry, "then_silence", path, 0.0), frames)


def parse_table(text: str, source: str, options: Mapping[str, Any],
                macros: Mapping[str, Macro]) -> list[Case]:
    """The cases of a table (``for_each`` expanded over ``options``)."""
    data, lines, problems = read_yaml(text, source)
    r = _Reader(source, lines)
    r.problems.extend(problems)
    entries = data.get("cases") if isinstance(data, dict) else None
    if not isinstance(entries, list):
        if data is not None or not problems:
            r.err("cases", "the file must hold 'cases:', a list of cases")
        raise TableError(r.problems)
    cases: list[Case] = []
    seen: dict[str, int] = {}
    for i, entry in enumerate(entries):
        path = f"cases[{i}]"
        if not isinstance(entry, dict):
            r.err(path, "a case must be a mapping with name and steps")
            continue
        for key in entry:
            if key not in _CASE_KEYS:
                r.err(f"{path}.{key}", f"unknown key {key!r}")
        name, doc = entry.get("name"), entry.get("doc", "")
        if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9_.-]+", name):
            r.err(f"{path}.name", "name must be a word (letters, digits, _ . -)")
            continue
        if name in seen:
            r.err(f"{path}.name", f"case {name!r} is already defined at line {seen[name]}")
        seen[name] = lines.get(path, 0)
        raw_steps = entry.get("steps")
        if raw_steps is None:
            raw_steps = [{k: v for k, v in entry.items() if k in _STEP_KEYS}]
            step_paths = [path]
        elif isinstance(raw_steps, list):
            step_paths = [f"{path}.steps[{j}]" for j in range(len(raw_steps))]
        else:
            r.err(f"{path}.steps", "steps must be a list")
            continue
        steps = []
        for sp, st in zip(step_paths, raw_steps):
            if not isinstance(st, dict):
                r.err(sp, "a step must be a mapping")
                continue
            s = _step(r, st, sp, options, macros)
            if s is not None:
                steps.append(s)
        where = f"{os.path.basename(source)}:{lines.get(path, '?')}"
        for_each = entry.get("for_each")
        values: list[Any] = [None]
        if for_each is not None:
            v = options.get(for_each) if isinstance(for_each, str) else None
            if not isinstance(for_each, str) or for_each not in options:
                r.err(f"{path}.for_each", f"for_each names an option, not {for_each!r} "
                                          f"(options: {', '.join(sorted(options))})")
                continue
            values = list(v) if isinstance(v, (list, tuple)) else [v]
        for value in values:
            cases.append(_table_case(name, str(doc), tuple(steps), for_each, value, macros,
                                     bool(entry.get("motion", False)), where))
    if r.problems:
        raise TableError(sorted(r.problems, key=lambda p: p.line or 0))
    return cases


def _table_case(name: str, doc: str, steps: tuple[Step, ...], key: str | None, value: Any,
                macros: Mapping[str, Macro], motion: bool, where: str) -> Case:
    def run(ctx: Context) -> None:
        if key is not None:
            ctx = Context(ctx.link, ctx.clock, {**ctx.options, key: value}, ctx.notes)
        run_steps(ctx, steps, macros)
    label = name if key is None else f"{name}[{key}={value}]"
    return Case(label, doc, run, motion, where)


def load_table(path: str | os.PathLike, options: Mapping[str, Any],
               macros: Mapping[str, Macro]) -> list[Case]:
    """The cases of the table file at ``path``. Raises TableError."""
    return load_file(path, lambda text, source: parse_table(text, source, options, macros),
                     TableError)
