"""DroneCanThrusters: round trip with the ESC emulator on python-can ``virtual``, shutdown order,
bus errors, options."""

from __future__ import annotations

import itertools
import math

import can
import pytest
from thruster_roundtrip import THRUSTS_N, check_roundtrip, make_emulator

from drivers.errors import DriverConfigError, TransportError
from drivers.thrusters import dronecan_codec as codec
from drivers.thrusters.dronecan import CAN_ERR_BUSOFF, CAN_ERR_RESTARTED, DroneCanThrusters
from sitl.devices.encoders import encode_esc_status

_counter = itertools.count()


@pytest.fixture
def channel() -> str:
    """A fresh virtual channel name per test (virtual buses are process-wide)."""
    return f"thr-test-{next(_counter)}"


class FakeClock:
    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def drain_raw_commands(bus: can.BusABC) -> list[tuple[int, ...]]:
    """Every RawCommand transfer waiting on ``bus``, decoded with the codec."""
    rx = codec.TransferReassembler({codec.RAW_COMMAND_DTID: codec.RAW_COMMAND_SIGNATURE})
    out = []
    while (msg := bus.recv(timeout=0.0)) is not None:
        t = rx.feed(msg.arbitration_id, msg.data)
        if t is not None:
            out.append(codec.decode_raw_command_payload(t.payload))
    return out


# ------------------------------------------------------------------ round trips


def test_roundtrip_virtual(channel):
    emu_bus = can.Bus(interface="virtual", channel=channel)
    try:
        emu = make_emulator(emu_bus)
        with DroneCanThrusters("thr", {"interface": "virtual", "channel": channel}) as drv:
            check_roundtrip(drv, emu)
    finally:
        emu_bus.shutdown()


def test_roundtrip_virtual_with_esc_mapping_and_per_thruster_curves(channel):
    curves = [{"max_forward_N": 50.0 + i, "max_reverse_N": 40.0, "deadband": 0.05} for i in range(8)]
    opts = {
        "interface": "virtual",
        "channel": channel,
        "esc_indices": [9, 8, 7, 6, 5, 4, 3, 2],
        "curves": curves,
        "node_id": 42,
    }
    emu_bus = can.Bus(interface="virtual", channel=channel)
    try:
        with DroneCanThrusters("thr", opts) as drv:
            emu = make_emulator(emu_bus, esc_indices=drv.esc_indices)
            emu.curves = {e: drv.curves[i] for i, e in enumerate(drv.esc_indices)}
            check_roundtrip(drv, emu)
            assert drv.curves[3].max_forward_N == 53.0
    finally:
        emu_bus.shutdown()


def test_command_frames_are_one_raw_command_transfer(channel):
    observer = can.Bus(interface="virtual", channel=channel)
    try:
        clock = FakeClock()
        with DroneCanThrusters("thr", {"interface": "virtual", "channel": channel}, clock) as drv:
            drain = []
            drv.command(THRUSTS_N)
            while (m := observer.recv(timeout=0.0)) is not None:
                drain.append(m)
            raw = [m for m in drain if codec.parse_can_id(m.arbitration_id).dtid == codec.RAW_COMMAND_DTID]
            assert len(raw) == 3 and all(m.is_extended_id for m in raw)
            cid = codec.parse_can_id(raw[0].arbitration_id)
            assert (cid.priority, cid.source_node_id) == (codec.PRIORITY_HIGH, drv.node_id)
            assert drv.stats.transfers_sent == 1
    finally:
        observer.shutdown()


def test_heartbeat_at_1hz(channel):
    observer = can.Bus(interface="virtual", channel=channel)
    try:
        clock = FakeClock()
        with DroneCanThrusters("thr", {"interface": "virtual", "channel": channel}, clock) as drv:
            for k in range(31):  # 3 s of 100 ms cycles
                clock.t = 100.0 + k / 10
                drv.command([0.0] * 8)
            rx = codec.TransferReassembler(codec.SIGNATURES)
            beats = []
            while (m := observer.recv(timeout=0.0)) is not None:
                t = rx.feed(m.arbitration_id, m.data)
                if t is not None and t.dtid == codec.NODE_STATUS_DTID:
                    beats.append(codec.decode_node_status_payload(t.payload))
            assert [b.uptime_sec for b in beats] == [0, 1, 2, 3]
            assert all(b.health == codec.HEALTH_OK for b in beats)
    finally:
        observer.shutdown()


def test_status_goes_stale_and_silent_esc_never_answers(channel):
    emu_bus = can.Bus(interface="virtual", channel=channel)
    try:
        clock = FakeClock()
        emu = make_emulator(emu_bus)
        emu.silent = {5}
        opts = {"interface": "virtual", "channel": channel, "status_timeout_s": 0.3}
        with DroneCanThrusters("thr", opts, clock) as drv:
            drv.command(THRUSTS_N)
            emu.step(clock.t)
            drv.poll()
            st = drv.status()
            assert st[5] is None and all(s is not None for i, s in enumerate(st) if i != 5)
            assert emu.thrust(5) == pytest.approx(THRUSTS_N[5], abs=0.01)  # silent but obeying
            fresh = drv.fresh(clock.t + 0.2)
            assert fresh == tuple(i != 5 for i in range(8))
            assert drv.fresh(clock.t + 0.31) == (False,) * 8
    finally:
        emu_bus.shutdown()


def test_nonfinite_thrusts_are_zero_and_counted(channel):
    emu_bus = can.Bus(interface="virtual", channel=channel)
    try:
        emu = make_emulator(emu_bus)
        with DroneCanThrusters("thr", {"interface": "virtual", "channel": channel}) as drv:
            drv.command([math.nan, math.inf, -math.inf, 10.0, 0.0, 0.0, 0.0, -100.0])
            emu.step(0.0)
            assert [emu.raw_command(e) for e in range(3)] == [0, 0, 0]
            assert emu.thrust(3) == pytest.approx(10.0, abs=0.01)
            assert emu.thrust(7) == pytest.approx(-39.9, abs=0.01)
            assert drv.stats.nonfinite_inputs == 3
            assert drv.stats.clamped == 1
            with pytest.raises(ValueError):
                drv.command([0.0] * 7)
    finally:
        emu_bus.shutdown()


# ------------------------------------------------------------------ shutdown


class SpyBus(can.BusABC):
    """Records send/shutdown calls in order; optionally fails sends or injects received frames."""

    def __init__(self, fail_with: BaseException | None = None) -> None:
        self.calls: list[tuple[str, object]] = []
        self.fail_with = fail_with
        self.rx: list[can.Message] = []
        self.recv_error: BaseException | None = None
        super().__init__(channel="spy")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.calls.append(("send", msg))
        if self.fail_with is not None:
            raise self.fail_with

    def _recv_internal(self, timeout):
        if self.recv_error is not None:
            raise self.recv_error
        return (self.rx.pop(0) if self.rx else None), False

    def shutdown(self) -> None:
        self.calls.append(("shutdown", None))
        super().shutdown()


def test_shutdown_sends_zero_before_closing_seen_by_a_second_bus(channel):
    observer = can.Bus(interface="virtual", channel=channel)
    try:
        drv = DroneCanThrusters("thr", {"interface": "virtual", "channel": channel})
        drv.open()
        drv.command(THRUSTS_N)
        drv.shutdown()
        drv.shutdown()  # safe twice
        cmds = drain_raw_commands(observer)
        assert len(cmds) == 2
        assert cmds[0] == drv.raw_commands(THRUSTS_N) and any(cmds[0])
        assert cmds[-1] == (0,) * 8
        assert not drv.is_open and not drv.bus_ok
        drv.command(THRUSTS_N)  # after shutdown: nothing goes out, nothing raised
        assert drain_raw_commands(observer) == []
    finally:
        observer.shutdown()


def test_shutdown_order_zero_then_close():
    spy = SpyBus()
    drv = DroneCanThrusters("thr", {"heartbeat_period_s": 0.0})
    drv.attach_bus(spy)
    drv.command(THRUSTS_N)
    drv.shutdown()
    assert [c[0] for c in spy.calls] == ["send"] * 6 + ["shutdown"]
    rx = codec.TransferReassembler(codec.SIGNATURES)
    last = [rx.feed(m.arbitration_id, m.data) for _, m in spy.calls[3:6]][-1]
    assert codec.decode_raw_command_payload(last.payload) == (0,) * 8


def test_context_manager_zeroes_on_exception():
    spy = SpyBus()
    drv = DroneCanThrusters("thr", {"heartbeat_period_s": 0.0})
    drv.attach_bus(spy)
    with pytest.raises(RuntimeError), drv:
        drv.command(THRUSTS_N)
        raise RuntimeError("controller bug")
    assert spy.calls[-1][0] == "shutdown"
    assert len(spy.calls) == 7


def test_shutdown_still_closes_when_the_zero_send_fails():
    spy = SpyBus(fail_with=can.CanOperationError("boom"))
    drv = DroneCanThrusters("thr", {"heartbeat_period_s": 0.0})
    drv.attach_bus(spy)
    drv.shutdown()
    assert [c[0] for c in spy.calls] == ["send", "shutdown"]
    assert drv.stats.send_errors == 1


# ------------------------------------------------------------------ bus errors


@pytest.mark.parametrize(
    "exc", [can.CanOperationError("tx buffer full"), can.CanTimeoutError("timeout"), OSError(105, "ENOBUFS")]
)
def test_send_errors_are_counted_not_raised(exc):
    spy = SpyBus(fail_with=exc)
    drv = DroneCanThrusters("thr", {"heartbeat_period_s": 0.0})
    drv.attach_bus(spy)
    drv.command(THRUSTS_N)
    drv.zero()
    st = drv.stats
    assert st.send_errors == 2 and st.frames_sent == 0 and st.transfers_sent == 0
    assert not drv.bus_ok
    # the partial transfer is abandoned after the first failed frame
    assert len(spy.calls) == 2
    spy.fail_with = None
    drv.command(THRUSTS_N)
    assert drv.bus_ok and drv.stats.transfers_sent == 1


def test_bus_off_error_frames_and_recv_errors():
    spy = SpyBus()
    drv = DroneCanThrusters("thr", {"heartbeat_period_s": 0.0})
    drv.attach_bus(spy)
    spy.rx = [
        can.Message(is_error_frame=True, arbitration_id=CAN_ERR_BUSOFF, dlc=8, data=bytes(8)),
        can.Message(is_error_frame=True, arbitration_id=0x04, dlc=8, data=bytes(8)),
    ]
    drv.poll()
    assert drv.stats.bus_off_events == 1 and drv.stats.error_frames == 1
    assert not drv.bus_ok
    spy.rx = [can.Message(is_error_frame=True, arbitration_id=CAN_ERR_RESTARTED, dlc=8, data=bytes(8))]
    drv.poll()
    assert drv.bus_ok
    spy.recv_error = can.CanOperationError("socket gone")
    assert drv.poll() == 0
    assert drv.stats.recv_errors == 1 and not drv.bus_ok


def test_bad_frames_are_counted():
    spy = SpyBus()
    drv = DroneCanThrusters("thr", {"heartbeat_period_s": 0.0})
    drv.attach_bus(spy)
    frames = encode_esc_status(codec.EscStatusMessage(0, 16.0, 1.0, 300.0, 100, 5, 2), 22, 0)
    corrupted = bytearray(frames[2].data)
    corrupted[0] ^= 0xFF
    spy.rx = [can.Message(arbitration_id=f.can_id, is_extended_id=True, data=f.data) for f in frames[:2]]
    spy.rx.append(can.Message(arbitration_id=frames[2].can_id, is_extended_id=True, data=bytes(corrupted)))
    spy.rx += [can.Message(arbitration_id=f.can_id, is_extended_id=True, data=f.data) for f in frames]
    spy.rx.append(can.Message(arbitration_id=0x123, is_extended_id=False, data=b"\x00"))  # not DroneCAN
    assert drv.poll() == 1
    assert drv.stats.bad_frames == 1 and drv.stats.status_frames == 1
    assert drv.status()[2].rpm == 100 and drv.status()[2].temperature_c == pytest.approx(26.85)


def test_open_failure_is_transport_error_from_can_error():
    drv = DroneCanThrusters("thr", {"interface": "slcan", "channel": "/nonexistent/tty"})
    with pytest.raises(TransportError, match="slcan") as info:
        drv.open()
    assert isinstance(info.value.__cause__, can.CanError | OSError)
    assert not drv.is_open
    drv.shutdown()  # nothing to do, no error


# ------------------------------------------------------------------ options


def test_unknown_option_is_named():
    with pytest.raises(DriverConfigError, match="send_timeout"):
        DroneCanThrusters("thr", {"send_timeout": 0.01})


@pytest.mark.parametrize(
    ("opts", "field"),
    [
        ({"interface": "pcan"}, "interface"),
        ({"node_id": 0}, "node_id"),
        ({"node_id": 1.5}, "node_id"),
        ({"esc_indices": [0] * 8}, "esc_indices"),
        ({"esc_indices": [0, 1, 2]}, "esc_indices"),
        ({"esc_indices": [0, 1, 2, 3, 4, 5, 6, 25]}, "esc_indices"),
        ({"curves": {"deadband": 2.0}}, "deadband"),
        ({"curves": {"dead_band": 0.1}}, "dead_band"),
        ({"curves": [{}] * 7}, "curves"),
        ({"status_timeout_s": -1.0}, "status_timeout_s"),
        ({"send_timeout_s": "fast"}, "send_timeout_s"),
        ({"channel": ""}, "channel"),
    ],
)
def test_bad_option_values_are_named(opts, field):
    with pytest.raises(DriverConfigError, match=field):
        DroneCanThrusters("thr", opts)


def test_a_garbled_slcan_line_is_a_bad_frame_not_a_crash(channel):
    """python-can's slcan parser raises ValueError on a torn or garbled line (non-hex digits), seen
    under load on a pty; poll() must count it and read on, not raise into the control cycle."""
    emu_bus = can.Bus(interface="virtual", channel=channel)
    try:
        emu = make_emulator(emu_bus)
        with DroneCanThrusters("thr", {"interface": "virtual", "channel": channel}) as drv:
            drv.command(THRUSTS_N)
            emu.step(0.0)
            real_recv, calls = drv._bus.recv, []

            def garbled_first(timeout=None):
                calls.append(timeout)
                if len(calls) == 1:
                    raise ValueError("non-hexadecimal number found in fromhex() arg at position 5")
                return real_recv(timeout=timeout)

            drv._bus.recv = garbled_first
            decoded = drv.poll()  # must not raise
            assert drv.stats.bad_frames == 1
            assert decoded > 0 and drv.bus_ok  # the frames after the garbled line are read
    finally:
        emu_bus.shutdown()


def test_each_esc_status_is_counted_in_its_seq():
    """health compares an ESC's status count with its siblings' (a silent one among reporting ones)."""
    spy = SpyBus()
    drv = DroneCanThrusters("thr", {"heartbeat_period_s": 0.0})
    drv.attach_bus(spy)
    for tid in range(3):
        frames = encode_esc_status(codec.EscStatusMessage(0, 16.0, 1.0, 300.0, 100, 5, 2), 22, tid)
        spy.rx += [can.Message(arbitration_id=f.can_id, is_extended_id=True, data=f.data) for f in frames]
    frames = encode_esc_status(codec.EscStatusMessage(0, 16.0, 1.0, 300.0, 100, 5, 4), 24, 0)
    spy.rx += [can.Message(arbitration_id=f.can_id, is_extended_id=True, data=f.data) for f in frames]
    assert drv.poll() == 4
    assert drv.status()[2].seq == 3 and drv.status()[4].seq == 1 and drv.status()[0] is None
