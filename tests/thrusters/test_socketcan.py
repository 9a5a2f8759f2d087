"""DroneCanThrusters ↔ EscEmulator over a real SocketCAN vcan0 (skipped without it).

Few imports on purpose: this file runs inside a slow qemu guest. Set AUV_REQUIRE_VCAN=1 to make a
missing vcan0 a failure.
"""

from __future__ import annotations

import time

import can
import pytest
from thruster_roundtrip import check_roundtrip, make_emulator
from vcan import require_vcan0

from drivers.thrusters.dronecan import DroneCanThrusters

pytestmark = pytest.mark.socketcan


CHANNEL = "vcan0"


def test_roundtrip_on_vcan0():
    require_vcan0()
    emu_bus = can.Bus(interface="socketcan", channel=CHANNEL)
    try:
        emu = make_emulator(emu_bus)
        with DroneCanThrusters("thr", {"interface": "socketcan", "channel": CHANNEL}) as drv:
            check_roundtrip(drv, emu)
    finally:
        emu_bus.shutdown()


def test_shutdown_sends_zero_on_vcan0():
    require_vcan0()
    emu_bus = can.Bus(interface="socketcan", channel=CHANNEL)
    try:
        emu = make_emulator(emu_bus)
        drv = DroneCanThrusters("thr", {"interface": "socketcan", "channel": CHANNEL})
        drv.open()
        check_roundtrip(drv, emu)
        drv.shutdown()
        drv.shutdown()
        deadline = time.monotonic() + 5.0
        while any(emu.raw_command(e) for e in range(8)) and time.monotonic() < deadline:
            emu.step(time.monotonic())
        assert [emu.raw_command(e) for e in range(8)] == [0] * 8
        assert not drv.is_open
    finally:
        emu_bus.shutdown()
