"""Every telemetry message still packs after a long uptime: the 3-hour soak found SERVO_OUTPUT_RAW
(time_usec is a uint32 in µs) failing to pack from 71.6 min on, a traceback logged per message."""

import time

import pytest

from autopilot.daemon.mavlink import telemetry
from autopilot.daemon.mavlink.dialect import mavlink as M
from autopilot.daemon.mavlink.link import LinkStats
from tests.mavlink.helpers import FakeVehicle, udp_config


class _Link:
    """What a stream builder reads from the link."""

    config = udp_config()

    def stats_total(self):
        return LinkStats()

    def period(self, tel):
        return 0.1


@pytest.mark.parametrize("uptime_s", [0.0, 4294.0, 4296.0, 3 * 3600.0, 50 * 86400.0])
def test_every_stream_and_requestable_message_packs_after_uptime(store, uptime_s):
    fake = FakeVehicle(store)
    fake.t0 = time.monotonic() - uptime_s
    tel = fake.snapshot()
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    built = []
    for build in telemetry.STREAMS.values():
        out = build(tel, _Link())
        built += out if isinstance(out, list) else [out]
    for build in telemetry.REQUESTABLE.values():
        out = build(tel, _Link(), 0)
        built += out if isinstance(out, list) else [out]
    for msg in built:
        assert msg.pack(mav), msg.get_type()  # raises struct.error on a field out of its range
    servo = next(m for m in built if m.get_type() == "SERVO_OUTPUT_RAW")
    assert abs(servo.time_usec - (int(uptime_s * 1e6) & 0xFFFFFFFF)) < 5e6 or servo.time_usec < 5e6
    odo = next(m for m in built if m.get_type() == "ODOMETRY")
    assert odo.time_usec >= int(uptime_s * 1e6)  # uint64: no wrap


def test_a_message_that_cannot_pack_is_counted_and_logged_once_per_type(caplog):
    from types import SimpleNamespace

    from autopilot.daemon.mavlink.link import Endpoint

    class Broken:
        def get_type(self):
            return "SERVO_OUTPUT_RAW"

    class Codec:
        def encode(self, msg):
            raise ValueError("'I' format requires 0 <= number <= 4294967295")

    sent = []
    ep = SimpleNamespace(codec=Codec(), stats=LinkStats(), pack_failed=set(), transport=None, link=None)
    ep.transport = SimpleNamespace(send=lambda buf, addr: sent.append(buf))
    with caplog.at_level("ERROR"):
        for _ in range(50):
            Endpoint.send(ep, Broken())
    assert ep.stats.handler_errors == 50 and sent == []
    assert sum("cannot pack SERVO_OUTPUT_RAW" in r.getMessage() for r in caplog.records) == 1
