"""Test program: a minimal radio client with faults on purpose (until SIGTERM).

It sends a PheromoneQuery (docs/radio.md) every --dt seconds from a fixed pose, as the
kinematic MCU does in trail mode, and counts a reply late after --budget seconds. Faults:

* ``--fault wrong-rid``: every third query carries the RID + 1;
* ``--fault flood``: a query not answered within the budget is sent again every 20 ms
  until a reply comes (a client that retries at once instead of waiting for its cycle).

Without faults it behaves (the radio device suite passes it).
"""

import argparse
import signal
import sys
import time

import serial

from wires import radio
from wires.base import FrameError
from wires.dle import DleDecoder

RETRY_EVERY = 0.02  # s: the flood fault's resend period


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--port", required=True)
    p.add_argument("--rid", type=int, default=1)
    p.add_argument("--dt", type=float, default=0.2)
    p.add_argument("--budget", type=float, default=0.15)
    p.add_argument("--fault", action="append", default=[], choices=("wrong-rid", "flood"))
    args = p.parse_args()
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    decoder = DleDecoder()
    sent = 0
    with serial.serial_for_url(args.port, 9600, timeout=0.01) as port:
        def query() -> float:
            nonlocal sent
            sent += 1
            wrong = "wrong-rid" in args.fault and sent % 3 == 0
            rid = (args.rid + 1) % 256 if wrong else args.rid
            port.write(radio.frame(radio.PheromoneQuery(rid, 0, 0, 0)))
            return time.monotonic()

        next_query = time.monotonic()
        pending = last = None  # when the unanswered query, and the last one, were sent
        while True:
            decoder.feed(port.read(64))
            if any(is_reply(f.payload) for f in decoder.frames()):
                pending = None
            now = time.monotonic()
            if now >= next_query:
                next_query += args.dt
                pending = last = query()
            elif ("flood" in args.fault and pending is not None and last is not None
                  and now - pending > args.budget and now - last >= RETRY_EVERY):
                last = query()


def is_reply(payload: bytes) -> bool:
    try:
        return isinstance(radio.decode_message(payload), radio.PheromoneReply)
    except FrameError:
        return False


if __name__ == "__main__":
    sys.exit(main())
