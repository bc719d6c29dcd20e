"""Radio link conformance, both roles (docs/conformance_radio.md).

Host role (:func:`host_suite`): the suite plays a robot and the pheromone server is on the
port. The table ``cases/radio_host.yaml`` holds the frames that must go unanswered (broken
framing, unknown opcodes, the other members' traffic); the code cases here send queries
and judge the replies: the RID echoed, DLE stuffing both ways, resync after garbage and
the latency against the 9600-baud wire time.

Device role (:func:`device_suite`): the suite plays the pheromone server and a radio
client (the kinematic MCU in trail mode) is on the port: its frames, its RID, its query
rate (Δt) and what it does when the replies stop.

Sources: docs/radio.md (DLE framing after the thesis's ``send_packet`` and receive ISR
``int_svc``, L9035-9350; the message layouts; "Resync: which garbage costs a frame"),
docs/pheromone_server.md (Messages: the server answers every query, whatever its RID, and
ignores the other messages), docs/kinematic.md (The radio: Δt = 200 ms, the 150 ms reply
budget, the server counted lost after 3 misses).
"""

from __future__ import annotations

import os
import statistics
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, replace
from typing import Any

from bench.conformance.core import RX, Case, CaseFailed, Context, Suite, rare
from bench.conformance.table import load_table
from core.line import LineSettings
from wires import dle, radio
from wires.base import FrameError
from wires.dle import DleDecoder, DleFrame

CASES_DIR = os.path.join(os.path.dirname(__file__), "cases")
HOST_TABLE = os.path.join(CASES_DIR, "radio_host.yaml")
STUFFED_RID = dle.DLE       # RID 16: its byte must go on the wire as 10 10
#: A query whose fields all hold 0x10: x = 0x1010, y = 0x0010, phi = 0x0110 = 272°
STUFFED_POSE = (0x1010, 0x0010, 0x0110)
#: Garbage that leaves the thesis's receiver idle, so the next frame must be answered
#: (docs/radio.md, "Resync: which garbage costs a frame").
GARBAGE: tuple[tuple[str, bytes], ...] = (
    ("idle fill", bytes.fromhex("00 55 AA FF")),
    ("a header error", bytes.fromhex("10 07")),
    ("an even run of DLE", bytes.fromhex("10 10")),
    ("a frame dropped on bad stuffing", bytes.fromhex("10 02 10 10 03 01 10 55")),
    ("a complete frame too short for a query", bytes.fromhex("10 02 10 10 03 01 10 03")),
)
#: Options whose values tables see as wire bytes: the RID 0x10 is written 10 10.
WIRE_BYTE_OPTIONS = ("rid", "rids")
MACROS: dict[str, Callable[[bytes], bytes]] = {"frame": dle.encode}

HOST_OPTIONS: dict[str, Any] = {
    "rid": 1,                    # the robot id the suite queries as
    "rids": [1, 2, 16, 127, 255],  # rid_echo: every one must come back (16 needs stuffing)
    "x": 0, "y": 0, "phi": 0,    # the pose of query_answered and reply_stuffed (mm, mm, °)
    "reply": None,               # [PL, PR] the server must answer at that pose; null: any
    "reply_timeout": 0.5,        # s: the longest wait for a reply
    "latency": 0.05,             # s the server may add to the wire time of query + reply
    "silence": 0.2,              # s a frame the server must not answer is listened after
}

DEVICE_OPTIONS: dict[str, Any] = {
    "rid": 1,                    # the client's robot id
    "dt": 0.2,                   # s: Δt, one query per cycle (docs/kinematic.md)
    "tolerance": 0.25,           # the median query period must be dt within ±25 %
    "window": 2.0,               # s each case watches the client
    "reply": [100, 100],         # PL, PR the suite answers (equal: straight on)
    "target": [5000, 0, 0],      # DefineTarget x, y, heading that starts a trail client;
    #                              null: none is sent (the client queries by itself)
    "start_within": 3.0,         # s: the first query must come this soon
    "misses": 3,                 # misses in a row before the client counts the server lost
    "min_period": 0.1,           # s: the least gap between two queries accepted (a resend
    #                              waits out the 150 ms reply budget; half Δt allows jitter)
}


def wire_time(nbytes: int, baud: int = radio.BAUD) -> float:
    """Seconds ``nbytes`` take on an 8N1 line."""
    return nbytes * LineSettings(baud).char_time


def _wire_byte(value: Any) -> Any:
    """An int option as it goes on the wire inside a DLE frame: 0x10 doubled
    (docs/radio.md, DLE framing); other values as they are."""
    if isinstance(value, bool) or not isinstance(value, int):
        return value
    return "10 10" if value == dle.DLE else f"{value:02X}"


def wire_options(options: Mapping[str, Any]) -> dict[str, Any]:
    """``options`` with the :data:`WIRE_BYTE_OPTIONS` (and the items of lists) as wire
    bytes, so ``{rid}`` in a table renders 16 as ``10 10``."""
    out = dict(options)
    for key in WIRE_BYTE_OPTIONS:
        if key in out:
            value = out[key]
            out[key] = [_wire_byte(v) for v in value] if isinstance(value, list) \
                else _wire_byte(value)
    return out


def _stuffing(case: Case) -> Case:
    """A table case that renders its templates with :func:`wire_options`."""
    def run(ctx: Context) -> None:
        case.run(Context(ctx.link, ctx.clock, wire_options(ctx.options), ctx.notes))
    return replace(case, run=run)


def _message(frame: DleFrame) -> radio.Message:
    """The message a frame carries; a payload ``decode_message`` refuses is a FAIL."""
    try:
        return radio.decode_message(frame.payload)
    except FrameError as e:
        raise CaseFailed(f"malformed payload {frame.payload.hex(' ')}: {e}") from None


def _received(ctx: Context, mark: int) -> bytes:
    return b"".join(e.data for e in ctx.link.since(mark) if e.direction == RX)


def _ms(values: list[float], digits: int = 0) -> str:
    """Seconds as a list of milliseconds: ``200, 201, 199``."""
    return ", ".join(f"{v * 1e3:.{digits}f}" for v in values)


# --- host role: the suite is a robot ---------------------------------------------------------

@dataclass(frozen=True)
class Answer:
    """A reply as it came: the message, its wire bytes, seconds from the query's write
    to the read that completed it."""

    reply: radio.PheromoneReply
    wire: bytes
    elapsed: float


def _next_frame(ctx: Context, timeout: float, what: str) -> DleFrame:
    """The next DLE frame from the port; a decoding error or nothing by ``timeout`` is a
    FAIL (``what`` names the frame awaited)."""
    link = ctx.link
    errors = link.decode_errors
    deadline = ctx.clock.now() + timeout
    while True:
        assert link.decoder is not None
        for frame in link.decoder.frames():
            return frame
        if link.decode_errors != errors:
            link.listen(wire_time(dle.RBSIZE))  # the rest of the frame, for the report
            ctx.fail(f"{what}: the bytes do not form a DLE frame "
                     f"({link.decoder.last_error})")
        if ctx.clock.now() >= deadline:
            ctx.fail(f"no {what} within {timeout:g} s")
        link.read_some()


def ask(ctx: Context, query: radio.PheromoneQuery, prefix: bytes = b"") -> Answer:
    """Send ``prefix`` and the query in one write; the reply, which must be a
    PheromoneReply (opcode 0x83) to the query's RID (docs/pheromone_server.md, Messages)."""
    link = ctx.link
    mark = link.mark()
    sent = link.send(prefix + radio.frame(query))
    frame = _next_frame(ctx, float(ctx.option("reply_timeout")),
                        f"reply to {radio.describe(query)}")
    elapsed = ctx.clock.now() - sent
    message = _message(frame)
    ctx.check(isinstance(message, radio.PheromoneReply),
              f"{radio.describe(query)} answered by {radio.describe(message)}")
    assert isinstance(message, radio.PheromoneReply)
    ctx.check(message.rid == query.rid,
              f"{radio.describe(query)} answered for rid {message.rid}")
    return Answer(message, _received(ctx, mark), elapsed)


def _pose_query(ctx: Context, rid: int) -> radio.PheromoneQuery:
    return radio.PheromoneQuery(rid, int(ctx.option("x")), int(ctx.option("y")),
                                int(ctx.option("phi")))


def _check_known(ctx: Context, answer: Answer) -> None:
    """With the ``reply`` option, PL and PR must be those bytes."""
    known = ctx.option("reply")
    if known is not None:
        got = [answer.reply.left, answer.reply.right]
        ctx.check(got == [int(v) for v in known],
                  f"PL, PR = {got}, the option reply says {list(known)}")


def query_answered(ctx: Context) -> None:
    """A query at the option pose is answered with a reply to the same RID (docs/
    pheromone_server.md: 03 RID x y phi -> 83 RID PL PR 00 00); with ``reply``, exactly
    those intensities."""
    answer = ask(ctx, _pose_query(ctx, int(ctx.option("rid"))))
    _check_known(ctx, answer)
    ctx.note(f"{radio.describe(answer.reply)}: {answer.wire.hex(' ')}")


def _every(ctx: Context, attempts: Iterable[tuple[str, Callable[[], object]]]) -> None:
    """Run every attempt, a failed one not stopping the rest; the case fails once,
    naming each attempt that failed."""
    problems = []
    for label, attempt in attempts:
        try:
            attempt()
        except CaseFailed as e:
            problems.append(f"{label}: {e}")
            ctx.link.quiet()
    ctx.check(not problems, "; ".join(problems))


def rid_echo(ctx: Context) -> None:
    """Every RID of ``rids`` is answered with its own (the server serves every robot)."""
    rids = ctx.option("rids")
    _every(ctx, ((f"rid {rid}", lambda rid=rid: ask(ctx, _pose_query(ctx, int(rid))))
                 for rid in (rids if isinstance(rids, list) else [rids])))


def query_stuffed(ctx: Context) -> None:
    """A query whose x, y and phi all hold 0x10 bytes, sent stuffed, is answered: the
    server unstuffs (docs/radio.md, DLE framing: every 0x10 of the payload doubled)."""
    ask(ctx, radio.PheromoneQuery(int(ctx.option("rid")), *STUFFED_POSE))


def reply_stuffed(ctx: Context) -> None:
    """The reply to RID 16 carries the RID as 10 10 and decodes as one frame (docs/
    pheromone_server.md: the server stuffs, unlike the thesis's send_packet)."""
    answer = ask(ctx, _pose_query(ctx, STUFFED_RID))
    head = dle.HEADER + bytes([radio.QUERY_REPLY, dle.DLE, dle.DLE])
    ctx.check(answer.wire.startswith(head),
              f"reply {answer.wire.hex(' ')} does not start {head.hex(' ')}")
    _check_known(ctx, answer)


def resync(ctx: Context) -> None:
    """After each kind of :data:`GARBAGE` the next query, in the same write, is answered
    (docs/radio.md: garbage that leaves the receiver idle costs no frame)."""
    query = _pose_query(ctx, int(ctx.option("rid")))
    _every(ctx, ((f"after {name} ({garbage.hex(' ')})",
                  lambda garbage=garbage: ask(ctx, query, prefix=garbage))
                 for name, garbage in GARBAGE))


def latency(ctx: Context) -> None:
    """Three replies each come within the wire time of query + reply at 9600 baud plus
    the ``latency`` bound (a query and its reply are ~27 ms of air time, docs/
    kinematic.md; the robot waits 150 ms). One exchange first warms the server up."""
    query = _pose_query(ctx, int(ctx.option("rid")))
    ask(ctx, query)
    answers = [ask(ctx, query) for _ in range(3)]
    air = [wire_time(len(radio.frame(query)) + len(a.wire)) for a in answers]
    extra = [a.elapsed - w for a, w in zip(answers, air)]
    bound = float(ctx.option("latency"))
    ctx.note(f"replies {_ms([a.elapsed for a in answers], 1)} ms after the query's write: "
             f"wire time {_ms(air, 1)} ms + {_ms(extra, 1)} ms")
    ctx.check(max(extra) <= bound, f"a reply took {max(extra) * 1e3:.1f} ms beyond the "
                                   f"wire time (bound {bound * 1e3:.0f} ms)")


HOST_CASES = (
    Case("query_answered", "a query gets a reply with the same RID (and the known PL, PR "
         "with the option reply)", query_answered),
    Case("rid_echo", "every RID of the option rids gets a reply with its own RID", rid_echo),
    Case("query_stuffed", "a query with 0x10 in x, y and phi, sent stuffed, is answered",
         query_stuffed),
    Case("reply_stuffed", "the reply to RID 16 carries it stuffed (10 10) and decodes",
         reply_stuffed),
    Case("resync", "after garbage that leaves the receiver idle, the next query is "
         "answered", resync),
    Case("latency", "replies come within the 9600-baud wire time plus the option latency",
         latency),
)


def host_suite(options: Mapping[str, Any]) -> Suite:
    """The pheromone server on the port; the suite plays a robot."""
    merged = {**HOST_OPTIONS, **options}
    table = [_stuffing(c) for c in load_table(HOST_TABLE, wire_options(merged), MACROS)]
    return Suite("radio", "host", "The suite plays a robot: pheromone queries in DLE "
                 "frames at 9600 baud; the pheromone server is on the port.", radio.BAUD,
                 [*HOST_CASES, *table], DleDecoder, "radio", "radio", HOST_OPTIONS,
                 lambda ctx: ctx.link.quiet())


# --- device role: the suite is the pheromone server ----------------------------------------

@dataclass(frozen=True)
class Heard:
    """One frame from the client: when it was decoded, and its message."""

    t: float
    message: radio.Message


def _serve(ctx: Context, seconds: float, answering: bool,
           until: Callable[[list[Heard]], bool] | None = None) -> list[Heard]:
    """Play the server for ``seconds`` (or until ``until(heard)``): every frame heard,
    each query answered with the option reply when ``answering``, and each GoalRequest
    with the option target (the suite stands for the goal's sender too: docs/radio.md,
    Goal recovery). A payload ``decode_message`` refuses is a FAIL."""
    heard: list[Heard] = []
    left, right = (int(v) for v in ctx.option("reply"))
    target = ctx.option("target")

    def answer(frame: DleFrame, now: float) -> bytes | None:
        message = _message(frame)
        heard.append(Heard(now, message))
        if not answering:
            return None
        if isinstance(message, radio.PheromoneQuery):
            return radio.frame(radio.PheromoneReply(message.rid, left, right))
        if isinstance(message, radio.GoalRequest) and target is not None:
            return radio.frame(radio.DefineTarget(message.rid, *(int(v) for v in target)))
        return None

    ctx.link.serve(seconds, answer, (lambda: until(heard)) if until else None)
    return heard


def _queries(heard: list[Heard]) -> list[Heard]:
    return [h for h in heard if isinstance(h.message, radio.PheromoneQuery)]


def _any_query(heard: list[Heard]) -> bool:
    return bool(_queries(heard))


def _start(ctx: Context) -> None:
    """Wait for the client's query; a trail-mode client queries only once it has a goal,
    so without one within 2 Δt the option target is sent (again each second: a target
    sent before the client is up is lost, docs/kinematic.md)."""
    dt, target = float(ctx.option("dt")), ctx.option("target")
    if _queries(_serve(ctx, 2 * dt, True, _any_query)):
        return
    if target is None:
        ctx.fail(f"no query within {2 * dt:g} s (and no option target to start one)")
    deadline = ctx.clock.now() + float(ctx.option("start_within"))
    while ctx.clock.now() < deadline:
        ctx.link.send(radio.frame(radio.DefineTarget(int(ctx.option("rid")),
                                                     *(int(v) for v in target))))
        wait = min(1.0, deadline - ctx.clock.now())
        if _queries(_serve(ctx, wait, True, _any_query)):
            return
    ctx.fail(f"no query within {ctx.option('start_within')} s of a DefineTarget")


def _periods(heard: list[Heard]) -> list[float]:
    times = [h.t for h in _queries(heard)]
    return [b - a for a, b in zip(times, times[1:])]


def frames_valid(ctx: Context) -> None:
    """Every byte the client sends forms DLE frames (docs/radio.md, DLE framing) whose
    payloads are known messages from a robot (docs/radio.md, Messages)."""
    _start(ctx)
    errors = ctx.link.decode_errors
    heard = _serve(ctx, float(ctx.option("window")), True)
    ctx.check(ctx.link.decode_errors == errors,
              f"{ctx.link.decode_errors - errors} DLE framing error(s), the last: "
              f"{ctx.link.decoder.last_error if ctx.link.decoder else ''}")
    ctx.check(bool(heard), "no frame from the client")
    kinds: dict[str, int] = {}
    for h in heard:
        ctx.check(radio.classify(h.message) == "from_robot",
                  f"the client sent {radio.describe(h.message)}, not a robot's message")
        kinds[type(h.message).__name__] = kinds.get(type(h.message).__name__, 0) + 1
    ctx.note(", ".join(f"{n} {k}" for k, n in sorted(kinds.items())))


def query_fields(ctx: Context) -> None:
    """Every query carries the client's RID and a heading in 0..359 (docs/radio.md,
    PheromoneQuery), and the client's other messages carry its RID too."""
    _start(ctx)
    rid = int(ctx.option("rid"))
    heard = _serve(ctx, float(ctx.option("window")), True)
    ctx.check(bool(_queries(heard)), "no query")
    for h in heard:
        ctx.check(getattr(h.message, "rid", rid) == rid,
                  f"{radio.describe(h.message)}: rid is not {rid}")
        if isinstance(h.message, radio.PheromoneQuery):
            ctx.check(0 <= h.message.phi <= 359,
                      f"{radio.describe(h.message)}: heading outside 0..359")


def query_rate(ctx: Context) -> None:
    """Queries come once per Δt (docs/kinematic.md: every dt, 200 ms as in the thesis's
    experiments): the median period is within ``tolerance`` of ``dt``."""
    _start(ctx)
    dt, tol = float(ctx.option("dt")), float(ctx.option("tolerance"))
    periods = _periods(_serve(ctx, float(ctx.option("window")), True))
    ctx.check(len(periods) >= 3, f"{len(periods) + 1} queries: too few to time")
    median = statistics.median(periods)
    ctx.note(f"query period median {median * 1e3:.0f} ms, min {min(periods) * 1e3:.0f}, "
             f"max {max(periods) * 1e3:.0f} over {len(periods)} periods")
    ctx.check(abs(median - dt) <= tol * dt,
              f"median query period {median * 1e3:.0f} ms, Δt is {dt * 1e3:.0f} ms")


def silent_server(ctx: Context) -> None:
    """With no replies the client keeps querying once per Δt: it counts misses, then the
    server lost (after ``misses``), and goes on asking (docs/kinematic.md: "it drives on
    with the first reply that comes back"); it asks no sooner than ``min_period`` after
    its last query (docs/kinematic.md: a reply is awaited for the 150 ms budget), but for
    one gap in ten, which a stall of the suite's own host can shorten."""
    _start(ctx)
    dt, tol = float(ctx.option("dt")), float(ctx.option("tolerance"))
    seconds = max(float(ctx.option("window")), (int(ctx.option("misses")) + 2) * dt)
    heard = _serve(ctx, seconds, answering=False)
    periods = _periods(heard)
    ctx.note(f"{len(_queries(heard))} queries in {seconds:g} s unanswered; periods "
             f"{_ms(periods)} ms")
    least = int(seconds / (dt * (1 + tol))) - 1
    ctx.check(len(periods) + 1 >= max(least, 2),
              f"{len(_queries(heard))} queries in {seconds:g} s without replies, "
              f"at least {max(least, 2)} expected")
    least_gap = float(ctx.option("min_period"))
    short = [g for g in periods if g < least_gap]
    ctx.check(rare(len(short), len(periods)),
              f"{len(short)} of {len(periods)} gaps between unanswered queries under "
              f"min_period {least_gap * 1e3:.0f} ms (Δt {dt * 1e3:.0f} ms), the least "
              f"{min(periods) * 1e3:.0f} ms: a flood")


DEVICE_CASES = (
    Case("frames_valid", "the client's bytes are DLE frames carrying known robot messages",
         frames_valid, motion=True),
    Case("query_fields", "every query carries the client's RID and a heading in 0..359",
         query_fields, motion=True),
    Case("query_rate", "queries come once per Δt (median period within the tolerance)",
         query_rate, motion=True),
    Case("silent_server", "without replies the client goes on querying once per Δt, "
         "with no flood of resends", silent_server, motion=True),
)


def device_suite(options: Mapping[str, Any]) -> Suite:
    """A radio client on the port; the suite plays the pheromone server."""
    return Suite("radio", "device", "The suite plays the pheromone server (and sends a "
                 "DefineTarget to start a trail-mode client); a radio client is on the "
                 "port.", radio.BAUD, DEVICE_CASES, DleDecoder, "radio", "radio",
                 DEVICE_OPTIONS, lambda ctx: ctx.link.quiet())
