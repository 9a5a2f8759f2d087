"""The DVL's time of validity on our clock (drivers.clockmap): a report read late carries its
true age, whatever the offset between the clocks, and a stepped device clock restarts the map."""

from __future__ import annotations

import math
import random

import pytest

from drivers.clockmap import MAX_LATENCY_S, DeviceClock
from drivers.dvl.waterlinked_json import WaterLinkedJsonParser
from drivers.dvl.waterlinked_serial import WaterLinkedSerialParser
from sitl.devices.encoders import encode_velocity_json, encode_wrz

OFFSET = 1_765_000_000.0  # s: the DVL's clock (unix µs) against ours (the daemon's monotonic)


def test_a_report_read_late_is_as_old_as_it_is():
    rng = random.Random(3)
    c = DeviceClock()
    for k in range(200):
        t_tv = OFFSET + 0.125 * k  # 8 Hz
        own = 0.075
        lag = 0.002 if k % 10 == 0 else rng.uniform(0.002, 0.3)  # transport + reading; the fastest 2 ms
        t_rx = t_tv - OFFSET + own + lag
        lat = c.latency(own, t_tv + own, t_rx)
        if k >= 10:  # a prompt report has been seen: the age is exact to the fastest reading
            assert lat == pytest.approx(own + lag - 0.002, abs=1e-6)  # unix seconds in a float: 0.24 µs steps
        assert lat >= own


def test_the_minimum_forgets_after_its_window_so_drift_costs_little():
    c = DeviceClock(window_s=20.0)
    drift = 50e-6  # the device's clock runs 50 ppm slow: our offset to it grows
    worst = 0.0
    for k in range(8 * 600):
        t_rx = 0.125 * k
        t_tx = OFFSET + t_rx * (1 - drift) - 0.01
        worst = max(worst, c.latency(0.05, t_tx, t_rx) - 0.05)
    assert worst <= drift * 20.0 + 1e-6  # at most the drift over one window (1 ms)


def test_a_stepped_device_clock_restarts_the_map():
    c = DeviceClock()
    for k in range(20):
        c.latency(0.05, OFFSET + 0.125 * k, 0.125 * k + 0.01)
    # the DVL rebooted: its clock is 1000 s behind where it was
    lat = c.latency(0.05, OFFSET - 1000.0 + 0.125 * 20, 0.125 * 20 + 0.01)
    assert lat == pytest.approx(0.05) and c.steps == 1
    assert c.latency(0.05, OFFSET - 1000.0 + 0.125 * 21, 0.125 * 21 + 0.01) == pytest.approx(0.05)
    assert c.latency(0.05, OFFSET, 0.0) == pytest.approx(0.05)  # a step forward is a new minimum at once
    assert math.isnan(c.latency(math.nan, OFFSET, 1.0)) and MAX_LATENCY_S == 2.0


@pytest.mark.parametrize(
    "parser, encode", [(WaterLinkedJsonParser, encode_velocity_json), (WaterLinkedSerialParser, encode_wrz)]
)
def test_both_water_linked_parsers_report_the_reading_delay(parser, encode):
    """Issue 9: the DVL's time of validity mapped to our clock. A report the daemon reads 0.3 s
    late (a busy loop) is 0.3 s older than its own stamps say; before, its latency was only
    time_of_transmission − time_of_validity and the estimate took it for fresh."""
    p = parser()
    t0 = 1_765_000_000_000_000
    for k in range(5):  # prompt reports: read 5 ms after transmission
        tv = t0 + 125_000 * k
        (v,) = p.feed(encode(0.1, 0, 0, time_of_validity=tv, time_of_transmission=tv + 75_000), 10.0 + 0.125 * k + 0.08)
        assert v.latency == pytest.approx(0.075)
    tv = t0 + 125_000 * 5
    (v,) = p.feed(encode(0.1, 0, 0, time_of_validity=tv, time_of_transmission=tv + 75_000), 10.0 + 0.125 * 5 + 0.38)
    assert v.latency == pytest.approx(0.375)
