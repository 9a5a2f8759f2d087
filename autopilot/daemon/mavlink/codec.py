"""One pymavlink MAVLink 2 parser/packer per link, hardened: nothing it is fed can raise.

Malformed input (bad CRC, wrong length, bad prefix, unknown message id, a packet cut by the
end of a datagram, bad or missing signatures) is counted in :class:`LinkStats` and dropped.
pymavlink's own signature check records a stream's timestamp *before* checking the hash, so
one forged packet with a far-future timestamp would lock out the real ground station; our
:class:`_MAVLink` checks the hash first.
"""

from __future__ import annotations

import hashlib
import logging

from autopilot.daemon.mavlink.dialect import mavlink
from autopilot.daemon.mavlink.stats import LinkStats

log = logging.getLogger(__name__)

MAX_DATAGRAM = 2048  # bytes parsed per datagram (MAVLink 2 packets are ≤ 280 bytes)
NEW_STREAM_WINDOW = 6000 * 1000  # 10 µs units: a new signing stream may be 60 s behind us


class _MAVLink(mavlink.MAVLink):
    """pymavlink's MAVLink with the signature hash checked before any timestamp is stored."""

    def check_signature(self, msgbuf, srcSystem, srcComponent):  # noqa: N803 (pymavlink's names)
        sig = self.signing
        if sig.secret_key is None:
            return False
        h = hashlib.new("sha256")
        h.update(sig.secret_key)
        h.update(msgbuf[:-6])
        if h.digest()[:6] != bytes(msgbuf[-6:]):
            return False
        tlow, thigh = self.mav_sign_unpacker.unpack(msgbuf[-12:-6])
        timestamp = tlow + (thigh << 32)
        key = (msgbuf[-13], srcSystem, srcComponent)
        last = sig.stream_timestamps.get(key)
        if last is not None:
            if timestamp <= last:
                return False  # replay or reordered
        elif timestamp + NEW_STREAM_WINDOW < sig.timestamp:
            return False  # a new stream far in the past: a replay
        sig.stream_timestamps[key] = timestamp
        sig.timestamp = max(sig.timestamp, timestamp)
        return True


class Codec:
    """Parse bytes into messages and pack messages into bytes for one link.

    Parameters
    ----------
    system_id, component_id : int
        Our identity in outgoing packets.
    stats : LinkStats
        Where malformed input is counted.
    datagram : bool
        True for UDP (each datagram parsed on its own: a partial packet at the end is
        dropped and counted), False for a byte stream (serial).
    """

    def __init__(self, system_id: int, component_id: int, stats: LinkStats, datagram: bool = True):
        self.mav = _MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.mav.robust_parsing = True
        self.stats = stats
        self.datagram = datagram

    # ------------------------------------------------------------------ input
    def parse(self, data: bytes) -> list:
        """Every good message in ``data``; never raises."""
        st = self.stats
        st.bytes_in += len(data)
        if len(data) > MAX_DATAGRAM:
            st.oversize += 1
            data = data[:MAX_DATAGRAM]
        out = []
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception as exc:  # pymavlink raises MAVError, struct.error, IndexError …
            st.parse_errors += 1
            log.debug("parse error: %s", exc)
            msgs = []
            self._reset()
        for m in msgs:
            if m is None:
                continue
            name = m.get_type()
            if name == "BAD_DATA":
                self._count_bad(str(getattr(m, "reason", "")))
            elif name.startswith("UNKNOWN_"):
                st.unknown_id += 1
            else:
                st.packets_in += 1
                out.append(m)
        if self.datagram:
            if self.mav.buf_len() > 0:
                st.truncated += 1
            self._reset()
        return out

    def _count_bad(self, reason: str) -> None:
        st = self.stats
        r = reason.lower()
        if "signature" in r:
            st.signing_rejected += 1
        elif "crc" in r:
            st.bad_crc += 1
        elif "length" in r or "needs" in r:
            st.bad_length += 1
        elif "prefix" in r:
            st.bad_prefix += 1
        else:
            st.bad_other += 1

    def _reset(self) -> None:
        mav = self.mav
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False

    # ------------------------------------------------------------------ output
    def encode(self, msg) -> bytes:
        """Pack ``msg`` (signed when this link has a key), advance the sequence number."""
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.stats.packets_out += 1
        self.stats.bytes_out += len(buf)
        return buf
