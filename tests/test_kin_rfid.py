"""The floor-tag reader driver (mcu.kin.rfid) against literal PN532 bytes and hand arithmetic.

What the driver sends is checked against literal frames; LCS = −LEN & 0xFF, DCS = −(TFI +
data) & 0xFF. Chip answers are literal where a fixed example exists, otherwise built with
wires.pn532.chip_response around memory from wires.floortag.user_memory.
"""

from __future__ import annotations

import pytest

from mcu.kin.rfid import WAKE_UP, ReaderSettings, TagRead, TagReader
from wires.floortag import FloorTag, ndef_end, user_memory
from wires.pn532 import chip_response

pytestmark = pytest.mark.timeout(30)


def h(text: str) -> bytes:
    return bytes.fromhex(text)


# --- host frames (what the reader must send) ------------------------------------------------
WAKE = h("55 55 00 00 00 00 00 00 00 00 00 00 00 00 00 00")
SAM = h("00 00 FF 05 FB D4 14 01 14 01 02 00")
# RFConfiguration 05 FF 01 01: LEN = 6 (D4 32 05 FF 01 01), LCS = 0x100 − 6 = 0xFA;
# D4 + 32 + 05 + FF + 01 + 01 = 0x20C → DCS = 0x100 − 0x0C = 0xF4
RFCONFIG = h("00 00 FF 06 FA D4 32 05 FF 01 01 F4 00")
LIST = h("00 00 FF 04 FC D4 4A 01 00 E1 00")
READ4 = h("00 00 FF 05 FB D4 40 01 30 04 B7 00")
READ8 = h("00 00 FF 05 FB D4 40 01 30 08 B3 00")
# READ 12: D4 + 40 + 01 + 30 + 0C = 0x151 → DCS = 0x100 − 0x51 = 0xAF
READ12 = h("00 00 FF 05 FB D4 40 01 30 0C AF 00")
# READ 16: D4 + 40 + 01 + 30 + 10 = 0x155 → DCS = 0xAB
READ16 = h("00 00 FF 05 FB D4 40 01 30 10 AB 00")
ABORT = h("00 00 FF 00 FF 00")        # a host ACK

# --- chip frames ------------------------------------------------------------------------------
ACK = h("00 00 FF 00 FF 00")
SAM_OK = h("00 00 FF 02 FE D5 15 16 00")
RF_OK = h("00 00 FF 02 FE D5 33 F8 00")
NO_TAG = h("00 00 FF 03 FD D5 4B 00 E0 00")
UID = h("04 A1 B2 C3 D4 E5 F6")
TAG_FOUND = h("00 00 FF 0F F1 D5 4B 01 01 00 44 00 07 04 A1 B2 C3 D4 E5 F6 CA 00")
READ_TIMEOUT = h("00 00 FF 03 FD D5 41 01 E9 00")   # status 01: the tag did not answer
ERROR = h("00 00 FF 01 FF 7F 81 00")
# NTAG213 layout with type "ab.cd:gpt": x 1200, y −350, look-ahead (1500, −350), pheromone 200
LAYOUT_B_4 = h("00 00 FF 13 ED D5 41 00 01 03 A0 0C 34 03 18 D4 09 0C 61 62 2E 63 64 3A 10 00")
LAYOUT_B_8 = h("00 00 FF 13 ED D5 41 00 67 70 74 01 03 04 B0 FE A2 05 DC FE A2 C8 70 FE 90 00")

TAG = FloorTag(1200, -350, look=(1500, -350), pheromone=200)


def uid_found(uid: bytes) -> bytes:
    """``D5 4B 01 01 00 44 00 <len> <uid>`` for another UID."""
    return chip_response(0x4B, h("01 01 00 44 00") + bytes([len(uid)]) + uid)


def read_answer(memory: bytes, page: int) -> bytes:
    """``D5 41 00`` + the 16 bytes from ``page`` (memory starts at page 4), 00-padded."""
    start = (page - 4) * 4
    chunk = memory[start:start + 16]
    return chip_response(0x41, b"\x00" + chunk + bytes(16 - len(chunk)))


def make(**kw) -> tuple[TagReader, list[bytes]]:
    sent: list[bytes] = []
    return TagReader(sent.append, "left", ReaderSettings(**kw) if kw else None), sent


def bring_up(reader: TagReader, sent: list[bytes]) -> None:
    """Wake-up, SAMConfiguration and RFConfiguration, all answered at once; first poll at
    t = 0.01."""
    reader.poll(0.0)
    assert sent == [WAKE, SAM]
    reader.feed(ACK + SAM_OK, 0.002)
    assert sent[-1] == RFCONFIG
    reader.feed(ACK + RF_OK, 0.004)
    assert reader.ready
    sent.clear()
    reader.poll(0.01)
    assert sent == [LIST]


def read_tag(reader: TagReader, sent: list[bytes], memory: bytes, t: float) -> None:
    """Answer the pending poll with TAG_FOUND and the READs from ``memory``."""
    reader.feed(ACK + TAG_FOUND, t)
    while sent[-1] in (READ4, READ8, READ12, READ16):
        page = sent[-1][9]
        before = len(sent)
        reader.feed(ACK + read_answer(memory, page), t + 0.001)
        if len(sent) == before:
            break


def test_wake_up_bytes() -> None:
    assert WAKE_UP == WAKE


def test_start_up_sequence() -> None:
    reader, sent = make()
    bring_up(reader, sent)
    assert reader.stats.wakes == 1 and reader.stats.polls == 1


def test_no_tag_and_pacing() -> None:
    reader, sent = make()
    bring_up(reader, sent)                   # poll 1 at 0.01
    reader.feed(ACK + NO_TAG, 0.012)
    assert reader.reads == [] and reader.state == "ready"
    reader.poll(0.02)                        # 0.01 + 0.02 = 0.03 not reached
    assert sent == [LIST]
    reader.poll(0.03)
    assert sent == [LIST, LIST]
    assert reader.stats.polls == 2 and reader.stats.timeouts == 0


def test_tag_read_with_two_reads() -> None:
    reader, sent = make()
    bring_up(reader, sent)
    memory = user_memory(TAG, "ntag213")     # 5 + 2 + 3 + 9 + 12 + 1 = 32 bytes: pages 4..11
    assert len(memory) == 32
    reader.feed(ACK + TAG_FOUND, 0.015)
    assert sent[-1] == READ4
    reader.feed(ACK + read_answer(memory, 4), 0.017)
    assert sent[-1] == READ8
    reader.feed(ACK + read_answer(memory, 8), 0.019)
    assert sent == [LIST, READ4, READ8]
    assert reader.reads == [TagRead("left", UID, TAG, 0.015)]
    s = reader.stats
    assert (s.detections, s.tags, s.reads_ok, s.parse_errors) == (1, 1, 2, 0)
    assert reader.present == UID


def test_research_layout_b_literal_frames() -> None:
    reader, sent = make(record_type=b"ab.cd:gpt")
    bring_up(reader, sent)
    reader.feed(ACK + TAG_FOUND, 0.015)
    reader.feed(ACK + LAYOUT_B_4, 0.016)
    reader.feed(ACK + LAYOUT_B_8, 0.017)
    assert sent == [LIST, READ4, READ8]
    assert [r.tag for r in reader.reads] == [TAG]


def test_once_per_passage() -> None:
    reader, sent = make()
    bring_up(reader, sent)
    memory = user_memory(TAG, "ntag213")
    read_tag(reader, sent, memory, 0.015)
    assert len(reader.reads) == 1
    t = 0.03
    # the same UID still in the field: polled, not read, not reported
    reader.poll(t)
    assert sent[-1] == LIST
    reader.feed(ACK + TAG_FOUND, t + 0.001)
    assert sent[-1] == LIST and len(reader.reads) == 1
    # one missed poll (gone_after = 2) does not end the passage
    t += 0.02
    reader.poll(t)
    reader.feed(ACK + NO_TAG, t + 0.001)
    t += 0.02
    reader.poll(t)
    reader.feed(ACK + TAG_FOUND, t + 0.001)
    assert sent[-1] == LIST and len(reader.reads) == 1
    # two "no tag" answers in a row: the tag has left
    for _ in range(2):
        t += 0.02
        reader.poll(t)
        reader.feed(ACK + NO_TAG, t + 0.001)
    assert reader.present is None
    t += 0.02
    reader.poll(t)
    read_tag(reader, sent, memory, t + 0.001)
    assert len(reader.reads) == 2 and reader.reads[1].t == pytest.approx(t + 0.001)
    assert reader.stats.detections == 4 and reader.stats.tags == 2


def test_gone_after_one() -> None:
    reader, sent = make(gone_after=1)
    bring_up(reader, sent)
    memory = user_memory(TAG, "ntag213")
    read_tag(reader, sent, memory, 0.015)
    reader.poll(0.03)
    reader.feed(ACK + NO_TAG, 0.031)
    assert reader.present is None


def test_a_different_tag_is_read_at_once() -> None:
    reader, sent = make()
    bring_up(reader, sent)
    read_tag(reader, sent, user_memory(TAG, "ntag213"), 0.015)
    other = h("04 11 22 33 44 55 66")
    reader.poll(0.03)
    reader.feed(ACK + uid_found(other), 0.031)
    assert sent[-1] == READ4
    second = FloorTag(1500, -350, pheromone=90)
    mem = user_memory(second, "ntag215")
    reader.feed(ACK + read_answer(mem, 4), 0.032)
    reader.feed(ACK + read_answer(mem, 8), 0.033)
    assert [(r.uid, r.tag) for r in reader.reads] == [(UID, TAG), (other, second)]


def test_reads_extended_while_the_tlv_runs_on() -> None:
    # type "example.com:gp" (14): 5 + 2 + 3 + 14 + 12 + 1 = 37 bytes → pages 4..13: 3 READs
    reader, sent = make(record_type=b"example.com:gp")
    bring_up(reader, sent)
    memory = user_memory(TAG, "ntag213", b"example.com:gp")
    read_tag(reader, sent, memory, 0.015)
    assert sent == [LIST, READ4, READ8, READ12]
    assert [r.tag for r in reader.reads] == [TAG]


def test_at_most_max_reads() -> None:
    # a 60-byte type: the TLV needs 5 + 2 + 3 + 60 + 12 = 82 bytes > 4 READs (64): the
    # memory read does not parse
    kind = b"x" * 60
    reader, sent = make(record_type=kind)
    bring_up(reader, sent)
    read_tag(reader, sent, user_memory(TAG, "ntag213", kind), 0.015)
    assert sent == [LIST, READ4, READ8, READ12, READ16]
    assert reader.reads == [] and reader.stats.parse_errors == 1
    assert reader.present is None       # retried at the next poll
    reader.poll(0.03)
    reader.feed(ACK + TAG_FOUND, 0.031)
    assert sent[-1] == READ4


def test_read_error_retried() -> None:
    reader, sent = make()
    bring_up(reader, sent)
    reader.feed(ACK + TAG_FOUND, 0.015)
    reader.feed(ACK + READ_TIMEOUT, 0.016)
    assert reader.stats.read_errors == 1 and reader.reads == []
    assert reader.state == "ready"
    reader.poll(0.03)
    read_tag(reader, sent, user_memory(TAG, "ntag213"), 0.031)
    assert len(reader.reads) == 1


def test_bad_crc_is_a_parse_error() -> None:
    memory = bytearray(user_memory(TAG, "ntag213"))
    memory[30] ^= 0xFF                     # the payload's CRC-8 byte
    reader, sent = make()
    bring_up(reader, sent)
    read_tag(reader, sent, bytes(memory), 0.015)
    assert reader.reads == [] and reader.stats.parse_errors == 1


def test_response_split_and_noise() -> None:
    reader, sent = make()
    bring_up(reader, sent)
    data = b"\x55\x00" + ACK + TAG_FOUND + b"\x00\x00"
    for i, byte in enumerate(data):
        reader.feed(bytes([byte]), 0.015 + i * 1e-4)
    assert sent[-1] == READ4
    memory = user_memory(TAG, "ntag213")
    reader.feed(ACK + read_answer(memory, 4), 0.02)
    assert sent[-1] == READ8
    reader.feed(read_answer(memory, 8), 0.021)                # no ACK: taken anyway
    assert len(reader.reads) == 1 and reader.stats.unexpected == 0
    reader.feed(ACK + NO_TAG, 0.022)                           # answers nothing pending
    assert reader.stats.unexpected == 2
    reader.feed(h("00 FF 05 00 13"), 0.023)                    # a bad LCS: the decoder's
    assert reader.decoder.stats.errors == 1 and reader.state == "ready"


def test_timeouts_abort_and_rewake() -> None:
    reader, sent = make()
    bring_up(reader, sent)                  # LIST at 0.01, deadline 0.11 for the ACK
    reader.poll(0.10)
    assert sent == [LIST]
    reader.poll(0.11)                       # no ACK: abort, poll again (pacing passed)
    assert sent == [LIST, ABORT, LIST] and reader.stats.timeouts == 1
    reader.feed(ACK, 0.15)                  # ACK, then no response by 0.15 + 0.1
    reader.poll(0.24)
    assert sent[-1] == LIST
    reader.poll(0.25)
    assert sent[-2:] == [ABORT, LIST] and reader.stats.timeouts == 2
    reader.poll(0.35)                       # third consecutive failure: wake up again
    assert sent[-3:] == [ABORT, WAKE, SAM]
    assert reader.stats.timeouts == 3 and reader.stats.rewakes == 1
    assert reader.stats.wakes == 2
    reader.feed(ACK + SAM_OK, 0.36)
    assert sent[-1] == RFCONFIG


def test_answer_resets_the_failure_count() -> None:
    reader, sent = make()
    bring_up(reader, sent)
    reader.poll(0.115)                      # timeout 1, LIST again at 0.115
    reader.poll(0.22)                       # timeout 2, LIST again at 0.22
    reader.feed(ACK + NO_TAG, 0.225)        # an answer
    reader.poll(0.245)                      # LIST at 0.245
    reader.poll(0.35)                       # timeout 3, but only 1 in a row
    assert reader.stats.timeouts == 3 and reader.stats.rewakes == 0


def test_set_up_step_repeated_on_timeout_and_error_frame() -> None:
    reader, sent = make()
    reader.poll(0.0)
    reader.poll(0.1)                        # SAMConfiguration unanswered
    assert sent == [WAKE, SAM, ABORT, SAM]
    reader.feed(ACK + SAM_OK, 0.15)
    assert sent[-1] == RFCONFIG
    reader.feed(ERROR, 0.16)                # the chip found a syntax error
    assert sent[-2:] == [ABORT, RFCONFIG] and reader.stats.error_frames == 1
    reader.feed(ACK + RF_OK, 0.17)
    assert reader.ready


def test_max_retries_in_rfconfiguration() -> None:
    reader, sent = make(max_retries=0)
    reader.poll(0.0)
    reader.feed(ACK + SAM_OK, 0.001)
    # D4 + 32 + 05 + FF + 01 + 00 = 0x20B → DCS = 0xF5
    assert sent[-1] == h("00 00 FF 06 FA D4 32 05 FF 01 00 F5 00")


def test_ndef_end() -> None:
    assert ndef_end(user_memory(TAG, "ntag213")) == 31                 # 5 + 2 + 24
    assert ndef_end(user_memory(TAG, "ntag215")) == 26                 # 2 + 24
    assert ndef_end(h("01 03 A0 0C 34")) is None                       # NDEF not reached
    assert ndef_end(h("01 03 A0 0C 34 03")) is None                    # length not known
    assert ndef_end(h("00 00 03 10")) == 20                            # NULLs skipped
    assert ndef_end(h("03 FF 01 00")) == 4 + 256                       # 3-byte length
    assert ndef_end(h("03 FF 01")) is None
    assert ndef_end(h("FE 00 00")) == 1                                # terminator first
    assert ndef_end(b"") is None


def test_settings_validation() -> None:
    for bad in ({"max_retries": 255}, {"max_retries": -1}, {"response_timeout": 0},
                {"poll_every": -1}, {"pages": ()}, {"pages": (4, 12)}, {"pages": (8,)},
                {"pages": (4, 8, 12, 16, 20)}, {"gone_after": 0}, {"rewake_after": 0}):
        with pytest.raises(ValueError):
            ReaderSettings(**bad)
    assert ReaderSettings(pages=[4]).pages == (4,)
    with pytest.raises(ValueError):
        TagReader(lambda b: None, "")
