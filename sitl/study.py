"""One vehicle, one scenario, one controller (or a mode schedule): the Section 5.1 study loop.

Per 100 ms sample k: measure → reference → controller → allocation → hold the delivered force
B·u plus disturbances on the plant for T with RK4 (``sitl.plant.advance``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from autopilot.config import VehicleConfig
from autopilot.control.common import ControlInput
from autopilot.control.modes import ControllerBank, Mode
from autopilot.model.dynamics import wrap_angle
from sitl.measure import MeasurementModel
from sitl.plant import PlantCoeffs, advance
from sitl.scenario import AXIS_NAMES, Scenario
from sitl.thruster_model import ThrusterModel, lag, lag_mean


@dataclass
class Trace:
    """Time histories, one row per controller sample. Errors are truth: e = η_r − η."""

    t: np.ndarray  # (K,) s
    eta: np.ndarray  # (K, 4) truth
    nu: np.ndarray  # (K, 4) truth
    eta_r: np.ndarray  # (K, 4)
    F: np.ndarray  # (K, 4) controller output (body, N / N·m)
    F_delivered: np.ndarray  # (K, 4) B·u after desaturation
    u: np.ndarray  # (K, 8) thrusts (N)
    s: np.ndarray  # (K, 4) sliding variable
    saturated: np.ndarray  # (K,) bool
    mode: np.ndarray  # (K,) int (Mode)

    @property
    def error(self) -> np.ndarray:
        e = self.eta_r - self.eta
        e[:, 3] = wrap_angle(e[:, 3])
        return e

    def window(self, t0: float, t1: float) -> np.ndarray:
        return (self.t >= t0 - 1e-9) & (self.t <= t1 + 1e-9)

    def rms(self, t0: float, t1: float) -> dict:
        """{axis: {"rms_error", "rms_control", "mean_error"}} over [t0, t1]."""
        w = self.window(t0, t1)
        e, F = self.error[w], self.F[w]
        return {
            a: {
                "rms_error": float(np.sqrt(np.mean(e[:, i] ** 2))),
                "rms_control": float(np.sqrt(np.mean(F[:, i] ** 2))),
                "mean_error": float(np.mean(e[:, i])),
            }
            for i, a in enumerate(AXIS_NAMES)
        }

    @property
    def diverged(self) -> bool:
        return not bool(np.all(np.isfinite(self.eta))) or float(np.max(np.abs(self.error[:, :3]))) > 100.0


ESTIMATION = ("none", "filter", "predictor")


def simulate(
    vehicle: VehicleConfig, scn: Scenario, mode: str | None = None, seed: int | None = None, estimation: str = "none"
) -> Trace:
    """Run ``scn`` with one controller (``mode``) or, if None, the scenario's phase schedule.

    ``estimation``: what the controller acts on. ``none``: the measurements as they come (late
    by ``sensors.delay_samples``, noisy). ``filter``: the EKF of :mod:`autopilot.estimation`
    fed those measurements at their own time and the delivered forces, its estimate at the
    latest measurement's time (filtered, still late). ``predictor``: the same EKF, its state
    predicted with the model and the forces in flight to the instant the force acts (now).
    """
    if estimation not in ESTIMATION:
        raise ValueError(f"estimation must be one of {ESTIMATION}, got {estimation!r}")
    from sitl import kernel  # the compiled kernel when numba is there; the code below is the reference

    if estimation == "none" and kernel.enabled():
        return kernel.simulate_study(vehicle, scn, mode, seed)
    p = vehicle.model
    gains = scn.gains or vehicle.control.gains
    bank = ControllerBank(p, gains, vehicle.control.bumpless_tau)
    alloc = vehicle.allocation.allocator()
    thr = ThrusterModel.from_vehicle(vehicle, scn.sitl.escs.spinup_tau_s)
    B, F_del = alloc.B, np.zeros(4)  # F_del: the body force the thrusters deliver (N, N·m)
    coeffs = PlantCoeffs.from_params(scn.plant_params(p))
    rng = np.random.default_rng(scn.seed if seed is None else seed)
    measure = MeasurementModel(scn.sensors, rng)
    ref = scn.reference.make()
    dist = scn.disturbance
    a_sin, omega, const, _ = dist.forces()
    d_const = np.asarray(const)  # (4,) N: added to the held force each sample
    schedule = [(0.0, Mode.parse(mode))] if mode else [(ph.t, Mode.parse(ph.mode)) for ph in scn.phases]
    if not schedule:
        raise ValueError(f"scenario {scn.name}: give a controller or a phase schedule")
    T, K, d = scn.period, scn.n_samples, scn.sensors.delay_samples
    out = {
        k: np.zeros((K, n)) for k, n in (("eta", 4), ("nu", 4), ("eta_r", 4), ("F", 4), ("Fd", 4), ("u", 8), ("s", 4))
    }
    sat = np.zeros(K, bool)
    modes = np.zeros(K, int)
    x = (*(float(q) for q in scn.reference.start), 0.0, 0.0, 0.0, 0.0)  # at rest where the reference starts
    st = bank.initial()
    F_lost = None
    nxt = 0
    # the random disturbance sequence, drawn up front from its own stream of the seed
    d_rand_seq = dist.random_sequence(scn.seed if seed is None else seed, K)
    est = _estimator(p, scn, x) if estimation != "none" else None
    for k in range(K):
        t = k * T
        eta = np.array(x[:4])
        nu = np.array(x[4:])
        eta_m, nu_m = measure(eta, nu)
        if est is not None:
            eta_m, nu_m = _fuse_and_estimate(est, eta_m, nu_m, max(t - d * T, 0.0), t, estimation)
        t_ref = t - d * T if scn.sensors.reference_at_measurement_time else t
        r, rd, rdd = ref(max(t_ref, 0.0))
        r_now = r if t_ref == t else ref(t)[0]
        inp = ControlInput(eta_m, nu_m, r, rd, rdd)
        while nxt < len(schedule) and schedule[nxt][0] <= t + 1e-9:
            st = bank.switch(st, schedule[nxt][1], inp)
            nxt += 1
        F, st = bank.step(st, inp, T, F_lost)
        res = alloc.allocate(F)
        F_lost = res.F_lost
        if est is not None:
            est.on_thrust(t, res.F)  # delivered B·u, held over [t, t + T)
        hold = res.F + d_const + d_rand_seq[k]
        out["eta"][k], out["nu"][k], out["eta_r"][k] = eta, nu, r_now
        out["F"][k], out["Fd"][k], out["u"][k], out["s"][k] = F, res.F, res.u, st.s
        sat[k], modes[k] = bool(res.saturated), int(st.mode)
        if thr.tau <= 0.0:
            x = advance(x, tuple(hold.tolist()), coeffs, t, T, scn.substeps, a_sin, omega, dist.sinusoid.phase)
        else:  # thruster spin-up (sitl.thruster_model): the delivered force lags B·u, per substep
            F_ss, h = B @ thr.steady(res.u), T / scn.substeps
            for j in range(scn.substeps):
                held = tuple((lag_mean(F_del, F_ss, h, thr.tau) + hold - res.F).tolist())
                x = advance(x, held, coeffs, t + j * h, h, 1, a_sin, omega, dist.sinusoid.phase)
                F_del = lag(F_del, F_ss, h, thr.tau)
    return Trace(
        np.arange(K) * T, out["eta"], out["nu"], out["eta_r"], out["F"], out["Fd"], out["u"], out["s"], sat, modes
    )


def _estimator(p, scn: Scenario, x0):
    """The EKF, told the scenario's sensor noise (floors keep it sane for ideal sensors)."""
    from autopilot.estimation import EstimatorParams, StateEstimator

    n = scn.sensors.noise
    cfg = EstimatorParams(
        dvl_velocity=max(n.velocity, 1e-4),
        dvl_position=max(n.position, 1e-4),
        position_drift=0.0,
        depth=max(n.depth, 1e-4),
        heading=max(n.heading, 1e-5),
        gyro_rate=max(n.yaw_rate, 1e-5),
        horizon=max(1.0, 2.0 * scn.period * (scn.sensors.delay_samples + 1)),
        max_step=min(0.02, scn.period),
    )
    est = StateEstimator(p, cfg)
    est.reset(0.0, eta=x0[:4], nu=x0[4:], sigma=(0.01, 0.01, 0.01, 0.01, *cfg.sigma0_nu, *cfg.sigma0_bias))
    return est


def _fuse_and_estimate(est, eta_m, nu_m, t_m: float, t: float, estimation: str):
    """Push one late measurement (taken at ``t_m``) into the EKF; return the (η, ν) the law sees."""
    est.on_position(t_m, eta_m[0], eta_m[1])
    est.on_pressure(t_m, eta_m[2])
    est.on_heading(t_m, eta_m[3])
    est.on_velocity(t_m, nu_m[0], nu_m[1], nu_m[2])
    est.on_gyro(t_m, rate=nu_m[3])
    x = est.state_at(t if estimation == "predictor" else t_m)
    return np.array(x[:4]), np.array(x[4:8])
