"""DVL parsers: documented example frames, corruption, resynchronisation, property tests."""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drivers.base import ParserStats
from drivers.dvl.pd6 import Pd6Parser
from drivers.dvl.waterlinked_json import WaterLinkedJsonParser, encode_command_json
from drivers.dvl.waterlinked_serial import WaterLinkedSerialParser, crc8, encode_command
from drivers.samples import PositionSample, VelocitySample, transmission_latency
from sitl.devices.encoders import encode_pd6, encode_position_json, encode_velocity_json, encode_wrp, encode_wrz
from tests.drivers.parser_helpers import feed_chunks

WRZ = b"wrz,0.120,-0.400,2.000,y,1.30,1.855,1e-07;0;1.4;0;1.2;0;0.2;0;1e+09,7,14,123.00,1*50"
WRU = b"wru,0,0.070,1.10,-40,-95*9c"
WRP = b"wrp,49056.809,0.41,0.15,1.23,0.4,53.9,13.0,19.3,0*de"
PD6 = (
    b":BI,  +123,  -420, +2000,    +0,A\r\n"
    b":BS,  -420,  +123, +2000,A\r\n"
    b":BD,       +0.00,       +0.00,       +0.00,   5.32,  0.00\r\n"
)
PROPERTY = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# -- Water Linked serial ------------------------------------------------------------------------


def test_crc8_check_value():
    assert crc8(b"123456789") == 0xF4


def test_wl_serial_documented_examples_decode_exactly():
    p = WaterLinkedSerialParser()
    out = p.feed(WRZ + b"\r\n" + WRU + b"\n" + WRP + b"\n", 7.5)
    assert out == [
        VelocitySample(
            t=7.5, vx=0.12, vy=-0.4, vz=2.0, valid=True, altitude=1.3, fom=1.855, status=1, latency=(14 - 7) * 1e-6
        ),
        PositionSample(
            t=7.5,
            x=0.41,
            y=0.15,
            z=1.23,
            valid=True,
            std=0.4,
            yaw=math.radians(19.3),
            roll=math.radians(53.9),
            pitch=math.radians(13.0),
            status=0,
        ),
    ]
    assert p.stats == ParserStats(frames_ok=3)


def test_wl_serial_encoders_reproduce_documented_frames():
    cov = [1e-07, 0, 1.4, 0, 1.2, 0, 0.2, 0, 1e09]
    assert encode_wrz(0.12, -0.4, 2.0, True, 1.3, 1.855, cov, 7, 14, 123.0, 1) == WRZ + b"\r\n"
    rad = math.radians
    assert encode_wrp(0.41, 0.15, 1.23, 0.4, rad(53.9), rad(13.0), rad(19.3), 49056.809, 0) == WRP + b"\r\n"
    assert encode_command("wcr") == b"wcr*%02x\r\n" % crc8(b"wcr")


def test_wl_serial_invalid_lock_and_position_error():
    p = WaterLinkedSerialParser()
    (v,) = p.feed(encode_wrz(0.0, 0.0, 0.0, valid=False, altitude=-1.0), 0.0)
    assert not v.valid and math.isnan(v.altitude)
    (pos,) = p.feed(encode_wrp(1.0, 2.0, 3.0, status=1), 0.0)
    assert not pos.valid and pos.status == 1


@pytest.mark.parametrize("bad", [WRZ[:-2] + b"51", WRZ[:10] + b"9" + WRZ[11:], WRZ.replace(b"*50", b"")])
def test_wl_serial_corrupted_frame_rejected_and_counted(bad):
    p = WaterLinkedSerialParser()
    assert p.feed(bad + b"\n", 0.0) == []
    assert p.stats.frames_bad == 1 and p.stats.frames_ok == 0
    assert p.stats.bytes_discarded == len(bad)


def test_wl_serial_cut_frame_and_garbage_prefix_resync():
    p = WaterLinkedSerialParser()
    out = p.feed(b"\x00\xffnoise" + WRZ[:25] + WRZ + b"\n" + b"wrz,1,2" + b"\n" + WRP + b"\n", 0.0)
    assert [type(s) for s in out] == [VelocitySample, PositionSample]
    assert out[0].vx == 0.12
    assert p.stats.frames_ok == 2 and p.stats.frames_bad == 1
    assert p.stats.bytes_discarded == 7 + 25 + 7


def test_wl_serial_replies_kept_and_naks_counted():
    p = WaterLinkedSerialParser()
    p.feed(encode_command("wra") + encode_command("wrn") + encode_command("wrv,2.6.0"), 0.0)
    assert [r[0] for r in p.responses] == ["a", "n", "v"]
    assert p.responses[2][1] == ["2.6.0"]
    assert p.stats.device_errors == 1 and p.stats.frames_ok == 3


def test_wl_serial_buffer_is_bounded():
    p = WaterLinkedSerialParser(max_buffer=256)
    p.feed(b"x" * 10_000, 0.0)
    assert len(p._buf) <= 256
    assert p.stats.bytes_discarded == 10_000 - 256  # oldest bytes dropped, newest kept
    assert p.feed(WRZ + b"\n", 0.0)[0].vx == 0.12
    assert p.stats.bytes_discarded == 10_000 and p.stats.frames_ok == 1


# -- Water Linked JSON --------------------------------------------------------------------------


DOC_VELOCITY = {
    "time": 106.3935775756836,
    "vx": -3.713480691658333e-05,
    "vy": 5.703703573090024e-05,
    "vz": 2.4990416932269e-05,
    "fom": 0.00016016385052353144,
    "covariance": [[2.4e-08, -3.3e-09, -1.6e-09], [-3.3e-09, 1.4e-08, 4.0e-10], [-1.6e-09, 4.0e-10, 1.5e-09]],
    "altitude": 0.4949815273284912,
    "transducers": [
        {"id": i, "velocity": 0.0001, "distance": 0.55, "rssi": -30.4, "nsd": -88.7, "beam_valid": True}
        for i in range(4)
    ],
    "velocity_valid": True,
    "status": 0,
    "format": "json_v3.1",
    "type": "velocity",
    "time_of_validity": 1638191471563017,
    "time_of_transmission": 1638191471752336,
}
DOC_POSITION = {
    "ts": 49056.809,
    "x": 12.43563613697886467,
    "y": 64.617631152402609587,
    "z": 1.767641898933798075,
    "std": 0.001959984190762043,
    "roll": 0.6173566579818726,
    "pitch": 0.6173566579818726,
    "yaw": 0.6173566579818726,
    "type": "position_local",
    "status": 0,
    "format": "json_v2",
}


def test_wl_json_documented_examples_decode_exactly():
    p = WaterLinkedJsonParser()
    data = json.dumps(DOC_VELOCITY).encode() + b"\n" + json.dumps(DOC_POSITION).encode() + b"\r\n"
    v, pos = p.feed(data, 3.0)
    assert v == VelocitySample(
        t=3.0,
        vx=-3.713480691658333e-05,
        vy=5.703703573090024e-05,
        vz=2.4990416932269e-05,
        valid=True,
        altitude=0.4949815273284912,
        fom=0.00016016385052353144,
        latency=(1638191471752336 - 1638191471563017) * 1e-6,  # time_of_transmission − time_of_validity
    )
    assert pos.x == 12.435636136978865 and pos.z == 1.767641898933798
    assert pos.yaw == pytest.approx(math.radians(0.6173566579818726)) and pos.valid
    assert p.stats == ParserStats(frames_ok=2)


def test_wl_json_matches_on_type_only_and_counts_garbage():
    p = WaterLinkedJsonParser()
    lines = [
        b'{"type":"velocity-report","vx":1}',  # unknown type: ignored but well formed
        b'{"type":"dead_reckoning","x":1}',
        b"not json at all",
        b'{"vx":1,"vy":2,"vz":3,"velocity_valid":true}',  # no type
        b'{"type":"velocity","vx":"fast","vy":0,"vz":0,"velocity_valid":true}',  # bad field
        b"[1, 2, 3]",
    ]
    assert p.feed(b"\n".join(lines) + b"\n", 0.0) == []
    assert p.stats.frames_ok == 2 and p.stats.frames_bad == 4


def test_wl_json_responses():
    p = WaterLinkedJsonParser()
    ok = {"response_to": "reset_dead_reckoning", "success": True, "error_message": "", "type": "response"}
    bad = {**ok, "success": False, "error_message": "nope"}
    p.feed((json.dumps(ok) + "\n" + json.dumps(bad) + "\n").encode(), 0.0)
    assert [r["success"] for r in p.responses] == [True, False]
    assert p.stats.device_errors == 1
    assert json.loads(encode_command_json("reset_dead_reckoning")) == {"command": "reset_dead_reckoning"}
    assert json.loads(encode_command_json("set_config", {"speed_of_sound": 1480})) == {
        "command": "set_config",
        "parameters": {"speed_of_sound": 1480},
    }


def test_wl_json_cut_frame_and_garbage_prefix_resync():
    p = WaterLinkedJsonParser()
    frame = encode_velocity_json(0.5, -0.25, 0.125, altitude=2.0)
    out = p.feed(b'\xff{"ty' + frame[:40] + frame + encode_position_json(1.0, 2.0, 3.0, yaw=0.5), 0.0)
    assert [type(s) for s in out] == [VelocitySample, PositionSample]
    assert (out[0].vx, out[0].vy, out[0].vz, out[0].altitude) == (0.5, -0.25, 0.125, 2.0)
    assert out[1].yaw == pytest.approx(0.5)
    assert p.stats.frames_ok == 2 and p.stats.bytes_discarded == 5 + 40


def test_wl_json_no_lock():
    (v,) = WaterLinkedJsonParser().feed(encode_velocity_json(0, 0, 0, valid=False, altitude=-1.0), 0.0)
    assert not v.valid and math.isnan(v.altitude)


# -- PD6 ----------------------------------------------------------------------------------------


def test_pd6_documented_example_ship_frame():
    p = Pd6Parser()
    out = p.feed(PD6 + PD6, 2.0)
    v1, pos1, v2, _ = out
    # BS: T -420 (to port), L +123 (forward), N +2000 (away from the bottom = up)
    assert (v1.vx, v1.vy, v1.vz, v1.valid) == (0.123, -0.42, -2.0, True)
    assert math.isnan(v1.altitude)  # no :BD seen yet
    assert v2.altitude == 5.32  # the previous ensemble's range to bottom
    assert pos1 == PositionSample(t=2.0, x=0.0, y=0.0, z=0.0, valid=True)
    assert p.stats == ParserStats(frames_ok=6)


def test_pd6_documented_example_instrument_frame():
    (v, _) = Pd6Parser(frame="instrument").feed(PD6, 0.0)
    # Teledyne instrument frame: X starboard, Y forward, Z up
    assert (v.vx, v.vy, v.vz) == (-0.42, 0.123, -2.0)
    assert v.fom == 0.0


def test_pd6_vertical_down_option():
    (v, _) = Pd6Parser(vertical="down").feed(PD6, 0.0)
    assert v.vz == 2.0


def test_pd6_invalid_flags_and_bad_values():
    p = Pd6Parser()
    (v,) = p.feed(b":BS,  -420,  +123, +2000,V\r\n", 0.0)
    assert not v.valid and v.vx == 0.123
    (v,) = p.feed(b":BS,-32768,-32768,-32768,V\r\n", 0.0)
    assert not v.valid and math.isnan(v.vx) and math.isnan(v.vz)
    (_, pos) = p.feed(encode_pd6(0, 0, 0, time_since_good=9.0), 0.0)
    assert not pos.valid


def test_pd6_encoder_roundtrip():
    v, pos = Pd6Parser().feed(encode_pd6(0.5, -0.25, 0.1, altitude=3.5, distance=(1.0, 2.0, -3.0)), 0.0)
    assert (v.vx, v.vy, v.vz, v.valid) == (0.5, -0.25, 0.1, True)
    assert (pos.x, pos.y, pos.z) == (2.0, 1.0, 3.0)


@pytest.mark.parametrize(
    "bad",
    [
        b":BS,  -420,  +123,A",  # too few fields
        b":BS,  -420,  +1x3, +2000,A",  # not a number
        b":BS,  -420,  +123, +2000,Q",  # bad flag
        b":BD,       +0.00,       +0.00,   5.32,  0.00",
        b":ZZ,1,2,3",  # unknown sentence
        b"BS,  -420,  +123, +2000,A",  # no leading colon
    ],
)
def test_pd6_malformed_lines_counted(bad):
    p = Pd6Parser()
    assert p.feed(bad + b"\r\n", 0.0) == []
    assert p.stats.frames_bad == 1 and p.stats.bytes_discarded == len(bad)


def test_pd6_cut_frame_and_garbage_prefix_resync():
    p = Pd6Parser()
    out = p.feed(b"\x13\x37:TS," + b":BS,  -420,  +1" + PD6, 0.0)
    assert out[0].vx == 0.123 and len(out) == 2
    assert p.stats.bytes_discarded == 6 + 15 and p.stats.frames_bad == 0


# -- property tests -----------------------------------------------------------------------------

finite = st.floats(min_value=-5.0, max_value=5.0, allow_nan=False)
garbage = st.binary(max_size=80)
cuts = st.lists(st.integers(min_value=0, max_value=4000), max_size=12)

PARSERS = {
    "wl_serial": WaterLinkedSerialParser,
    "wl_json": WaterLinkedJsonParser,
    "pd6": Pd6Parser,
}


@pytest.mark.parametrize("make", PARSERS.values(), ids=PARSERS.keys())
@PROPERTY
@given(data=st.binary(max_size=3000), cuts=cuts)
def test_random_bytes_never_raise(make, data, cuts):
    p = make()
    out = feed_chunks(p, data, cuts)
    assert all(isinstance(s, VelocitySample | PositionSample) for s in out)
    assert len(p._buf) <= p.max_buffer


def _wl_serial_frame(v):
    return encode_wrz(*v), (round(v[0], 3), round(v[1], 3), round(v[2], 3))


def _wl_json_frame(v):
    return encode_velocity_json(*v), v


def _pd6_frame(v):
    return encode_pd6(*v), tuple(round(c * 1000) / 1000.0 for c in v)


FRAMES = {"wl_serial": _wl_serial_frame, "wl_json": _wl_json_frame, "pd6": _pd6_frame}


@pytest.mark.parametrize("name", PARSERS.keys())
@PROPERTY
@given(
    items=st.lists(st.tuples(garbage, st.tuples(finite, finite, finite)), min_size=1, max_size=8),
    cuts=cuts,
)
def test_valid_frames_recovered_between_garbage(name, items, cuts):
    p = PARSERS[name]()
    data = b""
    want = []
    for junk, v in items:
        frame, expected = FRAMES[name](v)
        data += junk + frame
        want.append(expected)
    got = [(s.vx, s.vy, s.vz) for s in feed_chunks(p, data, cuts) if isinstance(s, VelocitySample)]
    flat = [c for v in got[-len(want) :] for c in v]
    assert flat == pytest.approx([c for v in want for c in v], abs=1e-9)
    assert p.stats.frames_ok >= len(want)


def test_wl_reports_carry_the_dvls_own_latency():
    """Issue 9: the delay the gain check uses comes from the DVL (time_of_transmission −
    time_of_validity), not from the configured latency; missing or impossible stamps give nan."""
    t0 = 1_765_000_000_000_000
    (v,) = WaterLinkedJsonParser().feed(
        encode_velocity_json(0.1, 0, 0, time_of_validity=t0, time_of_transmission=t0 + 180_000), 1.0
    )
    assert v.latency == pytest.approx(0.18)
    (s,) = WaterLinkedSerialParser().feed(
        encode_wrz(0.1, 0, 0, time_of_validity=t0, time_of_transmission=t0 + 75_000), 1.0
    )
    assert s.latency == pytest.approx(0.075)
    for tv, tt in ((0, 0), (t0, t0 - 1), (t0, t0 + 3_000_000)):  # not stamped; transmitted before valid; 3 s
        (n,) = WaterLinkedJsonParser().feed(
            encode_velocity_json(0.1, 0, 0, time_of_validity=tv, time_of_transmission=tt), 1.0
        )
        assert math.isnan(n.latency), (tv, tt)
    assert math.isnan(transmission_latency(None, t0)) and math.isnan(transmission_latency(True, t0))
