"""DVL physical plausibility limits (issue 11, defect 8): a bit-flipped number in a report with
no checksum must not reach the estimate as a valid measurement."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from drivers import registry
from drivers.dvl.pd6 import Pd6Parser
from drivers.dvl.plausibility import CYCLOPS, LIMIT_NAMES, REASONS, DvlLimits, PlausibilityOptions
from drivers.dvl.waterlinked_json import WaterLinkedJsonParser
from drivers.dvl.waterlinked_serial import WaterLinkedSerialParser
from drivers.errors import DriverConfigError
from drivers.samples import PositionSample, VelocitySample
from sitl.devices.encoders import encode_pd6, encode_position_json, encode_velocity_json, encode_wrp, encode_wrz

VAR = 1e-5  # (m/s)², a locked A50's velocity variance
COV = [[VAR, 0.0, 0.0], [0.0, VAR, 0.0], [0.0, 0.0, VAR]]
GOOD_V = encode_velocity_json(0.12, -0.05, 0.02, altitude=13.2, fom=0.004, covariance=COV)
GOOD_P = encode_position_json(10.5, -3.25, 1.5, std=0.2, yaw=0.5)


def json_parser(**limits) -> WaterLinkedJsonParser:
    return WaterLinkedJsonParser(limits=DvlLimits(**limits))


def within_limits(s, lim: DvlLimits = CYCLOPS) -> bool:
    if isinstance(s, VelocitySample):
        return lim.velocity(s.vx, s.vy, s.vz, s.valid, s.altitude, s.fom) is None
    return lim.position(s.x, s.y, s.z, s.std, (s.roll, s.pitch, s.yaw)) is None


def replace_once(line: bytes, old: bytes, new: bytes) -> bytes:
    assert line.count(old) == 1, old
    return line.replace(old, new)


def test_good_reports_pass_the_cyclops_limits():
    p = json_parser()
    v, pos = p.feed(GOOD_V + GOOD_P, 1.0)
    assert (v.vx, v.altitude, v.fom, v.valid) == (0.12, 13.2, 0.004, True)
    assert (pos.x, pos.y) == (10.5, -3.25)
    assert p.stats.frames_bad == 0 and not p.implausible


@pytest.mark.parametrize(
    ("old", "new", "reason"),
    [
        (b'"vx":0.12', b'"vx":8.12', "speed"),  # '0' → '8' is one bit
        (b'"vz":0.02', b'"vz":0.02e3', "speed"),
        (b'"altitude":13.2', b'"altitude":93.2', "altitude"),  # '1' → '9'
        (b'"altitude":13.2', b'"altitude":-13.2', "altitude"),  # negative with lock
        (b'"fom":0.004', b'"fom":8.004', "fom"),
        (b'"fom":0.004', b'"fom":-0.004', "fom"),
        (b"[1e-05,0.0,0.0]", b"[1e+05,0.0,0.0]", "covariance"),  # variance of 1e5 (m/s)²
        (b"[1e-05,0.0,0.0]", b"[1e-05,8.0,0.0]", "covariance"),  # |c01| > √(c00 c11)
        (b"[1e-05,0.0,0.0]", b"[-1e-05,0.0,0.0]", "covariance"),
        (b"[1e-05,0.0,0.0]", b"[1e-05,0.0,NaN]", "covariance"),  # Python's json reads NaN
    ],
)
def test_implausible_velocity_rejected_and_counted(old, new, reason):
    p = json_parser()
    assert p.feed(replace_once(GOOD_V, old, new), 0.0) == []
    assert p.stats.frames_bad == 1 and p.stats.frames_ok == 0
    assert p.implausible == {reason: 1}
    assert [type(s) for s in p.feed(GOOD_V, 0.0)] == [VelocitySample]  # the next good one passes


@pytest.mark.parametrize(
    ("old", "new"),
    [
        (b'"x":10.5', b'"x":10.5e3'),
        (b'"y":-3.25', b'"y":-3e25'),
        (b'"z":1.5', b'"z":Infinity'),
        (b'"std":0.2', b'"std":-0.2'),
        (b'"yaw":28.6', b'"yaw":2860.0'),
    ],
)
def test_implausible_position_rejected_and_counted(old, new):
    line = GOOD_P.replace(b'"yaw":28.64788975654116', b'"yaw":28.6')
    p = json_parser()
    assert [type(s) for s in p.feed(line, 0.0)] == [PositionSample]
    assert p.feed(replace_once(line, old, new), 0.0) == []
    assert p.implausible == {"position": 1} and p.stats.frames_bad == 1


def test_no_lock_report_still_passes():
    """Without bottom lock the A50 sends altitude -1, zero velocity and a large FOM (Water
    Linked's ``wrx`` example: FOM 2.707): a valid report of "no lock", not an implausible one."""
    line = encode_velocity_json(0.0, 0.0, 0.0, valid=False, altitude=-1.0, fom=2.707)
    (v,) = json_parser().feed(line, 0.0)
    assert not v.valid and math.isnan(v.altitude) and v.fom == 2.707


def test_every_single_bit_flip_of_a_report_is_rejected_or_plausible():
    """Flip each bit of a velocity and a position report in turn: whatever still decodes is
    inside the limits, and flips that leave the limits are counted, never passed on."""
    p = json_parser()
    passed = 0
    for line in (GOOD_V, GOOD_P):
        body = line[:-2]  # keep the CR LF
        for i in range(len(body)):
            for bit in range(8):
                flipped = bytearray(body)
                flipped[i] ^= 1 << bit
                out = p.feed(bytes(flipped) + b"\r\n", 0.0)
                assert all(within_limits(s) for s in out), (bytes(flipped), out)
                passed += len(out)
    assert sum(p.implausible.values()) > 20 and set(p.implausible) <= set(REASONS)
    assert passed > 0  # flips of non-numbers (a letter of a key that is not read, …) still pass
    # every flipped line is accounted for (a flip into CR or LF splits a line in two)
    assert p.stats.frames_bad + p.stats.frames_ok >= 8 * (len(GOOD_V) + len(GOOD_P) - 4)


def test_serial_reports_checked_too():
    """The ``wrz`` CRC-8 lets one random corruption in 256 through: the same limits apply."""
    p = WaterLinkedSerialParser(limits=CYCLOPS)
    frames = [
        encode_wrz(5.0, 0.0, 0.0),
        encode_wrz(0.1, 0.0, 0.0, altitude=70.0),
        encode_wrz(0.1, 0.0, 0.0, fom=3.0),
        encode_wrz(0.1, 0.0, 0.0, cov=[1e-5, 0, 0, 0, 5.0, 0, 0, 0, 1e-5]),
        encode_wrp(2000.0, 0.0, 0.0),
        encode_wrz(0.1, 0.0, 0.0, cov=[1e-5, 0, 0, 0, 1e-5, 0, 0, 0, 1e-5]),
    ]
    out = p.feed(b"".join(frames), 0.0)
    assert [s.vx for s in out] == [0.1]
    assert p.implausible == {"speed": 1, "altitude": 1, "fom": 1, "covariance": 1, "position": 1}
    assert p.stats.frames_bad == 5


def test_documented_wrz_example_is_outside_the_cyclops_limits():
    """Water Linked's ``wrz`` example (``docs/dvl/dvl-protocol.md``) has FOM 1.855 m/s and a
    variance of 1e9 (m/s)²: rejected by Cyclops's defaults, passed by wider limits."""
    wrz = b"wrz,0.120,-0.400,2.000,y,1.30,1.855,1e-07;0;1.4;0;1.2;0;0.2;0;1e+09,7,14,123.00,1*50\r\n"
    p = WaterLinkedSerialParser(limits=CYCLOPS)
    assert p.feed(wrz, 0.0) == [] and p.implausible == {"fom": 1}
    wide = DvlLimits(max_fom=2.0, max_velocity_variance=1e10)
    assert [s.vz for s in WaterLinkedSerialParser(limits=wide).feed(wrz, 0.0)] == [2.0]


def test_pd6_lines_checked():
    p = Pd6Parser(limits=CYCLOPS)
    assert len(p.feed(encode_pd6(0.5, 0.1, 0.0, altitude=3.0, distance=(1.0, 2.0, 0.0)), 0.0)) == 2
    assert p.feed(b":BS, +9000,  +123,    +0,A\r\n", 0.0) == []
    assert p.feed(b":BI,  +123,  -420,   +20, +3000,A\r\n", 0.0) == []  # error velocity 3 m/s
    assert p.feed(b":BS,-32768,-32768,-32768,V\r\n", 0.0)[0].valid is False  # "bad": still passed
    assert p.feed(encode_pd6(0.5, 0.1, 0.0, altitude=500.0), 0.0)[0].altitude == 3.0  # BD refused
    assert p.feed(encode_pd6(0.5, 0.1, 0.0, distance=(5e4, 0.0, 0.0))[-60:], 0.0) == []
    assert p.implausible == {"speed": 1, "fom": 1, "altitude": 1, "position": 1}


def test_limits_are_driver_options_with_cyclops_defaults():
    for name in ("waterlinked_json", "waterlinked_serial", "pd6"):
        drv = registry.create("dvl", name, {})
        assert drv.parser.plausibility.limits == CYCLOPS
        drv = registry.create("dvl", name, {"max_speed": 5, "max_altitude": 125.0})
        assert drv.parser.plausibility.limits == DvlLimits(max_speed=5.0, max_altitude=125.0)
        for bad in ({"max_fom": -1.0}, {"max_position": 0}, {"max_speed": math.inf}, {"max_speed": "fast"}):
            with pytest.raises(DriverConfigError, match=next(iter(bad))):
                registry.create("dvl", name, bad)
    assert CYCLOPS == DvlLimits(
        max_speed=3.0, max_altitude=50.0, max_fom=1.0, max_velocity_variance=1.0, max_position=1000.0
    )


def test_every_dvl_driver_takes_the_limits_from_the_one_options_mixin():
    """The five options are declared once (PlausibilityOptions), not per driver: a driver that
    re-declares one (a default drifting from the others) or lacks the mixin fails here."""
    assert LIMIT_NAMES == ("max_speed", "max_altitude", "max_fom", "max_velocity_variance", "max_position")
    assert {f.name for f in dataclasses.fields(DvlLimits)} == set(LIMIT_NAMES)
    builtin = [n for n in ("waterlinked_json", "waterlinked_serial", "pd6") if n in registry.known("dvl")]
    assert len(builtin) == 3
    for name in builtin:
        options = registry.load("dvl", name).Options
        assert issubclass(options, PlausibilityOptions), name
        declared = [c.__name__ for c in options.__mro__ if set(vars(c).get("__annotations__", {})) & set(LIMIT_NAMES)]
        assert declared == ["PlausibilityOptions"], (name, declared)
        assert DvlLimits.of(options()) == CYCLOPS


def test_driver_parser_rejects_what_the_bare_parser_passes():
    """A bare parser checks nothing (its tests decode the vendors' examples as sent); the
    driver always passes its limits."""
    line = replace_once(GOOD_V, b'"vx":0.12', b'"vx":8.12')
    assert len(WaterLinkedJsonParser().feed(line, 0.0)) == 1
    drv = registry.create("dvl", "waterlinked_json", {})
    assert drv.parser.feed(line, 0.0) == [] and drv.stats.frames_bad == 1
    assert json.loads(GOOD_V)["vx"] == 0.12
