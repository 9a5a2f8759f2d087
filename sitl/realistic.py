"""The study with the SITL's sensor models instead of one late, noisy copy of the truth.

On a 10 ms grid, with the rates, latencies and noise of the scenario's ``sitl`` section (the
ones the full-stack plant process emulates on the wire):

- FOG yaw rate at ``gyro.rate_hz`` (100 Hz when null), noise and bias, ``gyro.latency`` late;
- DVL body velocity at ``dvl.rate_hz`` (8 Hz), ``dvl.velocity_noise``, ``dvl.latency`` (75 ms)
  late; its dead-reckoned position report at ``dvl.position_rate_hz`` with a random-walk error
  of ``dvl.position_drift`` m/√s, as late;
- depth from pressure at 10 Hz (the daemon's polling), ``pressure.noise`` Pa over ρg, the
  ``pressure.latency`` late.

The force computed at t acts from t + ``actuation_delay`` until the next one does. The law
acts either on what the daemon's estimator does today (``raw``: heading integrated from the
FOG, the latest DVL velocity, position from the DVL's report dead-reckoned with the velocities
since, the latest depth) or on the EKF's state predicted to the instant the force acts
(``predictor``), with the reference taken at that instant too.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.config import VehicleConfig
from autopilot.control.common import ControlInput
from autopilot.control.modes import ControllerBank, Mode
from autopilot.estimation import EstimatorParams, StateEstimator, StatePredictor
from autopilot.model.dynamics import wrap_angle
from sitl.plant import PlantCoeffs, advance
from sitl.scenario import Scenario
from sitl.study import Trace

H = 0.01  # s, the plant step and the sensors' time grid
RHO_G = 1025.0 * 9.80665  # Pa/m
ESTIMATION = ("raw", "predictor")


class _RawEstimate:
    """What autopilot.daemon.estimator does with the same samples (no filtering)."""

    def __init__(self, eta0):
        self.psi, self.r = float(eta0[3]), 0.0
        self.u = self.v = self.w = 0.0
        self.x, self.y, self.z = float(eta0[0]), float(eta0[1]), float(eta0[2])
        self._t_gyro = self._t_vel = None

    def on_gyro(self, t, rate):
        if self._t_gyro is not None:
            self.psi += 0.5 * (self.r + rate) * (t - self._t_gyro)
        self.r, self._t_gyro = rate, t

    def on_velocity(self, t, u, v, w):
        if self._t_vel is not None:
            dt = t - self._t_vel
            um, vm = 0.5 * (self.u + u), 0.5 * (self.v + v)
            c, s = math.cos(self.psi), math.sin(self.psi)
            self.x += (c * um - s * vm) * dt
            self.y += (s * um + c * vm) * dt
        self.u, self.v, self.w, self._t_vel = u, v, w, t

    def on_position(self, t, x, y):
        self.x, self.y = x, y

    def on_pressure(self, t, z):
        self.z = z

    def state(self):
        psi = wrap_angle(self.psi)
        return np.array([self.x, self.y, self.z, psi]), np.array([self.u, self.v, self.w, self.r])


def ekf_params(scn: Scenario) -> EstimatorParams:
    """The EKF told the sensor models' noise."""
    s = scn.sitl
    return EstimatorParams(
        gyro_rate=max(s.gyro.noise, 1e-5),
        dvl_velocity=max(s.dvl.velocity_noise, 1e-4),
        dvl_position=0.003,
        position_drift=max(s.dvl.position_drift, 1e-4),
        depth=max(s.pressure.noise / RHO_G, 2e-4),
    )


def simulate_realistic(
    vehicle: VehicleConfig,
    scn: Scenario,
    mode: str,
    estimation: str = "raw",
    actuation_delay: float = 0.0,
    seed: int | None = None,
) -> Trace:
    """Run ``scn`` with controller ``mode`` on the sensor models above; truth in the Trace."""
    if estimation not in ESTIMATION:
        raise ValueError(f"estimation must be one of {ESTIMATION}, got {estimation!r}")
    if not 0.0 <= actuation_delay <= 0.5:
        raise ValueError("actuation_delay must be in [0, 0.5] s")
    p = vehicle.model
    bank = ControllerBank(p, scn.gains or vehicle.control.gains, vehicle.control.bumpless_tau)
    alloc = vehicle.allocation.allocator()
    coeffs = PlantCoeffs.from_params(scn.plant_params(p))
    seed = scn.seed if seed is None else seed
    rng = np.random.default_rng([seed, 2])
    ref = scn.reference.make()
    dist = scn.disturbance
    a_sin, omega, const, _ = dist.forces()
    d_const = np.asarray(const)  # (4,) N: added to the held force each sample
    T, K = scn.period, scn.n_samples
    n_sub = int(round(T / H))
    d_rand_seq = dist.random_sequence(seed, K)
    s = scn.sitl
    gyro_every = max(1, int(round(1.0 / ((s.gyro.rate_hz or 100.0) * H))))
    dvl_every = 1.0 / s.dvl.rate_hz
    pos_every = 1.0 / s.dvl.position_rate_hz
    x = (*(float(q) for q in scn.reference.start), 0.0, 0.0, 0.0, 0.0)
    raw = _RawEstimate(x[:4])
    est = StateEstimator(p, ekf_params(scn))
    est.reset(0.0, eta=x[:4], sigma=(1e-3, 1e-3, 1e-2, 1e-3, 0.01, 0.01, 0.01, 1e-3, 10, 10, 10, 2))
    pred = StatePredictor(est)
    pending: list = []  # (arrival, seq, name, args)
    seq = 0
    pos_err = np.zeros(2)
    next_dvl = next_pos = 0.0
    schedule = [(0.0, np.zeros(4))]  # (t from, delivered force)
    st = bank.initial()
    F_lost = None
    out = {
        k: np.zeros((K, n)) for k, n in (("eta", 4), ("nu", 4), ("eta_r", 4), ("F", 4), ("Fd", 4), ("u", 8), ("s", 4))
    }
    sat = np.zeros(K, bool)
    for k in range(K):
        t = k * T
        pending.sort(key=lambda q: (q[0], q[1]))
        while pending and pending[0][0] <= t + 1e-9:
            _, _, name, args = pending.pop(0)
            getattr(raw, name)(*args)
            getattr(est, name)(*args)
        if estimation == "predictor":
            t_act = t + actuation_delay
            eta_m, nu_m = pred.predict(t_act)
        else:
            t_act = t
            eta_m, nu_m = raw.state()
        r, rd, rdd = ref(t_act)
        inp = ControlInput(eta_m, nu_m, r, rd, rdd)
        if k == 0:
            st = bank.switch(st, Mode.parse(mode), inp)
        F, st = bank.step(st, inp, T, F_lost)
        res = alloc.allocate(F)
        F_lost = res.F_lost
        schedule.append((t + actuation_delay, np.asarray(res.F, dtype=float)))
        est.on_thrust(t + actuation_delay, res.F)
        out["eta"][k], out["nu"][k], out["eta_r"][k] = x[:4], x[4:], ref(t)[0]
        out["F"][k], out["Fd"][k], out["u"][k], out["s"][k] = F, res.F, res.u, st.s
        sat[k] = bool(res.saturated)
        for j in range(n_sub):
            tj = t + j * H
            eta, nu = np.array(x[:4]), np.array(x[4:])

            # sensors sample the truth at tj; each arrives after its latency
            def send(lat, name, *args, _t=tj):
                nonlocal seq
                seq += 1
                pending.append((_t + lat, seq, name, (_t, *args)))

            if round(tj / H) % gyro_every == 0:
                send(s.gyro.latency, "on_gyro", nu[3] + s.gyro.bias + s.gyro.noise * rng.standard_normal())
            if tj >= next_dvl - 1e-9:
                next_dvl += dvl_every
                send(s.dvl.latency, "on_velocity", *(nu[:3] + s.dvl.velocity_noise * rng.standard_normal(3)))
            if tj >= next_pos - 1e-9:
                pos_err += s.dvl.position_drift * math.sqrt(pos_every) * rng.standard_normal(2)
                next_pos += pos_every
                send(s.dvl.latency, "on_position", *(eta[:2] + pos_err))
            if round(tj / H) % 10 == 5:  # the daemon polls the pressure sensor at 10 Hz
                send(s.pressure.latency, "on_pressure", eta[2] + s.pressure.noise / RHO_G * rng.standard_normal())
            Fj = next(Fq for tq, Fq in reversed(schedule) if tq <= tj + 1e-9)
            hold = Fj + d_const + d_rand_seq[k]
            x = advance(x, tuple(hold.tolist()), coeffs, tj, H, 1, a_sin, omega, dist.sinusoid.phase)
        if len(schedule) > 4:
            del schedule[:-4]
    modes = np.full(K, int(Mode.parse(mode)))
    return Trace(
        np.arange(K) * T, out["eta"], out["nu"], out["eta_r"], out["F"], out["Fd"], out["u"], out["s"], sat, modes
    )
