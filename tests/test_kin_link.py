"""The kinematic MCU's ARCOS link against literal bytes (docs/arcos.md) and hand arithmetic.

Checksum: the payload (command number onward) summed as big-endian 16-bit words, & 0xFFFF,
sent high byte first. Robot-side input packets are built with the wires.arcos codecs.
"""

from __future__ import annotations

import pytest

from mcu.kin.link import ArcosLink, LinkSettings, RobotView, s16
from wires.arcos import Cmd, encode_packet
from wires.arcos_server import Sip, SyncReply

pytestmark = pytest.mark.timeout(30)

# docs/arcos.md, "Golden packets"
SYNC0 = bytes.fromhex("FA FB 03 00 00 00")     # also PULSE
SYNC1 = bytes.fromhex("FA FB 03 01 00 01")     # also OPEN (no argument)
SYNC2 = bytes.fromhex("FA FB 03 02 00 02")
# ENABLE 1: payload 04 3B 01 00 -> 0x043B + 0x0100 = 0x053B
ENABLE1 = bytes.fromhex("FA FB 06 04 3B 01 00 05 3B")
# CLOSE 1: payload 02 3B 01 00 -> 0x023B + 0x0100 = 0x033B
CLOSE1 = bytes.fromhex("FA FB 06 02 3B 01 00 03 3B")
# VEL +200: payload 0B 3B C8 00 -> 0x0B3B + 0xC800 = 0xD33B (docs/arcos.md)
VEL200 = bytes.fromhex("FA FB 06 0B 3B C8 00 D3 3B")

# the robot's echoes of SYNC0 and SYNC1 are the same bytes as the commands
ECHO0, ECHO1 = SYNC0, SYNC1


def sip(**kw) -> bytes:
    return Sip(**kw).encode()


def make(sync_restart: bool = True) -> tuple[ArcosLink, list[bytes]]:
    """A link; ``sync_restart=False`` steps through a silent start-up (the thesis's pacing),
    for the tests that need the later steps without answers."""
    sent: list[bytes] = []
    return ArcosLink(sent.append, LinkSettings(sync_restart=sync_restart)), sent


def bring_up(link: ArcosLink, sent: list[bytes]) -> float:
    """Run the start-up with every answer; returns the time the link is up."""
    link.poll(0.0)
    assert sent[-1] == SYNC0
    link.feed(ECHO0, 0.01)
    link.poll(0.01)
    assert sent[-1] == SYNC1
    link.feed(ECHO1, 0.02)
    link.poll(0.02)
    assert sent[-1] == SYNC2
    link.feed(SyncReply("MobileSim").encode(), 0.03)
    link.poll(0.03)
    assert sent[-1] == SYNC1  # OPEN
    link.feed(sip(), 0.04)
    link.poll(0.04)
    assert sent[-1] == ENABLE1
    # ENABLE has no answer of its own: the next SIP ends the step
    link.poll(0.5)
    assert not link.up
    link.feed(sip(), 0.6)
    link.poll(0.6)
    assert link.up
    return 0.6


def test_start_sends_sync0() -> None:
    link, sent = make()
    link.poll(0.0)
    assert sent == [SYNC0]
    assert link.step == 0
    assert link.stats.syncs == 1
    assert not link.up


def test_echo_advances_to_sync1_at_once() -> None:
    link, sent = make()
    link.poll(0.0)
    assert link.feed(ECHO0, 0.05) == 0
    link.poll(0.05)
    assert sent == [SYNC0, SYNC1]
    assert link.step == 1


def test_a_silent_robot_gets_sync0_again_every_sync_step() -> None:
    # ARIA's rule (P3MAN start-up): an unanswered SYNC starts the sequence over
    link, sent = make()
    link.poll(0.0)
    link.poll(0.5)
    link.poll(0.99)
    assert sent == [SYNC0]
    link.poll(1.0)
    link.poll(2.0)
    assert sent == [SYNC0, SYNC0, SYNC0]
    assert link.stats.sync_retries == 2 and link.stats.syncs == 1


def test_an_unanswered_sync1_starts_over_at_sync0() -> None:
    link, sent = make()
    link.poll(0.0)
    link.feed(ECHO0, 0.1)
    link.poll(0.1)
    link.poll(1.1)              # SYNC1 not echoed within sync_step
    assert sent == [SYNC0, SYNC1, SYNC0]


def test_the_thesis_pacing_steps_on_after_sync_step() -> None:
    sent: list[bytes] = []
    link = ArcosLink(sent.append, LinkSettings(sync_step=0.25, sync_restart=False))
    link.poll(0.0)
    link.poll(0.25)
    link.poll(0.5)
    assert sent == [SYNC0, SYNC1, SYNC2]


def test_wrong_echo_does_not_advance() -> None:
    link, sent = make()
    link.poll(0.0)
    link.feed(ECHO1, 0.05)  # SYNC1's echo while waiting for SYNC0's
    link.poll(0.05)
    assert sent == [SYNC0]


def test_full_start_up_sequence() -> None:
    link, sent = make()
    bring_up(link, sent)
    assert sent == [SYNC0, SYNC1, SYNC2, SYNC1, ENABLE1]
    assert link.name == "MobileSim"
    assert link.step == -1
    assert link.stats.sent == 5


def test_sync2_reply_leads_to_open() -> None:
    link, sent = make()
    link.poll(0.0)
    link.feed(ECHO0, 0.0)
    link.poll(0.0)
    link.feed(ECHO1, 0.0)
    link.poll(0.0)
    link.feed(SyncReply("robo", "Pioneer", "p3dx-sh").encode(), 0.1)
    link.poll(0.1)
    assert sent[-1] == SYNC1  # OPEN is command 1, no argument
    assert link.step == 3
    assert link.name == "robo"


def test_first_sip_after_open_sends_enable_1() -> None:
    link, sent = make(sync_restart=False)
    for t in (0.0, 1.0, 2.0):   # silent through SYNC0..SYNC2
        link.poll(t)
    link.poll(3.0)              # OPEN
    assert sent == [SYNC0, SYNC1, SYNC2, SYNC1]
    link.feed(sip(x=5), 3.1)
    link.poll(3.1)
    assert sent[-1] == ENABLE1
    assert link.robot.x == 5


def test_heartbeat_pulse_every_half_second() -> None:
    link, sent = make()
    t = bring_up(link, sent)
    n = len(sent)
    link.feed(sip(), t + 0.25)
    link.poll(t + 0.25)
    assert len(sent) == n
    link.poll(t + 0.5)
    assert sent[n:] == [SYNC0]   # PULSE is command 0
    link.feed(sip(), t + 0.75)
    link.poll(t + 0.75)
    assert sent[n:] == [SYNC0]
    link.poll(t + 1.0)
    assert sent[n:] == [SYNC0, SYNC0]
    assert link.up


@pytest.mark.parametrize("steps", [
    pytest.param(0, id="SYNC0"),
    pytest.param(1, id="SYNC1"),
    pytest.param(2, id="SYNC2"),
])
def test_sip_while_syncing_closes_and_restarts(steps: int) -> None:
    link, sent = make(sync_restart=False)
    link.poll(0.0)
    for i in range(steps):
        link.poll(1.0 * (i + 1))
    assert link.step == steps
    before = list(sent)
    link.feed(sip(x=99), 5.0)
    assert sent == before + [CLOSE1, SYNC0]
    assert link.stats.closes == 1
    assert link.stats.syncs == 2
    assert link.step == 0
    assert link.robot.sips == 0  # the stale SIP is not taken


def test_close_counts_as_a_sent_command() -> None:
    link, sent = make()
    link.poll(0.0)
    link.feed(sip(), 0.1)
    assert sent == [SYNC0, CLOSE1, SYNC0]
    assert link.stats.sent == len(sent)


def test_sip_timeout_counts_a_loss_and_syncs_again() -> None:
    link, sent = make()
    t = bring_up(link, sent)
    link.feed(sip(), t + 0.5)
    link.poll(t + 0.5)
    n = len(sent)
    link.poll(t + 2.5)       # exactly sip_timeout since the last SIP: still up
    assert link.up
    assert link.stats.losses == 0
    link.poll(t + 2.6)
    assert link.stats.losses == 1
    assert not link.up
    assert sent[-1] == SYNC0
    assert link.stats.syncs == 2
    assert link.step == 0
    # the heartbeat PULSE before the loss also was SYNC0's bytes
    assert all(p == SYNC0 for p in sent[n:])


def test_robot_view_from_a_sip() -> None:
    view = RobotView()
    # x raw 0xF060 = 61536 -> 61536 - 65536 = -4000; y 0x0FA0 = 4000
    # th -512: -512*180/2048 = -45 -> 315
    view.update(Sip(moving=True, x=0xF060, y=0x0FA0, th=-512, l_vel=-120, r_vel=130,
                    stall_bumpers=0x0001, sonars=((0, 1234), (3, 6000), (9, 7000))))
    assert (view.x, view.y, view.heading) == (-4000, 4000, 315)
    assert (view.left_vel, view.right_vel) == (-120, 130)
    assert view.moving is True
    assert view.stall is True
    # 1234 mm -> 123 cm; 6000 mm -> 600 cm, front eight clipped at 500; 9 is not clipped
    assert view.sonar[0] == 123
    assert view.sonar[3] == 500
    assert view.sonar[9] == 700
    assert view.sonar[1] == 500  # untouched
    assert view.sips == 1


@pytest.mark.parametrize("th,heading", [
    (0, 0), (512, 45),          # 512*180/2048 = 45
    (-1, 359),                  # floor(-0.0879) = -1 -> 359
    (1, 0),                     # floor(0.0879) = 0
    (2047, 179),                # floor(179.91) = 179
    (-2048, 180),               # -180 -> 180
    (1024, 90), (-1024, 270),
])
def test_heading_floor_mod_360(th: int, heading: int) -> None:
    view = RobotView()
    view.update(Sip(th=th))
    assert view.heading == heading


@pytest.mark.parametrize("bits,stall", [
    (0x0001, True), (0x0100, True), (0x0101, True),
    (0x0000, False), (0x0002, False), (0x0200, False), (0xFEFE, False),
])
def test_stall_from_bit_0_of_either_byte(bits: int, stall: bool) -> None:
    view = RobotView()
    view.update(Sip(stall_bumpers=bits))
    assert view.stall is stall


def test_s16() -> None:
    assert s16(0x7FFF) == 32767
    assert s16(0x8000) == -32768
    assert s16(0xFFFF) == -1
    assert s16(0x1FFFF) == -1


def test_robot_view_through_feed() -> None:
    link, sent = make()
    t = bring_up(link, sent)
    assert link.feed(sip(x=0xF060, y=0xF060, th=-512, stall_bumpers=0x0100,
                         sonars=((7, 4999),)), t + 0.1) == 1
    r = link.robot
    assert (r.x, r.y, r.heading, r.stall) == (-4000, -4000, 315, True)
    assert r.sonar[7] == 499


def test_garbage_before_header_is_skipped() -> None:
    link, sent = make()
    link.poll(0.0)
    link.feed(b"WMS2\r\x00\x55\xfa" + ECHO0, 0.1)
    link.poll(0.1)
    assert sent == [SYNC0, SYNC1]
    assert link.stats.bad_packets == 0


def test_garbage_before_a_sip() -> None:
    link, sent = make()
    t = bring_up(link, sent)
    assert link.feed(b"\x01\x02\x03" + sip(x=42) + b"\xff" + sip(x=43), t + 0.1) == 2
    assert link.robot.x == 43


def test_sip_split_across_feeds() -> None:
    link, sent = make()
    t = bring_up(link, sent)
    data = sip(x=77)
    assert link.feed(data[:5], t) == 0
    assert link.feed(data[5:], t) == 1
    assert link.robot.x == 77


def test_undecodable_server_packet_is_counted() -> None:
    link, sent = make()
    t = bring_up(link, sent)
    # a SIP (0x32) with a 1-byte payload cannot decode
    link.feed(encode_packet(0x32, b"\x01"), t)
    assert link.stats.bad_packets == 1
    assert link.up


def test_command_dropped_while_not_up() -> None:
    link, sent = make()
    link.command(Cmd.VEL, 200)
    assert sent == []
    link.poll(0.0)
    link.command(Cmd.VEL, 200)
    assert sent == [SYNC0]
    assert link.stats.sent == 1


def test_command_sent_while_up() -> None:
    link, sent = make()
    bring_up(link, sent)
    link.command(Cmd.VEL, 200)
    assert sent[-1] == VEL200
    # RVEL 0: payload 15 3B 00 00 -> 0x153B
    link.command(Cmd.RVEL, 0)
    assert sent[-1] == bytes.fromhex("FA FB 06 15 3B 00 00 15 3B")
    # MOVE -200: payload 08 1B C8 00 -> 0x081B + 0xC800 = 0xD01B
    link.command(Cmd.MOVE, -200)
    assert sent[-1] == bytes.fromhex("FA FB 06 08 1B C8 00 D0 1B")


def test_sync1_echo_does_not_answer_open() -> None:
    link, sent = make(sync_restart=False)
    for t in (0.0, 1.0, 2.0, 3.0):   # silent through SYNC0..SYNC2, then OPEN
        link.poll(t)
    assert link.step == 3
    link.feed(ECHO1, 3.1)
    link.poll(3.1)
    assert sent == [SYNC0, SYNC1, SYNC2, SYNC1]   # still waiting: no ENABLE yet
