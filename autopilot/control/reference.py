"""Reference trajectories η_r(t) with their first two derivatives, and setpoint smoothing.

Each reference is a callable ``ref(t) -> (eta_r, eta_r_dot, eta_r_ddot)`` returning three
(4,) arrays (m, m/s, m/s²; rad for yaw). Times in seconds since the reference started.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from autopilot.model.dynamics import vec4, wrap_angle


def _v(x) -> np.ndarray:
    return vec4(x, "a reference vector")


@dataclass(frozen=True)
class Constant:
    value: tuple = (0.0, 0.0, 0.0, 0.0)

    def __call__(self, t):
        z = np.zeros(4)
        return _v(self.value), z, z.copy()


@dataclass(frozen=True)
class Step:
    """η_r = start before ``t0``, ``value`` after (a raw step: its derivatives are zero)."""

    value: tuple
    start: tuple = (0.0, 0.0, 0.0, 0.0)
    t0: float = 0.0

    def __call__(self, t):
        z = np.zeros(4)
        return (_v(self.value) if t >= self.t0 else _v(self.start)), z, z.copy()


@dataclass(frozen=True)
class Ramp:
    """η_r = start + rate·t, e.g. x_r = 0.1t, y_r = 0.01t of Section 5.1."""

    rate: tuple
    start: tuple = (0.0, 0.0, 0.0, 0.0)

    def __call__(self, t):
        return _v(self.start) + _v(self.rate) * t, _v(self.rate), np.zeros(4)


@dataclass(frozen=True)
class RaisedCosine:
    """η_r,i = base + A − A cos(2πt/P) on one axis: eq (34) with A = 1/20 m, P = 100 s, and
    eq (35) with A = 1/2 m."""

    axis: int
    amplitude: float
    period: float
    base: tuple = (0.0, 0.0, 0.0, 0.0)

    def __call__(self, t):
        w = 2.0 * np.pi / self.period
        r, rd, rdd = _v(self.base).copy(), np.zeros(4), np.zeros(4)
        r[self.axis] += self.amplitude * (1.0 - np.cos(w * t))
        rd[self.axis] = self.amplitude * w * np.sin(w * t)
        rdd[self.axis] = self.amplitude * w * w * np.cos(w * t)
        return r, rd, rdd


@dataclass(frozen=True)
class FilterState:
    """Smoothed reference η_r and its rate η̇_r (navigation frame)."""

    eta_r: np.ndarray
    eta_r_dot: np.ndarray


@dataclass(frozen=True)
class SetpointFilter:
    """Critically damped second-order prefilter η̈_r = ω²(target − η_r) − 2ω η̇_r, integrated
    exactly over each step, with an optional speed limit per axis.

    A new setpoint then gives a smooth η_r, η̇_r, η̈_r instead of a step whose derivative would
    spike the PD, SMC and ISMC derivative terms. ``omega`` per axis in rad/s (time constant 1/ω).
    Yaw takes the short way round.
    """

    omega: tuple = (0.5, 0.5, 0.5, 0.5)
    max_rate: tuple = (0.3, 0.3, 0.2, 0.3)  # m/s, m/s, m/s, rad/s
    _w: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        w = _v(self.omega)
        if np.any(~(w > 0)):
            raise ValueError(f"setpoint filter omega must be > 0, got {self.omega}")
        object.__setattr__(self, "_w", w)

    def start(self, eta) -> FilterState:
        return FilterState(_v(eta).copy(), np.zeros(4))

    def step(self, st: FilterState, target, dt: float):
        """Advance by ``dt``; return (new state, η̈_r over the step)."""
        # on floats per axis (numpy's per-call overhead on 4-vectors was most of the cost); the
        # exponential stays numpy's, the rest are the same IEEE operations in the same order
        W = self._w.tolist()
        ex = np.exp(-self._w * dt).tolist()
        tg = _v(target).tolist()
        P, V0 = st.eta_r.tolist(), st.eta_r_dot.tolist()
        vmax = _v(self.max_rate).tolist()
        eta_r, v, a = [], [], []
        for i in range(4):
            y0 = P[i] - tg[i]
            if i == 3:
                y0 = wrap_angle(y0)
            B = V0[i] + W[i] * y0
            y = (y0 + B * dt) * ex[i]
            vi = (V0[i] - W[i] * B * dt) * ex[i]
            if abs(vi) > vmax[i]:
                vi = min(max(vi, -vmax[i]), vmax[i])
                y = y0 + 0.5 * (V0[i] + vi) * dt  # move at the limited speed
            v.append(vi)
            a.append((vi - V0[i]) / dt if dt > 0 else 0.0)
            eta_r.append(tg[i] + y)
        eta_r[3] = wrap_angle(eta_r[3])
        return FilterState(np.array(eta_r), np.array(v)), np.array(a)
