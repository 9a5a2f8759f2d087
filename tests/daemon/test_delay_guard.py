"""The delay guard: while the daemon reads late the sliding-mode laws fly a widened boundary
layer Ω (bumplessly, said once per change), and the configured gains return when the delay
has recovered. Before the guard the daemon only warned and flew the failing gains."""

from collections import deque
from dataclasses import replace

import numpy as np

from autopilot.config import DelayGuard
from autopilot.control.modes import Mode
from autopilot.daemon.api import Setpoint
from autopilot.daemon.clock import ManualClock
from autopilot.daemon.core import Autopilot
from autopilot.daemon.cyclelog import COLUMNS
from autopilot.daemon.delay import CHECK_EVERY, GUARD_WINDOW, RESTORE_S, DelayMonitor
from autopilot.settings import Action
from drivers.samples import GyroSample, PressureSample, VelocitySample
from tests.daemon.fakes import P_ATM, FakeSensor, World


class LateWorld(World):
    """The fake world read ``lag`` s late, as a busy daemon reads its sensors: every sample keeps
    its own time stamp and arrives ``lag`` later, in order (a growing lag stalls the stream, a
    shrinking one delivers the backlog at once)."""

    def __init__(self, vehicle):
        super().__init__(vehicle)
        # timeouts above the lag (the SITL's sensors: a sample read 0.3-0.5 s late is not stale)
        self.dvl, self.gyro, self.pressure = FakeSensor(1.0), FakeSensor(1.0), FakeSensor(1.0)
        self.lag = 0.0
        self._line: deque = deque()

    def emit(self):
        X, Y, Z, P, U, V, W, R = self.x
        t = self.t
        self._line.append(
            (
                t,
                (
                    VelocitySample(t, U, V, W, True),
                    GyroSample(t, R),
                    PressureSample(t, P_ATM + 1025 * 9.80665 * Z, 10.0),
                ),
            )
        )
        while self._line and self._line[0][0] <= self.t - self.lag + 1e-9:
            dvl, gyro, pressure = self._line.popleft()[1]
            self.dvl.push(dvl)
            self.gyro.push(gyro)
            self.pressure.push(pressure)


class RowLog:
    problem = ""

    def __init__(self):
        self.rows = []

    def write(self, row):
        self.rows.append(dict(zip(COLUMNS, row, strict=True)))


def fly(vehicle, latencies, log=None, setpoints=None, offsets=None):
    """Arm, ISMC, a 0.5 m sway step; then ``latencies``: [(cycles, s the sensors are read late)];
    ``setpoints`` {cycle: Setpoint} on the way. Returns the autopilot, the force, the events and
    whether widened, per cycle (``offsets`` gets the bank's transfer offset per cycle)."""
    world = LateWorld(vehicle)
    clock = ManualClock(0.0)
    ap = Autopilot(vehicle, clock, world.sensors(), world.thrusters, log)

    def tick():
        world.step(0.1)
        clock.t = world.t
        ap.cycle()

    for _ in range(12):
        world.emit()
    for _ in range(5):
        tick()
    assert ap.request_arm("test").accepted
    ap.request_mode(Mode.ISMC, "test")
    ap.set_setpoint(Setpoint(y=0.5, z=1.0), "test")
    ap.drain_events()
    F, events, widened = [], [], []
    for n, lat in latencies:
        world.lag = lat
        for _ in range(n):
            if setpoints and len(F) in setpoints:
                ap.set_setpoint(setpoints[len(F)], "test")
            tick()
            if offsets is not None:
                offsets.append(ap.bank_state.offset.copy())
            F.append(ap.snapshot().F.copy())
            events.append([e.text for e in ap.drain_events()])
            widened.append(ap.delay.widened)
    return ap, np.array(F), events, np.array(widened)


def test_late_readings_widen_omega_and_the_configured_gains_return(vehicle):
    """Every sensor read 0.34 s late (0.35-0.36 s at use, with the actuation) with the predictor:
    beyond the 0.3 s it is trusted for, the guard flies a wider Ω; read on time again (0.05 s)
    the configured Ω return after RESTORE_S s. One warning per change, the cycle log says
    widened and the Ω flown."""
    log = RowLog()
    restore_cycles = GUARD_WINDOW + int(RESTORE_S / 0.1) + 3 * CHECK_EVERY  # the window empties, then the hold
    ap, F, events, widened = fly(vehicle, [(60, 0.05), (150, 0.34), (restore_cycles, 0.05)], log)
    cfg = vehicle.control.gains
    assert not widened[:60].any()  # on time: the configured gains
    assert widened[100:210].all()  # late: widened
    assert not widened[-1] and ap.bank.gains is ap.gains  # recovered: the configured gains, the same object
    texts = [t for ev in events for t in ev]
    widen = [t for t in texts if t.startswith("delay guard: Ω widened")]
    restored = [t for t in texts if t.startswith("delay guard: configured Ω restored")]
    assert 1 <= len(widen) <= 2 and len(restored) == 1, texts  # not every cycle
    assert "sway 1.5/1.5→" in widen[0] and "delay 35" in widen[0], widen  # 0.34 + the actuation (+ ≤ 10 ms)
    rows = log.rows
    late = [r for r in rows[-(restore_cycles + 110) : -(restore_cycles)] if r["widened"]]
    assert late and all(r["omega_v"] > cfg.ismc.omega[1] for r in late)
    assert rows[-1]["widened"] == 0 and rows[-1]["omega_v"] == cfg.ismc.omega[1]
    assert ap.snapshot().extra["delay_guard"]["widenings"] == len(widen)
    from autopilot.daemon.mavlink.telemetry import estimator_values

    vals = {m.name.decode() if isinstance(m.name, bytes) else m.name: m.value for m in estimator_values(ap.snapshot())}
    assert vals["dg_wide"] == 0.0 and vals["dg_count"] == len(widen)  # what the GCS sees


def test_the_switches_are_bumpless(vehicle):
    """Widened mid-step and restored mid-step, the force is continuous at each switch: the
    first cycle on the new Ω sends the last force, and the law's own jump (the transfer offset
    the bank's retune arms, several N here) decays from there. A hard swap would step it."""
    offsets: list = []
    sp = {200: Setpoint(y=0.0, z=1.0)}  # moving again when the configured Ω return (~cycle 214)
    ap, F, events, widened = fly(vehicle, [(15, 0.05), (150, 0.34), (220, 0.05)], setpoints=sp, offsets=offsets)
    switches = np.flatnonzero(widened[1:] != widened[:-1]) + 1  # widened[k] flips at the end of cycle k
    assert len(switches) == 2 and 200 < switches[1] < 240, switches
    for k in switches:  # the bank retunes at the start of cycle k + 1
        assert np.allclose(F[k + 1], F[k], atol=1e-6), (k, F[k + 1] - F[k])
        assert np.max(np.abs(offsets[k + 1])) > 0.5, (k, offsets[k + 1])  # there was a jump to absorb
        assert np.all(np.abs(offsets[k + 30]) < 0.1 * np.abs(offsets[k + 1]) + 1e-3)  # and it decays (τ = 1 s)


def test_warn_only_keeps_the_configured_gains(vehicle):
    """``control.delay_guard: warn`` is the old behaviour: the gains are flown as configured."""
    v = replace(vehicle, control=replace(vehicle.control, delay_guard=DelayGuard.WARN))
    ap, F, events, widened = fly(v, [(60, 0.05), (100, 0.34)])
    assert not widened.any() and ap.bank.gains is ap.gains


def test_beyond_the_ceiling_raises_the_configured_failsafe(vehicle):
    """0.5 s late no Ω up to omega_max passes in surge, sway and heave: the widest Ω is flown
    and the ``delay_beyond`` failsafe takes the configured action (here hold)."""
    v = replace(vehicle, control=replace(vehicle.control, delay_beyond=Action.HOLD))
    ap, F, events, widened = fly(v, [(60, 0.05), (80, 0.5)])
    assert ap.delay.beyond and "delay_beyond" in ap.safety.active
    assert ap.safety.action() is Action.HOLD
    assert ap.bank.gains.ismc.omega[:3] == v.control.omega_max[:3]
    texts = [t for ev in events for t in ev]
    assert sum("failsafe delay_beyond" in t for t in texts) == 1


def test_monitor_widens_without_the_predictor_at_the_measured_delay(vehicle):
    """Without the predictor the guard checks the measured delay itself: 0.2 s (2 samples)
    fails the configured Ω (SMC ρ 1.04, ISMC 1.08) and widens; 0.09 s does not."""
    gains = vehicle.control.gains
    m = DelayMonitor(replace(vehicle.control, predictor=False))
    out = [w for _ in range(3 * CHECK_EVERY) for w in m.update({"dvl": 0.2}, gains, armed=True)]
    assert m.widened and len([w for w in out if "Ω widened" in w]) == 1
    flown = m.flown(gains)
    assert flown is m.flown(gains)  # one object while Ω stays: the core retunes once
    assert all(flown.ismc.omega[i] > gains.ismc.omega[i] for i in range(3))
    assert flown.pd == gains.pd  # PD+NC has no boundary layer: left alone
    short = DelayMonitor(replace(vehicle.control, predictor=False))
    for _ in range(3 * CHECK_EVERY):
        short.update({"dvl": 0.09}, gains, armed=True)
    assert not short.widened and short.flown(gains) is gains
    m.update({"dvl": 0.2}, gains, armed=False)  # disarmed: the configured gains, the windows afresh
    assert not m.widened and m.flown(gains) is gains and len(m.window["dvl"]) == 1


def test_a_delay_beyond_the_model_is_said_once_not_at_every_check(vehicle):
    """Through the stack a daemon read 1.1-1.8 s late after arming said "beyond 10 samples" at
    every check (each delay a new key); now once while it stays beyond."""
    gains = vehicle.control.gains
    m = DelayMonitor(replace(vehicle.control, delay_guard=DelayGuard.WARN))
    out = []
    for d in np.linspace(1.8, 1.1, 12 * CHECK_EVERY):
        out += m.update({"pressure": float(d), "gyro": 0.02}, gains, armed=True)
    assert len([w for w in out if "beyond" in w]) == 1, out


def test_the_check_and_the_search_run_beside_the_loop_not_in_its_cycles(vehicle, monkeypatch):
    """Each delay level's check (eigenvalues of the loop with the predictor) and Ω search take
    1-15 ms: inside a cycle, an overrun at 10x. A level the cycle finds missing is asked of a
    worker, one level at a time, and used at a later check; a second monitor in the process finds
    the levels cached."""
    import threading

    from autopilot.daemon import delay

    monkeypatch.setattr(delay._PREFETCH, "inline", False)  # the worker, as in the daemon
    callers = []
    for name in ("validate_sampled", "widened_omegas"):
        real = getattr(delay, name)
        monkeypatch.setattr(
            delay, name, lambda *a, _real=real, **k: callers.append(threading.current_thread().name) or _real(*a, **k)
        )
    control = replace(vehicle.control, thruster_tau_s=0.0123)  # a loop model no other test filled
    gains = control.gains
    m = DelayMonitor(control)
    delays = np.linspace(0.0, 1.2, 40 * CHECK_EVERY)  # every level, armed: the guard widens and restores
    for d in delays:
        m.update({"gyro": float(d), "dvl": float(d) + 0.1}, gains, armed=True)
        m.error(gains, compute=False)
        assert m.prefetch.wait(60.0)  # the worker's turn (checks are a second apart in flight)
    assert m.widenings >= 1 and callers
    assert set(callers) == {"delay-check"}  # not one check or search in the loop's thread
    before = len(callers)
    m2 = DelayMonitor(control)  # another daemon in the same process: the verdicts are shared
    for d in delays:
        m2.update({"gyro": float(d), "dvl": float(d) + 0.1}, gains, armed=False)
        assert m2.error(gains, compute=False) == m2.error(gains)  # cached: nothing left to compute
    assert len(callers) == before


def test_the_snapshot_s_pre_arm_list_does_not_judge_in_the_cycle(vehicle, monkeypatch):
    """The per-cycle snapshot asks the pre-arm list every cycle while disarmed; an unjudged
    delay level is left to the worker there (compute=False), and only an arm request judges it
    at once, so arming never flies unjudged gains."""
    from autopilot.daemon import delay

    monkeypatch.setattr(delay._PREFETCH, "inline", False)
    monkeypatch.setattr(delay._PREFETCH, "submit", lambda job: None)  # a worker that never gets there
    control = replace(vehicle.control, predictor=False, thruster_tau_s=0.0321)
    m = DelayMonitor(control)
    for _ in range(CHECK_EVERY):
        m.update({"dvl": 0.25}, control.gains, armed=False)  # 2.5 samples: the configured gains fail
    assert m.error(control.gains, compute=False) == ""  # not judged yet: nothing computed in the cycle
    assert "measured delay 250 ms" in m.error(control.gains)  # the arm request's judgement
    assert m.error(control.gains, compute=False) == m.error(control.gains)  # and now it is known
