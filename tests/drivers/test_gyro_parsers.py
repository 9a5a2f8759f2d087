"""Gyro parsers (KVH DSP-1760 binary, NMEA HDT): examples, corruption, resync, properties."""

from __future__ import annotations

import math
import random
import struct

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drivers.base import ParserStats
from drivers.errors import DriverConfigError
from drivers.gyro.kvh_dsp1760 import KvhParser, crc32_kvh
from drivers.gyro.nmea_hdt import NmeaHdtParser, nmea_checksum
from drivers.samples import GyroSample
from sitl.devices.encoders import encode_hdt, encode_kvh
from tests.drivers.parser_helpers import feed_chunks

KVH_EXAMPLE = bytes.fromhex("fe81ff5500000000000000003c8efa3900000000000000003f800000770500237d0b111c")
PROPERTY = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# -- KVH ----------------------------------------------------------------------------------------


def test_kvh_crc_check_value():
    assert crc32_kvh(b"123456789") == 0x0376E6E7
    assert crc32_kvh(KVH_EXAMPLE[:32]) == 0x7D0B111C


def test_kvh_crc_equals_the_bitwise_mpeg2_crc_on_any_bytes():
    """The zlib-based CRC against the textbook MSB-first shift register, on many lengths."""

    def bitwise(data: bytes) -> int:
        c = 0xFFFFFFFF
        for b in data:
            c ^= b << 24
            for _ in range(8):
                c = ((c << 1) ^ 0x04C11DB7) & 0xFFFFFFFF if c & 0x80000000 else (c << 1) & 0xFFFFFFFF
        return c

    rng = random.Random(7)
    for n in [0, 1, 2, 3, 4, 31, 32, 33, 100]:
        for _ in range(20):
            data = rng.randbytes(n)
            assert crc32_kvh(data) == bitwise(data)
            assert crc32_kvh(bytearray(data)) == bitwise(data)


def test_kvh_documented_example_rate_mode():
    p = KvhParser(rotfmt="rate")
    (s,) = p.feed(KVH_EXAMPLE, 4.0)
    z = struct.unpack(">f", bytes.fromhex("3c8efa39"))[0]
    assert s == GyroSample(t=4.0, yaw_rate=z, valid=True, seq=5, temperature=35.0)
    assert s.yaw_rate == pytest.approx(0.0174533, rel=1e-6)
    assert p.stats == ParserStats(frames_ok=1)


def test_kvh_example_delta_mode_and_units():
    (s,) = KvhParser(rotfmt="delta", rate_hz=100.0).feed(KVH_EXAMPLE, 0.0)
    assert s.delta_angle == pytest.approx(0.0174533, rel=1e-6)
    assert s.yaw_rate == pytest.approx(1.74533, rel=1e-6)
    (s,) = KvhParser(rotfmt="rate", rotunits="deg", sign=-1.0).feed(KVH_EXAMPLE, 0.0)
    assert s.yaw_rate == pytest.approx(-math.radians(0.0174533), rel=1e-6)
    (s,) = KvhParser(rotfmt="rate", axis="x").feed(KVH_EXAMPLE, 0.0)
    assert s.yaw_rate == 0.0


def test_kvh_validity_bit_and_temperature_scale():
    (s,) = KvhParser(temp_c100=True).feed(encode_kvh((0, 0, 0.1), 1, status=0x03, temperature=3550), 0.0)
    assert not s.valid and s.temperature == 35.5


def test_kvh_corrupted_crc_rejected_and_counted():
    bad = bytearray(KVH_EXAMPLE)
    bad[10] ^= 0x01
    p = KvhParser()
    assert p.feed(bytes(bad), 0.0) == []
    assert p.stats.frames_bad == 1 and p.stats.frames_ok == 0
    assert p.stats.bytes_discarded == 36 - 3  # the last 3 bytes are kept as a possible header start


def test_kvh_cut_frame_and_garbage_resync():
    p = KvhParser()
    data = b"\x00\xfe\x81\x00\xaa junk" + KVH_EXAMPLE[:20] + encode_kvh((0, 0, 0.5), 6) + encode_kvh((0, 0, 0.25), 7)
    out = feed_chunks(p, data, [3, 17, 40, 41, 70])
    assert [s.seq for s in out] == [6, 7]
    assert p.stats.frames_ok == 2 and p.stats.frames_bad == 1
    assert p.stats.bytes_discarded == 10 + 20


def test_kvh_sequence_gaps_counted_with_wrap():
    p = KvhParser()
    frames = b"".join(encode_kvh((0, 0, 0), s) for s in (125, 126, 127, 0, 1, 5, 6, 0))
    out = p.feed(frames, 0.0)
    assert [s.seq for s in out] == [125, 126, 127, 0, 1, 5, 6, 0]
    assert p.stats.seq_gaps == 2  # 1 -> 5 and 6 -> 0


def test_kvh_bad_options():
    with pytest.raises(DriverConfigError):
        KvhParser(rotfmt="angle")
    with pytest.raises(DriverConfigError):
        KvhParser(sign=2.0)


# -- NMEA HDT -----------------------------------------------------------------------------------


def test_hdt_documented_example():
    p = NmeaHdtParser()
    (s,) = p.feed(b"$HEHDT,123.45,T*1E\r\n", 2.0)
    assert (s.t, s.heading, s.valid, s.seq) == (2.0, math.radians(123.45), True, -1)
    assert math.isnan(s.yaw_rate) and math.isnan(s.delta_angle)
    assert p.stats == ParserStats(frames_ok=1)
    assert nmea_checksum(b"HEHDT,123.45,T") == 0x1E


def test_hdt_other_talkers_and_other_sentences():
    p = NmeaHdtParser()
    out = p.feed(
        encode_hdt(math.radians(10.0), talker="HC")
        + b"$PASHR,145719.272,252.41,T,1.22,0.48,0.01,0.090,0.090,0.116,2,1*11\r\n",
        0.0,
    )
    assert len(out) == 1 and out[0].heading == pytest.approx(math.radians(10.0))
    assert p.stats.frames_ok == 2


def test_hdt_empty_heading_is_invalid():
    body = b"HEHDT,,T"
    (s,) = NmeaHdtParser().feed(b"$" + body + b"*%02X\r\n" % nmea_checksum(body), 0.0)
    assert not s.valid and math.isnan(s.heading)


@pytest.mark.parametrize(
    "bad",
    [
        b"$HEHDT,123.45,T*1F",
        b"$HEHDT,123.45,T",
        b"$HEHDT,abc,T*00",
        b"$HEHDT,400.0,T*%02X" % nmea_checksum(b"HEHDT,400.0,T"),
    ],
)
def test_hdt_bad_sentences_counted(bad):
    p = NmeaHdtParser()
    assert p.feed(bad + b"\r\n", 0.0) == []
    assert p.stats.frames_bad == 1 and p.stats.bytes_discarded == len(bad)


def test_hdt_checksum_optional():
    (s,) = NmeaHdtParser(require_checksum=False).feed(b"$HEHDT,90.0,T\r\n", 0.0)
    assert s.heading == pytest.approx(math.pi / 2)


def test_hdt_derived_rate_wraps_through_north():
    p = NmeaHdtParser(derive_rate=True, max_dt=1.0)
    (a,) = p.feed(encode_hdt(math.radians(359.0)), 0.0)
    (b,) = p.feed(encode_hdt(math.radians(1.0)), 0.5)
    (c,) = p.feed(encode_hdt(math.radians(359.0)), 2.0)  # dt > max_dt: no rate
    assert math.isnan(a.yaw_rate)
    assert b.yaw_rate == pytest.approx(math.radians(2.0) / 0.5)
    assert math.isnan(c.yaw_rate)


def test_hdt_cut_frame_and_garbage_resync():
    p = NmeaHdtParser()
    out = p.feed(b"\x00$HEH" + b"$HEHDT,12" + encode_hdt(1.0) + b"\xff\xfe" + encode_hdt(2.0), 0.0)
    assert [s.heading for s in out] == pytest.approx([1.0, 2.0], abs=1e-4)
    assert p.stats.frames_ok == 2 and p.stats.bytes_discarded == 5 + 9 + 2


# -- property tests -----------------------------------------------------------------------------

cuts = st.lists(st.integers(min_value=0, max_value=3000), max_size=12)
garbage = st.binary(max_size=60)


@pytest.mark.parametrize("make", [KvhParser, NmeaHdtParser], ids=["kvh", "hdt"])
@PROPERTY
@given(data=st.binary(max_size=3000), cuts=cuts)
def test_random_bytes_never_raise(make, data, cuts):
    p = make()
    out = feed_chunks(p, data, cuts)
    assert all(isinstance(s, GyroSample) for s in out)
    assert len(p._buf) <= p.max_buffer


@PROPERTY
@given(
    items=st.lists(st.tuples(garbage, st.floats(-1.0, 1.0, width=32)), min_size=1, max_size=10),
    cuts=cuts,
)
def test_kvh_frames_recovered_between_garbage(items, cuts):
    p = KvhParser(rotfmt="rate")
    data = b"".join(junk + encode_kvh((0.0, 0.0, z), i) for i, (junk, z) in enumerate(items))
    out = feed_chunks(p, data, cuts)
    assert [(s.seq, s.yaw_rate) for s in out] == [(i, z) for i, (_, z) in enumerate(items)]


@PROPERTY
@given(
    items=st.lists(st.tuples(garbage, st.integers(0, 35999)), min_size=1, max_size=10),
    cuts=cuts,
)
def test_hdt_frames_recovered_between_garbage(items, cuts):
    p = NmeaHdtParser()
    data = b"".join(junk + encode_hdt(math.radians(c / 100.0)) for junk, c in items)
    out = feed_chunks(p, data, cuts)
    got = [round(math.degrees(s.heading) * 100) for s in out if s.valid]
    assert got[-len(items) :] == [c for _, c in items]
