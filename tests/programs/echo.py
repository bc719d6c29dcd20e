"""Test program: echo every byte received on --port back to it (until SIGTERM)."""

import argparse
import signal
import sys

import serial


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--port", required=True)
    p.add_argument("--baud", type=int, default=9600)
    p.add_argument("--tag", default="", help="ignored; lets tests find the process")
    args = p.parse_args()
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    with serial.serial_for_url(args.port, args.baud, timeout=0.1) as port:
        while True:
            data = port.read(port.in_waiting or 1)
            if data:
                port.write(data)


if __name__ == "__main__":
    sys.exit(main())
