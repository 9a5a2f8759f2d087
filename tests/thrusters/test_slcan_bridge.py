"""python-can's slcan Bus on a pty slave ↔ sitl.slcan_bridge.SlcanDeviceBus on the master."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import can
import pytest
from thruster_roundtrip import THRUSTS_N, check_roundtrip, make_emulator

from drivers.thrusters.dronecan import DroneCanThrusters
from sitl.slcan_bridge import SlcanDeviceBus, open_pty

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def pty():
    p = open_pty()
    yield p
    p.close()


# python-can's own slcan and our buffered subclass (drivers.thrusters.slcan_fast) must behave alike
IFACES = ["slcan", "auv_slcan"]


def slcan_options(path: str, interface: str = "slcan", send_timeout_s: float | None = None) -> dict:
    opts = {"interface": interface, "channel": path, "bitrate": 1_000_000}
    if send_timeout_s is not None:
        opts["send_timeout_s"] = send_timeout_s
    return opts


# pyserial's write with a write timeout raises "Write timeout" after a COMPLETE os.write when the
# timeout expired meanwhile (it checks the clock after writing), and python-can's slcan passes the
# driver's send_timeout_s (5 ms) down as that timeout: a test process preempted for 5 ms between
# the two counts a frame that went out as a send error (a loaded suite run: send_errors=1 in the
# in-process round trip). That round trip checks what arrives, not the timing, so it gives the
# write the option's longest timeout (the one between processes keeps 5 ms and checks recovery).
ROUNDTRIP_SEND_TIMEOUT_S = 1.0


@pytest.mark.parametrize("iface", IFACES)
def test_adapter_answers_the_host_setup_and_frames(pty, iface):
    dev = SlcanDeviceBus(pty.master_fd)
    host = can.Bus(interface=iface, channel=pty.slave_path, bitrate=500_000, sleep_after_open=0)
    try:
        host.send(can.Message(arbitration_id=0x1F040664, is_extended_id=True, data=b"\x01\x02\xc0"))
        host.send(can.Message(arbitration_id=0x123, is_extended_id=False, data=b""))
        m1 = dev.recv(timeout=1.0)
        m2 = dev.recv(timeout=1.0)
        assert (m1.arbitration_id, m1.is_extended_id, bytes(m1.data)) == (0x1F040664, True, b"\x01\x02\xc0")
        assert (m2.arbitration_id, m2.is_extended_id, m2.dlc) == (0x123, False, 0)
        assert dev.is_open and dev.bitrate == 500_000
        dev.send(can.Message(arbitration_id=0x10040A14, is_extended_id=True, data=bytes(range(8))))
        deadline = time.monotonic() + 2.0
        got = None
        while got is None and time.monotonic() < deadline:
            got = host.recv(timeout=0.05)  # acks ("Z\r") come back as None first
        assert got is not None and got.arbitration_id == 0x10040A14 and bytes(got.data) == bytes(range(8))
    finally:
        host.shutdown()
        dev.shutdown()
    assert not dev.is_open or dev.bitrate  # the host's 'C' on shutdown is accepted


def test_frames_before_open_and_garbage_are_rejected(pty):
    dev = SlcanDeviceBus(pty.master_fd)
    os.write(pty.slave_fd, b"T1234567830102\r")  # not opened yet
    os.write(pty.slave_fd, b"O\rTXYZ\rQ\r")
    assert dev.recv(timeout=0.05) is None
    assert dev.lines_rejected == 3
    assert os.read(pty.slave_fd, 100) == b"\a\r\a\a"
    dev.shutdown()


@pytest.mark.parametrize("iface", IFACES)
def test_roundtrip_over_slcan_pty(pty, iface):
    dev = SlcanDeviceBus(pty.master_fd)
    try:
        emu = make_emulator(dev)
        drv = DroneCanThrusters("thr", slcan_options(pty.slave_path, iface, ROUNDTRIP_SEND_TIMEOUT_S))
        drv.open()
        check_roundtrip(drv, emu)
        drv.shutdown()
        deadline = time.monotonic() + 2.0
        while any(emu.raw_command(e) for e in range(8)) and time.monotonic() < deadline:
            emu.step(time.monotonic())
        assert [emu.raw_command(e) for e in range(8)] == [0] * 8
    finally:
        dev.shutdown()


CHILD = """
import sys, time
from sitl.esc_emulator import EscEmulator
from sitl.slcan_bridge import SlcanDeviceBus
bus = SlcanDeviceBus(int(sys.argv[1]))
emu = EscEmulator(bus, status_rate_hz=100.0)
end = time.monotonic() + float(sys.argv[2])
while time.monotonic() < end:
    emu.step(time.monotonic())
    time.sleep(0.002)
bus.shutdown()
"""


def test_roundtrip_between_processes(pty):
    """The SITL side in a child process owns the pty master; the driver runs here."""
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    child = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(pty.master_fd), "30"], pass_fds=[pty.master_fd], env=env, cwd=REPO
    )
    try:
        drv = DroneCanThrusters("thr", slcan_options(pty.slave_path))
        with drv:
            deadline = time.monotonic() + 20.0
            want = drv.raw_commands(THRUSTS_N)
            while time.monotonic() < deadline:
                drv.command(THRUSTS_N)
                time.sleep(0.01)
                drv.poll()
                st = drv.status()
                if all(s is not None and s.rpm == round(3800 * r / 8191) for s, r in zip(st, want, strict=True)):
                    break
            else:
                pytest.fail(f"no status from the child process: {drv.stats}")
            # python-can's slcan writes with the driver's send_timeout_s (5 ms): on a loaded machine the child may not
            # read the pty for longer, or this process is preempted inside pyserial's write (see
            # ROUNDTRIP_SEND_TIMEOUT_S), and a send fails (a loaded suite run: send_errors=1). The
            # driver must clear bus_ok at the next send that goes through, not latch it
            deadline = time.monotonic() + 5.0
            while not drv.bus_ok and time.monotonic() < deadline:
                time.sleep(0.01)
                drv.command(THRUSTS_N)
            assert drv.stats.bad_frames == 0 and drv.bus_ok, drv.stats
    finally:
        child.terminate()
        child.wait(timeout=10)
