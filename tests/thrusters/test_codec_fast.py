"""The thruster codec's per-cycle fast paths give what the generic DSDL bit coder gives."""

import math
import random

import pytest

from drivers.errors import FrameError
from drivers.thrusters import dronecan_codec as codec


def _same(a: codec.EscStatusMessage, b: codec.EscStatusMessage) -> bool:
    """Field by field, NaN equal to NaN (a float16 NaN decodes to NaN either way)."""
    fa = [getattr(a, f) for f in a.__slots__]
    fb = [getattr(b, f) for f in b.__slots__]
    return all(
        x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y)) for x, y in zip(fa, fb, strict=True)
    )


@pytest.mark.parametrize("seed", range(4))
def test_esc_status_fast_decode_equals_the_bit_reader(seed):
    rng = random.Random(seed)
    for _ in range(2000):
        payload = bytes(rng.getrandbits(8) for _ in range(rng.choice((14, 14, 14, 15, 20))))
        assert _same(codec.decode_esc_status_payload(payload), codec._decode_esc_status_bits(payload)), payload.hex()


def test_esc_status_round_trip_through_the_encoder():
    from sitl.devices.encoders import encode_esc_status_payload

    for rpm in (-131072, -1234, -1, 0, 1, 4321, 131071):
        msg = codec.EscStatusMessage(7, 16.0, 1.5, 300.0, rpm, 99, 31)
        assert codec.decode_esc_status_payload(encode_esc_status_payload(msg)) == msg


def test_a_short_esc_status_is_still_refused():
    with pytest.raises(FrameError, match="too short"):
        codec.decode_esc_status_payload(b"\x00" * 13)


def _raw_command_bits(cmd):
    w = codec.BitWriter()
    for c in cmd:
        w.uint(codec.saturate(int(c), -8192, 8191), 14)
    return w.to_bytes()


def test_raw_command_payload_equals_the_bit_writer():
    rng = random.Random(1)
    for n in (0, 1, 2, 7, 8, 20):
        for _ in range(300):
            cmd = [rng.randint(-9000, 9000) for _ in range(n)]
            assert codec.encode_raw_command_payload(cmd) == _raw_command_bits(cmd), cmd


def test_feed_ignores_service_anonymous_and_unknown_frames_as_before():
    rx = codec.TransferReassembler(codec.SIGNATURES)
    cid = codec.message_can_id(codec.ESC_STATUS_DTID, 20, 16)
    tail = bytes([0xC0 | 3])  # start and end: a single frame
    assert rx.feed(cid | 0x80, b"\x01" + tail) is None  # a service frame
    assert rx.feed(cid & ~0x7F, b"\x01" + tail) is None  # anonymous
    assert rx.feed(codec.message_can_id(999, 20, 16), b"\x01" + tail) is None  # unknown DTID
    t = rx.feed(cid, b"\x01" + tail)
    assert t == codec.Transfer(codec.ESC_STATUS_DTID, 20, 16, 3, b"\x01")
