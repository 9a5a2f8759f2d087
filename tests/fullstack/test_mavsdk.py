"""MAVSDK (the real SDK from PyPI: its C++ core through ctypes) flies the daemon in the full-stack
SITL: discover, telemetry, parameters (get, set, a refused set), arm, offboard to a depth with
PositionNedYaw and reach it, offboard stop, a 3-waypoint mission planned in GLOBAL_RELATIVE_ALT_INT
(as QGC plans) uploaded, started, every item reached, downloaded and cleared, disarm. Every command
it sends must be accepted."""

import math
import os
import queue
import signal
import subprocess
import sys
import threading
import time

import pytest

from autopilot.daemon.mavlink import dialect
from sitl.fullstack import free_udp_port
from tests.conftest import ROOT

pytestmark = pytest.mark.slow
mavsdk = pytest.importorskip("mavsdk", reason="MAVSDK is not installed (pip install mavsdk)")

from mavsdk import ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.mission_raw import MissionItem, MissionRaw  # noqa: E402
from mavsdk.plugins.offboard import Offboard, PositionNedYaw  # noqa: E402
from mavsdk.plugins.param import Param, ParamError  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, Telemetry  # noqa: E402

M = dialect.mavlink
DENIED, FAILED = M.MAV_RESULT_DENIED, M.MAV_RESULT_FAILED
TEMPORARILY_REJECTED, ARM = M.MAV_RESULT_TEMPORARILY_REJECTED, M.MAV_CMD_COMPONENT_ARM_DISARM
TARGET_DEPTH = 0.6  # m below the surface, where the vehicle floats before arming
EARTH_RADIUS = 6_378_137.0  # m, the daemon's flat-earth origin conversion


def _reader(proc, q):
    for line in proc.stdout:
        q.put(line.rstrip("\n"))


def _wait(pred, timeout, what):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        v = pred()
        if v:
            return v
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def _retry(fn, timeout, what):
    """Call ``fn`` until it does not raise (pre-arm checks pass once every sensor is fresh)."""
    end = time.monotonic() + timeout
    while True:
        try:
            return fn()
        except mavsdk.MavsdkError as exc:
            if time.monotonic() > end:
                raise AssertionError(f"{what}: {exc}") from exc
            time.sleep(1.0)


def _tlog_messages(path):
    """The messages of a tlog: records of an 8-byte timestamp and one MAVLink packet."""
    b = path.read_bytes()
    mav = M.MAVLink(None)
    i = 0
    while i + 11 <= len(b):
        magic, length = b[i + 8], b[i + 9]
        n = 12 + length + (13 if b[i + 10] & 1 else 0) if magic == 0xFD else 8 + length
        yield from mav.parse_buffer(b[i + 8 : i + 8 + n]) or []
        i += 8 + n


def _acks(run_dir):
    """Every COMMAND_ACK the daemon sent, from its tlog."""
    return [
        m
        for tlog in run_dir.rglob("daemon.tlog")
        for m in _tlog_messages(tlog)
        if m.get_type() == "COMMAND_ACK" and m.get_srcSystem() == 1
    ]


def _mission_items(home, north, east, waypoints):
    """NAV_WAYPOINTs in GLOBAL_RELATIVE_ALT_INT from ``home`` (MAVSDK's Telemetry.home()):
    ``waypoints`` (dn, de, depth, hold) relative to (north, east); altitude = −depth."""
    out = []
    for seq, (dn, de, depth, hold) in enumerate(waypoints):
        lat = home.latitude_deg + math.degrees((north + dn) / EARTH_RADIUS)
        r_east = EARTH_RADIUS * math.cos(math.radians(home.latitude_deg))
        lon = home.longitude_deg + math.degrees((east + de) / r_east)
        out.append(
            MissionItem(
                seq,
                M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                M.MAV_CMD_NAV_WAYPOINT,
                int(seq == 0),
                1,
                hold,
                0.25,
                0.0,
                float("nan"),
                int(round(lat * 1e7)),
                int(round(lon * 1e7)),
                -depth,
                M.MAV_MISSION_TYPE_MISSION,
            )
        )
    return out


def test_mavsdk_flies_the_daemon(tmp_path):
    port = str(free_udp_port())
    sitl = subprocess.Popen(
        [sys.executable, "-m", "sitl", "run", "--scenario", "tank-step", "--no-gcs", "--out", str(tmp_path)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=dict(os.environ, AUV_SITL_MAVLINK_PORT=port),
        start_new_session=True,
    )
    sdk = None
    seen: list[str] = []
    try:
        q: queue.Queue = queue.Queue()
        threading.Thread(target=_reader, args=(sitl, q), daemon=True).start()
        end = time.monotonic() + 90
        while not any("daemon running" in s for s in seen):
            assert time.monotonic() < end and sitl.poll() is None, "\n".join(seen[-30:])
            try:
                seen.append(q.get(timeout=0.5))
            except queue.Empty:
                pass
        sdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = sdk.first_autopilot(30.0)
        assert system is not None, "MAVSDK did not discover the vehicle"
        tel, par, act, off = Telemetry(system), Param(system), Action(system), Offboard(system)

        # telemetry: position, mode, battery from the ESCs
        _wait(lambda: math.isfinite(tel.position_velocity_ned().position.down_m), 20, "LOCAL_POSITION_NED")
        pv = tel.position_velocity_ned()
        assert abs(pv.position.down_m) < 0.3  # floating at the surface
        assert not tel.armed() and tel.flight_mode() == FlightMode.MANUAL  # STANDBY
        assert _wait(lambda: tel.battery().voltage_v > 10.0, 20, "battery voltage")

        # parameters: get, set (accepted and persisted), a refused set keeps the old value
        assert par.get_param_float("ISMC_KI_Z") == pytest.approx(4.0)
        par.set_param_float("FS_GCS_TOUT", 6.0)
        assert par.get_param_float("FS_GCS_TOUT") == pytest.approx(6.0)
        with pytest.raises(ParamError):
            par.set_param_float("ISMC_KI_Z", -1.0)
        assert par.get_param_float("ISMC_KI_Z") == pytest.approx(4.0)

        # arm (retried while the pre-arm checks wait for fresh sensors), offboard to a depth
        _retry(act.arm, 60, "arm")
        _wait(tel.armed, 5, "armed in the heartbeat")
        pv = tel.position_velocity_ned()
        off.set_position_ned(PositionNedYaw(pv.position.north_m, pv.position.east_m, TARGET_DEPTH, 0.0))
        off.start()
        assert tel.flight_mode() == FlightMode.OFFBOARD or _wait(
            lambda: tel.flight_mode() == FlightMode.OFFBOARD, 5, "OFFBOARD in the heartbeat"
        )
        _wait(
            lambda: abs(tel.position_velocity_ned().position.down_m - TARGET_DEPTH) < 0.05,
            90,
            f"depth {TARGET_DEPTH} m",
        )
        time.sleep(3.0)
        assert abs(tel.position_velocity_ned().position.down_m - TARGET_DEPTH) < 0.05  # holds it
        assert off.is_active()

        # offboard stop = hold: still armed, still holding the depth
        off.stop()
        time.sleep(2.0)
        assert tel.armed() and abs(tel.position_velocity_ned().position.down_m - TARGET_DEPTH) < 0.08

        # a mission: upload, start (AUTO.MISSION), every item reached in turn, download, clear
        mis = MissionRaw(system)
        progress: list = []
        mis.subscribe_mission_progress(lambda p, _ud: progress.append((p.current, p.total)))
        here = tel.position_velocity_ned().position
        waypoints = [(0.0, 0.0, 0.9, 2.0), (1.0, 0.0, 0.9, 0.0), (1.0, 0.6, 0.6, 0.0)]
        items = _mission_items(tel.home(), here.north_m, here.east_m, waypoints)
        mis.upload_mission(items)
        mis.start_mission()
        _wait(lambda: tel.flight_mode() == FlightMode.MISSION, 5, "MISSION in the heartbeat")
        _wait(mis.is_mission_finished, 180, f"mission finished (progress {progress})")
        assert mis.mission_progress().current == 3 and mis.mission_progress().total == 3
        # the subscription's callbacks may lag the query on a loaded machine (a loaded run saw 0, 1, 2 only)
        _wait(lambda: bool(progress) and progress[-1][0] == 3, 10, f"progress 3 of 3 in the stream ({progress})")
        reached = [c for c, _t in progress]
        assert reached == sorted(reached) and {1, 2, 3} <= set(reached), progress  # each item in turn
        end = tel.position_velocity_ned().position
        dn, de, depth, _ = waypoints[-1]
        assert math.dist((end.north_m, end.east_m, end.down_m), (here.north_m + dn, here.east_m + de, depth)) < 0.3
        got = mis.download_mission()
        assert [(g.seq, g.frame, g.command, g.x, g.y, g.param1) for g in got] == [
            (i.seq, i.frame, i.command, i.x, i.y, i.param1) for i in items
        ]
        assert [g.z for g in got] == pytest.approx([i.z for i in items])  # a float32 on the wire
        mis.clear_mission()
        assert mis.download_mission() == []
        assert tel.armed()
        act.disarm()
        _wait(lambda: not tel.armed(), 5, "disarmed in the heartbeat")
    finally:
        if sdk is not None:
            sdk.destroy()
        if sitl.poll() is None:
            sitl.send_signal(signal.SIGINT)
            try:
                sitl.wait(30)
            except subprocess.TimeoutExpired:
                sitl.kill()
        # the plant and the daemon run in process groups of their own: none may be left running
        for pid in subprocess.run(["pgrep", "-f", str(tmp_path)], capture_output=True, text=True).stdout.split():
            subprocess.run(["kill", "-9", pid])
    acks = _acks(tmp_path)
    assert acks, "no COMMAND_ACK in the daemon's tlog"
    bad = [
        (a.command, a.result)
        for a in acks
        if a.result in (DENIED, FAILED, TEMPORARILY_REJECTED)
        and not (a.command == ARM and a.result == TEMPORARILY_REJECTED)
    ]  # arming before sensors are fresh
    assert not bad, bad
    journal = "\n".join(p.read_text(errors="replace") for p in tmp_path.rglob("daemon.log"))
    refusals = [
        ln for ln in journal.splitlines() if "refused" in ln or "must be finite" in ln or "unsupported mode" in ln
    ]
    assert refusals and all("ISMC_KI_Z" in ln for ln in refusals), refusals  # only the one refused set
