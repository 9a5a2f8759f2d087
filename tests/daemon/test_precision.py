"""Issue 9 through the daemon: the EKF as the daemon's estimator, the measured delay and the
sampled-loop check at it, σ and delays in the snapshot, the cycle log and MAVLink."""

import math
from dataclasses import replace

import numpy as np
import pytest

from autopilot.config import DelayGuard
from autopilot.control.modes import Mode
from autopilot.daemon.api import Setpoint
from autopilot.daemon.clock import ManualClock
from autopilot.daemon.core import Autopilot
from autopilot.daemon.cyclelog import COLUMNS
from autopilot.daemon.delay import CHECK_EVERY, DelayMonitor
from autopilot.daemon.settings import SensorLatency
from tests.daemon.fakes import World


class RowLog:
    problem = ""  # the disk is fine

    def __init__(self):
        self.rows = []

    def write(self, row):
        self.rows.append(row)


def make_ap(vehicle, log=None):
    world = World(vehicle)
    clock = ManualClock(0.0)
    ap = Autopilot(vehicle, clock, world.sensors(), world.thrusters, log)

    def tick(n=1):
        for _ in range(n):
            world.step(0.1)
            clock.t = world.t
            ap.cycle()

    ap.tick = tick
    for _ in range(12):
        world.emit()
    tick(5)
    return ap, world


def with_delay(vehicle, predictor: bool, dvl_latency: float):
    est = replace(vehicle.daemon.estimator, latency=SensorLatency(dvl=dvl_latency, gyro=0.0, pressure=0.0))
    return replace(
        vehicle, control=replace(vehicle.control, predictor=predictor), daemon=replace(vehicle.daemon, estimator=est)
    )


def test_delay_monitor_refuses_gains_unstable_at_the_measured_delay(vehicle):
    """The flown Ω = 2.5 pass at the configured one sample (ρ 0.84/0.87) but not at two
    (1.04/1.08): without the predictor that is refused; with it the check is the predictor's."""
    gains = vehicle.control.gains
    plain = DelayMonitor(replace(vehicle.control, predictor=False))
    pred = DelayMonitor(replace(vehicle.control, predictor=True))
    for _ in range(CHECK_EVERY):
        for m in (plain, pred):
            m.update({"dvl": 0.2, "gyro": 0.01, "pressure": 0.05}, gains, armed=False)
    assert "measured delay 200 ms" in plain.error(gains) and "unstable" in plain.error(gains)
    assert pred.error(gains) == ""
    short = DelayMonitor(replace(vehicle.control, predictor=False))
    for _ in range(CHECK_EVERY):
        short.update({"dvl": 0.09}, gains, armed=False)
    assert short.error(gains) == ""


def test_delay_monitor_warns_once_while_armed(vehicle):
    gains = vehicle.control.gains
    m = DelayMonitor(replace(vehicle.control, predictor=False, delay_guard=DelayGuard.WARN))
    warnings = [w for _ in range(5 * CHECK_EVERY) for w in m.update({"dvl": 0.2}, gains, armed=True)]
    assert len(warnings) == 1 and "measured delay" in warnings[0]


def test_arming_refused_when_the_measured_delay_breaks_the_gains(vehicle):
    ap, _ = make_ap(with_delay(vehicle, predictor=False, dvl_latency=0.2))
    ap.tick(2 * CHECK_EVERY)
    res = ap.request_arm("test")
    assert not res.accepted and "gains at the measured delay" in res.reason
    ok, _ = make_ap(with_delay(vehicle, predictor=True, dvl_latency=0.2))
    ok.tick(2 * CHECK_EVERY)
    assert ok.request_arm("test").accepted


def test_the_dvls_reported_latency_is_the_measured_delay_and_refuses_arming(vehicle):
    """Issue 9: the configured DVL latency (75 ms) passes the flown gains without the predictor;
    the DVL reports 0.2 s (time_of_transmission − time_of_validity). The measured delay is the
    reported one, and the pre-arm check refuses the gains at it."""
    ap, world = make_ap(with_delay(vehicle, predictor=False, dvl_latency=0.075))
    ap.tick(2 * CHECK_EVERY)
    assert ap.request_arm("test").accepted  # at the configured latency the gains pass
    ap, world = make_ap(with_delay(vehicle, predictor=False, dvl_latency=0.075))
    world.dvl_latency = 0.2
    ap.tick(2 * CHECK_EVERY)
    tau = vehicle.daemon.estimator.actuation_delay
    assert ap.snapshot().delays["dvl"] == pytest.approx(0.2 + tau, abs=1e-6)
    res = ap.request_arm("test")
    assert not res.accepted and "gains at the measured delay" in res.reason, res.reason


def test_delays_and_sigma_in_snapshot_and_cycle_log(vehicle):
    log = RowLog()
    ap, _ = make_ap(vehicle, log)
    ap.tick(3)
    snap = ap.snapshot()
    lat, tau = vehicle.daemon.estimator.latency, vehicle.daemon.estimator.actuation_delay
    # the fakes stamp samples at the cycle's time: the delay is the latency plus the actuation
    assert snap.delays["dvl"] == pytest.approx(lat.dvl + tau, abs=1e-6)
    assert snap.delays["pressure"] == pytest.approx(lat.pressure + tau, abs=1e-6)
    assert len(snap.sigma_eta) == 4 and all(0 < s < 1 for s in snap.sigma_eta)
    row = dict(zip(COLUMNS, log.rows[-1], strict=True))
    assert row["delay_dvl"] == pytest.approx(snap.delays["dvl"])
    assert row["sigma_z"] == pytest.approx(snap.sigma_eta[2])


def test_daemon_estimate_is_consistent_holding_depth(vehicle):
    """The EKF in the loop: holding 1 m against 2.5 N of buoyancy, the estimate stays within 3σ
    of the truth and the delivered thrust keeps the force bias near the buoyancy."""
    ap, world = make_ap(vehicle)
    assert ap.request_arm("test").accepted
    ap.request_mode(Mode.ISMC, "test")
    ap.set_setpoint(Setpoint(z=1.0), "test")
    inside = []
    for _ in range(300):
        ap.tick()
        snap = ap.snapshot()
        inside.append(abs(snap.eta[2] - world.depth) <= 3 * snap.sigma_eta[2])
    assert world.depth == pytest.approx(1.0, abs=0.02)
    assert np.mean(inside[100:]) >= 0.95
    e = ap.estimator.ekf.estimate(ap.clock())
    assert abs(e.bias[2]) < 1.5  # N: the model's g₃ is the world's buoyancy; nothing left to learn


def test_new_depth_zero_forgets_the_depth(vehicle):
    from autopilot.daemon.estimator import Estimator
    from drivers.samples import PressureSample

    est = Estimator(vehicle.daemon.estimator, params=vehicle.model)
    for k in range(12):
        est.on_pressure(PressureSample(0.1 * k, 101325.0))
    assert est.depth == pytest.approx(0.0, abs=0.01)
    p_new = 101325.0 - 1025.0 * 9.80665 * 2.0  # a new zero under which the same pressure reads 2 m

    def add(p):
        est.zero.generation = gen + 1  # as a re-zero does
        return p_new

    gen, est.zero.add = est.zero.generation, add
    est.on_pressure(PressureSample(1.3, 101325.0))
    # the old depth is no reference: the new level is taken at once, not gated as a 2 m jump
    assert est.depth == pytest.approx(2.0, abs=0.01) and est.depth_rejected == 0


def test_odometry_and_named_values_carry_sigma_and_delays():
    from autopilot.daemon.mavlink import telemetry as tm

    class Tel:
        t, boot_time = 12.0, 2.0
        eta = np.array([1.0, 2.0, 3.0, 0.5])
        nu = np.array([0.1, 0.2, 0.3, 0.01])
        sigma_eta = (0.01, 0.02, 0.005, 0.001)
        sigma_nu = (0.03, 0.03, 0.01, 0.002)
        delays = {"dvl": 0.16, "gyro": 0.02, "pressure": 0.07}

    od = tm.odometry(Tel)
    assert od.pose_covariance[0] == pytest.approx(1e-4) and od.pose_covariance[11] == pytest.approx(0.005**2)
    assert od.pose_covariance[20] == pytest.approx(1e-6)  # yaw, the (6, 6) entry
    assert od.velocity_covariance[20] == pytest.approx(0.002**2)
    assert od.q[3] == pytest.approx(math.sin(0.25))
    vals = {(m.name.decode() if isinstance(m.name, bytes) else m.name): m.value for m in tm.estimator_values(Tel)}
    assert vals["dly_dvl"] == pytest.approx(0.16) and vals["sig_z"] == pytest.approx(0.005)
    Tel.sigma_eta = ()
    assert math.isnan(tm.odometry(Tel).pose_covariance[0])  # unknown, as MAVLink says


def test_horizontal_fix_back_after_an_outage_is_not_a_step(vehicle):
    """fault-dvl-dropout: while the DVL is out the estimate drifts (σ grows); when the fix comes
    back the estimate jumps to it. The reference must follow, not be a step of the drift: the
    full stack saturated at 898 N there before."""
    from drivers.samples import PositionSample

    ap, world = make_ap(vehicle)
    assert ap.request_arm("test").accepted
    ap.request_mode(Mode.ISMC, "test")
    ap.set_setpoint(Setpoint(z=0.5), "test")
    ap.tick(100)
    world.dvl.silent = True
    ap.tick(30)  # 3 s without the DVL: dvl_stale -> hold
    assert "dvl_stale" in ap.snapshot().failsafes
    world.dvl.silent = False
    n0 = len(world.thrusters.commands)
    for _ in range(30):
        world.dvl.push(PositionSample(world.t, world.x[0] + 0.3, world.x[1] - 0.2, world.x[2], True))  # the fix
        ap.tick()
    assert "dvl_stale" not in ap.snapshot().failsafes
    assert abs(ap.snapshot().eta[0] - (world.x[0] + 0.3)) < 0.05  # the estimate took the fix
    peak = max(float(np.max(np.abs(u))) for u in world.thrusters.commands[n0:])
    assert peak < 10.0, peak  # N per thruster: no step of 0.3 m driven at full thrust


def test_delay_percentiles_are_numpys(vehicle):
    """The monitor's percentiles (plain Python: they run inside the cycle) equal numpy's, over
    a window that has wrapped; the check runs at the worst sensor's p95."""
    m = DelayMonitor(vehicle.control)
    xs = np.random.default_rng(3).exponential(0.1, 14 * CHECK_EVERY)
    for x in xs:
        m.update({"dvl": float(x), "gyro": 0.5 * float(x)}, vehicle.control.gains, armed=False)
    w = list(m.window["dvl"])
    assert len(w) == 100
    p50, p95 = m.percentiles()["dvl"]
    assert p50 == pytest.approx(np.percentile(w, 50), abs=1e-12)
    assert p95 == pytest.approx(np.percentile(w, 95), abs=1e-12)
    assert m.measured_s == pytest.approx(p95, abs=1e-12)
