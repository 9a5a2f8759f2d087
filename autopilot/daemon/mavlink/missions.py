"""Mission protocol answers (an empty mission; uploads refused) and a MAVFTP NAK.

Missions: MISSION_REQUEST_LIST → MISSION_COUNT 0; MISSION_CLEAR_ALL and an upload of 0 items →
MISSION_ACK ACCEPTED; an upload of items → MISSION_ACK UNSUPPORTED with a STATUSTEXT (waypoint
missions are not implemented); item requests → MISSION_ACK INVALID_SEQUENCE.

MAVFTP: every request gets a NAK (ERR_FileNotFound; ACK for session resets) at once, so
MAVProxy falls back to PARAM_REQUEST_LIST instead of waiting ~11 s.
"""

from __future__ import annotations

import struct

from autopilot.daemon.mavlink.dialect import mavlink as M

FTP_ACK = 128
FTP_NAK = 129
FTP_TERMINATE = 1
FTP_RESET = 2
FTP_ERR_FILE_NOT_FOUND = 10


def _mtype(msg) -> int:
    return int(getattr(msg, "mission_type", 0) or 0)


def request_list(link, req, msg) -> None:
    link.reply(req, M.MAVLink_mission_count_message(req.sysid, req.compid, 0, _mtype(msg)))


def clear_all(link, req, msg) -> None:
    link.reply(req, M.MAVLink_mission_ack_message(req.sysid, req.compid, M.MAV_MISSION_ACCEPTED, _mtype(msg)))


def count(link, req, msg) -> None:
    result = M.MAV_MISSION_ACCEPTED if msg.count == 0 else M.MAV_MISSION_UNSUPPORTED
    link.reply(req, M.MAVLink_mission_ack_message(req.sysid, req.compid, result, _mtype(msg)))
    if msg.count:
        link.statustext(M.MAV_SEVERITY_WARNING, "mission upload refused: missions are not supported")


def item(link, req, msg) -> None:
    link.reply(req, M.MAVLink_mission_ack_message(req.sysid, req.compid, M.MAV_MISSION_UNSUPPORTED, _mtype(msg)))


def request_item(link, req, msg) -> None:
    link.reply(req, M.MAVLink_mission_ack_message(req.sysid, req.compid, M.MAV_MISSION_INVALID_SEQUENCE,
                                                  _mtype(msg)))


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
