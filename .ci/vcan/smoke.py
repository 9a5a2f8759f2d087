#!/usr/bin/env python3
"""Smoke check: a real SocketCAN vcan0 carries a frame between two python-can buses.

Run it where vcan0 exists, e.g. `.ci/vcan/run-in-guest.sh python3 .ci/vcan/smoke.py`.
Prints OK and exits 0 on success; exits non-zero otherwise.
"""

import sys

import can

CHANNEL = "vcan0"


def main() -> int:
    msg = can.Message(arbitration_id=0x1ABCDE0, is_extended_id=True, data=[0xDE, 0xAD, 0xBE, 0xEF, 1, 2, 3, 4])
    with can.Bus(interface="socketcan", channel=CHANNEL) as tx, can.Bus(interface="socketcan", channel=CHANNEL) as rx:
        tx.send(msg)
        got = rx.recv(timeout=10.0)
    if got is None:
        print(f"FAIL: no frame received on {CHANNEL}", file=sys.stderr)
        return 1
    if got.arbitration_id != msg.arbitration_id or bytes(got.data) != bytes(msg.data) or not got.is_extended_id:
        print(f"FAIL: sent {msg}, received {got}", file=sys.stderr)
        return 1
    print(f"OK: python-can {can.__version__} socketcan round trip on {CHANNEL}: {got}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
