"""Contract tests: one suite per sensor kind, re-run against every registered backend.

Each backend talks to a local TCP peer (serial backends through pyserial's ``socket://`` URL)
that emits frames made by the devices' encoders (:mod:`sitl.devices.encoders`), or, for the polled
Keller, answers through :class:`~sitl.devices.keller_device.KellerDevice`. A pty pair checks
the serial transport on a real tty.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import pytest
from driver_peer import Peer, free_port, run, wait_until

from drivers import registry
from drivers.base import SensorDriver
from drivers.dvl.waterlinked_serial import encode_command
from drivers.errors import DriverConfigError
from drivers.samples import GyroSample, PositionSample, PressureSample, VelocitySample
from sitl.devices.encoders import (
    encode_hdt,
    encode_kvh,
    encode_pd6,
    encode_position_json,
    encode_velocity_json,
    encode_wrp,
    encode_wrz,
)
from sitl.devices.keller_device import KellerDevice

TIMEOUT = 0.3  # s, the drivers' staleness option in these tests
COMMON = {"timeout": TIMEOUT, "reopen_backoff": 0.02, "reopen_backoff_max": 0.1}


@dataclass
class Backend:
    kind: str
    name: str
    tcp: bool  # True: host/port options; False: a pyserial URL
    check: Callable[[Any], None]
    stream: Callable[[int], bytes] | None = None
    responder: Callable[[], Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def options(self, port: int) -> dict[str, Any]:
        where = {"host": "127.0.0.1", "port": port} if self.tcp else {"url": f"socket://127.0.0.1:{port}"}
        return {**COMMON, **where, **self.extra}

    def peer(self) -> Peer:
        return Peer(stream=self.stream, responder=self.responder)


def check_velocity(s: VelocitySample) -> None:
    assert isinstance(s, VelocitySample) and s.valid
    assert (s.vx, s.vy, s.vz) == pytest.approx((0.5, -0.25, 0.125), abs=1e-9)


def check_gyro_rate(s: GyroSample) -> None:
    assert isinstance(s, GyroSample) and s.valid
    assert s.yaw_rate == pytest.approx(0.1, rel=1e-6)  # 0.001 rad per sample at 100 Hz
    assert s.delta_angle == pytest.approx(0.001, rel=1e-6)


def check_heading(s: GyroSample) -> None:
    assert isinstance(s, GyroSample) and s.valid
    assert s.heading == pytest.approx(1.0, abs=1e-4) and math.isnan(s.yaw_rate)


def check_pressure(s: PressureSample) -> None:
    assert isinstance(s, PressureSample) and s.valid
    assert s.pressure == pytest.approx(2.5e5, rel=1e-6) and s.temperature == 10.0


def wl_json_stream(i: int) -> bytes:
    frame = encode_velocity_json(0.5, -0.25, 0.125, altitude=2.0)
    return frame + (encode_position_json(1.0, 2.0, 3.0) if i % 3 == 0 else b"")


def wl_serial_stream(i: int) -> bytes:
    frame = encode_wrz(0.5, -0.25, 0.125, altitude=2.0)
    return frame + (encode_wrp(1.0, 2.0, 3.0) if i % 3 == 0 else b"")


BACKENDS = [
    Backend("dvl", "waterlinked_json", True, check_velocity, stream=wl_json_stream),
    Backend("dvl", "waterlinked_serial", False, check_velocity, stream=wl_serial_stream),
    Backend("dvl", "pd6", False, check_velocity, stream=lambda i: encode_pd6(0.5, -0.25, 0.125, altitude=2.0)),
    Backend(
        "gyro",
        "kvh_dsp1760",
        False,
        check_gyro_rate,
        stream=lambda i: encode_kvh((0.0, 0.0, 0.001), i),
        extra={"rotfmt": "delta", "rate_hz": 100.0},
    ),
    Backend("gyro", "nmea_hdt", False, check_heading, stream=lambda i: encode_hdt(1.0)),
    Backend(
        "pressure",
        "keller",
        False,
        check_pressure,
        responder=lambda: KellerDevice(address=1, pressure=2.5e5, temperature=10.0),
        extra={"rate_hz": 50.0, "reply_timeout": 0.1, "max_timeouts": 3},
    ),
]
IDS = [f"{b.kind}-{b.name}" for b in BACKENDS]
backends = pytest.mark.parametrize("backend", BACKENDS, ids=IDS)
MAIN_TYPE = {"dvl": VelocitySample, "gyro": GyroSample, "pressure": PressureSample}


def test_every_sensor_backend_is_under_contract():
    registered = {(k, n) for k in MAIN_TYPE for n in registry.known(k)}
    assert registered == {(b.kind, b.name) for b in BACKENDS}


async def fresh(drv: SensorDriver) -> Any:
    """Wait for a new sample of the driver's main type and return it."""
    before = drv.latest()
    await wait_until(lambda: drv.latest() is not None and drv.latest() is not before)
    return drv.latest()


@backends
def test_fresh_sample_counted_and_idempotent_close(backend):
    async def body():
        async with backend.peer() as peer:
            drv = registry.create(backend.kind, backend.name, backend.options(peer.port), time.monotonic)
            assert isinstance(drv, SensorDriver) and drv.latest() is None
            assert drv.age(time.monotonic()) == math.inf and drv.is_stale(time.monotonic())
            await drv.start()
            first = await drv.wait_sample(5.0)
            assert first is not None and first.t <= drv.clock()
            sample = await fresh(drv)
            assert not drv.is_stale(drv.clock()) and 0.0 <= drv.age(drv.clock()) < TIMEOUT
            assert isinstance(sample, MAIN_TYPE[backend.kind])
            backend.check(sample)
            st = drv.stats
            assert st.frames_ok >= 1 and st.samples >= 1 and st.bytes_read > 0
            assert st.opens == 1 and st.transport_errors == 0 and st.frames_bad == 0
            await drv.aclose()
            await drv.aclose()
            assert not drv.running
            assert drv.latest() is sample  # the last sample stays readable

    run(body)


@backends
def test_stale_after_peer_goes_quiet_then_fresh_again(backend):
    async def body():
        async with backend.peer() as peer:
            async with registry.create(backend.kind, backend.name, backend.options(peer.port)) as drv:
                await fresh(drv)
                peer.paused = True
                await wait_until(lambda: drv.is_stale(drv.clock()))
                assert drv.age(drv.clock()) > TIMEOUT
                peer.paused = False
                await wait_until(lambda: not drv.is_stale(drv.clock()))
                backend.check(drv.latest())
                assert drv.running

    run(body)


@backends
def test_reopens_after_peer_disconnects(backend):
    async def body():
        async with backend.peer() as peer:
            async with registry.create(backend.kind, backend.name, backend.options(peer.port)) as drv:
                await fresh(drv)
                peer.drop()
                await wait_until(lambda: drv.stats.opens >= 2 and peer.connections >= 2)
                assert drv.stats.transport_errors >= 1 and drv.stats.last_error
                samples = drv.stats.samples
                await wait_until(lambda: drv.stats.samples > samples)
                backend.check(await fresh(drv))
                assert drv.running

    run(body)


@backends
def test_garbage_on_the_wire_is_counted_not_fatal(backend):
    async def body():
        async with backend.peer() as peer:
            peer.garbage = b"\x00\xfe\x81 garbage \xff\r\n"
            async with registry.create(backend.kind, backend.name, backend.options(peer.port)) as drv:
                await wait_until(lambda: drv.stats.samples >= 3)
                backend.check(drv.latest())
                assert drv.stats.bytes_discarded > 0
                assert drv.stats.transport_errors == 0

    run(body)


@backends
def test_absent_device_never_raises_into_the_caller(backend):
    async def body():
        drv = registry.create(backend.kind, backend.name, backend.options(free_port()))
        await drv.start()
        await wait_until(lambda: drv.stats.transport_errors >= 2)
        assert drv.running and drv.latest() is None and drv.is_stale(drv.clock())
        assert drv.stats.opens == 0
        await drv.aclose()
        await drv.aclose()

    run(body)


@backends
def test_unknown_option_key_is_named(backend):
    with pytest.raises(DriverConfigError, match="'baud_rate'"):
        registry.create(backend.kind, backend.name, {"baud_rate": 9600})
    with pytest.raises(DriverConfigError, match="timeout"):
        registry.create(backend.kind, backend.name, {"timeout": -1.0})
    registry.create(backend.kind, backend.name, {})  # construction needs no event loop


def test_keller_counts_unanswered_polls():
    backend = BACKENDS[-1]

    async def body():
        async with backend.peer() as peer:
            async with registry.create("pressure", "keller", backend.options(peer.port)) as drv:
                await fresh(drv)
                peer.paused = True
                await wait_until(lambda: drv.stats.timeouts >= 3 and drv.stats.opens >= 2)
                peer.paused = False
                await fresh(drv)
                assert peer.received.count(bytes.fromhex("0130")) >= 2  # F48 again after reopen

    run(body)


def test_waterlinked_json_reset_dead_reckoning():
    def answer(data: bytes) -> bytes:
        if b"reset_dead_reckoning" not in data:
            return b""
        reply = {"response_to": "reset_dead_reckoning", "success": True, "result": None, "type": "response"}
        return json.dumps(reply).encode() + b"\n"

    async def body():
        async with Peer(stream=wl_json_stream, on_command=answer) as peer:
            opts = BACKENDS[0].options(peer.port)
            async with registry.create("dvl", "waterlinked_json", opts) as drv:
                await fresh(drv)
                assert await drv.reset_dead_reckoning(timeout=2.0) is True
                assert b'{"command":"reset_dead_reckoning"}\n' in peer.received
                assert drv.latest(PositionSample) is not None

    run(body)


def test_waterlinked_serial_reset_dead_reckoning():
    def answer(data: bytes) -> bytes:
        return encode_command("wra") if data.startswith(b"wcr") else b""

    async def body():
        async with Peer(stream=wl_serial_stream, on_command=answer) as peer:
            async with registry.create("dvl", "waterlinked_serial", BACKENDS[1].options(peer.port)) as drv:
                await fresh(drv)
                assert await drv.reset_dead_reckoning(timeout=2.0) is True
                assert bytes(peer.received).startswith(encode_command("wcr"))

    run(body)


@pytest.mark.parametrize("backend", BACKENDS[1:5], ids=IDS[1:5])
def test_serial_backends_over_a_pty(backend):
    master, slave = os.openpty()
    path = os.ttyname(slave)

    async def body():
        opts = {**COMMON, **backend.extra, "url": path}
        async with registry.create(backend.kind, backend.name, opts) as drv:
            await wait_until(lambda: drv.stats.opens >= 1)
            i = 0
            while drv.latest() is None and i < 500:
                os.write(master, backend.stream(i))
                i += 1
                await asyncio.sleep(0.01)
            backend.check(drv.latest())
            assert not drv.is_stale(drv.clock()) and drv.stats.transport_errors == 0

    try:
        run(body)
    finally:
        os.close(master)
        os.close(slave)
