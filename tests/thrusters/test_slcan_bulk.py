"""auv_slcan's fast paths: the bulk receive (every whole line of the buffer split at once) gives
the frames, the order, the refused-line count and the leftover of the per-line path it
shortcuts; send_frames writes the lines send_batch writes."""

from __future__ import annotations

import os
import random
import time

import can
import pytest

from drivers.thrusters.slcan_fast import FastSlcanBus, slcan_line
from sitl.slcan_bridge import open_pty


def _wire(rng: random.Random, refusals: bool) -> bytes:
    out = b""
    for _ in range(rng.randint(1, 40)):
        k = rng.random()
        if k < 0.6:
            n = rng.randint(0, 8)
            msg = can.Message(arbitration_id=rng.getrandbits(29), is_extended_id=True, data=rng.randbytes(n))
            out += slcan_line(msg)
        elif k < 0.75:
            out += rng.choice((b"\r", b"z\r", b"Z\r"))
        elif k < 0.82:
            out += b"\a" if refusals else b"z\r"  # the adapter refused a line (the bulk path steps aside)
        elif k < 0.9:
            out += rng.choice((b"T1004XYZ80011\r", b"T10040A1\r", b"t1230\r", b"T12\r", b"V1013\r"))
        else:
            out += rng.choice((b"T0804060A3", b"T08"))  # a line the next read completes (or never)
    return out


def _bus(path: str) -> FastSlcanBus:
    return FastSlcanBus(channel=path, bitrate=1_000_000, sleep_after_open=0)


def _drain_master(fd: int) -> None:
    os.set_blocking(fd, False)
    try:
        while os.read(fd, 65536):
            pass
    except BlockingIOError:
        pass


def _receive(bus: FastSlcanBus, limit: int) -> list:
    got, idle = [], 0
    while idle < 3:  # a few empty polls in a row: everything written was read
        part = bus.recv_frames(limit)
        got.append(part)
        idle = idle + 1 if not part else 0
        if not part:
            time.sleep(0.005)
    return got


@pytest.mark.parametrize("seed", range(5))
def test_bulk_receive_equals_the_per_line_path(seed):
    rng = random.Random(seed)
    ptys = [open_pty(), open_pty()]
    buses = [_bus(p.slave_path) for p in ptys]
    buses[1]._take_lines = lambda out, limit: False  # the reference: one line at a time
    try:
        for p in ptys:
            _drain_master(p.master_fd)  # the buses' set-up lines
        for k in range(6):
            wire = _wire(rng, refusals=k % 3 == 2)
            limit = rng.choice((1, 3, 64))
            for p in ptys:
                os.write(p.master_fd, wire)
            got = [_receive(b, limit) for b in buses]
            flat = [[f for part in g for f in part] for g in got]
            assert flat[0] == flat[1]
            assert all(len(part) <= limit for g in got for part in g)
            assert buses[0].tx_refused == buses[1].tx_refused
            assert bytes(buses[0]._buffer) == bytes(buses[1]._buffer)  # the same partial line left
    finally:
        for b in buses:
            b.shutdown()
        for p in ptys:
            p.close()


def _read_all(fd: int, n: int) -> bytes:
    out = b""
    deadline = time.monotonic() + 10.0  # bounds a broken run only
    while len(out) < n and time.monotonic() < deadline:
        try:
            out += os.read(fd, 65536)
        except BlockingIOError:
            time.sleep(0.005)
    return out


def test_send_frames_writes_the_lines_send_batch_writes():
    """The DroneCAN command's fast path (no can.Message per frame): byte-identical lines."""
    rng = random.Random(11)
    frames = [(rng.getrandbits(29), rng.randbytes(rng.randint(0, 8))) for _ in range(200)]
    frames += [(0, b""), (0x1FFFFFFF, b"\x00" * 8), (0x1004060A, bytes(range(8)))]
    ptys = [open_pty(), open_pty()]
    buses = [_bus(p.slave_path) for p in ptys]
    try:
        for p in ptys:
            _drain_master(p.master_fd)
        want = b"".join(slcan_line(can.Message(arbitration_id=i, is_extended_id=True, data=d)) for i, d in frames)
        for k in range(0, len(frames), 20):
            part = frames[k : k + 20]
            assert buses[0].send_frames(part) == 0
            assert (
                buses[1].send_batch([can.Message(arbitration_id=i, is_extended_id=True, data=d) for i, d in part]) == 0
            )
        got = [_read_all(p.master_fd, len(want)) for p in ptys]
        assert got[0] == got[1] == want
        with pytest.raises(ValueError, match="classic"):
            buses[0].send_frames([(1, b"\x00" * 9)])
    finally:
        for b in buses:
            b.shutdown()
        for p in ptys:
            p.close()
