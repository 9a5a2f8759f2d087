"""The vehicle: one control cycle (estimate → reference → controller → allocation → thrusters)
plus the requests a ground station may make (:class:`~autopilot.daemon.api.VehicleAPI`).

No asyncio here: :mod:`autopilot.daemon.loop` calls :meth:`Autopilot.cycle` on schedule, the
drivers' tasks feed the estimator, the MAVLink link calls the request methods; all run on the
one event-loop thread. Every exit path commands zero thrust (:meth:`cycle` on disarm, failsafe
or exception; :meth:`shutdown` before the bus closes).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import replace

import numpy as np

from autopilot.config import VehicleConfig
from autopilot.control.allocation import failed_force
from autopilot.control.common import ControlInput
from autopilot.control.gains import GainSet
from autopilot.control.modes import ControllerBank, Mode
from autopilot.daemon.api import (
    CommandResult,
    EscTelemetry,
    Event,
    ProfileRequest,
    SensorHealth,
    Setpoint,
    Severity,
    Telemetry,
)
from autopilot.daemon.delay import DelayMonitor
from autopilot.daemon.depthzero import DepthZero
from autopilot.daemon.estimator import Estimator
from autopilot.daemon.mission import MissionRunner
from autopilot.daemon.reference import ReferenceManager
from autopilot.daemon.safety import Safety
from autopilot.daemon.settings import Action, SafetyConfig
from autopilot.errors import ConfigError
from autopilot.model.dynamics import wrap_angle

log = logging.getLogger("autopilot")
SENSORS = ("dvl", "gyro", "pressure")
STALE_FLOOR_REAL = 0.5  # s of real time: the shortest timeout a sensor gets on a sped-up clock (SITL only)
ESC_FLOOR_REAL = 0.1  # s of real time, the same for the ESC status stream (streamed, never polled)
XY_SETTLE = 1.5  # s after a horizontal hold during which the reference follows the estimate
PROFILE_KINDS = ("step", "ramp", "sine", "stop")


class Autopilot:
    """``sensors``: {"dvl"|"gyro"|"pressure": :class:`~drivers.base.SensorDriver` or None};
    ``thrusters``: a :class:`~drivers.thrusters.base.Thrusters` or None; ``clock``: callable
    giving the daemon's time (s); ``state_dir``: where the depth zero is saved across restarts
    (None: not saved)."""

    def __init__(self, cfg: VehicleConfig, clock, sensors: dict, thrusters=None, cycle_log=None, state_dir=None):
        self.cfg = cfg
        self.clock = clock
        self.period = cfg.control.period
        # on the vehicle (1x) the configured timeouts rule; sped up, one unanswered Keller poll costs
        # the driver 2 x reply_timeout = 0.4 real s (not scaled) before its next sample
        speedup = float(getattr(clock, "speedup", 1.0))
        self._stale_floor = STALE_FLOOR_REAL * speedup if speedup > 1.0 else 0.0
        # the ESCs stream their status: no poll to wait out, and a dead thruster must be taken out
        # of the allocation within its 0.3 s status timeout, not the sensors' 5 simulated s at 10x
        self._esc_floor = ESC_FLOOR_REAL * speedup if speedup > 1.0 else 0.0
        self.sensors = {k: sensors.get(k) for k in SENSORS}
        self.thrusters = thrusters
        self.cycle_log = cycle_log
        self.safety_cfg: SafetyConfig = cfg.daemon.safety
        self.gains: GainSet = cfg.control.gains
        self.bank = ControllerBank(cfg.model, self.gains, cfg.control.bumpless_tau)
        self.bank_state = self.bank.initial()
        self._allocator_all = cfg.allocation.allocator()  # every thruster, the real limits (below)
        self.reference = ReferenceManager(
            cfg.reference.filter(), cfg.daemon.envelope.envelope(self.safety_cfg.depth_limit)
        )
        self.estimator = Estimator(
            cfg.daemon.estimator, DepthZero.from_config(cfg.daemon.estimator, state_dir), cfg.model
        )
        self.delay = DelayMonitor(cfg.control)  # measured delay and the sampled-loop check at it
        self._tau_a = cfg.daemon.estimator.actuation_delay
        self.safety = Safety()
        self.mission = MissionRunner(cfg.daemon.mission, self.reference, self.event)  # feeds the reference
        self.requested_mode = Mode.ISMC
        self.boot_time = clock()
        self.params = None  # a ParamStore, attached by the app
        self._pending_gains: GainSet | None = None
        self._gains_error = self._check_gains(self.gains)
        self._events: list[Event] = []
        self._log_problem = ""  # the cycle log's last reported problem (a failing disk)
        self._failed: tuple[int, ...] = ()  # thrusters out of the allocation (health)
        if thrusters is not None:
            self._allocator_all = self._use_curve_limits(self._allocator_all, thrusters.limits())
        self.allocator = self._allocator_all
        self._probe = cfg.allocation.probe(self.period)  # null-space dither while armed (autopilot.control.probe)
        self._probe_u = np.zeros(8)  # N: the probe added to the last allocation
        self._F_lost: np.ndarray | None = None  # the force the last allocation could not deliver
        self._F_failed = np.zeros(4)  # N: what the failed thrusters still push (a stuck one, by its rpm)
        self.delays: dict[str, float] = {}
        self._held_xy = False  # the last cycle held the horizontal axes (no fix)
        self._xy_settle = -math.inf  # until then the horizontal reference follows the estimate
        self._thr_bad_since: float | None = None
        self._last_t: float | None = None
        self.cycles = 0
        self.overruns = 0
        self.consecutive_overruns = 0
        self.exceptions = 0
        self.compute_ms = 0.0
        self.late_ms = 0.0  # true lateness of the last cycle, real ms (not modulo the period)
        self.late_max_ms = 0.0
        self.missed = 0  # deadlines the last cycle's lateness skipped
        self.healthy = False
        self._connect_listeners()
        z = np.zeros(4)
        self._snapshot = self._make_snapshot(
            self.boot_time, self.estimator.estimate(False, False, False), z, z, z, np.zeros(8), False, {}, []
        )

    def _connect_listeners(self) -> None:
        from drivers.samples import GyroSample, PositionSample, PressureSample, VelocitySample

        route = {
            VelocitySample: self.estimator.on_velocity,
            PositionSample: self.estimator.on_position,
            GyroSample: self.estimator.on_gyro,
            PressureSample: self.estimator.on_pressure,
        }
        for drv in self.sensors.values():
            if drv is not None:
                drv.add_listener(lambda s, route=route: route[type(s)](s) if type(s) in route else None)

    # ------------------------------------------------------------------------------ events
    def event(self, severity: Severity, text: str) -> None:
        ev = Event(self.clock(), severity, text[:200])
        self._events.append(ev)
        log.log(logging.WARNING if severity <= Severity.WARNING else logging.INFO, "%s", text)
        if len(self._events) > 500:  # nobody drains (no GCS link): keep the newest
            del self._events[:100]

    def drain_events(self) -> list[Event]:
        for sev, text in self.estimator.zero.drain():  # logged by the depth zero itself
            self._events.append(Event(self.clock(), sev, text[:200]))
        for ev in self.safety.drain():
            self._events.append(ev)
            log.warning("%s", ev.text)
        out, self._events = self._events, []
        return out

    # ------------------------------------------------------------------------------ health
    def _stale(self, drv, now: float) -> bool:
        return drv.age(now) > max(drv.options.timeout, self._stale_floor)

    def thrusters_fresh(self, now: float) -> tuple[bool, ...]:
        return self.thrusters.fresh(now, self._esc_floor)

    def _use_curve_limits(self, alloc, lim):
        """One source of truth for thrust limits: the allocation's ``thrust_limit`` tightened by
        the thruster curves' (asymmetric) limits, said out loud when they disagree."""
        pairs = enumerate(zip(lim.forward_N, lim.reverse_N, strict=True))
        tighter = [f"{i + 1}: -{r:g}/+{f:g} N" for i, (f, r) in pairs if f < alloc.u_max[i] or r < alloc.u_rev[i]]
        if tighter:
            self.event(
                Severity.WARNING,
                f"thruster curves below allocation.thrust_limit "
                f"{float(alloc.u_max.max()):g} N, allocating with the curves' ({'; '.join(tighter)})",
            )
        return alloc.limited(lim.forward_N, lim.reverse_N)

    def _update_thruster_health(self, now: float) -> None:
        """Per-thruster health → the allocation in use; a change is re-solved in this cycle."""
        th, tc = self.thrusters, self.cfg.daemon.thrusters
        if th is None or not tc.reallocate:
            return
        health = th.update_health(now, self._esc_floor)
        failed = tuple(i for i, h in enumerate(health) if not h.ok)
        if len(failed) == len(health) and all(h.reason.endswith("silent") for h in health):
            failed = self._failed  # every ESC silent at once: the bus, not eight thrusters (thruster_fault)
        if failed != self._failed:
            self.allocator = self._allocator_all.without(failed)
            lost = self.allocator.lost_dofs()
            new = sorted(set(failed) - set(self._failed))
            back = sorted(set(self._failed) - set(failed))
            if new:
                why = "; ".join(sorted({health[i].reason for i in new}))
                self.event(
                    Severity.WARNING,
                    f"thruster(s) {','.join(str(i + 1) for i in new)} failed ({why}): "
                    "re-allocated, " + (f"lost {','.join(lost)}" if lost else "all DOFs still controllable"),
                )
            if back:
                self.event(
                    Severity.NOTICE,
                    f"thruster(s) {','.join(str(i + 1) for i in back)} healthy again: rejoined the allocation",
                )
            self._failed = failed
        # none failed: nothing to cancel (failed_force would give zeros; the curves cost ~0.1 ms a cycle)
        self._F_failed = (
            failed_force(self._allocator_all.B, failed, th.reported_thrusts(now, self._esc_floor))
            if failed
            else np.zeros(4)
        )
        s, lost = self.safety, self.allocator.lost_dofs()
        names = ",".join(str(i + 1) for i in failed)
        s.set(now, "thruster_failed", bool(failed), Action.WARN, f"thruster(s) {names} out of the allocation")
        action = tc.on_depth_lost if "heave" in lost else tc.on_dof_lost
        cur = s.active.get("thruster_dof_lost")
        if cur is not None and (cur.action is not action or not lost):
            s.set(now, "thruster_dof_lost", False, cur.action, "")
        s.set(now, "thruster_dof_lost", bool(lost), action, f"lost {','.join(lost)} (thruster(s) {names} failed)")

    def freshness(self, now: float) -> dict[str, bool]:
        """Which sensors have a sample younger than their timeout (clock time). On a clock
        faster than real time the timeout is never below STALE_FLOOR_REAL real seconds: a
        loaded host's scheduler cannot deliver bytes faster than that, whatever the speedup."""
        out = {k: (d is not None and not self._stale(d, now)) for k, d in self.sensors.items()}
        th = self.thrusters
        if th is None:
            out["thrusters"] = False
        else:
            ok = bool(th.is_open and th.bus_ok)
            if ok and self.cfg.daemon.thrusters.status_required:
                ok = all(self.thrusters_fresh(now))
            out["thrusters"] = ok
            out["thruster_bus"] = bool(th.is_open and th.bus_ok)
        return out

    def prearm_failures(self, now: float, fresh: dict[str, bool], judge: bool = True) -> list[str]:
        """Why arming would be refused now. ``judge=False`` (the per-cycle snapshot): a sampled-loop
        verdict the delay monitor's worker has not reached yet is not computed in the cycle."""
        fails = [f"{k} not fresh" for k in self.safety_cfg.arm_requires_fresh if not fresh.get(k, False)]
        if self.thrusters is None or not self.thrusters.is_open:
            fails.append("CAN bus not open")
        elif not self.thrusters.bus_ok:
            fails.append("CAN bus error")
        if self._failed:
            fails.append(f"thruster(s) {','.join(str(i + 1) for i in self._failed)} failed")
        if (
            self.sensors["pressure"] is not None or "pressure" in self.safety_cfg.arm_requires_fresh
        ) and self.estimator.zero.p_surface is None:
            fails.append(self.estimator.zero.refusal)
        if self._gains_error:
            fails.append(f"gains invalid: {self._gains_error}")
        elif why := self.delay.error(self.gains, compute=judge):
            fails.append(f"gains at the measured delay: {why}")
        return fails

    def _check_gains(self, gains: GainSet) -> str:
        """The sampled-loop check, run when gains change (not every cycle: it costs eigenvalues)."""
        try:
            self.cfg.control.validate_gains(gains)
        except ConfigError as exc:
            return str(exc)
        return ""

    def _update_failsafes(self, now: float, fresh: dict[str, bool], est) -> None:
        sc, s = self.safety_cfg, self.safety
        for name, sensor in (("dvl_stale", "dvl"), ("gyro_stale", "gyro"), ("pressure_stale", "pressure")):
            drv = self.sensors[sensor]
            # before a sensor's first sample, disarmed, pre-arm refuses to arm: no failsafe (it
            # raised three CRITICAL "stale" texts and three "cleared" on every start)
            if drv is not None and (self.safety.armed or name in s.active or drv.latest() is not None):
                s.set(now, name, not fresh[sensor], getattr(sc, name), f"no fresh {sensor} sample")
        if self.thrusters is not None:
            # debounced: one failed CAN send (a full adapter buffer) is not a thruster fault; a
            # fault that lasts thruster_fault_time is. With re-allocation, a thruster whose ESC
            # is silent is taken out of the allocation instead (_update_thruster_health).
            ok = fresh["thrusters"]
            if self.cfg.daemon.thrusters.reallocate:  # one silent ESC is re-allocated; all of them is the bus
                ok = fresh["thruster_bus"] and (
                    not self.cfg.daemon.thrusters.status_required or any(self.thrusters_fresh(now))
                )
            if ok:
                self._thr_bad_since = None
            elif self._thr_bad_since is None:
                self._thr_bad_since = now
            bad = self._thr_bad_since is not None and now - self._thr_bad_since >= sc.thruster_fault_time
            if bad or ok:
                s.set(now, "thruster_fault", bad, sc.thruster_fault, self._thruster_reason(now))
        s.set(
            now,
            "depth_exceeded",
            est.depth_valid and est.eta[2] > sc.depth_limit,
            sc.depth_exceeded,
            f"depth {est.eta[2]:.1f} m beyond limit {sc.depth_limit:g} m",
        )
        s.set(
            now,
            "loop_fault",
            self.consecutive_overruns >= sc.disarm_on_overruns,
            sc.loop_fault,
            f"{self.consecutive_overruns} consecutive overruns",
        )

    def _thruster_reason(self, now: float) -> str:
        th = self.thrusters
        if not th.is_open:
            return "CAN bus closed"
        if not th.bus_ok:
            return "CAN bus error"
        stale = [str(i + 1) for i, ok in enumerate(self.thrusters_fresh(now)) if not ok]
        return f"no ESC status from thruster(s) {','.join(stale)}" if stale else "thruster fault"

    # ------------------------------------------------------------------------------ the cycle
    def cycle(self, lateness: float = 0.0) -> None:
        """One control cycle. ``lateness``: s by which this cycle started after its deadline.
        Never raises: an exception commands zero thrust and raises the loop_fault failsafe."""
        t0 = time.perf_counter()
        now = self.clock()
        self.late_ms = lateness * 1e3  # before the cycle: its own row and snapshot carry it
        self.late_max_ms = max(self.late_max_ms, self.late_ms)
        late_clock = lateness * float(getattr(self.clock, "speedup", 1.0))
        self.missed = math.floor(late_clock / self.period) if late_clock > self.period else 0
        try:
            self._cycle(now)
        except Exception as exc:  # the loop must survive anything; thrusters go to zero first
            self.exceptions += 1
            self._zero_thrust()
            log.exception("control cycle failed")
            self.safety.set(now, "loop_exception", True, Action.DISARM, f"exception in control cycle: {exc!r}")
            self._snapshot = replace(
                self._snapshot,
                t=now,
                armed=False,
                mode=Mode.STANDBY,
                failsafes=tuple(self.safety.active),
                thrusts=np.zeros(8),
                F=np.zeros(4),
            )
        self.cycles += 1
        self.compute_ms = (time.perf_counter() - t0) * 1e3

    def _cycle(self, now: float) -> None:
        dt = self.period if self._last_t is None else min(max(now - self._last_t, 1e-3), 1.0)
        self._last_t = now
        if self._pending_gains is not None:  # a parameter change, applied at a cycle boundary
            self.gains, self._pending_gains = self._pending_gains, None
        flown = self.delay.flown(self.gains)  # the delay guard's widened Ω, or the gains themselves
        if flown is not self.bank.gains:
            self.bank_state = self.bank.retune(self.bank_state, flown)
        th = self.thrusters
        if th is not None:
            th.poll()
        fresh = self.freshness(now)
        est = self.estimator.estimate(fresh["dvl"], fresh["gyro"], fresh["pressure"], t=now)
        t_act = now + self._tau_a  # the instant the force computed now acts
        eta_c, nu_c = self.estimator.predict(t_act, est) if self.cfg.control.predictor else (est.eta, est.nu)
        self._update_thruster_health(now)
        self._update_failsafes(now, fresh, est)
        action = self.safety.action() if self.safety.armed else None
        self.mission.step(
            now,
            est.eta,
            self.safety.armed,  # a failsafe (disarm too) ends a mission flight
            ok=self.safety.action() in (None, Action.WARN) and est.horizontal_valid,
        )
        saturated = False
        if not self.safety.armed or action is Action.DISARM:
            if self.safety.armed:
                self.safety.disarm(now, "failsafe")
            self.reference.hold(est.eta)
            self.bank_state = self.bank.switch(self.bank_state, Mode.STANDBY, None)
            F = np.zeros(4)
            eta_r, s = est.eta, np.zeros(4)
        elif action is Action.SURFACE:
            self.reference.hold(est.eta)
            self.bank_state = self.bank.switch(self.bank_state, Mode.STANDBY, None)
            F = np.array([0.0, 0.0, -self.safety_cfg.surface_thrust, 0.0])  # up is −z
            eta_r, s = est.eta, np.zeros(4)
        else:
            holding = action is Action.HOLD or not est.horizontal_valid
            if holding:
                # hold depth and heading only: no horizontal error, no horizontal force
                self.reference.hold_axes((0, 1), est.eta)
            elif self._held_xy or now < self._xy_settle:
                # the horizontal fix is back: the estimate jumps to it (at once, or after the χ² gate
                # believes it), and the reference goes with it for XY_SETTLE s, not a step of the drift
                self._xy_settle = now + XY_SETTLE if self._held_xy else self._xy_settle
                self.reference.hold_axes((0, 1), eta_c)
            self._held_xy = holding
            eta_r, eta_r_dot, eta_r_ddot = self.reference.step(now, dt)
            inp = ControlInput(eta_c, nu_c, eta_r, eta_r_dot, eta_r_ddot)
            if self.bank_state.mode is not self.requested_mode:
                self.bank_state = self.bank.switch(self.bank_state, self.requested_mode, inp)
            F, self.bank_state = self.bank.step(self.bank_state, inp, dt, self._F_lost)
            if action is Action.HOLD or not est.horizontal_valid:
                F = F.copy()
                F[:2] = 0.0
            s = self.bank_state.s
        # armed, the others make up for what a failed (stuck) thruster still pushes; disarmed, all zero
        res = self.allocator.allocate(F - self._F_failed if self.safety.armed else F)
        self._F_lost = res.F_lost
        saturated = bool(res.saturated)
        u, self._probe_u = res.u, np.zeros(8)
        if self.safety.armed and self._probe.enabled:  # after desaturation, within the limits; B·probe = 0
            p = self._probe.without(self._failed)
            u, self._probe_u = p.apply(u, self.cycles, self.allocator.u_max, self.allocator.u_rev)
        if th is not None:
            th.command(u)
        t_act = self.clock() + self._tau_a  # measured: after the command left
        self.estimator.on_thrust(t_act, self.allocator.B @ np.asarray(u, float) + self._F_failed)  # delivered B·u
        self.delays = self.estimator.delays(t_act)
        fresh_delays = {k: v for k, v in self.delays.items() if fresh.get(k)}  # a stale sensor is a failsafe
        for ev in self.delay.update(fresh_delays, self.gains, self.safety.armed):
            self.event(Severity.WARNING, ev)
        if self.cfg.control.delay_beyond is not Action.WARN:  # warn: the guard's own warning, the widest Ω
            why = f"delay {self.delay.seen_s:.2f} s: no boundary layer up to omega_max is stable"
            beyond = self.delay.beyond and self.safety.armed
            self.safety.set(now, "delay_beyond", beyond, self.cfg.control.delay_beyond, why)
        self._record(now, est, eta_r, s, F, u, saturated, fresh)

    def _zero_thrust(self) -> None:
        if self.thrusters is not None:
            try:
                self.thrusters.zero()
            except Exception:  # the driver counts its own bus errors; nothing may escape here
                log.exception("zero thrust failed")

    def _record(self, now, est, eta_r, s, F, u, saturated, fresh) -> None:
        prearm = self.prearm_failures(now, fresh, judge=False) if not self.safety.armed else []
        self._snapshot = self._make_snapshot(now, est, eta_r, s, F, u, saturated, fresh, prearm)
        if self.cycle_log is not None:
            self._report_log_problem()
            ages = [d.age(now) if d is not None else float("inf") for d in self.sensors.values()]
            self.cycle_log.write(
                (
                    now,
                    int(self.bank_state.mode),
                    int(self.safety.armed),
                    "|".join(self.safety.active),
                    *est.eta,
                    *est.nu,
                    *eta_r,
                    *s,
                    *F,
                    *u,
                    int(saturated),
                    self.compute_ms,
                    self.late_ms,
                    self.overruns,
                    *ages,
                    self.missed,
                    *est.sigma_eta,
                    *est.sigma_nu,
                    *(self.delays.get(k, math.nan) for k in SENSORS),
                    int(self.delay.widened),
                    *self.bank.gains.ismc.omega,
                    *self._probe_u,
                )
            )

    def _report_log_problem(self) -> None:
        """A full or failing log disk is said once (journal and STATUSTEXT), and its end too; the
        loop flies on either way."""
        problem = self.cycle_log.problem
        if problem != self._log_problem:
            self._log_problem = problem
            if problem:
                self.event(Severity.ERROR, f"{problem}; flying on, cycle rows dropped")
            else:
                self.event(Severity.NOTICE, "cycle log written again")

    def _make_snapshot(self, now, est, eta_r, s, F, u, saturated, fresh, prearm) -> Telemetry:
        health = {
            k: SensorHealth(d is not None, d is not None and d.running, bool(fresh.get(k, False)))
            for k, d in self.sensors.items()
        }  # keyed by SENSORS, in order
        th = self.thrusters
        health["thrusters"] = SensorHealth(
            th is not None, th is not None and th.is_open, bool(fresh.get("thrusters", False)) and not self._failed
        )
        escs: tuple = (None,) * 8
        if th is not None:
            ok = self.thrusters_fresh(now)
            escs = tuple(
                None
                if st is None
                else EscTelemetry(
                    st.rpm, st.voltage, st.current, st.temperature_c, st.error_count, ok[i] and i not in self._failed
                )
                for i, st in enumerate(th.status())
            )
        mode = self.bank_state.mode if self.safety.armed else Mode.STANDBY
        prof = self.reference.profile.kind if self.reference.profile is not None else ""
        return Telemetry(
            t=now,
            boot_time=self.boot_time,
            armed=self.safety.armed,
            mode=mode,
            failsafes=tuple(self.safety.active),
            eta=est.eta,
            nu=est.nu,
            eta_r=np.asarray(eta_r, float),
            s=np.asarray(s, float),
            F=np.asarray(F, float),
            thrusts=np.asarray(u, float),
            saturated=saturated,
            depth=float(est.eta[2]) if est.depth_valid else float("nan"),
            pressure=est.pressure,
            water_temperature=est.temperature,
            sensors=health,
            escs=escs,
            prearm_ok=not prearm,
            prearm_failures=tuple(prearm),
            loop_compute_ms=self.compute_ms,
            loop_lateness_ms=self.late_ms,
            overruns=self.overruns,
            cycles=self.cycles,
            profile=prof,
            loop_late_max_ms=self.late_max_ms,
            loop_missed=self.missed,
            sigma_eta=tuple(map(float, est.sigma_eta)),
            sigma_nu=tuple(map(float, est.sigma_nu)),
            delays=dict(self.delays),
            extra={
                "requested_mode": int(self.requested_mode),
                "exceptions": self.exceptions,
                "thrusters_failed": tuple(i + 1 for i in self._failed),
                "dofs_lost": self.allocator.lost_dofs(),
                "mission": self.mission.status(),
                "delay_guard": {"widened": self.delay.widened, "widenings": self.delay.widenings},
            },
        )

    # ------------------------------------------------------------------------------ requests
    def snapshot(self) -> Telemetry:
        snap = self._snapshot
        if snap.armed != self.safety.armed or snap.failsafes != tuple(self.safety.active):
            # a request or failsafe between cycles: say so now, not at the next cycle
            snap = replace(
                snap,
                armed=self.safety.armed,
                failsafes=tuple(self.safety.active),
                mode=snap.mode if self.safety.armed else Mode.STANDBY,
            )
        return snap

    def request_arm(self, source: str) -> CommandResult:
        now = self.clock()
        fresh = self.freshness(now)
        self.safety.set(now, "loop_exception", False, Action.DISARM, "")  # an explicit re-arm clears it
        res = self.safety.arm(now, self.prearm_failures(now, fresh), source)
        if res.accepted:
            est = self.estimator.estimate(fresh["dvl"], fresh["gyro"], fresh["pressure"])
            self.reference.hold(est.eta)
            if self.requested_mode is Mode.STANDBY:
                self.requested_mode = Mode.ISMC
        return res

    def request_disarm(self, source: str, force: bool = False) -> CommandResult:
        res = self.safety.disarm(self.clock(), f"by {source}")
        self._zero_thrust()
        return res

    def request_mode(self, mode: Mode, source: str) -> CommandResult:
        mode = Mode(mode)
        self.mission.stop(f"{mode.name} selected ({source})")
        if mode is Mode.STANDBY:
            self.requested_mode = Mode.STANDBY
            return self.request_disarm(source)
        old = self.requested_mode
        self.requested_mode = mode
        if not self.safety.armed:  # say what happens: nothing flies until armed
            self.event(Severity.NOTICE, f"{mode.name} selected, engaged on arming (disarmed: STANDBY) ({source})")
        elif old is not mode:
            self.event(Severity.NOTICE, f"mode {old.name} -> {mode.name} ({source})")
        return CommandResult.ok()

    def request_mission(self, source: str, first: int | None = None) -> CommandResult:
        """Fly the uploaded mission (PX4's AUTO.MISSION) with the selected controller."""
        if self.requested_mode is Mode.STANDBY:
            self.requested_mode = Mode.ISMC
        return self.mission.start(source, self.requested_mode.name, first)

    def set_setpoint(self, sp: Setpoint, source: str) -> CommandResult:
        if self.mission.flying:
            return CommandResult.refuse("setpoint ignored: a mission is flown (choose PD, SMC or ISMC first)")
        vals = (sp.x, sp.y, sp.z, sp.yaw)
        for name, v in zip("x y z yaw".split(), vals, strict=True):
            if v is not None and not math.isfinite(v):
                return CommandResult.refuse(f"setpoint {name} is not finite")
        yaw = None if sp.yaw is None else wrap_angle(sp.yaw)
        reason = self.reference.check_setpoint((sp.x, sp.y, sp.z, yaw))  # the safety envelope
        if reason:
            return CommandResult.refuse(reason)
        self.reference.set_target((sp.x, sp.y, sp.z, yaw))
        return CommandResult.ok()

    def start_profile(self, req: ProfileRequest, source: str) -> CommandResult:
        if req.kind not in PROFILE_KINDS:
            return CommandResult.refuse(f"unknown profile {req.kind!r}; known: {', '.join(PROFILE_KINDS)}")
        if not 0 <= req.axis <= 3:
            return CommandResult.refuse(f"profile axis {req.axis} not in 0..3 (x, y, z, yaw)")
        vals = (req.amplitude, req.rate, req.period, req.duration)
        if not all(math.isfinite(v) for v in vals) or req.period <= 0 or req.duration < 0:
            return CommandResult.refuse("profile parameters must be finite, period > 0, duration >= 0")
        if req.kind != "stop" and not self.safety.armed:
            return CommandResult.refuse("arm first", temporarily=True)
        if self.mission.flying:
            return CommandResult.refuse("profile refused: a mission is flown (choose PD, SMC or ISMC first)")
        reason = self.reference.check_profile(req, self.clock())  # the safety envelope
        if reason:
            return CommandResult.refuse(reason)
        until = "" if req.duration or req.kind != "ramp" else " (ends at the envelope boundary)"
        self.reference.start_profile(req, self.clock())
        self.event(Severity.INFO, f"profile {req.kind} on axis {req.axis} started by {source}{until}")
        return CommandResult.ok()

    def request_rezero(self, source: str, force: bool = False) -> CommandResult:
        """Re-zero depth at the surface (the operator's word): refused armed or without fresh pressure."""
        if self.safety.armed:
            return CommandResult.refuse("re-zero: disarm first", temporarily=True)
        if self.sensors["pressure"] is None or not self.freshness(self.clock())["pressure"]:
            return CommandResult.refuse("re-zero: no fresh pressure reading", temporarily=True)
        res = self.estimator.zero.rezero(force)
        if not res.accepted:
            self.event(Severity.WARNING, f"re-zero refused ({source}): {res.reason}")
        return res

    def set_failsafe(self, name: str, active: bool, action: str, reason: str) -> None:
        self.safety.set(self.clock(), name, active, Action(action), reason)

    # called by the ParamStore after validation
    def apply_gains(self, gains: GainSet) -> None:
        self._pending_gains = gains
        self._gains_error = self._check_gains(gains)
        log.info("new gains take effect at the next cycle")  # the PARAM_VALUE echo tells the GCS

    def apply_safety(self, safety: SafetyConfig) -> None:
        self.safety_cfg = safety
        self.reference.set_envelope(self.cfg.daemon.envelope.envelope(safety.depth_limit))

    def shutdown(self) -> None:
        """Disarm and command zero thrust, then close the bus (driver's shutdown sends zero first)."""
        self.safety.disarm(self.clock(), "shutdown")
        self._zero_thrust()
        self.estimator.zero.flush(1.0)  # a depth zero being saved reaches the disk
        if self.thrusters is not None:
            try:
                self.thrusters.shutdown()
            except Exception:
                log.exception("thruster shutdown failed")
