"""MAVLink 2 signing: the key file, which unsigned messages may pass, and the persisted
replay-protection state.

The key is 32 bytes, stored raw or as 64 hex digits in a file named by the config (never in
the YAML). With ``require_signing`` only the messages in :data:`UNSIGNED_OK` (heartbeats and
requests for data) pass unsigned; everything that commands or configures the vehicle
(COMMAND_*, SET_MODE, PARAM_SET, SET_POSITION_TARGET_*, MISSION_* writes, SETUP_SIGNING …)
must carry a good signature with a fresh timestamp.

Replays. pymavlink rejects a packet whose timestamp is not newer than the last one of the
same (link id, system, component) stream, but forgets the streams on restart and accepts a
new stream up to 60 s behind its own clock. We persist our timestamp and every stream's last
timestamp in ``<state_dir>/mavlink-signing.json`` (atomic write, every
``persist_interval`` s while they change and on shutdown) and restore them at start, so a
packet recorded before a reboot is rejected after it. Packets received in the last
``persist_interval`` before a power cut are not covered.
"""

from __future__ import annotations

import binascii
import json
import logging
import time
from pathlib import Path

from autopilot.daemon.mavlink.dialect import mavlink
from autopilot.daemon.mavlink.errors import SigningError

log = logging.getLogger(__name__)

STATE_FILE = "mavlink-signing.json"
DEFAULT_KEY_FILE = "mavlink-signing.key"
EPOCH_2015 = 1420070400  # MAVLink signing timestamps count 10 µs units from 2015-01-01 UTC
MAX_STREAMS = 256

#: Message ids that may arrive unsigned when signing is required.
UNSIGNED_OK = frozenset({
    mavlink.MAVLINK_MSG_ID_HEARTBEAT,
    mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_READ,
    mavlink.MAVLINK_MSG_ID_PARAM_REQUEST_LIST,
    mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_LIST,
    mavlink.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
    mavlink.MAVLINK_MSG_ID_MISSION_REQUEST,
    mavlink.MAVLINK_MSG_ID_MISSION_ACK,
    mavlink.MAVLINK_MSG_ID_REQUEST_DATA_STREAM,
    mavlink.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL,  # answered with a NAK only
    mavlink.MAVLINK_MSG_ID_RADIO_STATUS,
    mavlink.MAVLINK_MSG_ID_TIMESYNC,
    mavlink.MAVLINK_MSG_ID_SYSTEM_TIME,
    mavlink.MAVLINK_MSG_ID_PING,
})


def read_key(path: str | Path) -> bytes:
    """The 32-byte key in ``path`` (raw, or 64 hex digits with optional whitespace).

    Raises
    ------
    SigningError
        Unreadable, or not 32 bytes.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise SigningError(f"cannot read signing key {path}: {exc.strerror}") from exc
    text = raw.strip()
    if len(text) == 64:
        try:
            return binascii.unhexlify(text)
        except (binascii.Error, ValueError) as exc:
            raise SigningError(f"{path}: 64 characters but not hex") from exc
    if len(raw) == 32:
        return raw
    raise SigningError(f"{path}: a signing key is 32 bytes raw or 64 hex digits, got {len(raw)} bytes")


def now_timestamp(wall: float | None = None) -> int:
    """MAVLink signing timestamp of the wall clock (10 µs since 2015-01-01)."""
    wall = time.time() if wall is None else wall
    return max(0, int((wall - EPOCH_2015) * 100_000))


def allow_unsigned(require: bool):
    """The ``allow_unsigned_callback`` for pymavlink: everything unless ``require``."""
    if not require:
        return lambda mav, msg_id: True
    return lambda mav, msg_id: msg_id in UNSIGNED_OK


class SigningState:
    """Our timestamp and the streams' last timestamps, shared by all links' parsers."""

    def __init__(self, path: Path | None):
        self.path = path
        self.timestamp = 0
        self.streams: dict[tuple[int, int, int], int] = {}
        self._saved: tuple | None = None

    def load(self) -> None:
        """Restore from the state file; a missing or corrupt file starts empty (logged)."""
        if self.path is None or not self.path.exists():
            return
        try:
            doc = json.loads(self.path.read_text())
            self.timestamp = int(doc["timestamp"])
            for link_id, sysid, compid, ts in doc.get("streams", [])[:MAX_STREAMS]:
                self.streams[(int(link_id), int(sysid), int(compid))] = int(ts)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            log.warning("signing state %s unreadable (%s): starting from the clock", self.path, exc)
        self._saved = self._key()

    def _key(self) -> tuple:
        return self.timestamp, tuple(sorted(self.streams.items()))

    def dirty(self) -> bool:
        return self._key() != self._saved

    def snapshot(self) -> bytes:
        """The state as JSON bytes (marks it saved: call :func:`atomic_write` with it)."""
        if len(self.streams) > MAX_STREAMS:  # keep the freshest streams
            keep = sorted(self.streams.items(), key=lambda kv: kv[1])[-MAX_STREAMS:]
            self.streams.clear()
            self.streams.update(keep)
        self._saved = self._key()
        doc = {"timestamp": self.timestamp,
               "streams": [[*k, v] for k, v in sorted(self.streams.items())]}
        return json.dumps(doc).encode()
