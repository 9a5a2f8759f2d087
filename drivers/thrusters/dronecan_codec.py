"""A small DroneCAN (UAVCAN v0) codec for the thruster path: no asyncio, no python-can.

Covers the transport layer for broadcast messages (29-bit CAN ID, tail byte, multi-frame
transfers with the transfer CRC) and three data types:

- ``uavcan.equipment.esc.RawCommand`` (DTID 1030): ``saturated int14[<=20] cmd``.
- ``uavcan.equipment.esc.Status`` (DTID 1034): 110 bits, so always a 3-frame transfer.
- ``uavcan.protocol.NodeStatus`` (DTID 341): 56 bits, single frame.

Frames are ``(can_id, data)`` pairs (:class:`Frame`); the caller wraps them into its bus's
message type. Decoding errors raise :class:`drivers.errors.FrameError`, which callers count.

References: the DroneCAN specification (transport layer, DSDL serialisation) and
``dronecan/pydronecan`` ``dronecan/transport.py``, against which the tests check this module.
"""

from __future__ import annotations

import binascii
import math
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import NamedTuple

from drivers.errors import FrameError

RAW_COMMAND_DTID = 1030
RAW_COMMAND_SIGNATURE = 0x217F5C87D7EC951D
RAW_COMMAND_MAX_LEN = 20

ESC_STATUS_DTID = 1034
ESC_STATUS_SIGNATURE = 0xA9AF28AEA2FBB254

NODE_STATUS_DTID = 341
NODE_STATUS_SIGNATURE = 0x0F0868D0C1A7C6F1

SIGNATURES: dict[int, int] = {
    RAW_COMMAND_DTID: RAW_COMMAND_SIGNATURE,
    ESC_STATUS_DTID: ESC_STATUS_SIGNATURE,
    NODE_STATUS_DTID: NODE_STATUS_SIGNATURE,
}
"""Data type signatures by DTID for the types this module knows."""

PRIORITY_HIGH = 8
PRIORITY_MEDIUM = 16
PRIORITY_LOW = 24
PRIORITY_LOWEST = 31

_SOT, _EOT, _TOGGLE = 0x80, 0x40, 0x20
_FLOAT16_MAX = 65504.0

# NodeStatus constants (uavcan.protocol.NodeStatus)
HEALTH_OK, HEALTH_WARNING, HEALTH_ERROR, HEALTH_CRITICAL = 0, 1, 2, 3
MODE_OPERATIONAL, MODE_INITIALIZATION, MODE_MAINTENANCE, MODE_SOFTWARE_UPDATE, MODE_OFFLINE = 0, 1, 2, 3, 7


class Frame(NamedTuple):
    """One classic CAN frame: 29-bit extended ``can_id`` and up to 8 data bytes."""

    can_id: int
    data: bytes


# --------------------------------------------------------------------------- CRC and CAN ID


def crc16_ccitt(data: bytes | bytearray, initial: int = 0xFFFF) -> int:
    """CRC-16-CCITT (poly 0x1021, no reflection, no final xor); check value 0x29B1 for '123456789'.

    ``binascii.crc_hqx`` is exactly this CRC, in C: a bit loop in Python cost the daemon ~20 µs
    per received transfer (160 a second from eight ESCs)."""
    return binascii.crc_hqx(data, initial)


def signature_crc(signature: int) -> int:
    """Seed of a data type's transfer CRC: CRC-16-CCITT of the 64-bit signature as 8 LE bytes."""
    return crc16_ccitt(signature.to_bytes(8, "little"))


def message_can_id(dtid: int, source_node_id: int, priority: int = PRIORITY_LOWEST) -> int:
    """29-bit CAN ID of a (non-anonymous) message frame: ``prio<<24 | dtid<<8 | 0<<7 | src``."""
    if not 0 <= priority <= 31:
        raise ValueError(f"priority must be in 0..31, got {priority}")
    if not 0 <= dtid <= 0xFFFF:
        raise ValueError(f"message DTID must be in 0..65535, got {dtid}")
    if not 1 <= source_node_id <= 127:
        raise ValueError(f"source node id must be in 1..127, got {source_node_id}")
    return (priority << 24) | (dtid << 8) | source_node_id


class CanId(NamedTuple):
    """Fields of a DroneCAN 29-bit CAN ID (message frames; ``dtid`` is -1 for service frames)."""

    priority: int
    dtid: int
    source_node_id: int
    service: bool


def parse_can_id(can_id: int) -> CanId:
    """Split a 29-bit CAN ID. Anonymous messages give only the 2 low DTID bits, as the spec says."""
    priority = (can_id >> 24) & 0x1F
    source = can_id & 0x7F
    if can_id & 0x80:
        return CanId(priority, -1, source, True)
    if source == 0:
        return CanId(priority, (can_id >> 8) & 0x3, 0, False)
    return CanId(priority, (can_id >> 8) & 0xFFFF, source, False)


# --------------------------------------------------------------------------- transfers


def encode_transfer(
    dtid: int,
    payload: bytes,
    source_node_id: int,
    transfer_id: int,
    priority: int = PRIORITY_LOWEST,
    signature: int | None = None,
) -> list[Frame]:
    """Split a message payload into CAN frames with tail bytes.

    Parameters
    ----------
    dtid : int
        Data type ID.
    payload : bytes
        Serialised message (already padded to whole bytes).
    source_node_id : int
        Publishing node, 1..127.
    transfer_id : int
        Transfer ID, taken mod 32.
    priority : int
        0 (highest) .. 31 (lowest).
    signature : int, optional
        Data type signature; needed for payloads over 7 bytes (multi-frame). Defaults to the
        known signature of ``dtid``.

    Returns
    -------
    list of Frame
        One frame for payloads up to 7 bytes, otherwise CRC (LE) + payload in 7-byte chunks.
    """
    can_id = message_can_id(dtid, source_node_id, priority)
    tid = transfer_id & 0x1F
    if len(payload) <= 7:
        return [Frame(can_id, bytes(payload) + bytes([_SOT | _EOT | tid]))]
    sig = SIGNATURES.get(dtid) if signature is None else signature
    if sig is None:
        raise ValueError(f"no data type signature known for DTID {dtid}")
    crc = crc16_ccitt(payload, signature_crc(sig))
    stream = bytes([crc & 0xFF, crc >> 8]) + bytes(payload)
    frames = []
    toggle = 0
    for start in range(0, len(stream), 7):
        chunk = stream[start : start + 7]
        tail = (_SOT if start == 0 else 0) | (_EOT if start + 7 >= len(stream) else 0) | toggle | tid
        frames.append(Frame(can_id, chunk + bytes([tail])))
        toggle ^= _TOGGLE
    return frames


@dataclass(frozen=True, slots=True)
class Transfer:
    """A complete, CRC-checked message transfer."""

    dtid: int
    source_node_id: int
    priority: int
    transfer_id: int
    payload: bytes


class _Session:
    __slots__ = ("tid", "toggle", "buf")

    def __init__(self, tid: int) -> None:
        self.tid = tid
        self.toggle = 0
        self.buf = bytearray()


class TransferReassembler:
    """Reassembles message transfers from frames, checking tail bytes, toggle and CRC.

    One receive session per (DTID, source node), as in libcanard. A frame with the start-of-transfer
    bit always restarts its session. Frames of DTIDs not in ``signatures`` are ignored.

    Parameters
    ----------
    signatures : mapping of int to int
        Accepted DTIDs and their data type signatures.
    """

    def __init__(self, signatures: Mapping[int, int]) -> None:
        self._seeds = {dtid: signature_crc(sig) for dtid, sig in signatures.items()}
        self._sessions: dict[tuple[int, int], _Session] = {}

    def reset(self) -> None:
        """Drop every partial transfer."""
        self._sessions.clear()

    def feed(self, can_id: int, data: bytes | bytearray) -> Transfer | None:
        """Add one extended frame.

        Returns
        -------
        Transfer or None
            The transfer this frame completes; None if incomplete or ignored.

        Raises
        ------
        FrameError
            Empty frame, missing start of transfer, wrong toggle or transfer ID, CRC mismatch.
        """
        # parse_can_id inline (this runs for every received frame): a service frame, an
        # anonymous message (source 0) and an unknown DTID are ignored
        source = can_id & 0x7F
        if can_id & 0x80 or source == 0:
            return None
        dtid = (can_id >> 8) & 0xFFFF
        seed = self._seeds.get(dtid)
        if seed is None:
            return None
        if not data:
            raise FrameError(f"empty DroneCAN frame, CAN ID 0x{can_id:08X}")
        tail = data[-1]
        tid = tail & 0x1F
        key = (dtid, source)
        if tail & _SOT:
            if tail & _EOT:  # single frame
                self._sessions.pop(key, None)
                if tail & _TOGGLE:
                    raise FrameError(f"toggle set on a single-frame transfer, DTID {dtid}")
                return Transfer(dtid, source, (can_id >> 24) & 0x1F, tid, bytes(data[:-1]))
            if tail & _TOGGLE:
                self._sessions.pop(key, None)
                raise FrameError(f"toggle set on the first frame, DTID {dtid}")
            session = _Session(tid)
            self._sessions[key] = session
        else:
            found = self._sessions.get(key)
            if found is None:
                raise FrameError(f"frame without start of transfer, DTID {dtid} from {source}")
            session = found
            if tid != session.tid or (tail & _TOGGLE) != session.toggle:
                del self._sessions[key]
                raise FrameError(f"toggle or transfer ID out of sequence, DTID {dtid} from {source}")
        session.buf += data[:-1]
        session.toggle ^= _TOGGLE
        if not tail & _EOT:
            if len(session.buf) > 256:
                del self._sessions[key]
                raise FrameError(f"transfer too long, DTID {dtid}")
            return None
        del self._sessions[key]
        buf = session.buf
        if len(buf) < 3:
            raise FrameError(f"multi-frame transfer shorter than its CRC, DTID {dtid}")
        crc = buf[0] | (buf[1] << 8)
        payload = bytes(buf[2:])
        if crc16_ccitt(payload, seed) != crc:
            raise FrameError(f"transfer CRC mismatch, DTID {dtid} from {source}")
        return Transfer(dtid, source, (can_id >> 24) & 0x1F, tid, payload)


# --------------------------------------------------------------------------- bit packing


class BitWriter:
    """DSDL bit stream writer: each value as LE byte chunks, written MSB first (public: the
    emulators' encoders in :mod:`sitl.devices.encoders` serialise with it too)."""

    def __init__(self) -> None:
        self._acc = 0
        self._n = 0

    def uint(self, value: int, bits: int) -> None:
        value &= (1 << bits) - 1
        offset = 0
        while offset < bits:
            width = min(8, bits - offset)
            self._acc = (self._acc << width) | ((value >> offset) & ((1 << width) - 1))
            self._n += width
            offset += 8

    def to_bytes(self) -> bytes:
        pad = -self._n % 8
        return (self._acc << pad).to_bytes((self._n + pad) // 8, "big") if self._n else b""


class _BitReader:
    def __init__(self, data: bytes) -> None:
        self._val = int.from_bytes(data, "big")
        self._total = len(data) * 8
        self._pos = 0

    @property
    def remaining(self) -> int:
        return self._total - self._pos

    def _take(self, width: int) -> int:
        if width > self.remaining:
            raise FrameError(f"payload too short: need {width} more bits, have {self.remaining}")
        shift = self._total - self._pos - width
        self._pos += width
        return (self._val >> shift) & ((1 << width) - 1)

    def uint(self, bits: int) -> int:
        value = 0
        offset = 0
        while offset < bits:
            width = min(8, bits - offset)
            value |= self._take(width) << offset
            offset += 8
        return value

    def sint(self, bits: int) -> int:
        v = self.uint(bits)
        return v - (1 << bits) if v & (1 << (bits - 1)) else v


def saturate(value: int, lo: int, hi: int) -> int:
    return lo if value < lo else hi if value > hi else int(value)


def f16_bits(value: float) -> int:
    """float → IEEE half bits, saturated to ±65504 (DSDL ``saturated float16``); NaN stays NaN."""
    if not math.isnan(value):
        value = max(-_FLOAT16_MAX, min(_FLOAT16_MAX, value))
    return struct.unpack("<H", struct.pack("<e", value))[0]


def _f16_value(bits: int) -> float:
    return struct.unpack("<e", struct.pack("<H", bits))[0]


# --------------------------------------------------------------------------- RawCommand


def encode_raw_command_payload(cmd: Sequence[int]) -> bytes:
    """Serialise ``esc.RawCommand``: int14 per ESC, saturated to -8192..8191, no length prefix (TAO).

    Raises
    ------
    ValueError
        More than 20 values.
    """
    if len(cmd) > RAW_COMMAND_MAX_LEN:
        raise ValueError(f"RawCommand carries at most {RAW_COMMAND_MAX_LEN} values, got {len(cmd)}")
    # what BitWriter.uint(v, 14) writes per value (a low byte, then the high 6 bits), on one int
    acc = 0
    for c in cmd:
        c = int(c)
        v = (-8192 if c < -8192 else 8191 if c > 8191 else c) & 0x3FFF
        acc = (acc << 14) | ((v & 0xFF) << 6) | (v >> 8)
    n = 14 * len(cmd)
    pad = -n % 8
    return (acc << pad).to_bytes((n + pad) // 8, "big") if n else b""


def decode_raw_command_payload(payload: bytes) -> tuple[int, ...]:
    """Parse ``esc.RawCommand``: the count is ``payload_bits // 14`` (tail array optimisation)."""
    n = len(payload) * 8 // 14
    if n > RAW_COMMAND_MAX_LEN:
        raise FrameError(f"RawCommand payload of {len(payload)} bytes exceeds {RAW_COMMAND_MAX_LEN} values")
    r = _BitReader(payload)
    return tuple(r.sint(14) for _ in range(n))


def encode_raw_command(
    cmd: Sequence[int], source_node_id: int, transfer_id: int, priority: int = PRIORITY_HIGH
) -> list[Frame]:
    """``esc.RawCommand`` → frames (3 frames for 8 ESCs)."""
    return encode_transfer(RAW_COMMAND_DTID, encode_raw_command_payload(cmd), source_node_id, transfer_id, priority)


# --------------------------------------------------------------------------- esc.Status


@dataclass(frozen=True, slots=True)
class EscStatusMessage:
    """``uavcan.equipment.esc.Status`` in wire units.

    Attributes
    ----------
    error_count : int
        Cumulative error count (uint32).
    voltage : float
        Supply voltage, V (float16).
    current : float
        Current, A (float16).
    temperature : float
        Temperature, K (float16).
    rpm : int
        Signed speed, rev/min (int18; negative is reverse).
    power_rating_pct : int
        Instant demand, percent of the maximum (uint7, 0..127).
    esc_index : int
        Index of this ESC in ``RawCommand.cmd`` (uint5, 0..31).
    """

    error_count: int
    voltage: float
    current: float
    temperature: float
    rpm: int
    power_rating_pct: int
    esc_index: int


_ESC_STATUS_HEAD = struct.Struct("<Ieee")  # error_count uint32, voltage, current, temperature float16


def decode_esc_status_payload(payload: bytes) -> EscStatusMessage:
    """Parse ``esc.Status``; raises :class:`FrameError` when shorter than 110 bits.

    The fields up to bit 80 are whole little-endian bytes (DSDL writes each value as LE byte
    chunks): one ``struct`` unpack; rpm (int18: a byte, a byte, 2 bits), power_rating_pct (7)
    and esc_index (5) from the next 32 bits. The same values as the bit reader
    (:func:`_decode_esc_status_bits`, the reference; a test compares them), at 160 transfers a
    second from eight ESCs."""
    if len(payload) < 14:
        return _decode_esc_status_bits(payload)  # raises, naming what is missing
    error_count, voltage, current, temperature = _ESC_STATUS_HEAD.unpack_from(payload)
    v = int.from_bytes(payload[10:14], "big")
    rpm = (v >> 24) | ((v >> 16) & 0xFF) << 8 | ((v >> 14) & 0x3) << 16
    return EscStatusMessage(
        error_count=error_count,
        voltage=voltage,
        current=current,
        temperature=temperature,
        rpm=rpm - (1 << 18) if rpm & (1 << 17) else rpm,
        power_rating_pct=(v >> 7) & 0x7F,
        esc_index=(v >> 2) & 0x1F,
    )


def _decode_esc_status_bits(payload: bytes) -> EscStatusMessage:
    """``esc.Status`` through the generic DSDL bit reader (the reference of the fast decode)."""
    r = _BitReader(payload)
    return EscStatusMessage(
        error_count=r.uint(32),
        voltage=_f16_value(r.uint(16)),
        current=_f16_value(r.uint(16)),
        temperature=_f16_value(r.uint(16)),
        rpm=r.sint(18),
        power_rating_pct=r.uint(7),
        esc_index=r.uint(5),
    )


# --------------------------------------------------------------------------- NodeStatus


@dataclass(frozen=True, slots=True)
class NodeStatus:
    """``uavcan.protocol.NodeStatus``: the 1 Hz heartbeat of every DroneCAN node.

    Attributes
    ----------
    uptime_sec : int
        Seconds since the node started (uint32).
    health : int
        ``HEALTH_OK`` .. ``HEALTH_CRITICAL`` (uint2).
    mode : int
        ``MODE_OPERATIONAL``, ``MODE_INITIALIZATION``, ... (uint3).
    sub_mode : int
        Mode-specific (uint3), normally 0.
    vendor_specific_status_code : int
        uint16.
    """

    uptime_sec: int
    health: int = HEALTH_OK
    mode: int = MODE_OPERATIONAL
    sub_mode: int = 0
    vendor_specific_status_code: int = 0


def encode_node_status_payload(msg: NodeStatus) -> bytes:
    """Serialise ``NodeStatus`` (56 bits → 7 bytes, one frame)."""
    w = BitWriter()
    w.uint(saturate(msg.uptime_sec, 0, 0xFFFFFFFF), 32)
    w.uint(saturate(msg.health, 0, 3), 2)
    w.uint(saturate(msg.mode, 0, 7), 3)
    w.uint(saturate(msg.sub_mode, 0, 7), 3)
    w.uint(saturate(msg.vendor_specific_status_code, 0, 0xFFFF), 16)
    return w.to_bytes()


def decode_node_status_payload(payload: bytes) -> NodeStatus:
    """Parse ``NodeStatus``; raises :class:`FrameError` when shorter than 56 bits."""
    r = _BitReader(payload)
    return NodeStatus(r.uint(32), r.uint(2), r.uint(3), r.uint(3), r.uint(16))


def encode_node_status(
    msg: NodeStatus, source_node_id: int, transfer_id: int, priority: int = PRIORITY_LOW
) -> list[Frame]:
    """``NodeStatus`` → 1 frame."""
    return encode_transfer(NODE_STATUS_DTID, encode_node_status_payload(msg), source_node_id, transfer_id, priority)
