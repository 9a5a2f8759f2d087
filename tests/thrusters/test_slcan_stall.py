"""A stalled reader on either side of the SITL's slcan pty must not block the other side's loop,
cut lines on the wire, or turn into a thruster fault (the soak's spurious thruster_fault disarms,
the CI run where all eight ESCs went silent after arming).

No timing is asserted: a blocking write shows as an exception or a send error, not as a duration.
"""

from __future__ import annotations

import os
import re
import time

import can
import pytest
from thruster_roundtrip import THRUSTS_N

from drivers.thrusters import dronecan_codec as codec
from drivers.thrusters.dronecan import DroneCanThrusters
from drivers.thrusters.slcan_fast import slcan_line
from sitl.can_link import CanChoice, CanLink
from sitl.devices.encoders import encode_esc_status
from sitl.esc_emulator import EscEmulator
from sitl.slcan_bridge import SlcanDeviceBus, open_pty

LINE = re.compile(rb"T[0-9A-F]{8}[0-8](?:[0-9A-F]{2})*\r")


@pytest.fixture
def pty():
    p = open_pty()
    yield p
    p.close()


def drain(fd: int) -> bytes:
    os.set_blocking(fd, False)
    out = bytearray()
    while True:
        try:
            chunk = os.read(fd, 65536)
        except BlockingIOError:
            return bytes(out)
        if not chunk:
            return bytes(out)
        out += chunk


def frame_lines(data: bytes) -> list[bytes]:
    """The frame lines of an slcan stream; fails on any line that is not a whole frame or an ack."""
    lines = re.findall(rb"[^\r\a]*[\r\a]", data)
    assert b"".join(lines) == data, "a cut line at the end"
    frames = [ln for ln in lines if ln not in (b"\r", b"Z\r", b"z\r", b"\a")]
    bad = [ln for ln in frames if not LINE.fullmatch(ln)]
    assert not bad, f"cut or garbled lines on the wire: {bad[:3]}"
    return frames


def status_transfer(esc: int, tid: int) -> list[can.Message]:
    st = codec.EscStatusMessage(
        error_count=0, voltage=16.0, current=1.0, temperature=290.0, rpm=100 * esc, power_rating_pct=10, esc_index=esc
    )
    return [
        can.Message(arbitration_id=f.can_id, is_extended_id=True, data=f.data)
        for f in encode_esc_status(st, 20 + esc, tid)
    ]


def test_adapter_keeps_its_loop_and_whole_lines_when_the_host_stops_reading(pty):
    """The plant's side: before, a full pty made send() raise (or wait its timeout) after a
    partial write, leaving a cut line in the host's stream."""
    dev = SlcanDeviceBus(pty.master_fd, unread_fd=pty.slave_fd)
    os.write(pty.slave_fd, b"O\r")
    assert dev.recv(timeout=0.0) is None and dev.is_open
    assert drain(pty.slave_fd) == b"\r"
    sent = 0
    for tid in range(400):  # 400 transfers of 3 frames: 32 kB, far more than the pty holds
        for msg in status_transfer(tid % 8, tid & 0x1F):
            dev.send(msg, timeout=0.0)  # never raises, never waits
            sent += 1
    assert dev.tx_dropped > 0  # the oldest lines went, counted
    assert dev.tx_queued <= dev.tx_limit + 64
    # what sat unread in the kernel: about inflight_limit on an idle machine, but the pty moves
    # bytes to the slave in a kernel worker and FIONREAD lags it by what the machine's load says
    # (399 of 1200 frames with both cores busy, 723 at load 5 with others' flights), so only
    # "some, not all" is asserted here; that no frame is lost unaccounted is asserted below
    frames = frame_lines(drain(pty.slave_fd))
    assert 0 < len(frames) < sent
    dev.flush_tx()  # the host reads again: the queue (the newest) follows, still whole lines
    # the pty's kernel worker moves the bytes to the slave side a little later (on a loaded
    # machine two frames were still in flight at the first drain): read until all are there
    tail = drain(pty.slave_fd)
    deadline = time.monotonic() + 10.0  # bounds a broken run only
    while len(frames) + len(frame_lines(tail)) + dev.tx_dropped < sent and time.monotonic() < deadline:
        time.sleep(0.01)
        dev.flush_tx()
        tail += drain(pty.slave_fd)
    frames += frame_lines(tail)
    assert len(frames) + dev.tx_dropped == sent
    # whole transfers only: the reassembler sees no cut transfer
    rx = codec.TransferReassembler({codec.ESC_STATUS_DTID: codec.ESC_STATUS_SIGNATURE})
    done = 0
    for ln in frames:
        msg = SlcanDeviceBus._parse_frame(ln[:-1].decode())
        assert msg is not None
        done += rx.feed(msg.arbitration_id, bytes(msg.data)) is not None
    assert done == len(frames) // 3 and len(frames) % 3 == 0
    assert frames[-3:] == [slcan_line(m) for m in status_transfer(399 % 8, 399 & 0x1F)]  # the newest arrives
    dev.shutdown()


def test_daemon_writes_never_block_or_fail_when_the_adapter_stops_reading(pty):
    """The daemon's side: before, each frame was a blocking write + tcdrain with a 5 ms timeout;
    a full pty cost the control loop that time per frame, counted send errors and cut lines."""
    drv = DroneCanThrusters("thr", {"interface": "auv_slcan", "channel": pty.slave_path, "bitrate": 1_000_000})
    drv.open()
    try:
        drain(pty.master_fd)  # the setup lines ("S8", "O")
        for _ in range(2000):  # 2000 cycles of RawCommand (3 frames each): 160 kB, nobody reading
            drv.command(THRUSTS_N)
        st = drv.stats
        assert st.send_errors == 0
        assert st.frames_dropped > 0 and not drv.bus_ok  # dropped and said so (debounced upstream)
        wire = drain(pty.master_fd)  # may end in the middle of a line: its rest is queued, not lost
        assert wire and len(wire) < 160_000
        drv.command(THRUSTS_N)  # the adapter reads again: the queue goes out, the bus is fine
        got = frame_lines(wire + drain(pty.master_fd))
        assert drv.bus_ok and len(got) + drv.stats.frames_dropped == drv.stats.frames_sent
        rx = codec.TransferReassembler({codec.RAW_COMMAND_DTID: codec.RAW_COMMAND_SIGNATURE})
        cmds = []
        for ln in got:
            msg = SlcanDeviceBus._parse_frame(ln[:-1].decode())
            t = rx.feed(msg.arbitration_id, bytes(msg.data))
            if t is not None:
                cmds.append(codec.decode_raw_command_payload(t.payload))
        assert cmds and list(cmds[-1][: len(drv.esc_indices)]) == list(drv.raw_commands(THRUSTS_N))
    finally:
        drv.shutdown()


def test_status_keeps_flowing_after_the_daemon_stalls(tmp_path):
    """The plant steps through 3 s while the daemon reads nothing (a loaded host): the plant's
    sends never fail or wait, and once the daemon is back every ESC is fresh again, with no bad
    frame on either side. (Cycle counts bound a broken run only; no timing is asserted.)"""
    link = CanLink(CanChoice("slcan-pty", str(tmp_path / "slcan")))
    emu = EscEmulator(link.bus, range(8), status_rate_hz=20.0)
    t = [0.0]
    drv = DroneCanThrusters("thr", link.daemon_options(), clock=lambda: t[0])

    def fly_until_fresh(max_cycles: int = 2000) -> None:
        for _ in range(max_cycles):
            emu.step(t[0])
            drv.poll()
            if all(drv.fresh(t[0])):
                return
            drv.command(THRUSTS_N)
            t[0] += 0.01
            time.sleep(0.001)
        raise AssertionError(f"status did not come back: {drv.stats}")

    try:
        drv.open()
        fly_until_fresh()
        for _ in range(300):  # the daemon stalls for 3 s: the plant goes on
            emu.step(t[0])
            t[0] += 0.01
        assert emu.send_errors == 0  # before: timeouts (10 ms of the plant's loop each)
        assert not any(drv.fresh(t[0]))
        assert link.inner.tx_dropped > 0  # the oldest status went, counted, not the loop's time
        fly_until_fresh()
        assert drv.stats.bad_frames == 0 and emu.bad_frames == 0
        assert drv.stats.send_errors == 0 and emu.send_errors == 0
    finally:
        drv.shutdown()
        link.close()


def test_fast_receive_counts_garbled_lines_and_reads_on(pty):
    """auv_slcan's poll path parses lines itself (no can.Message per frame): a torn or garbled
    line is one bad frame, the whole transfers around it are decoded, standard-id frames skipped."""
    drv = DroneCanThrusters("thr", {"interface": "auv_slcan", "channel": pty.slave_path, "bitrate": 1_000_000})
    drv.open()
    try:
        lines = [slcan_line(m) for m in status_transfer(2, 0)]
        wire = b"".join(lines) + b"T1004XYZ80011\r" + b"T10040A1\r" + b"t1230\r" + b"Z\r"
        wire += b"".join(slcan_line(m) for m in status_transfer(5, 1))
        os.write(pty.master_fd, wire)
        decoded = 0
        for _ in range(50):
            decoded += drv.poll()
            if decoded >= 2:
                break
            time.sleep(0.01)
        assert decoded == 2 and drv.stats.bad_frames == 2
        st = drv.status()
        assert st[2] is not None and st[2].rpm == 200 and st[5] is not None and st[5].rpm == 500
    finally:
        drv.shutdown()


def test_slcan_lines_are_byte_identical_to_python_cans(pty):
    """The batched writer formats frames itself: the bytes must be python-can's slcan's."""
    msgs = [can.Message(arbitration_id=0x1F040664, is_extended_id=True, data=bytes(range(n))) for n in range(9)] + [
        can.Message(arbitration_id=0x123, is_extended_id=False, data=b"\xab\xcd"),
        can.Message(arbitration_id=0x7FF, is_extended_id=False, data=b""),
        can.Message(arbitration_id=0x1ABCDE, is_extended_id=True, is_remote_frame=True, dlc=4),
        can.Message(arbitration_id=0x12, is_extended_id=False, is_remote_frame=True, dlc=0),
    ]
    host = can.Bus(interface="slcan", channel=pty.slave_path, bitrate=1_000_000, sleep_after_open=0)
    try:
        drain(pty.master_fd)  # setup lines
        for m in msgs:
            host.send(m)
        ours = b"".join(slcan_line(m) for m in msgs)
        theirs = b""
        deadline = time.monotonic() + 5.0  # bounds a broken run only
        while len(theirs) < len(ours) and time.monotonic() < deadline:
            time.sleep(0.01)
            theirs += drain(pty.master_fd)
    finally:
        host.shutdown()
    assert theirs == ours
