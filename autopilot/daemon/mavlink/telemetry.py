"""Telemetry messages built from a :class:`Telemetry` snapshot (pure functions, no I/O).

Frames: η = [x, y, z, ψ] NED; ν = [u, v, w, r] body. NED velocity = R(ψ)·[u, v], w.
SYS_STATUS sensor bits: DVL → VISION_POSITION (ArduSub reports its DVL as visual odometry),
FOG → 3D_GYRO, pressure → ABSOLUTE_PRESSURE, thrusters → MOTOR_OUTPUTS, plus PREARM_CHECK
(healthy = armable), AHRS (healthy = gyro healthy), GEOFENCE (the depth limit: unhealthy only
while the depth_exceeded failsafe is active), and the control loops engaged in a flying mode.
"""

from __future__ import annotations

import itertools
import math
import unicodedata
import zlib

from autopilot.control.modes import Mode
from autopilot.daemon.mavlink import compmeta
from autopilot.daemon.mavlink import modes as mm
from autopilot.daemon.mavlink.dialect import mavlink as M
from autopilot.model.dynamics import wrap_angle

SENSOR_BITS = {
    "dvl": M.MAV_SYS_STATUS_SENSOR_VISION_POSITION,
    "gyro": M.MAV_SYS_STATUS_SENSOR_3D_GYRO,
    "pressure": M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
    "thrusters": M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS,
}
CONTROL_BITS = (
    M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | M.MAV_SYS_STATUS_SENSOR_YAW_POSITION
    | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
)
EARTH_RADIUS = 6_378_137.0  # m, WGS-84 equatorial (flat-earth offset from the origin)

# Parameters are all REAL32, whose value is the same float under either encoding; exactly one
# PARAM_ENCODE bit is to be set, and BYTEWISE is PX4's (the identity we present, what QGC and
# MAVSDK assume for it). PARAM_FLOAT is the deprecated name of C_CAST: not both.
CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
)
AUTOPILOT = M.MAV_AUTOPILOT_PX4  # how the modes are presented: see autopilot.daemon.mavlink.modes
FLIGHT_SW_VERSION = (0 << 24) | (1 << 16) | (0 << 8) | M.FIRMWARE_VERSION_TYPE_DEV  # 0.1.0 dev


def boot_ms(tel) -> int:
    """time_boot_ms (uint32, ms): wraps after 49.7 days, as an autopilot's millis() does."""
    return max(0, int((tel.t - tel.boot_time) * 1000)) & 0xFFFFFFFF


def boot_us(tel) -> int:
    """A uint64 time_usec (µs since boot)."""
    return max(0, int((tel.t - tel.boot_time) * 1e6))


def boot_us32(tel) -> int:
    """A uint32 time_usec (SERVO_OUTPUT_RAW's): wraps every 71.6 min, as ArduPilot's micros()
    does; unwrapped it stopped packing after 1.2 h of uptime."""
    return boot_us(tel) & 0xFFFFFFFF


def heartbeat(tel):
    base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if tel.armed:
        base |= M.MAV_MODE_FLAG_SAFETY_ARMED
    if tel.failsafes:
        status = M.MAV_STATE_CRITICAL
    elif tel.armed:
        status = M.MAV_STATE_ACTIVE
    else:
        status = M.MAV_STATE_STANDBY
    return M.MAVLink_heartbeat_message(
        M.MAV_TYPE_SUBMARINE, AUTOPILOT, base, mm.presented(tel.mode, tel.armed, _mission(tel)), status, 3
    )


def _mission(tel) -> dict | None:
    return tel.extra.get("mission") if isinstance(tel.extra, dict) else None


def sys_status(tel, errors_comm: int = 0, period: float = 0.1, counts: tuple[int, int, int] = (0, 0, 0)):
    """SYS_STATUS. Error counters (uint16, saturating): ``errors_comm`` malformed packets +
    signing rejections; ``errors_count1`` signing rejections, ``errors_count2`` refused
    requests (commands, PARAM_SETs, setpoints), ``errors_count3`` malformed packets (``counts``,
    from :func:`link_counts`), ``errors_count4`` control-loop overruns."""
    present = enabled = health = 0
    for name, bit in SENSOR_BITS.items():
        h = tel.sensors.get(name)
        if h is None:
            continue
        present |= bit if h.present else 0
        enabled |= bit if h.enabled else 0
        health |= bit if h.healthy else 0
    if "thrusters" in tel.failsafes or "thruster_fault" in tel.failsafes:
        health &= ~SENSOR_BITS["thrusters"]
    gyro = tel.sensors.get("gyro")
    present |= M.MAV_SYS_STATUS_AHRS | M.MAV_SYS_STATUS_PREARM_CHECK | M.MAV_SYS_STATUS_GEOFENCE
    enabled |= M.MAV_SYS_STATUS_AHRS | M.MAV_SYS_STATUS_PREARM_CHECK | M.MAV_SYS_STATUS_GEOFENCE
    if gyro is not None and gyro.healthy:
        health |= M.MAV_SYS_STATUS_AHRS
    if tel.prearm_ok:
        health |= M.MAV_SYS_STATUS_PREARM_CHECK
    if not any("depth" in f for f in tel.failsafes):
        health |= M.MAV_SYS_STATUS_GEOFENCE
    present |= CONTROL_BITS
    if tel.armed and tel.mode is not Mode.STANDBY:
        enabled |= CONTROL_BITS
        health |= CONTROL_BITS
    load = int(min(1000, max(0, _fin(tel.loop_compute_ms) / (period * 1000.0) * 1000)))
    mv, ca = battery(tel)
    c1, c2, c3 = (min(int(c), 0xFFFF) for c in counts)
    return M.MAVLink_sys_status_message(
        present,
        enabled,
        health,
        load,
        mv,
        ca,
        -1,
        0,
        min(errors_comm, 0xFFFF),
        c1,
        c2,
        c3,
        min(tel.overruns, 0xFFFF),
        0,
        0,
        0,
    )


def link_counts(stats) -> tuple[int, tuple[int, int, int]]:
    """(errors_comm, (count1, count2, count3)) of :func:`sys_status` from a LinkStats total."""
    return stats.malformed + stats.signing_rejected, (stats.signing_rejected, stats.refused, stats.malformed)


def battery(tel) -> tuple[int, int]:
    """(mV, cA) of the thruster bus from the fresh esc.Status reports: mean voltage, summed
    current; (UINT16_MAX, -1) = unknown when no ESC reports."""
    fresh = [e for e in tel.escs if e is not None and e.fresh and math.isfinite(e.voltage) and math.isfinite(e.current)]
    if not fresh:
        return 0xFFFF, -1
    volts = sum(e.voltage for e in fresh) / len(fresh)
    amps = sum(e.current for e in fresh)
    return int(min(0xFFFE, max(0, round(volts * 1000)))), int(min(32767, max(0, round(amps * 100))))


def battery_status(tel):
    """BATTERY_STATUS of the thruster bus: voltage in cell 0 (cells not measured), current;
    consumption, remaining and temperature unknown."""
    mv, ca = battery(tel)
    return M.MAVLink_battery_status_message(
        0,
        M.MAV_BATTERY_FUNCTION_ALL,
        M.MAV_BATTERY_TYPE_UNKNOWN,
        0x7FFF,
        [mv] + [0xFFFF] * 9,
        ca,
        -1,
        -1,
        -1,
        0,
        M.MAV_BATTERY_CHARGE_STATE_UNDEFINED,
        [0] * 4,
        0,
        0,
    )


POSITION_AND_YAW = 0x9F8  # type_mask: velocity, acceleration and yaw rate ignored


def position_target_local_ned(tel):
    """The reference η_r the controller tracks (NED, m and rad): a GCS plots it against η."""
    r = [_fin(v) for v in tel.eta_r[:4]]
    return M.MAVLink_position_target_local_ned_message(
        boot_ms(tel),
        M.MAV_FRAME_LOCAL_NED,
        POSITION_AND_YAW,
        r[0],
        r[1],
        r[2],
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        wrap_angle(r[3]),
        0.0,
    )


def _ned_velocity(tel):
    psi = float(tel.eta[3])
    u, v, w = float(tel.nu[0]), float(tel.nu[1]), float(tel.nu[2])
    c, s = math.cos(psi), math.sin(psi)
    return c * u - s * v, s * u + c * v, w


def attitude(tel):
    return M.MAVLink_attitude_message(boot_ms(tel), 0.0, 0.0, wrap_angle(float(tel.eta[3])), 0.0, 0.0, float(tel.nu[3]))


def local_position_ned(tel):
    vx, vy, vz = _ned_velocity(tel)
    return M.MAVLink_local_position_ned_message(
        boot_ms(tel), float(tel.eta[0]), float(tel.eta[1]), float(tel.eta[2]), vx, vy, vz
    )


def latlon(cfg, north: float, east: float) -> tuple[int, int]:
    """degE7 of a local NED offset from the configured origin (flat earth)."""
    lat = cfg.origin_lat + math.degrees(north / EARTH_RADIUS)
    lon = cfg.origin_lon + math.degrees(east / (EARTH_RADIUS * max(1e-6, math.cos(math.radians(cfg.origin_lat)))))
    return int(round(lat * 1e7)), int(round(lon * 1e7))


def _fin(x, default: float = 0.0) -> float:
    """A float for an integer field: NaN/inf (no depth yet, a missing sensor) become ``default``."""
    x = float(x)
    return x if math.isfinite(x) else default


def _i16(x: float) -> int:
    return int(max(-32768, min(32767, round(_fin(x)))))


def global_position_int(tel, cfg):
    lat, lon = latlon(cfg, _fin(tel.eta[0]), _fin(tel.eta[1]))
    vx, vy, vz = _ned_velocity(tel)
    hdg = int(round(math.degrees(_fin(tel.eta[3])) * 100)) % 36000
    depth = _fin(tel.depth)  # NaN until the pressure sensor is zeroed
    alt = int(round((cfg.origin_alt - depth) * 1000))
    return M.MAVLink_global_position_int_message(
        boot_ms(tel), lat, lon, alt, int(round(-depth * 1000)), _i16(vx * 100), _i16(vy * 100), _i16(vz * 100), hdg
    )


def scaled_pressure(tel):
    return M.MAVLink_scaled_pressure_message(
        boot_ms(tel), float(tel.pressure) / 100.0, 0.0, _i16(float(tel.water_temperature) * 100), 0
    )


def servo_output_raw(tel, full_scale: float):
    pwm = [int(max(1100, min(1900, round(1500 + 400 * _fin(u) / full_scale)))) for u in tel.thrusts[:8]]
    pwm += [0] * (8 - len(pwm))
    return M.MAVLink_servo_output_raw_message(boot_us32(tel), 0, *pwm)


def actuator_output_status(tel):
    n = min(8, len(tel.thrusts))
    act = [float(u) for u in tel.thrusts[:n]] + [0.0] * (32 - n)
    return M.MAVLink_actuator_output_status_message(boot_us(tel), (1 << n) - 1, act)


def named_values(tel) -> list:
    """s1..s4 (sliding variables), loop_ms (compute), late_ms (true lateness of the last cycle),
    late_max (worst since start, ms), missed (deadlines skipped by the last cycle), overruns."""
    t = boot_ms(tel)
    out = [
        M.MAVLink_named_value_float_message(t, f"s{i + 1}".encode(), float(tel.s[i])) for i in range(min(4, len(tel.s)))
    ]
    out.append(M.MAVLink_named_value_float_message(t, b"loop_ms", float(tel.loop_compute_ms)))
    out.append(M.MAVLink_named_value_float_message(t, b"late_ms", float(tel.loop_lateness_ms)))
    out.append(M.MAVLink_named_value_float_message(t, b"late_max", float(tel.loop_late_max_ms)))
    out.append(M.MAVLink_named_value_float_message(t, b"missed", float(tel.loop_missed)))
    out.append(M.MAVLink_named_value_float_message(t, b"overruns", float(tel.overruns)))
    return out


def _upper_triangle(diag: list[float]) -> list[float]:
    """The 21 upper-triangle entries (row-major) of a 6×6 matrix with this diagonal (NaN =
    unknown: MAVLink's "first element NaN" convention is kept by the caller)."""
    out: list[float] = []
    for i in range(6):
        out.extend(diag[i] if j == i else 0.0 for j in range(i, 6))
    return out


def odometry(tel):
    """ODOMETRY: the estimate (position NED, body velocity) with its covariance, the operator's
    "how good is the position": pose variance [x, y, z, roll, pitch, yaw], velocity [u, v, w, p,
    q, r] (m², rad², (m/s)², (rad/s)²; roll and pitch are not estimated: NaN)."""
    se = [float(v) for v in getattr(tel, "sigma_eta", ())] or [math.nan] * 4
    sn = [float(v) for v in getattr(tel, "sigma_nu", ())] or [math.nan] * 4
    pose = _upper_triangle([se[0] ** 2, se[1] ** 2, se[2] ** 2, math.nan, math.nan, se[3] ** 2])
    vel = _upper_triangle([sn[0] ** 2, sn[1] ** 2, sn[2] ** 2, math.nan, math.nan, sn[3] ** 2])
    if not math.isfinite(se[0]):
        pose = [math.nan] + [0.0] * 20  # unknown
    if not math.isfinite(sn[0]):
        vel = [math.nan] + [0.0] * 20
    psi = wrap_angle(_fin(tel.eta[3]))
    q = [math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)]
    return M.MAVLink_odometry_message(
        boot_us(tel),
        M.MAV_FRAME_LOCAL_NED,
        M.MAV_FRAME_BODY_FRD,
        _fin(tel.eta[0]),
        _fin(tel.eta[1]),
        _fin(tel.eta[2]),
        q,
        _fin(tel.nu[0]),
        _fin(tel.nu[1]),
        _fin(tel.nu[2]),
        0.0,
        0.0,
        _fin(tel.nu[3]),
        pose,
        vel,
        0,
        M.MAV_ESTIMATOR_TYPE_NAIVE,
        0,
    )


DELAY_NAMES = {"dvl": b"dly_dvl", "gyro": b"dly_gyro", "pressure": b"dly_pres"}


def estimator_values(tel) -> list:
    """NAMED_VALUE_FLOAT: the measured delay per sensor (dly_dvl, dly_gyro, dly_pres: s from the
    measurement to the instant the force computed from it acts) and the estimate's 1σ
    (sig_x, sig_y, sig_z m, sig_psi rad), and the delay guard's dg_wide and dg_count."""
    t = boot_ms(tel)
    out = [
        M.MAVLink_named_value_float_message(t, DELAY_NAMES[k], float(v))
        for k, v in getattr(tel, "delays", {}).items()
        if k in DELAY_NAMES
    ]
    for name, v in zip((b"sig_x", b"sig_y", b"sig_z", b"sig_psi"), getattr(tel, "sigma_eta", ()), strict=False):
        out.append(M.MAVLink_named_value_float_message(t, name, float(v)))
    extra = getattr(tel, "extra", None)  # the delay guard: dg_wide 1 while Ω is widened, dg_count widenings
    guard = extra.get("delay_guard") if isinstance(extra, dict) else None
    if guard:
        out.append(M.MAVLink_named_value_float_message(t, b"dg_wide", float(guard["widened"])))
        out.append(M.MAVLink_named_value_float_message(t, b"dg_count", float(guard["widenings"])))
    return out


def current_mode(tel):
    """CURRENT_MODE; intended_custom_mode is the controller chosen for arming while disarmed."""
    cm = mm.presented(tel.mode, tel.armed, _mission(tel))
    want = tel.extra.get("requested_mode") if isinstance(tel.extra, dict) else None
    intended = mm.custom_mode(Mode(want)) if want is not None and not tel.armed else cm
    if (_mission(tel) or {}).get("selected"):
        intended = mm.MISSION_MODE
    return M.MAVLink_current_mode_message(M.MAV_STANDARD_MODE_NON_STANDARD, cm, intended)


MISSION_STATES = {
    "none": M.MISSION_STATE_NO_MISSION,
    "not started": M.MISSION_STATE_NOT_STARTED,
    "active": M.MISSION_STATE_ACTIVE,
    "paused": M.MISSION_STATE_PAUSED,
    "complete": M.MISSION_STATE_COMPLETE,
}


def mission_current(tel):
    """MISSION_CURRENT: the current item, the mission's size and state, and whether the mission
    mode is selected (mission_mode 1; it flies while armed)."""
    m = _mission(tel) or {}
    flying = 1 if m.get("selected") else 0
    return M.MAVLink_mission_current_message(
        int(m.get("current", 0)),
        int(m.get("total", 0)),
        MISSION_STATES.get(m.get("state"), M.MISSION_STATE_UNKNOWN),
        flying,
    )


def available_modes(index: int = 0) -> list:
    """AVAILABLE_MODES for mode ``index`` (1-based), or all when 0; every mode is user-selectable."""
    modes = [(m.name, cm, M.MAV_STANDARD_MODE_NON_STANDARD) for m, cm in mm.CUSTOM_MODES.items()]
    modes.append(("MISSION", mm.MISSION_MODE, M.MAV_STANDARD_MODE_MISSION))
    out = []
    for i, (name, cm, std) in enumerate(modes, start=1):
        if index in (0, i):
            out.append(M.MAVLink_available_modes_message(len(modes), i, std, cm, 0, name.encode()))
    return out


#: AVAILABLE_MODES_MONITOR.seq: changes whenever the mode table does (a GCS then re-reads it)
MODES_SEQ = zlib.crc32(repr(sorted((m.name, v) for m, v in mm.CUSTOM_MODES.items())).encode() + b"MISSION") & 0xFF


def available_modes_monitor():
    return M.MAVLink_available_modes_monitor_message(MODES_SEQ)


def home_position(tel, cfg):
    lat, lon = latlon(cfg, 0.0, 0.0)
    return M.MAVLink_home_position_message(
        lat, lon, int(round(cfg.origin_alt * 1000)), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, boot_us(tel)
    )


def autopilot_version(system_id: int, component_id: int):
    uid = (system_id << 8) | component_id
    return M.MAVLink_autopilot_version_message(
        CAPABILITIES, FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, uid, [0] * 18
    )


#: What a non-ASCII character in a text becomes (pymavlink-based GCSs decode STATUSTEXT as ASCII)
ASCII = {
    "ρ": "rho",
    "Ω": "Omega",
    "ω": "omega",
    "λ": "lambda",
    "ψ": "psi",
    "η": "eta",
    "ν": "nu",
    "τ": "tau",
    "σ": "sigma",
    "α": "alpha",
    "β": "beta",
    "γ": "gamma",
    "δ": "delta",
    "Δ": "Delta",
    "ε": "eps",
    "θ": "theta",
    "φ": "phi",
    "κ": "kappa",
    "μ": "u",
    "µ": "u",
    "π": "pi",
    "ζ": "zeta",
    "ξ": "xi",
    "≤": "<=",
    "≥": ">=",
    "≠": "!=",
    "≈": "~",
    "→": "->",
    "←": "<-",
    "↔": "<->",
    "⇒": "=>",
    "×": "x",
    "·": "*",
    "−": "-",
    "–": "-",
    "—": "-",
    "±": "+/-",
    "°": " deg",
    "²": "^2",
    "³": "^3",
    "√": "sqrt",
    "∞": "inf",
    "…": "...",
    "‖": "||",
    "‘": "'",
    "’": "'",
    "“": '"',
    "”": '"',
    "†": "+",
    "∈": " in ",
}


def ascii_text(text: str) -> str:
    """``text`` in printable ASCII: Greek letters and symbols spelled out (ρ → rho, ≤ → <=),
    accents dropped, anything else '?'."""
    if text.isascii():
        return text
    out = []
    for ch in text:
        if ch.isascii():
            out.append(ch)
        elif ch in ASCII:
            out.append(ASCII[ch])
        else:
            base = unicodedata.normalize("NFKD", ch).encode("ascii", "ignore").decode()
            out.append(base or "?")
    return "".join(out)


_STATUSTEXT_IDS = itertools.cycle(range(1, 65536))  # the id linking one text's chunks (0: a single message)


def statustext(severity: int, text: str) -> list:
    """STATUSTEXT in ASCII: one message (id 0) up to 50 characters, else chunks of exactly 50
    (``id`` > 0 links them, ``chunk_seq`` numbers them) and a shorter last one, empty when the
    text is a multiple of 50, since a receiver takes a chunk under 50 as the end."""
    raw = ascii_text(text).encode("ascii", errors="replace")[: 50 * 20]
    if len(raw) <= 50:
        return [M.MAVLink_statustext_message(int(severity), raw, 0, 0)]
    sid = next(_STATUSTEXT_IDS)
    chunks = [raw[i : i + 50] for i in range(0, len(raw), 50)]
    if len(chunks[-1]) == 50:
        chunks.append(b"")
    return [M.MAVLink_statustext_message(int(severity), c, sid, k) for k, c in enumerate(chunks)]


def _errors(link, tel):
    comm, counts = link_counts(link.stats_total())
    return comm, link.period(tel), counts


#: Stream name → builder(tel, link) returning a message or a list of messages.
STREAMS = {
    "SYS_STATUS": lambda tel, link: sys_status(tel, *_errors(link, tel)),
    "ATTITUDE": lambda tel, link: attitude(tel),
    "LOCAL_POSITION_NED": lambda tel, link: [local_position_ned(tel), odometry(tel)],
    "GLOBAL_POSITION_INT": lambda tel, link: global_position_int(tel, link.config),
    "SCALED_PRESSURE": lambda tel, link: scaled_pressure(tel),
    "SERVO_OUTPUT_RAW": lambda tel, link: servo_output_raw(tel, link.config.thrust_full_scale),
    "ACTUATOR_OUTPUT_STATUS": lambda tel, link: actuator_output_status(tel),
    "NAMED_VALUE_FLOAT": lambda tel, link: named_values(tel) + estimator_values(tel),
    "CURRENT_MODE": lambda tel, link: current_mode(tel),
    "AVAILABLE_MODES_MONITOR": lambda tel, link: available_modes_monitor(),
    "BATTERY_STATUS": lambda tel, link: battery_status(tel),
    "POSITION_TARGET_LOCAL_NED": lambda tel, link: position_target_local_ned(tel),
    "MISSION_CURRENT": lambda tel, link: mission_current(tel),
    # not streamed by default; MAVSDK sets a rate for it on connect (no VTOL, no landed state)
    "EXTENDED_SYS_STATE": lambda tel, link: M.MAVLink_extended_sys_state_message(
        M.MAV_VTOL_STATE_UNDEFINED, M.MAV_LANDED_STATE_UNDEFINED
    ),
    "HEARTBEAT": lambda tel, link: heartbeat(tel),
}

#: Messages MAV_CMD_REQUEST_MESSAGE can ask for (id → builder(tel, link, param2)).
REQUESTABLE = {
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: lambda tel, link, p2: autopilot_version(
        link.config.system_id, link.config.component_id
    ),
    M.MAVLINK_MSG_ID_HOME_POSITION: lambda tel, link, p2: home_position(tel, link.config),
    M.MAVLINK_MSG_ID_AVAILABLE_MODES: lambda tel, link, p2: available_modes(int(p2)),
    compmeta.MSG_ID_COMPONENT_METADATA: lambda tel, link, p2: compmeta.component_metadata(boot_ms(tel)),
}
for _name, _build in STREAMS.items():
    REQUESTABLE[getattr(M, f"MAVLINK_MSG_ID_{_name}")] = (lambda b: lambda tel, link, p2: b(tel, link))(_build)
REQUESTABLE[M.MAVLINK_MSG_ID_ODOMETRY] = lambda tel, link, p2: odometry(tel)
