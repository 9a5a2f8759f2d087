"""The MAVLink mission protocol (waypoint missions) and a MAVFTP NAK.

Missions (https://mavlink.io/en/services/mission.html), mission_type MISSION:

- upload: MISSION_COUNT → we ask for each item with MISSION_REQUEST_INT (seq 0, 1, …) → the
  GCS sends MISSION_ITEM_INT (or MISSION_ITEM) → MISSION_ACK. An item that does not come within
  ``daemon.mission.item_timeout`` s is asked for again, ``retries`` times, then the upload is
  cancelled (MISSION_ACK OPERATION_CANCELLED). An item with another seq than the one asked for
  (a duplicate, out of order) is not taken: the one expected is asked for again. A new
  MISSION_COUNT restarts the upload. The mission in place is replaced only when every item has
  arrived and the vehicle accepted the whole mission (all of it inside the safety envelope); a
  refusal is a MISSION_ACK error with a STATUSTEXT naming the item;
- download: MISSION_REQUEST_LIST → MISSION_COUNT; MISSION_REQUEST_INT (MISSION_REQUEST) →
  MISSION_ITEM_INT (MISSION_ITEM), as uploaded;
- MISSION_CLEAR_ALL → MISSION_ACK; MISSION_SET_CURRENT and MAV_CMD_DO_SET_MISSION_CURRENT choose
  the current item; MISSION_CURRENT is streamed (1 Hz) and sent at every change;
  MISSION_ITEM_REACHED is sent once per item reached.
- fence and rally points are not supported: their lists are empty; uploading some is refused.

Items: MAV_CMD_NAV_WAYPOINT only. param1 hold time s (NaN: 0), param2 acceptance radius m (0 or
NaN: ``daemon.mission.default_radius``), param3 (pass radius) ignored, param4 yaw deg (NaN: keep
the heading). Frames (z is converted to depth through the origin of ``daemon.mavlink``, which
GLOBAL_POSITION_INT and HOME_POSITION report, so a GCS draws the vehicle and the plan alike):

======================================  ====================================  =====================
frame                                   x, y                                  z → depth
======================================  ====================================  =====================
LOCAL_NED (1)                           m north, east (MISSION_ITEM_INT: m×1e4)  z (m, down)
GLOBAL (0), GLOBAL_INT (5)              lat, lon (MISSION_ITEM_INT: deg×1e7)  origin_alt − z (AMSL)
GLOBAL_RELATIVE_ALT (3), _INT (6)       lat, lon (as above)                   −z (height above home)
======================================  ====================================  =====================

Lat/lon become metres north/east of origin_lat/origin_lon on a flat earth (the inverse of
:func:`autopilot.daemon.mavlink.telemetry.latlon`).

MAVFTP: every request gets a NAK (ERR_FileNotFound; ACK for session resets) at once, so
MAVProxy falls back to PARAM_REQUEST_LIST instead of waiting ~11 s.
"""

from __future__ import annotations

import math
import struct
import time
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

from autopilot.daemon.mavlink import telemetry as tm
from autopilot.daemon.mavlink.dialect import mavlink as M
from autopilot.daemon.mission import Waypoint
from autopilot.model.dynamics import wrap_angle

if TYPE_CHECKING:  # link.py imports this module
    from autopilot.daemon.mavlink.link import Request

FTP_ACK = 128
FTP_NAK = 129
FTP_TERMINATE = 1
FTP_RESET = 2
FTP_ERR_FILE_NOT_FOUND = 10

MISSION = M.MAV_MISSION_TYPE_MISSION
LOCAL_FRAMES = (M.MAV_FRAME_LOCAL_NED,)
AMSL_FRAMES = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT)
RELATIVE_FRAMES = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
LOCAL_INT_SCALE = 1e4  # MISSION_ITEM_INT x, y in a local frame: m × 1e4
GLOBAL_INT_SCALE = 1e7  # deg × 1e7


class ItemRefused(Exception):
    """An item the vehicle cannot take: ``code`` is the MAV_MISSION_RESULT, the text the reason."""

    def __init__(self, code: int, text: str):
        super().__init__(text)
        self.code = code


def _mtype(msg) -> int:
    return int(getattr(msg, "mission_type", 0) or 0)


def _finite(x, code: int, what: str) -> float:
    x = float(x)
    if not math.isfinite(x):
        raise ItemRefused(code, f"{what} must be finite, got {x:g}")
    return x


def to_waypoint(msg, cfg) -> Waypoint:
    """The :class:`Waypoint` of a MISSION_ITEM_INT or MISSION_ITEM; ``cfg``: the MavlinkConfig
    (origin). Raises :class:`ItemRefused` with the MAV_MISSION_RESULT and the reason."""
    is_int = msg.get_type() == "MISSION_ITEM_INT"
    if msg.command != M.MAV_CMD_NAV_WAYPOINT:
        name = M.enums["MAV_CMD"].get(msg.command)
        raise ItemRefused(
            M.MAV_MISSION_UNSUPPORTED,
            f"command {name.name if name else msg.command} is not supported (only MAV_CMD_NAV_WAYPOINT)",
        )
    frame = int(msg.frame)
    if frame not in LOCAL_FRAMES + AMSL_FRAMES + RELATIVE_FRAMES:
        name = M.enums["MAV_FRAME"].get(frame)
        raise ItemRefused(
            M.MAV_MISSION_UNSUPPORTED_FRAME,
            f"frame {name.name if name else frame} is not supported "
            "(LOCAL_NED, GLOBAL(_INT), GLOBAL_RELATIVE_ALT(_INT))",
        )
    hold = 0.0 if math.isnan(msg.param1) else _finite(msg.param1, M.MAV_MISSION_INVALID_PARAM1, "param1 hold time")
    if hold < 0:
        raise ItemRefused(M.MAV_MISSION_INVALID_PARAM1, f"param1 hold time {hold:g} s is negative")
    radius = (
        0.0 if math.isnan(msg.param2) else _finite(msg.param2, M.MAV_MISSION_INVALID_PARAM2, "param2 acceptance radius")
    )
    if radius < 0:
        raise ItemRefused(M.MAV_MISSION_INVALID_PARAM2, f"param2 acceptance radius {radius:g} m is negative")
    yaw = None
    if not math.isnan(msg.param4):
        yaw = math.radians(_finite(msg.param4, M.MAV_MISSION_INVALID_PARAM4, "param4 yaw"))
        yaw = wrap_angle(yaw)
    x = _finite(msg.x, M.MAV_MISSION_INVALID_PARAM5_X, "x")
    y = _finite(msg.y, M.MAV_MISSION_INVALID_PARAM6_Y, "y")
    z = _finite(msg.z, M.MAV_MISSION_INVALID_PARAM7, "z")
    if frame in LOCAL_FRAMES:
        north, east = (x / LOCAL_INT_SCALE, y / LOCAL_INT_SCALE) if is_int else (x, y)
        depth = z
    else:
        lat, lon = (x / GLOBAL_INT_SCALE, y / GLOBAL_INT_SCALE) if is_int else (x, y)
        if not -90 <= lat <= 90:
            raise ItemRefused(M.MAV_MISSION_INVALID_PARAM5_X, f"latitude {lat:g} deg out of range")
        if not -180 <= lon <= 180:
            raise ItemRefused(M.MAV_MISSION_INVALID_PARAM6_Y, f"longitude {lon:g} deg out of range")
        north, east = local_of(cfg, lat, lon)
        depth = cfg.origin_alt - z if frame in AMSL_FRAMES else -z
    return Waypoint(north, east, depth, yaw, hold, radius, bool(msg.autocontinue))


def local_of(cfg, lat: float, lon: float) -> tuple[float, float]:
    """m north, east of the configured origin (flat earth; the inverse of ``telemetry.latlon``)."""
    d_lon = (lon - cfg.origin_lon + 180.0) % 360.0 - 180.0
    north = math.radians(lat - cfg.origin_lat) * tm.EARTH_RADIUS
    east = math.radians(d_lon) * tm.EARTH_RADIUS * max(1e-6, math.cos(math.radians(cfg.origin_lat)))
    return north, east


def _as_int_item(msg, seq: int, sysid: int, compid: int):
    """A stored item as MISSION_ITEM_INT (a float MISSION_ITEM is scaled as the frame wants)."""
    if msg.get_type() == "MISSION_ITEM_INT":
        x, y = msg.x, msg.y
    else:
        scale = LOCAL_INT_SCALE if msg.frame in LOCAL_FRAMES else GLOBAL_INT_SCALE
        x, y = int(round(msg.x * scale)), int(round(msg.y * scale))
    frame = msg.frame
    if msg.get_type() == "MISSION_ITEM":
        frame = {
            M.MAV_FRAME_GLOBAL: M.MAV_FRAME_GLOBAL_INT,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT: M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
        }.get(frame, frame)
    return _item(M.MAVLink_mission_item_int_message, msg, seq, sysid, compid, frame, x, y)


def _as_float_item(msg, seq: int, sysid: int, compid: int):
    """A stored item as MISSION_ITEM (a MISSION_ITEM_INT's x, y unscaled)."""
    if msg.get_type() == "MISSION_ITEM":
        x, y, frame = msg.x, msg.y, msg.frame
    else:
        scale = LOCAL_INT_SCALE if msg.frame in LOCAL_FRAMES else GLOBAL_INT_SCALE
        x, y = msg.x / scale, msg.y / scale
        frame = {
            M.MAV_FRAME_GLOBAL_INT: M.MAV_FRAME_GLOBAL,
            M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT: M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
        }.get(msg.frame, msg.frame)
    return _item(M.MAVLink_mission_item_message, msg, seq, sysid, compid, frame, x, y)


def _item(cls, msg, seq: int, sysid: int, compid: int, frame: int, x, y):
    """``cls`` (MISSION_ITEM or _INT) with ``msg``'s command and params, not current."""
    p = (msg.param1, msg.param2, msg.param3, msg.param4)
    return cls(sysid, compid, seq, frame, msg.command, 0, msg.autocontinue, *p, x, y, msg.z, MISSION)


def _local_item(wp: Waypoint, seq: int, sysid: int, compid: int):
    """A waypoint of a mission not uploaded over this link, as a LOCAL_NED MISSION_ITEM_INT."""
    yaw = math.nan if wp.yaw is None else math.degrees(wp.yaw)
    return M.MAVLink_mission_item_int_message(
        sysid,
        compid,
        seq,
        M.MAV_FRAME_LOCAL_NED,
        M.MAV_CMD_NAV_WAYPOINT,
        0,
        int(wp.autocontinue),
        wp.hold,
        wp.radius,
        0.0,
        yaw,
        int(round(wp.x * LOCAL_INT_SCALE)),
        int(round(wp.y * LOCAL_INT_SCALE)),
        wp.z,
        MISSION,
    )


@dataclass
class Upload:
    """An upload in progress: from ``peer`` (endpoint, address, sysid, compid), ``count`` items."""

    req: Request  # who uploads (replies and the same-peer check)
    count: int
    items: list = field(default_factory=list)  # the messages as received
    waypoints: list = field(default_factory=list)
    deadline: float = 0.0
    tries: int = 0

    @property
    def expected(self) -> int:
        return len(self.items)

    def same_peer(self, req) -> bool:
        a = self.req
        return a.ep is req.ep and a.addr == req.addr and a.sysid == req.sysid and a.compid == req.compid


class MissionProtocol:
    """The mission protocol of one :class:`~autopilot.daemon.mavlink.link.Link`; the mission
    itself is the vehicle's (``vehicle.mission``, a :class:`~autopilot.daemon.mission.MissionRunner`;
    a vehicle without one has an empty mission and refuses uploads)."""

    def __init__(self, link):
        self.link = link
        self.upload: Upload | None = None
        self.stored: list = []  # the items as uploaded, for download
        self.stored_generation = None  # the vehicle mission generation the stored items are
        self.last_done: tuple | None = None  # (peer, count) of the last accepted upload: its late duplicate re-acked
        self.rejected = 0  # items or uploads refused (counted)
        self.ignored = 0  # items out of sequence or outside an upload
        self._sent: tuple | None = None  # (current, state, total) last sent in MISSION_CURRENT
        self._reached_sent: int | None = None

    @property
    def runner(self):
        return getattr(self.link.vehicle, "mission", None)

    @property
    def cfg(self):
        return self.runner.cfg

    # ------------------------------------------------------------------ replies
    def _ack(self, req, result: int, mtype: int = MISSION) -> None:
        self.link.reply(req, M.MAVLink_mission_ack_message(req.sysid, req.compid, result, mtype))

    def _refuse(self, req, result: int, text: str, mtype: int = MISSION) -> None:
        self.rejected += 1
        self._ack(req, result, mtype)
        self.link.statustext(M.MAV_SEVERITY_WARNING, text)

    def _request(self, up: Upload) -> None:
        req = up.req
        self.link.reply(req, M.MAVLink_mission_request_int_message(req.sysid, req.compid, up.expected, MISSION))
        up.deadline = time.monotonic() + self.cfg.item_timeout

    # ------------------------------------------------------------------ download
    def items(self) -> list:
        """The mission's items as messages: as uploaded here, else the vehicle's waypoints in LOCAL_NED."""
        r = self.runner
        if r is None or not r.items:
            return []
        if self.stored_generation == r.generation and len(self.stored) == len(r.items):
            return self.stored
        return [_local_item(wp, i, 0, 0) for i, wp in enumerate(r.items)]

    def on_request_list(self, link, req, msg) -> None:
        n = len(self.items()) if _mtype(msg) == MISSION else 0
        link.reply(req, M.MAVLink_mission_count_message(req.sysid, req.compid, n, _mtype(msg)))

    def on_request_item(self, link, req, msg) -> None:
        items = self.items() if _mtype(msg) == MISSION else []
        if not 0 <= msg.seq < len(items):
            self._ack(req, M.MAV_MISSION_INVALID_SEQUENCE, _mtype(msg))
            return
        build = _as_int_item if msg.get_type() == "MISSION_REQUEST_INT" else _as_float_item
        item = build(items[msg.seq], msg.seq, req.sysid, req.compid)
        item.current = int(msg.seq == self.runner.current)
        link.reply(req, item)

    # ------------------------------------------------------------------ upload
    def on_count(self, link, req, msg) -> None:
        mtype, n = _mtype(msg), int(msg.count)
        if mtype != MISSION:
            if n == 0:
                self._ack(req, M.MAV_MISSION_ACCEPTED, mtype)
            else:
                self._refuse(req, M.MAV_MISSION_UNSUPPORTED, "fence and rally points are not supported", mtype)
            return
        if self.runner is None:
            self._refuse(req, M.MAV_MISSION_UNSUPPORTED, "mission upload refused: this vehicle has no missions")
            return
        if self.upload is not None and not self.upload.same_peer(req):
            self._refuse(req, M.MAV_MISSION_DENIED, "mission upload refused: another upload is in progress")
            return
        if n > self.cfg.max_items:
            self.upload = None
            self._refuse(
                req,
                M.MAV_MISSION_NO_SPACE,
                f"mission of {n} items refused: at most {self.cfg.max_items} (daemon.mission.max_items)",
            )
            return
        if n == 0:
            self.upload = None
            self._clear(req)
            return
        self.upload = Upload(req, n)
        self._request(self.upload)

    def on_item(self, link, req, msg) -> None:
        up = self.upload
        if _mtype(msg) != MISSION:
            self.ignored += 1
            return
        if up is None or not up.same_peer(req):
            last = self.last_done
            if up is None and last is not None and msg.seq == last[1] - 1 and _same(last[0], req):
                self._ack(req, M.MAV_MISSION_ACCEPTED)  # our ACK was lost: the GCS sent the last item again
            else:
                self.ignored += 1
            return
        if msg.seq != up.expected:  # a duplicate or out of order: ask again for the one expected
            self.ignored += 1
            self._request(up)
            return
        try:
            wp = to_waypoint(msg, link.config)
        except ItemRefused as exc:
            self.upload = None
            self._refuse(req, exc.code, f"mission refused: item {msg.seq}: {exc}")
            return
        why = self.runner.check_item(msg.seq, wp)
        if why:  # outside the safety envelope: refused at once, naming the item
            self.upload = None
            self._refuse(req, M.MAV_MISSION_ERROR, f"mission refused: {why}")
            return
        up.items.append(msg)
        up.waypoints.append(wp)
        up.tries = 0
        if up.expected < up.count:
            self._request(up)
            return
        self.upload = None
        res = self.runner.upload(up.waypoints, req.source)
        if not res.accepted:
            self.rejected += 1
            self._ack(req, M.MAV_MISSION_ERROR)  # the vehicle announced the reason itself
            return
        self.stored, self.stored_generation = list(up.items), self.runner.generation
        self.last_done = (req, up.count)
        self._ack(req, M.MAV_MISSION_ACCEPTED)
        self.send_current()

    # ------------------------------------------------------------------ clear, current
    def _clear(self, req) -> None:
        if self.runner is not None:
            self.runner.clear(req.source)
        self.stored, self.stored_generation = [], None
        self._ack(req, M.MAV_MISSION_ACCEPTED)
        self.send_current()

    def on_clear_all(self, link, req, msg) -> None:
        if _mtype(msg) not in (MISSION, M.MAV_MISSION_TYPE_ALL):
            self._ack(req, M.MAV_MISSION_ACCEPTED, _mtype(msg))  # no fence or rally points: nothing to clear
            return
        if self.upload is not None and self.upload.same_peer(req):
            self.upload = None
        self._clear(req)

    def set_current(self, req, seq: int):
        """Make ``seq`` the current item; returns the CommandResult (None: no missions here)."""
        if self.runner is None:
            return None
        res = self.runner.set_current(int(seq), req.source)
        if res.accepted:
            self.send_current()
        return res

    def on_set_current(self, link, req, msg) -> None:
        res = self.set_current(req, msg.seq)
        if res is None or not res.accepted:
            self._refuse(
                req,
                M.MAV_MISSION_INVALID_SEQUENCE,
                f"set current refused: {res.reason if res else 'this vehicle has no missions'}",
            )

    def send_current(self) -> None:
        tel = self.link.vehicle.snapshot()
        if self.runner is not None:  # between cycles: the snapshot's copy may be a cycle old
            extra = dict(tel.extra) if isinstance(tel.extra, dict) else {}
            extra["mission"] = self.runner.status()
            tel = replace(tel, extra=extra)
        m = tm.mission_current(tel)
        self._sent = (m.seq, m.mission_state, m.total, m.mission_mode)
        self.link.broadcast(m)

    # ------------------------------------------------------------------ periodic
    def tick(self, mono: float) -> None:
        """Upload timeouts; MISSION_CURRENT on a change; MISSION_ITEM_REACHED for each item reached."""
        up = self.upload
        if up is not None and mono >= up.deadline:
            up.tries += 1
            if up.tries > self.cfg.retries:
                self.upload = None
                self._refuse(
                    up.req,
                    M.MAV_MISSION_OPERATION_CANCELLED,
                    f"mission upload cancelled: item {up.expected} of {up.count} did not come",
                )
            else:
                self._request(up)
        r = self.runner
        if r is None:
            return
        st = r.status()
        if self._reached_sent is None:
            self._reached_sent = st["reached_count"]
        new = st["reached_count"] - self._reached_sent
        if new > 0:
            for seq in st["reached_seqs"][-new:]:
                self.link.broadcast(M.MAVLink_mission_item_reached_message(seq))
            self._reached_sent = st["reached_count"]
        now = (st["current"], tm.MISSION_STATES.get(st["state"], 0), st["total"], int(st["selected"]))
        if now != self._sent:
            self.send_current()


def _same(a, b) -> bool:
    return a.ep is b.ep and a.addr == b.addr and a.sysid == b.sysid and a.compid == b.compid


def ftp(link, req, msg) -> None:
    payload = bytes(msg.payload)
    if len(payload) < 12:
        return
    seq, session, opcode = struct.unpack_from("<HBB", payload)
    if opcode in (FTP_TERMINATE, FTP_RESET):
        head = struct.pack("<HBBBBBBI", (seq + 1) & 0xFFFF, session, FTP_ACK, 0, opcode, 0, 0, 0)
    else:
        head = struct.pack("<HBBBBBBI", (seq + 1) & 0xFFFF, session, FTP_NAK, 1, opcode, 0, 0, 0)
        head += bytes([FTP_ERR_FILE_NOT_FOUND])
    body = list(head) + [0] * (251 - len(head))
    link.reply(req, M.MAVLink_file_transfer_protocol_message(0, req.sysid, req.compid, body))
