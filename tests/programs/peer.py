"""Test program: send a payload on --port, collect --expect bytes, save them to --out.

With --sync, it first sends a probe byte every 0.2 s until the probe comes back (the far
end is an echo that may not have opened its port yet), then sends the payload.

Exits 0 when all expected bytes arrived within --timeout, 1 otherwise (what did arrive is
saved either way).
"""

import argparse
import sys

import serial


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--port", required=True)
    p.add_argument("--send-hex", default="")
    p.add_argument("--expect", type=int, required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--timeout", type=float, default=20.0)
    p.add_argument("--baud", type=int, default=9600)
    p.add_argument("--sync", action="store_true")
    args = p.parse_args()
    got = bytearray()
    with serial.serial_for_url(args.port, args.baud, timeout=args.timeout) as port:
        if args.sync:
            port.timeout = 0.2
            for _ in range(int(args.timeout / 0.2)):
                port.write(b"?")
                if port.read(1) == b"?":
                    break
            port.reset_input_buffer()  # late echoes of earlier probes
            port.timeout = args.timeout
        port.write(bytes.fromhex(args.send_hex))
        while len(got) < args.expect:
            chunk = port.read(args.expect - len(got))
            if not chunk:
                break
            got += chunk
    with open(args.out, "wb") as f:
        f.write(got)
    return 0 if len(got) == args.expect else 1


if __name__ == "__main__":
    sys.exit(main())
