"""The emulated devices' encoders (sitl.devices.encoders): reference vectors, and each one
decoded by its driver's parser or by the independent ``dronecan`` package."""

from __future__ import annotations

import math

import dronecan
import pytest
from dronecan import transport as dt
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.gyro.kvh_dsp1760 import FRAME_LEN, KvhParser
from drivers.gyro.nmea_hdt import NmeaHdtParser
from drivers.thrusters import dronecan_codec as codec
from sitl.devices.encoders import encode_esc_status, encode_esc_status_payload, encode_hdt, encode_kvh

KVH_EXAMPLE = bytes.fromhex("fe81ff5500000000000000003c8efa3900000000000000003f800000770500237d0b111c")
f16 = st.floats(-65504, 65504, width=16, allow_nan=False)
status_fields = st.fixed_dictionaries(
    {
        "error_count": st.integers(0, 2**32 - 1),
        "voltage": f16,
        "current": f16,
        "temperature": f16,
        "rpm": st.integers(-(2**17), 2**17 - 1),
        "power_rating_pct": st.integers(0, 127),
        "esc_index": st.integers(0, 31),
    }
)


def test_kvh_encoder_reproduces_example():
    assert encode_kvh((0.0, 0.0, 0.0174533), 5, accel=(0.0, 0.0, 1.0), status=0x77, temperature=35) == KVH_EXAMPLE
    assert len(encode_kvh((0, 0, 0), 0)) == FRAME_LEN
    (s,) = KvhParser(rotfmt="rate").feed(encode_kvh((0.0, 0.0, 0.25), 130), 0.0)
    assert s.seq == 2 and s.yaw_rate == 0.25  # the sequence wraps at 128


def test_hdt_encoder_reproduces_example_and_wraps():
    assert encode_hdt(math.radians(123.45)) == b"$HEHDT,123.45,T*1E\r\n"
    assert encode_hdt(math.radians(359.999)) == b"$HEHDT,0.00,T*1F\r\n"  # never 360.00
    (s,) = NmeaHdtParser().feed(encode_hdt(math.radians(-10.0), talker="HC"), 1.0)
    assert math.degrees(s.heading) == 350.0


def _our_decode(frames):
    rx = codec.TransferReassembler(codec.SIGNATURES)
    out = [rx.feed(*f) for f in frames]
    assert all(o is None for o in out[:-1]) and out[-1] is not None
    return out[-1]


def test_status_reference_vector_from_the_protocol_note():
    msg = codec.EscStatusMessage(0, 16.0, 2.5, 300.0, 1500, 10, 3)
    frames = encode_esc_status(msg, 20, 5, 16)
    assert [f.can_id for f in frames] == [0x10040A14] * 3
    assert [f.data.hex() for f in frames] == ["0d7e000000000085", "4c0041b05cdc0525", "050c45"]
    assert codec.decode_esc_status_payload(_our_decode(frames).payload) == msg


@settings(max_examples=200, deadline=None)
@given(fields=status_fields, src=st.integers(1, 127), tid=st.integers(0, 31), prio=st.integers(0, 31))
def test_status_ours_decoded_by_dronecan(fields, src, tid, prio):
    frames = encode_esc_status(codec.EscStatusMessage(**fields), src, tid, prio)
    assert len(frames) == 3
    t = dt.Transfer()
    t.from_frames([dt.Frame(f.can_id, f.data) for f in frames])
    assert (t.data_type_id, t.source_node_id, t.transfer_id) == (codec.ESC_STATUS_DTID, src, tid)
    assert isinstance(t.payload, type(dronecan.uavcan.equipment.esc.Status()))
    for k, v in fields.items():
        assert getattr(t.payload, k) == v, k


def test_status_float16_saturates_and_keeps_nan():
    msg = codec.EscStatusMessage(0, 1e6, -1e6, math.nan, 0, 0, 0)
    got = codec.decode_esc_status_payload(encode_esc_status_payload(msg))
    assert (got.voltage, got.current) == (65504.0, -65504.0)
    assert math.isnan(got.temperature)


def test_the_dvl_encoders_live_with_the_devices_and_the_drivers_parse_them():
    """The DVL drivers keep only what they parse and send (their commands); what the emulated DVLs
    send is encoded here, and the drivers' parsers read it back."""
    import drivers.dvl.pd6 as pd6
    import drivers.dvl.waterlinked_json as wl_json
    import drivers.dvl.waterlinked_serial as wl_serial
    from sitl.devices import encoders as enc

    for mod, names in (
        (pd6, ["encode_pd6"]),
        (wl_json, ["encode_velocity_json", "encode_position_json", "encode_response_json"]),
        (wl_serial, ["encode_wrz", "encode_wrp"]),
    ):
        for name in names:
            assert not hasattr(mod, name), f"{mod.__name__}.{name} is an emulator's encoder"
            assert name in enc.__all__
    assert wl_json.encode_command_json and wl_serial.encode_command  # what the drivers send stays
    vel = (0.25, -0.5, 0.125)
    (v, _) = pd6.Pd6Parser().feed(enc.encode_pd6(*vel), 0.0)  # velocity, then the :BD position
    assert (v.vx, v.vy, v.vz) == pytest.approx(vel)
    for parser, frame in (
        (wl_json.WaterLinkedJsonParser(), enc.encode_velocity_json(*vel)),
        (wl_serial.WaterLinkedSerialParser(), enc.encode_wrz(*vel)),
    ):
        (v,) = parser.feed(frame, 0.0)
        assert (v.vx, v.vy, v.vz) == pytest.approx(vel)
    (p,) = wl_serial.WaterLinkedSerialParser().feed(enc.encode_wrp(1.0, 2.0, 3.0), 0.0)
    assert (p.x, p.y, p.z) == pytest.approx((1.0, 2.0, 3.0))
