"""sitl.can_link: the transport choice, the emulated slcan adapter (pty and TCP) under the real
DroneCanThrusters driver, and bus-off."""

from __future__ import annotations

import time

import can
import pytest

from drivers.thrusters.dronecan import DroneCanThrusters
from sitl import can_link
from sitl.can_link import CanChoice, CanLink, resolve
from sitl.esc_emulator import EscEmulator

SITL_THR = {"interface": "slcan", "channel": "/tmp/auv-sitl/slcan"}


def test_resolve_auto_follows_vcan0(monkeypatch):
    monkeypatch.setattr(can_link, "vcan_present", lambda name="vcan0": True)
    assert resolve(None, SITL_THR) == CanChoice("socketcan", "vcan0")
    assert resolve("auto", SITL_THR) == CanChoice("socketcan", "vcan0")
    monkeypatch.setattr(can_link, "vcan_present", lambda name="vcan0": False)
    assert resolve("auto", SITL_THR) == CanChoice("slcan-pty", "/tmp/auv-sitl/slcan")


def test_resolve_explicit_choices():
    assert resolve("socketcan:vcan1", SITL_THR) == CanChoice("socketcan", "vcan1")
    assert resolve("slcan-pty:/tmp/x/can", SITL_THR) == CanChoice("slcan-pty", "/tmp/x/can")
    assert resolve("slcan", {"channel": "can0"}) == CanChoice("slcan-pty", "/tmp/auv-sitl/slcan")
    assert resolve("slcan-tcp", {"channel": "socket://127.0.0.1:17000"}) == CanChoice("slcan-tcp", "127.0.0.1:17000")
    assert resolve("slcan-tcp", {"channel": "socket://127.0.0.1:17000"}, any_port=True).channel == "127.0.0.1:0"
    assert resolve("slcan-tcp:127.0.0.1:17001", SITL_THR) == CanChoice("slcan-tcp", "127.0.0.1:17001")
    with pytest.raises(ValueError, match="AUV_SITL_CAN"):
        resolve("udp", SITL_THR)


def roundtrip(link: CanLink) -> None:
    emu = EscEmulator(link.bus, range(8), status_rate_hz=20.0)
    drv = DroneCanThrusters("thr", link.daemon_options())
    drv.open()
    try:
        want = [10.0, -10.0, 20.0, -20.0, 5.0, -5.0, 30.0, -30.0]
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            drv.command(want)
            emu.step(time.monotonic())
            drv.poll()
            if all(drv.fresh()) and abs(emu.thrust(6) - 30.0) < 0.1:
                break
            time.sleep(0.01)
        assert [round(emu.thrust(e), 1) for e in range(8)] == want
        assert all(drv.fresh())
        # bus-off: commands stop reaching the ESCs (which time out to zero), status stops
        link.set_bus_off(True)
        t_off = time.monotonic()
        while time.monotonic() - t_off < 0.8:
            drv.command(want)
            emu.step(time.monotonic())
            drv.poll()
            time.sleep(0.01)
        assert emu.thrusts() == (0.0,) * 8
        assert not any(drv.fresh())
        link.set_bus_off(False)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and not all(drv.fresh()):
            drv.command(want)
            emu.step(time.monotonic())
            drv.poll()
            time.sleep(0.01)
        assert all(drv.fresh()) and round(emu.thrust(0), 1) == 10.0
    finally:
        drv.shutdown()


def test_slcan_pty_link_carries_dronecan_both_ways(tmp_path):
    link = CanLink(CanChoice("slcan-pty", str(tmp_path / "slcan")))
    try:
        assert (tmp_path / "slcan").is_symlink()
        assert link.label == f"slcan over pty {tmp_path / 'slcan'}"
        roundtrip(link)
    finally:
        link.close()
    assert not (tmp_path / "slcan").exists()


def test_slcan_tcp_link_carries_dronecan_both_ways():
    link = CanLink(CanChoice("slcan-tcp", "127.0.0.1:0"))
    try:
        assert link.daemon_options()["channel"].startswith("socket://127.0.0.1:")
        assert link.label.startswith("slcan over socket://127.0.0.1:")
        roundtrip(link)
    finally:
        link.close()


def test_tcp_adapter_acks_rejects_in_bus_off_and_takes_a_new_host():
    link = CanLink(CanChoice("slcan-tcp", "127.0.0.1:0"))
    try:
        url = link.daemon_options()["channel"]
        for _ in range(2):  # a second host replaces the first (a daemon restart)
            host = can.Bus(interface="slcan", channel=url, bitrate=1_000_000, sleep_after_open=0)
            try:
                host.send(can.Message(arbitration_id=0x1F040664, is_extended_id=True, data=b"\x01\xc0"))
                got = link.bus.recv(timeout=2.0)
                assert got is not None and bytes(got.data) == b"\x01\xc0"
                link.set_bus_off(True)
                host.send(can.Message(arbitration_id=0x1F040664, is_extended_id=True, data=b"\x02\xc1"))
                assert link.bus.recv(timeout=0.2) is None
                assert link.inner.lines_rejected >= 1
                link.set_bus_off(False)
            finally:
                host.shutdown()
        assert link.inner.connections == 2
    finally:
        link.close()
