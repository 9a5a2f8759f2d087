"""``auv-sitl run``: the real daemon flying the simulated Cyclops through its real drivers.

Three parties on one machine, on one simulated clock (t = speedup·(monotonic − epoch)):
1. the plant process (:mod:`sitl.plant_process`): truth model, sensors on their real wires,
   ESCs on CAN (vcan0 when the kernel has it, else slcan over a pty);
2. the daemon, unchanged (``python -m autopilot``), with ``config/sitl.yaml`` plus the
   run's own paths (logs, state) and the CAN channel the plant reports;
3. a scripted ground station (:mod:`sitl.gcs`) over MAVLink that arms, sends the setpoint or
   profile and switches controllers at each phase, as in the tank experiment.
The processes are always stopped (SIGTERM, then SIGKILL), also when something fails, when
``auv-sitl`` itself gets SIGTERM/SIGHUP/SIGINT, and (parent-death signal) when it is killed.

The orchestrator watches both children while it flies: a plant or daemon that exits stops the
run at once, with the reason. A plant that cannot keep up with the shared clock says so
(``SITL-PLANT LAG``, :class:`sitl.plant_process.LagMeter`); the flight is then abandoned before
its late sensor bytes can look like sensor faults, and flown again at half the speedup (reported
in the results as ``speedup_requested``, ``speedup`` and ``speedup_reductions``).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import yaml

from autopilot.config import load_vehicle
from autopilot.control.modes import Mode
from autopilot.daemon.clock import ScaledClock
from sitl.fullstack_results import Phase, format_table, gains_statement, phase_table, plot_phases, read_csv
from sitl.resources import config_file
from sitl.scenario import load_scenario

VEHICLE = config_file("cyclops.yaml")
SITL_CONFIG = config_file("sitl.yaml")
CODE_ROOT = Path(__file__).resolve().parent.parent  # the children import the code this process runs
SLOW = float(os.environ.get("AUV_SITL_SLOW", "1"))
"""Factor on the orchestrator's start-up margin and waits (a qemu guest under software emulation
runs Python 50-100x slower: CI sets it there). The simulated-time behaviour is unchanged."""
STARTUP_MARGIN = 6.0 * SLOW  # real s between launch and simulated t = 0: both processes up by then
MAX_SPEEDUP = 50.0
"""The largest speedup ``auv-sitl run`` accepts; one the machine cannot hold is reduced."""
MIN_REDUCED_SPEEDUP = 0.25
"""Reductions stop here (or at the requested speedup, if that is lower: a slow guest). Below real
time: a busy machine can fail to hold even 1× (the plant once ran 115 ms behind with both cores
busy), and a slower clock gives every process's scheduling delay less simulated weight."""
MAX_REDUCTIONS = 2
"""Then the run fails with the reason (a machine this loaded shows something else than lag: e.g.
both ends of the slcan pty blocked on full buffers), instead of flying ever slower for ever longer."""
ABORTED = "aborted"  # where the attempts flown again at a lower speedup keep their files
EXPECTED_FAILSAFE = {
    "dvl_dropout": "dvl_stale",
    "gyro_dropout": "gyro_stale",
    "pressure_dropout": "pressure_stale",
    "pressure_garbage": "pressure_stale",
    "thruster_silent": "thruster_fault",
    "thruster_dead": "thruster_fault",
    "can_bus_off": "thruster_fault",
    "gcs_loss": "gcs_lost",
}


def _slcan_default() -> bool:
    """True unless the kernel has vcan0 or AUV_SITL_CAN chooses: then a per-run slcan pty path,
    so two runs on one machine never share a device (sensor ports are free ones too)."""
    from sitl.can_link import ENV_VAR, vcan_present

    return not os.environ.get(ENV_VAR) and not vcan_present()


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ChildExited(RuntimeError):
    """The plant or the daemon exited while the run needed it."""


class SpeedupNotHeld(RuntimeError):
    """The machine did not keep up with the requested speedup (the plant's lag once armed)."""

    def __init__(self, speedup: float, reason: str, lag_real_s: float | None = None):
        super().__init__(f"speedup {speedup:g} not held on this machine: {reason}")
        self.speedup = speedup
        self.reason = reason
        self.lag_real_s = lag_real_s


def _die_with_parent() -> None:
    """In the child before exec: SIGTERM when the orchestrator dies, even by SIGKILL (Linux)."""
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


class Proc:
    """A child process in its own session, its output copied to a file and watched for lines."""

    def __init__(self, name: str, argv: list[str], env: dict, log_path: Path):
        self.name = name
        self.log_path = log_path
        self.lines: list[str] = []
        self._tagged: dict[str, list] = {}
        self._f = open(log_path, "w", encoding="utf-8")  # noqa: SIM115 - closed in stop()
        self.p = subprocess.Popen(
            argv,
            env=env,
            cwd=log_path.parent,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            start_new_session=True,
            preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None,
        )
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self) -> None:
        assert self.p.stdout is not None  # stdout=PIPE
        for line in self.p.stdout:
            self.lines.append(line.rstrip("\n"))
            self._f.write(line)
            self._f.flush()

    def wait_line(self, prefix: str, timeout: float) -> str | None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for ln in self.lines:
                if ln.startswith(prefix):
                    return ln
            if self.p.poll() is not None:
                return None
            time.sleep(0.05)
        return None

    def tagged(self, tag: str) -> list[dict]:
        """The JSON payloads of lines ``TAG {json}`` so far (parsed once: the watch asks at every
        GCS pump, and a lagging plant prints many)."""
        seen, out = self._tagged.setdefault(tag, [0, []])
        lines = self.lines[seen:]
        for ln in lines:
            if ln.startswith(tag + " "):
                with contextlib.suppress(ValueError):
                    out.append(json.loads(ln[len(tag) + 1 :]))
        self._tagged[tag][0] = seen + len(lines)
        return list(out)

    def stop(self, timeout: float = 10.0) -> int | None:
        if self.p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.p.pid, signal.SIGTERM)
            try:
                self.p.wait(timeout)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(self.p.pid, signal.SIGKILL)
                self.p.wait(5)
        self._t.join(2)
        self._f.close()
        return self.p.returncode


class Watch:
    """What the orchestrator checks between everything it does: both children alive, and the
    plant holding the speedup. :meth:`check` raises :class:`ChildExited` or
    :class:`SpeedupNotHeld`; a lag counts only from simulated time ``since`` on (set at arming:
    before it a lag only delays the arm), and ``tolerate_lag`` only reports it (a hand-flown run)."""

    def __init__(self, plant: Proc, daemon: Proc | None, speedup: float, log, tolerate_lag: bool = False):
        self.plant, self.daemon, self.speedup, self.log = plant, daemon, speedup, log
        self.tolerate_lag = tolerate_lag
        self.since: float = 0.0
        self.lag_reports: list[dict] = []

    def check(self) -> None:
        for p in (self.plant, self.daemon):
            if p is not None and p.p.poll() is not None:
                tail = "; ".join(p.lines[-3:])
                raise ChildExited(f"the {p.name} process exited (code {p.p.returncode}): {tail} (see {p.log_path})")
        self.check_lag()

    def not_held(self) -> list[dict]:
        return [r for r in self.lag_reports if not r.get("held", True) and r.get("t_clock", r["t"]) >= self.since]

    def check_lag(self) -> None:
        lag = self.plant.tagged("SITL-PLANT LAG")
        for rec in lag[len(self.lag_reports) :]:
            self.log(
                f"plant behind the clock by {1000 * rec['lag_real_s']:.0f} ms real at t={rec['t']:.1f} s"
                + ("" if rec.get("held", True) else f": speedup {self.speedup:g} NOT HELD")
            )
        self.lag_reports = lag
        bad = self.not_held()
        if bad and not self.tolerate_lag:
            raise SpeedupNotHeld(
                self.speedup,
                f"the plant ran {1000 * bad[0]['lag_real_s']:.0f} ms behind real time at t={bad[0]['t']:.1f} s",
                bad[0]["lag_real_s"],
            )


def daemon_config(
    run_dir: Path, ready: dict, gcs_port: int, thruster_tau_s: float = 0.0, realtime_priority: int = 0
) -> Path:
    """config/sitl.yaml with this run's paths, the plant's ports and CAN channel, and an extra
    MAVLink endpoint for the scripted ground station (QGC's udpout 14550 stays).

    ``thruster_tau_s``: the plant's thruster spin-up (the scenario's ``sitl.escs.spinup_tau_s``,
    s): the daemon is told it as ``control.thruster_tau_s`` (the sampled-loop check's thruster
    lag) and its thruster health accepts a spin-up up to twice it (``rpm_tau_s``), as a vehicle
    file would say of its own thrusters. 0 (instant thrusters) leaves the file's values.
    ``realtime_priority``: the daemon's SCHED_FIFO priority, as the vehicle file gives it (0: the
    file's normal scheduling; the daemon says so and runs on normally where it may not set it)."""
    data = yaml.safe_load(SITL_CONFIG.read_text())
    d = data["daemon"]
    if realtime_priority:
        d["realtime"] = {"priority": int(realtime_priority)}
    if thruster_tau_s > 0.0:
        data.setdefault("control", {})["thruster_tau_s"] = float(thruster_tau_s)
        d["thrusters"].setdefault("options", {})["rpm_tau_s"] = 2.0 * float(thruster_tau_s)
    for kind, opts in ready.get("daemon_options", {}).get("sensors", {}).items():
        d["sensors"][kind]["options"].update(opts)
    d["thrusters"]["options"].update(ready.get("daemon_options", {}).get("thrusters", {}))
    d["log"]["dir"] = str(run_dir / "log")
    d["state_dir"] = str(run_dir / "state")
    eps = list(d.get("mavlink", {}).get("endpoints", []))
    topside = os.environ.get("AUV_SITL_MAVLINK_PORT")  # where a hand-flown GCS listens (default 14550)
    if topside:
        for ep in eps:
            if ep.get("kind") == "udpout" and str(ep.get("address", "")).startswith("127.0.0.1:"):
                ep["address"] = f"127.0.0.1:{int(topside)}"
    # loopback on this machine, like the tether: unsigned (sitl.yaml requires signing elsewhere)
    eps.append({"kind": "udpin", "address": f"127.0.0.1:{gcs_port}", "name": "scripted-gcs", "require_signing": False})
    d.setdefault("mavlink", {})["endpoints"] = eps
    d["mavlink"]["tlog"] = str(run_dir / "daemon.tlog")
    path = run_dir / "daemon.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def surface_zero(scn, state_dir: Path) -> None:
    """A run that starts under water (the study's open water, z₀ > 0): the vehicle was zeroed at
    the surface before it went down, so its saved depth zero is the plant's air pressure (else
    the daemon finds no zero at depth and refuses to arm, rightly)."""
    z0 = (scn.sitl.initial if scn.sitl.initial is not None else scn.reference.start)[2]
    if z0 > 0.0:
        from autopilot.daemon.depthzero import SAVE_FILE, ZeroRecord

        state_dir.mkdir(parents=True, exist_ok=True)
        rec = ZeroRecord(scn.sitl.pressure.p_atm, time.time(), "sitl: zeroed at the surface before the dive")
        (state_dir / SAVE_FILE).write_bytes(rec.to_json())


def gain_params(old, new) -> dict[str, float]:
    """The MAVLink parameters (autopilot.daemon.params names) that turn gain set ``old`` into
    ``new``."""
    from autopilot.daemon.paramtable import AXIS_SUFFIX, VECTOR_GAINS

    out = {}
    for prefix, ctrl, fld in VECTOR_GAINS:
        a, b = getattr(getattr(old, ctrl), fld), getattr(getattr(new, ctrl), fld)
        for i, sfx in enumerate(AXIS_SUFFIX):
            if a[i] != b[i]:
                out[f"{prefix}_{sfx}"] = float(b[i])
    return out


def push_gains(gcs, vehicle, scn, log) -> dict:
    """Tune the daemon to the scenario's gains over MAVLink, as an operator would from any GCS:
    one PARAM_SET per gain (an edit that needs others is staged by the daemon), then
    ``GAINS_APPLY`` = 1, which validates the whole set and flies it at once, or refuses it with
    the reason (the staged edits are then discarded and the vehicle file's gains flown)."""
    old = vehicle.control.gains
    todo = gain_params(old, scn.gains) if scn.gains is not None else {}
    if not todo:
        return {"requested": "vehicle", "flown": "vehicle", "set": {}}
    unset = [name for name, value in todo.items() if not gcs.set_param(name, value)]
    if not unset and gcs.set_param("GAINS_APPLY", 1):
        log(
            f"applied {len(todo)} gain parameter(s) over MAVLink as one set: "
            + ", ".join(f"{k}={v:g}" for k, v in todo.items())
        )
        return {"requested": "scenario", "flown": "scenario", "set": todo}
    # The daemon refused them (e.g. the paper's Section 5.1 gains with one sample of delay): say
    # why and fly the vehicle file's gains, which pass its sampled-loop check.
    gcs.pump(0.5)  # the reason (STATUSTEXT) follows the PARAM_VALUE / PARAM_ERROR
    reason = " ".join(t for t in gcs.texts[-6:] if "refused" in t or "sampled" in t or "boundary" in t)
    gcs.set_param("GAINS_DISCARD", 1)
    log(f"the daemon refused the scenario's gains ({', '.join(unset or todo)}): {reason.strip()}")
    log("flying the vehicle file's gains instead (docs/gains.md)")
    return {"requested": "scenario", "flown": "vehicle", "refused": todo, "reason": reason.strip()}


def fly(gcs, scn, clock, log, vehicle=None, on_armed=None) -> dict:
    """The scenario from the ground station: returns what happened (times are simulated)."""
    out: dict = {"arm_time": None, "mode_changes": [], "refused": []}
    if not gcs.wait_heartbeat(30.0 * SLOW):
        raise RuntimeError(f"no HEARTBEAT from the daemon within {30 * SLOW:g} s")
    phases = list(scn.phases) or []
    first = Mode.parse(phases[0].mode) if phases else Mode.ISMC
    if vehicle is not None:
        out["gains"] = push_gains(gcs, vehicle, scn, log)
    gcs.wait_until(0.0)
    gcs.set_mode(first)
    if not gcs.arm(60.0 * SLOW):
        raise RuntimeError("the daemon refused to arm: " + "; ".join(gcs.texts[-3:]))
    out["arm_time"] = clock.now()
    if on_armed is not None:
        on_armed(out["arm_time"])
    log(f"t={clock.now():7.1f} s armed, mode {first.name}")
    ref = scn.reference
    x, y, _, yaw = gcs.current_pose()
    if ref.kind == "step":
        gcs.setpoint(ref.value[0], ref.value[1], ref.value[2], ref.value[3])
    elif ref.kind == "ramp":
        for axis, rate in enumerate(ref.rate):
            if rate:
                gcs.profile("ramp", axis, rate=rate, duration=scn.duration)
    elif ref.kind == "cosine":
        gcs.profile("sine", ref.axis, amplitude=ref.amplitude, period=ref.period)
    else:
        gcs.setpoint(x, y, ref.start[2], yaw)
    for ph in phases[1:]:
        _wait_with_faults(gcs, scn, ph.t, clock)
        ok = gcs.set_mode(Mode.parse(ph.mode))
        out["mode_changes"].append({"t": clock.now(), "mode": ph.mode, "accepted": ok})
        log(f"t={clock.now():7.1f} s mode {ph.mode.upper()} {'accepted' if ok else 'REFUSED'}")
    _wait_with_faults(gcs, scn, scn.duration, clock)
    gcs.quiet = False
    out["disarmed"] = gcs.disarm()
    log(f"t={clock.now():7.1f} s disarmed")
    return out


def _wait_with_faults(gcs, scn, t_end: float, clock) -> None:
    while clock.now() < t_end:
        t = clock.now()
        gcs.quiet = any(f.kind == "gcs_loss" and f.active(t) for f in scn.faults)
        gcs.pump(0.05)


def assess_faults(scn, cyc: dict, vehicle, truth: dict | None = None) -> list[dict]:
    """Did each fault's failsafe appear after it, and was the thrust then safe? (A thruster fault:
    was the thruster re-allocated, see :mod:`sitl.thruster_faults`.)"""
    from sitl import thruster_faults

    out = []
    fs_col = cyc.get("failsafe_raw", [])
    for f in scn.faults:
        if f.kind in thruster_faults.THRUSTER_FAULTS and truth is not None:
            out.append(thruster_faults.assess(f, scn, cyc, truth, vehicle))
            continue
        name = EXPECTED_FAILSAFE[f.kind]
        action = getattr(vehicle.daemon.safety, name)
        idx = [i for i, (t, s) in enumerate(zip(cyc["t"], fs_col, strict=True)) if t >= f.t and name in s]
        rec = {"fault": f.kind, "t": f.t, "failsafe": name, "action": str(action), "raised": bool(idx)}
        if idx:
            i0 = idx[0]
            rec["raised_after"] = float(cyc["t"][i0] - f.t)
            thr = [[cyc[f"thrust{k}"][i] for k in range(1, 9)] for i in idx[1:]]
            armed_thr = [row for i, row in zip(idx[1:], thr, strict=True) if cyc["armed"][i] > 0]
            if str(action) == "disarm":
                rec["safe_thrust"] = all(all(abs(v) < 1e-9 for v in row) for row in thr)
            elif str(action) == "surface":
                # until the ground station disarms at the end: only the heave pair, pushing up
                rec["safe_thrust"] = bool(armed_thr) and all(
                    all(abs(v) < 1e-9 for v in row[:6]) and row[6] < 0 and row[7] < 0 for row in armed_thr
                )
            elif str(action) == "hold":
                # hold: no horizontal force (surge thrusters idle) while depth and heading are kept
                rec["safe_thrust"] = (
                    all(abs(row[0]) < 1e-9 and abs(row[1]) < 1e-9 for row in thr) if name == "dvl_stale" else True
                )
            else:
                rec["safe_thrust"] = True
        out.append(rec)
    return out


def spurious_failsafes(cyc: dict, t_first_fault: float | None) -> list[dict]:
    """Failsafes raised while armed before the scenario's first fault (all, without faults): in
    the SITL nothing but the machine can cause them. Rising edges of the cycle log's
    ``failsafe`` column (names joined by ``|``)."""
    out: list[dict] = []
    prev: set[str] = set()
    for t, armed, fs in zip(cyc.get("t", []), cyc.get("armed", []), cyc.get("failsafe_raw", []), strict=False):
        now = {n for n in fs.split("|") if n} if armed > 0 else set()
        if t_first_fault is not None and t >= t_first_fault:
            break
        out.extend({"t": float(t), "failsafe": n} for n in sorted(now - prev))
        prev = now
    return out


def read_cycle_log(log_dir: Path) -> dict:
    files = sorted(log_dir.glob("cycles-*.csv"))
    if not files:
        return {}
    cyc: dict = read_csv(files)  # the numeric columns, and the failsafe text column below
    import csv

    raw: list[str] = []
    for p in files:  # the failsafe column is text
        with open(p, newline="", encoding="utf-8") as fh:
            r = csv.DictReader(fh)
            raw.extend(row.get("failsafe", "") for row in r)
    cyc["failsafe_raw"] = raw[: len(cyc.get("t", []))]
    return cyc


def overruns_before(cyc: dict, t: float | None, since: float | None = None) -> int:
    """The daemon's overruns (a cumulative column of its cycle log) before simulated time ``t``
    (all of them when ``t`` is None), counted from ``since`` on (the arm: start-up overruns, while
    the daemon's first cycles run beside its imports, fly nothing)."""
    tt, ov = cyc.get("t", np.zeros(0)), cyc.get("overruns", np.zeros(0))
    base = ov[tt < since] if since is not None else np.zeros(0)
    if t is not None:
        ov = ov[tt < t]
    n = int(np.nanmax(ov)) if ov.size else 0
    return n - (int(np.nanmax(base)) if base.size else 0)


def launch(
    scn, scenario_arg: str, speedup: float, run_dir: Path, log, extra_plant: tuple = (), realtime_priority: int = 0
):
    """Start the plant, then the daemon on its endpoints: (plant, daemon, clock, gcs_port, ready).
    ``realtime_priority``: see :func:`daemon_config`."""
    epoch = time.monotonic() + STARTUP_MARGIN
    clock = ScaledClock(speedup, epoch)
    env = dict(
        os.environ,
        AUV_CLOCK_SPEEDUP=str(speedup),
        AUV_CLOCK_EPOCH=repr(epoch),
        PYTHONUNBUFFERED="1",
        PYTHONPATH=os.pathsep.join(p for p in (str(CODE_ROOT), os.environ.get("PYTHONPATH", "")) if p),
    )
    procs: list[Proc] = []
    try:
        plant = Proc(
            "plant",
            [
                sys.executable,
                "-m",
                "sitl.plant_process",
                "--vehicle",
                str(VEHICLE),
                "--sitl-config",
                str(SITL_CONFIG),
                "--scenario",
                scenario_arg,
                "--truth-log",
                str(run_dir / "truth.csv"),
                "--ports",
                "auto",
                "--parent",
                str(os.getpid()),
                *(["--can", f"slcan:{run_dir / 'slcan'}"] if _slcan_default() else []),
                *extra_plant,
            ],
            env,
            run_dir / "plant.log",
        )
        procs.append(plant)
        can_line = plant.wait_line("CAN:", 30 * SLOW)
        ready_line = plant.wait_line("SITL-PLANT READY", 30 * SLOW)
        if ready_line is None:
            raise ChildExited(f"the plant process did not start; see {run_dir / 'plant.log'}")
        ready = json.loads(ready_line.split(" ", 2)[2])
        log(f"{can_line}   (scenario {scn.name}, speedup {speedup:g}, run dir {run_dir})")
        gcs_port = free_udp_port()
        cfg_path = daemon_config(run_dir, ready, gcs_port, scn.sitl.escs.spinup_tau_s, realtime_priority)
        surface_zero(scn, run_dir / "state")
        daemon = Proc(
            "daemon", [sys.executable, "-m", "autopilot", "--config", str(cfg_path)], env, run_dir / "daemon.log"
        )
        procs.append(daemon)
    except BaseException:
        for p in reversed(procs):
            p.stop()
        raise
    return plant, daemon, clock, gcs_port, ready


def hand_flown(scn, scenario_arg: str, speedup: float, run_dir: Path, log) -> int:
    """``--no-gcs``: the plant keeps the vehicle in the water and the daemon runs until Ctrl-C or
    SIGTERM (or until one of them exits: that is reported, exit code 1)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    plant, daemon, _, _, _ = launch(scn, scenario_arg, speedup, run_dir, log)
    try:
        port = os.environ.get("AUV_SITL_MAVLINK_PORT", "14550")
        log(f"daemon running: connect QGroundControl or `mavproxy.py --master udpin:127.0.0.1:{port}`; Ctrl-C to stop")
        watch = Watch(plant, daemon, speedup, log, tolerate_lag=True)
        try:
            while True:
                watch.check()
                time.sleep(0.5)
        except ChildExited as exc:
            log(f"auv-sitl: {exc}")
            return 1
        except (KeyboardInterrupt, Terminated):
            log("stopping the daemon and the plant")
            return 0
    finally:
        for p in (daemon, plant):
            p.stop()


def run_once(scn, scenario_arg: str, vehicle, speedup: float, run_dir: Path, log) -> dict:
    """One flight: start the plant and the daemon, fly ``scn``, stop both, and evaluate the logs.

    Raises
    ------
    ChildExited
        The plant or the daemon exited before the flight was over.
    SpeedupNotHeld
        The plant fell behind the clock once armed: the flight's results would show the machine,
        not the vehicle.
    """
    run_dir.mkdir(parents=True, exist_ok=True)
    gcs = None
    plant, daemon, clock, gcs_port, ready = launch(scn, scenario_arg, speedup, run_dir, log)
    watch = Watch(plant, daemon, speedup, log)
    watch.since = float("inf")  # until armed
    try:
        from sitl.gcs import ScriptedGcs

        gcs = ScriptedGcs(f"udpout:127.0.0.1:{gcs_port}", clock, log, abort_check=watch.check)
        flight = fly(gcs, scn, clock, log, vehicle, on_armed=lambda t: setattr(watch, "since", t))
        watch.check()
    finally:
        if gcs is not None:
            gcs.close()
        rcs = {p.name: p.stop() for p in (daemon, plant)}
    watch.check_lag()  # what the plant said up to its exit
    exit_info = (plant.tagged("SITL-PLANT EXIT") or [{}])[-1]
    cyc = read_cycle_log(run_dir / "log")
    overruns = int(cyc["overruns"].max()) if cyc.get("overruns", []).size else 0
    # reported, not a reason to fly again: a few overruns per flight come from the daemon itself
    # (4 at every speedup from 10x to 2.5x in fault-pressure-garbage), not from the machine's load
    overruns_armed = overruns_before(cyc, min((f.t for f in scn.faults), default=None), flight.get("arm_time"))
    truth = read_csv(run_dir / "truth.csv")
    t_end = min(scn.duration, float(cyc["t"].max()) if cyc.get("t", []).size else 0.0)
    starts = [(Mode.parse(p.mode).name.lower(), p.t) for p in scn.phases]
    phases = [Phase(m, t0, (starts[i + 1][1] if i + 1 < len(starts) else t_end)) for i, (m, t0) in enumerate(starts)]
    fig = plot_phases(
        cyc,
        truth,
        phases,
        run_dir / f"{scn.name}.png",
        f"{scn.name}: response and control input, speedup {speedup:g}",
        axis=_plot_axis(scn),
    )
    return {
        "rows": phase_table(cyc, truth, phases),
        "ready": ready,
        "flight": flight,
        "exit_codes": rcs,
        "overruns": overruns,
        "overruns_armed_before_fault": overruns_armed,
        "plant": exit_info,
        "spurious_failsafes": spurious_failsafes(cyc, min((f.t for f in scn.faults), default=None)),
        "faults": assess_faults(scn, cyc, vehicle, truth) if scn.faults else [],
        "figure": str(fig),
    }


def fly_reducing(
    scn, scenario_arg: str, vehicle, speedup: float, run_dir: Path, log, reductions: list[dict]
) -> tuple[dict, float]:
    """:func:`run_once`, flown again at half the speedup while the machine does not hold it
    (at most MAX_REDUCTIONS times, not below MIN_REDUCED_SPEEDUP or the requested speedup); each
    reduction is appended to ``reductions``."""
    floor = min(MIN_REDUCED_SPEEDUP, speedup)
    while True:
        try:
            return run_once(scn, scenario_arg, vehicle, speedup, run_dir, log), speedup
        except SpeedupNotHeld as exc:
            lower = max(floor, speedup / 2.0)
            if lower >= speedup or len(reductions) >= MAX_REDUCTIONS:
                raise
            log(f"auv-sitl: {exc}; flying it again at speedup {lower:g}")
            # the attempt that did not fly is reported apart: its logs must not count as the flight's
            dest = archive_attempt(run_dir, len(reductions) + 1, speedup)
            t_fault = min((f.t for f in scn.faults), default=None) if scn is not None else None
            reductions.append(
                {
                    "from": speedup,
                    "to": lower,
                    "reason": exc.reason,
                    "spurious_failsafes": spurious_failsafes(read_cycle_log(dest / "log"), t_fault),
                    "run_dir": str(dest),
                }
            )
            speedup = lower


def archive_attempt(run_dir: Path, n: int, speedup: float) -> Path:
    """Move the files of attempt ``n`` (flown at ``speedup``, aborted) out of ``run_dir`` into
    ``run_dir/aborted/<n>-speedup-<speedup>``: the attempt flown again in ``run_dir`` then reads
    only its own logs (its cycle log would else be read with the aborted one's)."""
    dest = run_dir / ABORTED / f"{n}-speedup-{speedup:g}"
    dest.mkdir(parents=True, exist_ok=True)
    for p in sorted(run_dir.iterdir()):
        if p.name != ABORTED:
            shutil.move(str(p), str(dest / p.name))
    return dest


def _plot_axis(scn) -> int:
    if scn.reference.kind == "cosine":
        return scn.reference.axis
    if scn.reference.kind == "ramp":
        return int(max(range(4), key=lambda i: abs(scn.reference.rate[i])))
    return 2


class Terminated(BaseException):
    """SIGTERM or SIGHUP to ``auv-sitl``: unwinds like Ctrl-C, so the children are stopped."""

    def __init__(self, signum: int):
        super().__init__(f"signal {signum}")
        self.signum = signum


def _on_signal(signum, _frame) -> None:
    for sig in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT):  # the clean-up must not be cut short
        signal.signal(sig, signal.SIG_IGN)
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise Terminated(signum)


def install_signal_handlers() -> None:
    """Any of SIGTERM, SIGHUP, SIGINT unwinds ``auv-sitl`` through the ``finally`` blocks that stop
    its children (each runs in a session of its own, so a signal to our process group does not
    reach them by itself)."""
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT):
            signal.signal(sig, _on_signal)


def main(args) -> int:
    from dataclasses import replace

    from sitl.scenario import PhaseSpec

    scn = load_scenario(args.scenario)
    vehicle = load_vehicle(VEHICLE)
    speedup = float(args.speedup)
    if not 0 < speedup <= MAX_SPEEDUP:
        raise ValueError(f"--speedup must be in (0, {MAX_SPEEDUP:g}], got {args.speedup}")
    run_dir = (Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix=f"auv-sitl-{scn.name}-"))).resolve()
    install_signal_handlers()

    def log(msg):
        print(msg, flush=True)

    if getattr(args, "no_gcs", False):
        return hand_flown(scn, args.scenario, speedup, run_dir, log)
    if scn.phases:  # one flight with a mode change per phase (the tank experiment)
        flights = [(scn, run_dir)]
    else:  # one flight per controller, as in the study
        flights = [(replace(scn, phases=(PhaseSpec(0.0, m),)), run_dir / m) for m in ("pd", "smc", "ismc")]
    reductions: list[dict] = []
    runs = []
    flown = speedup
    try:
        for s, d in flights:
            run, flown = fly_reducing(s, args.scenario, vehicle, flown, d, log, reductions)
            runs.append(run)
    except (ChildExited, SpeedupNotHeld) as exc:
        log(f"auv-sitl: {exc}")
        run_dir.mkdir(parents=True, exist_ok=True)
        (run_dir / "results.json").write_text(
            json.dumps(
                {
                    "scenario": scn.name,
                    "speedup_requested": speedup,
                    "error": str(exc),
                    "speedup_reductions": reductions,
                },
                indent=2,
            )
        )
        return 3
    rows = [r for run in runs for r in run["rows"]]
    faults = [f for run in runs for f in run["faults"]]
    result = {
        "scenario": scn.name,
        "speedup": flown,
        "speedup_requested": speedup,
        "speedup_reductions": reductions,
        "plant_lag_max_real_s": max(r["plant"].get("lag_max_real_s", 0.0) for r in runs),
        "can": runs[0]["ready"].get("can", ""),
        "phases": rows,
        "phases_thrust": "rms_thrust and saturated_fraction are the demand's (the allocation before the null-space "
        "probe, allocation.probe_N); rms_probe is the probe's own rms (N)",
        "spurious_failsafes": [f for r in runs for f in r["spurious_failsafes"]],
        "aborted_spurious_failsafes": [f for r in reductions for f in r.get("spurious_failsafes", [])],
        "overruns": sum(r["overruns"] for r in runs),
        "faults": faults,
        "flights": [
            {
                "arm_time": r["flight"].get("arm_time"),
                "mode_changes": r["flight"]["mode_changes"],
                "gains": r["flight"].get("gains", {}),
                "exit_codes": r["exit_codes"],
                "figure": r["figure"],
            }
            for r in runs
        ],
        "mode_changes": [m for r in runs for m in r["flight"]["mode_changes"]],
        "run_dir": str(run_dir),
    }
    refused = scn.gains is None or any("refused" in r["flight"].get("gains", {}) for r in runs)
    result["gains"] = gains_statement(vehicle.control.gains if refused else scn.gains)  # vs the paper's printed
    print(format_table(rows))
    for f in faults:
        raised = f"raised after {f['raised_after']:.1f} s" if f["raised"] else "NOT RAISED"
        print(
            f"fault {f['fault']} at {f['t']:g} s -> {f['failsafe']} ({f['action']}): {raised}, "
            f"thrust {'safe' if f.get('safe_thrust') else 'NOT SAFE'}"
        )
        if "reallocated" in f:
            err = ", ".join(
                f"{a} {v['rms_pre'] * 1e3:.1f}->{v['rms_post'] * 1e3:.1f} mm" for a, v in f["truth_error"].items()
            )
            print(
                f"  re-allocated {f['reallocated']}, armed {f['stayed_armed']}, lost {f['dofs_lost'] or 'none'}, "
                f"rms error pre->post: {err}"
            )
    print(
        f"spurious failsafes (armed, before any fault): {len(result['spurious_failsafes'])}"
        + (f" (+{len(result['aborted_spurious_failsafes'])} in aborted attempts)" if reductions else "")
        + "; "
        f"overruns: {result['overruns']}; plant at most {1000 * result['plant_lag_max_real_s']:.0f} ms behind "
        f"real time; speedup {flown:g}" + (f" (reduced from {speedup:g})" if reductions else "")
    )
    if result["gains"]["departs_from_paper"]:
        print("gains flown depart from the paper's printed: " + ", ".join(result["gains"]["departs_from_paper"]))
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "results.json").write_text(json.dumps(result, indent=2))
    print(f"wrote {run_dir / 'results.json'} and " + ", ".join(r["figure"] for r in runs))
    ok = all(f["raised"] and f.get("safe_thrust") for f in faults)
    return 0 if ok else 1
