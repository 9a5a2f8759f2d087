"""Model-based state estimator: an extended Kalman filter over η, ν and a force bias.

The state, its units and the process model are in :mod:`autopilot.estimation.process`. The
filter is extended where ψ enters (J(ψ) of eq 5) and through the quadratic drag and C(ν).

Measurements, each fused at its own timestamp t (s, the daemon's clock):

- ``on_gyro(t, rate=…)`` FOG yaw rate (rad/s) → r; or ``delta_angle`` (rad) over ``dt`` (s),
  taken as the mean rate at the middle of the interval. Samples are averaged over
  ``gyro_batch`` s and fused as one mean rate at their mean time (σ/√n).
- ``on_heading(t, psi)`` an absolute heading (rad), when there is one.
- ``on_velocity(t, u, v, w, valid, fom)`` DVL body velocity (m/s); not fused when not valid;
  σ = max(figure of merit, ``dvl_velocity``).
- ``on_position(t, x, y, valid, std)`` the DVL's position report (m, its local frame);
  σ = ``dvl_position`` (the reported std is the drift's, carried by p; see the method).
- ``on_pressure(t, depth, valid)`` depth from the pressure sensor (m, down; the daemon turns
  pressure into depth: surface zero and formula stay with the sensor code).
- ``on_thrust(t, F)`` the *delivered* body force (N, N·m; B·u after saturation) acting from t
  on (zero-order hold); t may lie in the future (a force commanded now that acts after the
  actuation delay).

The ``on_*`` calls only check and queue a sample (cheap, callable from the drivers'
listeners); the next ``estimate``/``state_at`` fuses the queue in time order. Late and
out-of-order measurements: the filter keeps, for ``horizon`` s, a snapshot (t, x, P) after
every fusion and the measurements fused since. When the queue holds anything older than the
filter's time, the filter rolls back once to the last snapshot before the oldest of it and
re-propagates through all later measurements in time order, with the inputs as they were
(a replayed measurement keeps its first gate verdict).

Outliers: the normalised innovation squared y ᵀS⁻¹y is compared with a χ² threshold per
number of dof (``gate``); a rejected measurement is counted per sensor (``rejected``). After
``reacquire`` rejections in a row the sensor is believed (a real jump): the state's variance
on its axes is widened to the innovation and the measurement fused.

How the daemon calls it, once per cycle: push every sample as it arrives (``on_*``), push the
delivered force when the thrusters get it (``on_thrust``), then ``estimate(t_now)`` for η, ν and
the covariance, and :class:`autopilot.estimation.predictor.StatePredictor` for the state at the
instant the next force acts.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from autopilot.estimation.params import EstimatorParams
from autopilot.estimation.process import N_STATE, ProcessModel
from autopilot.model.dynamics import wrap_angle
from autopilot.model.params import VehicleParams

SENSORS = ("gyro", "heading", "velocity", "position", "depth")
# per measured component, the state indices whose sum it measures (H rows of ones)
_IDX = {
    "gyro": ((7,),),
    "heading": ((3,),),
    "velocity": ((4,), (5,), (6,)),
    "position": ((0, 12), (1, 13)),
    "depth": ((2,),),
}


@dataclass(frozen=True)
class Estimate:
    """The estimate at time ``t`` (s): η [x, y, z, ψ] (m, rad), ν [u, v, w, r] (m/s, rad/s),
    b the body force bias (N, N·m), ``dvl_position_error`` the estimated error of the DVL's
    position report (m), P the 14×14 covariance of [η, ν, b, p]."""

    t: float
    eta: np.ndarray
    nu: np.ndarray
    bias: np.ndarray
    P: np.ndarray
    dvl_position_error: np.ndarray | None = None

    @property
    def sigma_eta(self) -> np.ndarray:
        """1σ of η (m, m, m, rad)."""
        return np.sqrt(np.diag(self.P)[:4])

    @property
    def sigma_nu(self) -> np.ndarray:
        """1σ of ν (m/s, m/s, m/s, rad/s)."""
        return np.sqrt(np.diag(self.P)[4:8])


@dataclass
class _Meas:
    t: float
    seq: int
    kind: str
    z: tuple
    sigma: tuple
    accepted: bool | None = None  # the gate's verdict, kept for replays
    widen: bool = False  # believed after `reacquire` rejections: variance widened first


class StateEstimator:
    """EKF over [η, ν, b] with the model M, C, D of :mod:`autopilot.model`. Pure; not thread-safe."""

    def __init__(self, params: VehicleParams, cfg: EstimatorParams | None = None):
        self.cfg = cfg or EstimatorParams()
        self.model = ProcessModel(params)
        c = self.cfg
        self.Qc = np.concatenate(
            [
                np.zeros(4),
                (np.asarray(c.force_noise) / params.masses) ** 2,
                np.asarray(c.bias_walk, dtype=float) ** 2,
                np.full(2, c.position_drift**2),
            ]
        )
        self.t: float | None = None  # time of the filter state
        self.x: tuple = (0.0,) * N_STATE
        self.P = np.zeros((N_STATE, N_STATE))
        self._inputs: list[tuple[float, tuple]] = []  # (t from, F) sorted by t
        self._snaps: list[tuple[float, tuple, np.ndarray]] = []  # after each fusion
        self._meas: list[_Meas] = []  # fused within the horizon, sorted by (t, seq)
        self._seq = 0
        self._in_row = dict.fromkeys(SENSORS, 0)
        self.fused = dict.fromkeys(SENSORS, 0)
        self.rejected = dict.fromkeys(SENSORS, 0)  # χ² gate
        self.invalid = dict.fromkeys(SENSORS, 0)  # flagged invalid or not finite
        self.too_late = 0  # older than the horizon
        self.future = 0  # stamped too far ahead of the estimate's time
        self.late_inputs = 0  # forces back-dated beyond the horizon
        self.replays = 0  # roll-backs for late measurements
        self.last_nis: dict[str, float] = {}
        self._gbin = [0, 0.0, 0.0, 0.0]  # FOG batch: n, first t, Σt, Σrate
        self._queue: list[_Meas] = []  # pushed, not yet fused
        self._dirty: float | None = None  # earliest back-dated input time

    @property
    def _time(self) -> float:
        """The filter's time (s), once set by :meth:`reset` (the first sample or estimate does)."""
        if self.t is None:
            raise RuntimeError("the filter has no time yet: reset() it first")
        return self.t

    # -- set-up ----------------------------------------------------------------------------
    def reset(
        self, t: float, eta=(0.0, 0.0, 0.0, 0.0), nu=(0.0, 0.0, 0.0, 0.0), bias=(0.0, 0.0, 0.0, 0.0), sigma=None
    ) -> None:
        """Start the filter at time ``t`` (s) from η, ν, b with 1σ ``sigma`` (12 values for η, ν, b;
        default the configured sigma0_*). The DVL position report's error starts at 0 with σ 0:
        the report's frame is the filter's."""
        c = self.cfg
        sig = np.concatenate([c.sigma0_eta, c.sigma0_nu, c.sigma0_bias]) if sigma is None else np.asarray(sigma)
        if sig.shape != (12,):
            raise ValueError(f"sigma must be 12 values (η, ν, b), got shape {sig.shape}")
        sig = np.concatenate([sig, np.zeros(2)])
        self.t = float(t)
        self.x = tuple(float(q) for q in (*eta, *nu, *bias, 0.0, 0.0))
        self.P = np.diag(np.maximum(sig, 1e-9) ** 2)
        self.P[12, 12] = self.P[13, 13] = 0.0
        self._snaps = [(self.t, self.x, self.P.copy())]
        self._meas = []
        F0 = self._force_at(self.t)
        self._inputs = [(self.t, F0)] + [(q, F) for q, F in self._inputs if q > self.t]

    # -- inputs ----------------------------------------------------------------------------
    def on_thrust(self, t: float, F) -> None:
        """The delivered body force ``F`` (N, N, N, N·m) acts from time ``t`` (s) on."""
        F = tuple(float(q) for q in F)
        if len(F) != 4 or not all(map(math.isfinite, F)):
            raise ValueError(f"F must be 4 finite numbers (N, N·m), got {F!r}")
        i = bisect.bisect_right([q for q, _ in self._inputs], t)
        self._inputs.insert(i, (float(t), F))
        if self.t is not None and t < self.t:
            # a force back-dated into fused history: re-propagate from before it (next estimate);
            # beyond the horizon the history is gone: counted, it acts from the oldest snapshot
            if t < self._snaps[0][0]:
                self.late_inputs += 1
            self._dirty = t if self._dirty is None else min(self._dirty, t)

    def _force_at(self, t: float) -> tuple:
        F = (0.0, 0.0, 0.0, 0.0)
        for q, Fq in self._inputs:
            if q > t:
                break
            F = Fq
        return F

    # -- measurements ----------------------------------------------------------------------
    def on_gyro(
        self, t: float, rate: float = math.nan, delta_angle: float = math.nan, dt: float = math.nan, valid: bool = True
    ) -> bool:
        """FOG sample: ``rate`` (rad/s) at t, or ``delta_angle`` (rad) over the last ``dt`` s."""
        if valid and not math.isfinite(rate) and math.isfinite(delta_angle) and math.isfinite(dt) and dt > 0:
            rate, t = delta_angle / dt, t - 0.5 * dt
        if not (valid and math.isfinite(t) and math.isfinite(rate)):
            self.invalid["gyro"] += 1
            return False
        b, batch = self._gbin, self.cfg.gyro_batch
        if b[0] and (t - b[1] >= batch or t < b[1]):  # the batch is complete (or time went back)
            self._flush_gyro()
        if not b[0]:
            b[1] = t
        b[0] += 1
        b[2] += t
        b[3] += rate
        if batch <= 0.0:
            return self._flush_gyro()
        return True

    def _flush_gyro(self) -> bool:
        n, _, st, sr = self._gbin
        self._gbin[:] = [0, 0.0, 0.0, 0.0]
        if not n:
            return False
        return self._push("gyro", st / n, (sr / n,), (self.cfg.gyro_rate / math.sqrt(n),), True)

    def on_heading(self, t: float, psi: float, valid: bool = True, sigma: float = math.nan) -> bool:
        return self._push("heading", t, (psi,), (_sig(sigma, self.cfg.heading),), valid)

    def on_velocity(self, t: float, u: float, v: float, w: float, valid: bool = True, fom: float = math.nan) -> bool:
        s = _sig(fom, self.cfg.dvl_velocity)
        return self._push("velocity", t, (u, v, w), (s, s, s), valid)

    def on_position(self, t: float, x: float, y: float, valid: bool = True, std: float = math.nan) -> bool:
        """The DVL's dead-reckoned position report (m). Its error is the random walk p
        (``position_drift``) plus white noise of 1σ ``dvl_position``. The ``std`` a DVL reports
        (the Water Linked A50's grows as √t since its reset) is the 1σ of that accumulated drift:
        with p modelled (``position_drift`` > 0) it is p's, and counting it again as white noise
        would make the filter ignore the report and fall back on integrating the noisy velocity
        (about 3.5 mm/√s at 8 Hz, σ 1 cm/s, against the report's 2 mm/√s). Without p it is the
        white noise (the larger of it and the floor)."""
        c = self.cfg
        s = c.dvl_position if c.position_drift > 0.0 else _sig(std, c.dvl_position)
        if c.position_timing > 0.0 and self.t is not None:
            # a report stamped δt off (the host read it late) is off by η̇·δt: per axis, at the
            # filter's current rate (surge at 0.1 m/s and 0.1 s: 1 cm; sway at 0.01 m/s: 1 mm)
            psi, u, v = self.x[3], self.x[4], self.x[5]
            cp, sp = math.cos(psi), math.sin(psi)
            dx, dy = c.position_timing * (cp * u - sp * v), c.position_timing * (sp * u + cp * v)
            return self._push("position", t, (x, y), (math.hypot(s, dx), math.hypot(s, dy)), valid)
        return self._push("position", t, (x, y), (s, s), valid)

    def on_pressure(self, t: float, depth: float, valid: bool = True) -> bool:
        return self._push("depth", t, (depth,), (self.cfg.depth,), valid)

    def _push(self, kind, t, z, sigma, valid) -> bool:
        """Queue one measurement for fusion at its time (done by the next :meth:`estimate` or
        :meth:`state_at`); False when it is refused (invalid, or older than the horizon)."""
        t = float(t)
        z = tuple(float(q) for q in z)
        if not valid or not math.isfinite(t) or not all(map(math.isfinite, z)):
            self.invalid[kind] += 1
            return False
        if self.t is None:
            self.reset(t)
        if t < self._snaps[0][0]:
            self.too_late += 1
            return False
        self._seq += 1
        self._queue.append(_Meas(t, self._seq, kind, z, sigma))
        return True

    def _process(self, t_now: float) -> None:
        """Fuse what was queued since the last call, in time order. When anything is older than
        the filter's time, roll back once to the last snapshot before the oldest of it and
        re-propagate through everything after it. A sample stamped more than ``max_future``
        after ``t_now`` (a clock fault) is refused and counted in ``future``."""
        if self._gbin[0]:
            self._flush_gyro()
        if not self._queue and self._dirty is None:
            return
        limit = t_now + self.cfg.max_future
        if any(m.t > limit for m in self._queue):
            self.future += sum(m.t > limit for m in self._queue)
            self._queue = [m for m in self._queue if m.t <= limit]
        new = sorted(self._queue, key=lambda m: (m.t, m.seq))
        self._queue = []
        t_min = min(new[0].t if new else math.inf, math.inf if self._dirty is None else self._dirty)
        self._dirty = None
        if t_min < self._time:
            self.replays += 1
            times = [q[0] for q in self._snaps]
            i = max(bisect.bisect_right(times, t_min) - 1, 0)
            t0, x0, P0 = self._snaps[i]
            del self._snaps[i + 1 :]
            again = [m for m in self._meas if m.t > t0] + new
            again.sort(key=lambda m: (m.t, m.seq))
            self._meas = [m for m in self._meas if m.t <= t0]
            self.t, self.x, self.P = t0, x0, P0.copy()
            new = again
        for m in new:
            self._fuse(m)
        self._prune()

    def _fuse(self, m: _Meas) -> bool:
        """Propagate to m.t and fuse m. A replayed measurement keeps its first verdict.

        R is diagonal, so the update is done one component at a time (H a unit row: no matrix
        inverse); the sum of the sequential y_i²/S_i is the joint normalised innovation
        squared yᵀS⁻¹y that the gate compares with its χ² threshold."""
        first = m.accepted is None
        self._propagate_to(m.t)
        if m.accepted is False:
            self._meas.append(m)
            return False
        idx = _IDX[m.kind]
        if m.widen:
            self._widen(idx, m)
        x, P, nis = self._update(idx, m)
        if first:
            self.last_nis[m.kind] = nis
            if nis > self.cfg.gate[len(idx) - 1]:
                self._in_row[m.kind] += 1
                if self._in_row[m.kind] < self.cfg.reacquire:
                    self.rejected[m.kind] += 1
                    m.accepted = False
                    self._meas.append(m)  # kept so that a replay passes it in order
                    return False
                # believed after `reacquire` in a row: widen the variance on its axes to the jump
                m.widen = True
                self._widen(idx, m)
                x, P, _ = self._update(idx, m)
            self._in_row[m.kind] = 0
            m.accepted = True
            self.fused[m.kind] += 1
        self.x, self.P = x, P
        self._meas.append(m)
        self._snaps.append((self._time, x, P.copy()))
        return True

    def _update(self, idx, m: _Meas):
        """Sequential scalar Kalman updates of (x, P) by m's components; returns (x, P, NIS)."""
        x = np.array(self.x)
        P = self.P.copy()
        nis = 0.0
        # y and S as Python floats (.item: no numpy scalar per operation; the same IEEE results)
        for h, zi, si in zip(idx, m.z, m.sigma, strict=True):
            if len(h) == 1:  # H = a unit row
                i = h[0]
                y = zi - x.item(i)
                if i == 3:  # an angle: the innovation wraps
                    y = wrap_angle(y)
                PHt = P[:, i].copy()
                S = PHt.item(i) + si * si
            else:  # H = a sum of unit rows (the DVL position report: x + p_x)
                y = zi - sum(x[i] for i in h)
                PHt = P[:, list(h)].sum(axis=1)
                S = PHt[list(h)].sum() + si * si
            nis += y * y / S
            K = PHt / S
            x += K * y
            P -= K[:, None] * PHt  # the outer product K PHtᵀ (np.outer's result, without its overhead)
        xs = x.tolist()
        xs[3] = wrap_angle(xs[3])
        Ps = P + P.T
        Ps *= 0.5  # 0.5 (P + Pᵀ), one temporary fewer
        return tuple(xs), Ps, nis

    def _widen(self, idx, m: _Meas) -> None:
        """Widen the variance on idx to the innovation (a believed jump)."""
        for h, zi in zip(idx, m.z, strict=True):
            i = h[0]  # the vehicle's own state takes the jump
            y = zi - sum(self.x[j] for j in h)
            if i == 3:
                y = wrap_angle(y)
            self.P[i, i] += y * y

    def _propagate_to(self, t: float) -> None:
        self.x, self.P = self._propagate(self._time, self.x, self.P, t)
        self.t = max(self._time, t)

    def _propagate(self, t0, x, P, t1, with_cov=True):
        """Propagate (x, P) from t0 to t1 through the input history, steps ≤ max_step."""
        if t1 <= t0:
            return x, P
        m, hmax = self.model, self.cfg.max_step
        inputs = self._inputs
        times = [q for q, _ in inputs]
        i = max(bisect.bisect_right(times, t0) - 1, 0)
        F = inputs[i][1] if inputs and inputs[i][0] <= t0 else (0.0, 0.0, 0.0, 0.0)
        t = t0
        while t < t1 - 1e-12:
            t_next_in = inputs[i + 1][0] if i + 1 < len(inputs) else math.inf
            t_end = min(t1, t_next_in)
            while t < t_end - 1e-12:
                h = min(hmax, t_end - t)
                if with_cov:
                    P = m.step_cov(P, x, h, self.Qc)
                x = m.step_mean(x, F, h)
                t += h
            if t_next_in <= t1 + 1e-12 and i + 1 < len(inputs):
                i += 1
                F = inputs[i][1]
        return x, P

    def _prune(self) -> None:
        horizon = self._time - self.cfg.horizon
        if len(self._snaps) > 1 and self._snaps[1][0] < horizon:
            times = [s[0] for s in self._snaps]
            k = bisect.bisect_left(times, horizon) - 1  # keep the last snapshot before the horizon
            if k > 0:
                del self._snaps[:k]
                t0 = self._snaps[0][0]
                self._meas = [q for q in self._meas if q.t > t0]
        # inputs: keep the one in force at the oldest snapshot and everything after
        t0 = self._snaps[0][0]
        j = 0
        while j + 1 < len(self._inputs) and self._inputs[j + 1][0] <= t0:
            j += 1
        if j:
            del self._inputs[:j]

    def _keep_up(self, t: float) -> None:
        """Without measurements (all sensors out) the filter's own time would stay behind and
        every estimate would propagate further: beyond the horizon, move the filter to half a
        horizon before t (a time update, kept as a snapshot for late samples)."""
        if t - self._time > self.cfg.horizon:
            self._propagate_to(t - 0.5 * self.cfg.horizon)
            self._snaps.append((self._time, self.x, self.P.copy()))
            self._prune()

    # -- output ------------------------------------------------------------------------------
    def estimate(self, t: float) -> Estimate:
        """The estimate propagated to ``t`` (s) with the delivered forces. First fuses what was
        pushed since the last call, each at its own time (a measurement older than t that
        arrives later is still fused at its time then)."""
        if self.t is None:
            self.reset(t)
        self._process(t)
        self._keep_up(t)
        x, P = self._propagate(self.t, self.x, self.P, t)
        a = np.array(x)
        a[3] = wrap_angle(a[3])
        return Estimate(max(t, self._time), a[:4], a[4:8], a[8:12], P, a[12:14])

    def state_at(self, t: float) -> tuple:
        """The mean state (14 floats) propagated to ``t`` without the covariance (cheap)."""
        if self.t is None:
            self.reset(t)
        self._process(t)
        self._keep_up(t)
        x = self._propagate(self.t, self.x, None, t, with_cov=False)[0]
        return x[:3] + (wrap_angle(x[3]),) + x[4:]

    def stats(self) -> dict:
        """Counters for telemetry and logs."""
        return {
            "fused": dict(self.fused),
            "rejected": dict(self.rejected),
            "invalid": dict(self.invalid),
            "too_late": self.too_late,
            "future": self.future,
            "late_inputs": self.late_inputs,
            "replays": self.replays,
        }


def _sig(reported: float, floor: float) -> float:
    return max(float(reported), floor) if math.isfinite(reported) else floor
