"""Encoders of the emulated devices' wire formats: what the SITL's devices send, which the
drivers (:mod:`drivers`) only ever decode.

- :func:`encode_kvh`: a KVH DSP-1750/1760 36-byte binary frame (:mod:`drivers.gyro.kvh_dsp1760`
  documents the layout and parses it);
- :func:`encode_hdt`: an NMEA 0183 ``$--HDT`` true-heading sentence (:mod:`drivers.gyro.nmea_hdt`);
- :func:`encode_esc_status_payload` / :func:`encode_esc_status`: a DroneCAN ``esc.Status``
  (:mod:`drivers.thrusters.dronecan_codec` decodes it; the transport layer, RawCommand and
  NodeStatus encoders stay there: the thruster driver sends those);
- :func:`encode_pd6`: a PD6 bottom-track ensemble (:mod:`drivers.dvl.pd6`);
- :func:`encode_velocity_json`, :func:`encode_position_json`, :func:`encode_response_json`: the
  Water Linked DVL's JSON reports and replies (:mod:`drivers.dvl.waterlinked_json`; the commands
  the driver sends, ``encode_command_json``, stay there);
- :func:`encode_wrz`, :func:`encode_wrp`: the Water Linked serial reports
  (:mod:`drivers.dvl.waterlinked_serial`; its ``encode_command`` stays there).
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Mapping, Sequence
from typing import Any

from drivers.dvl.pd6 import BAD, Vendor
from drivers.dvl.waterlinked_json import EOL, FORMAT
from drivers.dvl.waterlinked_serial import crc8
from drivers.gyro.kvh_dsp1760 import FRAME_STRUCT, HEADER, crc32_kvh
from drivers.gyro.nmea_hdt import nmea_checksum
from drivers.thrusters.dronecan_codec import (
    ESC_STATUS_DTID,
    PRIORITY_MEDIUM,
    BitWriter,
    EscStatusMessage,
    Frame,
    encode_transfer,
    f16_bits,
    saturate,
)

__all__ = [
    "encode_esc_status",
    "encode_esc_status_payload",
    "encode_hdt",
    "encode_kvh",
    "encode_pd6",
    "encode_position_json",
    "encode_response_json",
    "encode_velocity_json",
    "encode_wrp",
    "encode_wrz",
]


def encode_kvh(
    gyro: Sequence[float],
    seq: int,
    accel: Sequence[float] = (0.0, 0.0, 0.0),
    status: int = 0x77,
    temperature: float = 35.0,
    temp_c100: bool = False,
) -> bytes:
    """Encode one 36-byte frame.

    Parameters
    ----------
    gyro : 3 floats
        Gyro x, y, z in the unit's configured format and units (delta angle or rate; rad or
        deg).
    seq : int
        Sequence counter (taken mod 128).
    accel : 3 floats
        Accelerations, g.
    status : int
        Status byte (0x77: all gyro and accel axes valid).
    temperature : float
        °C.
    temp_c100 : bool
        Send the temperature as °C × 100.
    """
    temp = round(temperature * 100 if temp_c100 else temperature)
    body = FRAME_STRUCT.pack(HEADER, *gyro, *accel, status & 0xFF, seq % 128, temp, 0)[:32]
    return body + struct.pack(">I", crc32_kvh(body))


def encode_hdt(heading: float, talker: str = "HE", decimals: int = 2) -> bytes:
    """Encode ``$<talker>HDT,<deg>,T*hh`` + CR LF from a heading in rad."""
    deg = math.degrees(heading) % 360.0
    if round(deg, decimals) >= 360.0:
        deg = 0.0
    body = f"{talker}HDT,{deg:.{decimals}f},T".encode("ascii")
    return b"$" + body + b"*%02X\r\n" % nmea_checksum(body)


def encode_esc_status_payload(msg: EscStatusMessage) -> bytes:
    """Serialise ``esc.Status`` (110 bits → 14 bytes); every field saturated to its range."""
    w = BitWriter()
    w.uint(saturate(msg.error_count, 0, 0xFFFFFFFF), 32)
    w.uint(f16_bits(msg.voltage), 16)
    w.uint(f16_bits(msg.current), 16)
    w.uint(f16_bits(msg.temperature), 16)
    w.uint(saturate(msg.rpm, -(1 << 17), (1 << 17) - 1), 18)
    w.uint(saturate(msg.power_rating_pct, 0, 127), 7)
    w.uint(saturate(msg.esc_index, 0, 31), 5)
    return w.to_bytes()


def encode_esc_status(
    msg: EscStatusMessage, source_node_id: int, transfer_id: int, priority: int = PRIORITY_MEDIUM
) -> list[Frame]:
    """``esc.Status`` → 3 frames."""
    return encode_transfer(ESC_STATUS_DTID, encode_esc_status_payload(msg), source_node_id, transfer_id, priority)


# ------------------------------------------------------------------ DVLs


def _json_line(obj: Mapping[str, Any]) -> bytes:
    """One compact JSON object and CR LF, as the Water Linked DVL sends its reports."""
    return json.dumps(obj, separators=(",", ":")).encode("utf-8") + EOL


def _wl_line(body: str) -> bytes:
    """A Water Linked serial line: the body, ``*``, its CRC-8 in hex, CR LF."""
    raw = body.encode("ascii")
    return raw + b"*%02x\r\n" % crc8(raw)


def encode_pd6(
    vx: float,
    vy: float,
    vz: float,
    valid: bool = True,
    altitude: float = 1.0,
    distance: tuple[float, float, float] = (0.0, 0.0, 0.0),
    time_since_good: float = 0.0,
    error: float = 0.0,
    vendor: Vendor = "teledyne",
) -> bytes:
    """Encode one PD6 bottom-track ensemble (``:BI``, ``:BS``, ``:BD`` lines, CR LF).

    Parameters
    ----------
    vx, vy, vz : float
        Body-frame velocity (x forward, y starboard, z down), m/s; sent in mm/s with the
        Teledyne axis conventions (N and Z up).
    valid : bool
        Sends ``A`` when true, else ``V`` with -32768 in every component.
    altitude : float
        Range to bottom, m.
    distance : (float, float, float)
        Distance made good east, north, up, m.
    time_since_good : float
        Time since the last good velocity, s.
    error : float
        Error velocity, m/s.
    vendor : {"teledyne", "waterlinked"}
        Conventions of the sender (module docstring): Water Linked sends ``:BI`` in the vehicle
        frame, N and Z positive down and zero ``:BD`` distances and time.
    """
    wl = vendor == "waterlinked"
    if valid:
        t, lo, n, e = (round(v * 1000.0) for v in (vy, vx, vz if wl else -vz, error))
        flag = "A"
    else:
        t = lo = n = e = BAD
        flag = "V"
    bi = (lo, t, n) if wl else (t, lo, n)
    if wl:
        distance, time_since_good = (0.0, 0.0, 0.0), 0.0
    de, dn, du = distance
    return (
        f":BI,{bi[0]:+6d},{bi[1]:+6d},{bi[2]:+6d},{e:+6d},{flag}\r\n"
        f":BS,{t:+6d},{lo:+6d},{n:+6d},{flag}\r\n"
        f":BD,{de:+12.2f},{dn:+12.2f},{du:+12.2f},{altitude:7.2f},{time_since_good:6.2f}\r\n"
    ).encode("ascii")


def encode_response_json(to: str, success: bool = True, result: Any = None, error: str = "") -> bytes:
    """A ``type: response`` line as the DVL sends it (CR LF)."""
    return _json_line(
        {
            "response_to": to,
            "success": success,
            "error_message": error,
            "result": result,
            "format": FORMAT,
            "type": "response",
        }
    )


def encode_velocity_json(
    vx: float,
    vy: float,
    vz: float,
    valid: bool = True,
    altitude: float = 1.0,
    fom: float = 0.002,
    covariance: Sequence[Sequence[float]] | None = None,
    time_ms: float = 100.0,
    time_of_validity: int = 0,
    time_of_transmission: int = 0,
    status: int = 0,
) -> bytes:
    """Encode a ``type: velocity`` report as the DVL sends it.

    Parameters
    ----------
    vx, vy, vz : float
        Velocity in the DVL frame (x forward, y starboard, z down), m/s.
    valid : bool
        Bottom lock (``velocity_valid``).
    altitude : float
        Altitude above the bottom, m (-1 without lock).
    fom : float
        Figure of merit, m/s.
    covariance : 3×3 nested sequence, optional
        Velocity covariance, (m/s)²; zeros by default.
    time_ms : float
        Time since the previous report, ms.
    time_of_validity, time_of_transmission : int
        Unix time, µs.
    status : int
        0 means no errors.

    Returns
    -------
    bytes
        One compact JSON object and CR LF.
    """
    cov = [[0.0] * 3 for _ in range(3)] if covariance is None else [list(r) for r in covariance]
    beams = [
        {"id": i, "velocity": 0.0, "distance": altitude, "rssi": -30.0, "nsd": -90.0, "beam_valid": valid}
        for i in range(4)
    ]
    return _json_line(
        {
            "time": time_ms,
            "vx": vx,
            "vy": vy,
            "vz": vz,
            "fom": fom,
            "covariance": cov,
            "altitude": altitude,
            "transducers": beams,
            "velocity_valid": valid,
            "status": status,
            "format": FORMAT,
            "type": "velocity",
            "time_of_validity": time_of_validity,
            "time_of_transmission": time_of_transmission,
        }
    )


def encode_position_json(
    x: float,
    y: float,
    z: float,
    std: float = 0.1,
    roll: float = 0.0,
    pitch: float = 0.0,
    yaw: float = 0.0,
    ts: float = 0.0,
    status: int = 0,
) -> bytes:
    """Encode a ``type: position_local`` report.

    Parameters
    ----------
    x, y, z : float
        Dead-reckoned position (z down), m.
    std : float
        Standard deviation, m.
    roll, pitch, yaw : float
        Attitude, rad (sent in degrees).
    ts : float
        Report time stamp, s.
    status : int
        0 ok.
    """
    return _json_line(
        {
            "ts": ts,
            "x": x,
            "y": y,
            "z": z,
            "std": std,
            "roll": math.degrees(roll),
            "pitch": math.degrees(pitch),
            "yaw": math.degrees(yaw),
            "type": "position_local",
            "status": status,
            "format": FORMAT,
        }
    )


def encode_wrz(
    vx: float,
    vy: float,
    vz: float,
    valid: bool = True,
    altitude: float = 1.0,
    fom: float = 0.002,
    cov: Sequence[float] | None = None,
    time_of_validity: int = 0,
    time_of_transmission: int = 0,
    time_ms: float = 100.0,
    status: int = 0,
) -> bytes:
    """Encode a ``wrz`` velocity report as the DVL sends it.

    Parameters
    ----------
    vx, vy, vz : float
        Velocity in the DVL frame (x forward, y starboard, z down), m/s.
    valid : bool
        Bottom lock.
    altitude : float
        Altitude above the bottom, m (the DVL sends -1 without lock).
    fom : float
        Figure of merit, m/s.
    cov : sequence of 9 floats, optional
        Row-major velocity covariance, (m/s)²; zeros by default.
    time_of_validity, time_of_transmission : int
        Unix time, µs.
    time_ms : float
        Time since the previous report, ms.
    status : int
        Status bits (bit 0 = high temperature).

    Returns
    -------
    bytes
        One CR LF-terminated line.
    """
    cov = [0.0] * 9 if cov is None else list(cov)
    body = "wrz,{:.3f},{:.3f},{:.3f},{},{:.2f},{:.3f},{},{:d},{:d},{:.2f},{:d}".format(
        vx,
        vy,
        vz,
        "y" if valid else "n",
        altitude,
        fom,
        ";".join(f"{c:g}" for c in cov),
        time_of_validity,
        time_of_transmission,
        time_ms,
        status,
    )
    return _wl_line(body)


def encode_wrp(
    x: float,
    y: float,
    z: float,
    std: float = 0.1,
    roll: float = 0.0,
    pitch: float = 0.0,
    yaw: float = 0.0,
    time_stamp: float = 0.0,
    status: int = 0,
) -> bytes:
    """Encode a ``wrp`` dead-reckoning report.

    Parameters
    ----------
    x, y, z : float
        Position in the DVL's local frame (z down), m.
    std : float
        Position standard deviation, m.
    roll, pitch, yaw : float
        Attitude, rad (sent in degrees).
    time_stamp : float
        Report time, s.
    status : int
        0 ok, 1 error.
    """
    r, p, w = (math.degrees(a) for a in (roll, pitch, yaw))
    body = f"wrp,{time_stamp:.3f},{x:.2f},{y:.2f},{z:.2f},{std:.3g},{r:.1f},{p:.1f},{w:.1f},{status:d}"
    return _wl_line(body)
