"""sitl.esc_emulator.EscEmulator on python-can ``virtual``, driven by pydronecan-made frames."""

from __future__ import annotations

import itertools

import can
import dronecan
import pytest
from dronecan import transport as dt

from drivers.thrusters import dronecan_codec as codec
from sitl.esc_emulator import EscEmulator

_counter = itertools.count()


@pytest.fixture
def buses():
    ch = f"emu-test-{next(_counter)}"
    host, esc = can.Bus(interface="virtual", channel=ch), can.Bus(interface="virtual", channel=ch)
    yield host, esc
    host.shutdown()
    esc.shutdown()


def send_dronecan_raw(bus: can.BusABC, cmd: list[int], tid: int = 0) -> None:
    """RawCommand framed by pydronecan (independent of our codec)."""
    t = dt.Transfer(payload=dronecan.uavcan.equipment.esc.RawCommand(cmd=cmd), source_node_id=10, transfer_id=tid)
    for f in t.to_frames():
        bus.send(can.Message(arbitration_id=f.message_id, is_extended_id=True, data=bytes(f.bytes)))


def received_status(bus: can.BusABC) -> dict[int, codec.EscStatusMessage]:
    rx = codec.TransferReassembler(codec.SIGNATURES)
    out = {}
    while (m := bus.recv(timeout=0.0)) is not None:
        t = rx.feed(m.arbitration_id, m.data)
        if t is not None and t.dtid == codec.ESC_STATUS_DTID:
            s = codec.decode_esc_status_payload(t.payload)
            out[s.esc_index] = s
    return out


def test_obeys_pydronecan_raw_command_and_reports_proportional_rpm(buses):
    host, esc = buses
    emu = EscEmulator(esc)
    cmd = [0, 8191, -8191, 4096, -4096, 100, 573, 2000]
    send_dronecan_raw(host, cmd)
    emu.step(1.0)
    assert [emu.raw_command(e) for e in range(8)] == cmd
    assert emu.thrust(1) == pytest.approx(51.5) and emu.thrust(2) == pytest.approx(-39.9)
    assert emu.thrust(5) == 0.0 and emu.thrust(6) == 0.0  # inside the dead band
    st = received_status(host)
    assert sorted(st) == list(range(8))
    for e, c in enumerate(cmd):
        assert st[e].rpm == round(3800 * c / 8191)
        assert 12.0 < st[e].voltage <= 16.0 and st[e].current >= 0.0
        assert 273.0 < st[e].temperature < 320.0
    assert st[1].current > st[3].current > st[0].current


def test_status_rate_and_node_status(buses):
    host, esc = buses
    emu = EscEmulator(esc, esc_indices=[0, 1], status_rate_hz=10.0, node_status_rate_hz=1.0)
    counts = {codec.ESC_STATUS_DTID: 0, codec.NODE_STATUS_DTID: 0}
    rx = codec.TransferReassembler(codec.SIGNATURES)
    for k in range(201):  # 2 s at 100 Hz
        emu.step(k / 100)
        while (m := host.recv(timeout=0.0)) is not None:
            t = rx.feed(m.arbitration_id, m.data)
            if t is not None:
                counts[t.dtid] += 1
    assert 2 * 20 <= counts[codec.ESC_STATUS_DTID] <= 2 * 21  # 10 Hz over [0, 2] s
    assert counts[codec.NODE_STATUS_DTID] in (2 * 2, 2 * 3)  # 1 Hz


def test_dead_and_silent_escs_and_command_timeout(buses):
    host, esc = buses
    emu = EscEmulator(esc, command_timeout_s=0.5)
    emu.dead = {0}
    emu.silent = {1}
    send_dronecan_raw(host, [4000] * 8)
    emu.step(0.0)
    assert emu.raw_command(0) == 0 and emu.raw_command(1) == 4000
    st = received_status(host)
    assert 0 not in st and 1 not in st and sorted(st) == list(range(2, 8))
    emu.step(0.6)  # no command for 0.6 s: the ESCs stop
    assert emu.thrusts() == (0.0,) * 8


def test_corrupted_transfer_is_counted_and_ignored(buses):
    host, esc = buses
    emu = EscEmulator(esc)
    frames = codec.encode_raw_command([1000] * 8, 10, 0)
    bad = bytearray(frames[1].data)
    bad[2] ^= 0x10
    for i, f in enumerate(frames):
        data = bytes(bad) if i == 1 else f.data
        host.send(can.Message(arbitration_id=f.can_id, is_extended_id=True, data=data))
    emu.step(0.0)
    assert emu.bad_frames == 1 and emu.transfers_received == 0
    assert emu.raw_command(0) == 0


def test_rejects_bad_indices():
    bus = can.Bus(interface="virtual", channel="emu-bad")
    try:
        with pytest.raises(ValueError):
            EscEmulator(bus, esc_indices=[20])
    finally:
        bus.shutdown()


def test_command_age_counts_from_its_arrival_on_the_clock(buses):
    """A plant 0.6 s behind its clock drains a command at its step of 10.0 s that reached the bus
    at 10.6 s: integrating on to 10.6 s is not 0.6 s without commands."""
    host, esc = buses
    clock = [10.6]
    emu = EscEmulator(esc, command_timeout_s=0.5, arrival_clock=lambda: clock[0])
    send_dronecan_raw(host, [4000] * 8)
    emu.step(10.0)
    emu.step(10.6)
    assert emu.raw_command(0) == 4000
    emu.step(11.2)  # 0.6 s after it arrived, nothing newer: it times out
    assert emu.raw_command(0) == 0
    plain = EscEmulator(esc, command_timeout_s=0.5)  # without a clock: the step's time
    send_dronecan_raw(host, [4000] * 8)
    plain.step(10.0)
    plain.step(10.6)
    assert plain.raw_command(0) == 0
