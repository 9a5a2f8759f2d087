"""The daemon's reference: a smoothed setpoint plus an optional built-in profile.

η_r = filtered target (``SetpointFilter``: a new setpoint never spikes the derivative terms)
      + profile offset on one axis (ramp, or eq (35)'s A − A cos(2πτ/P)) with its analytic
      derivatives. A "step" profile moves the target and so is smoothed like a setpoint.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.control.reference import SetpointFilter
from autopilot.daemon.api import ProfileRequest


class ReferenceManager:
    """Target + per-axis profiles (one running profile per axis: x and y ramps can run together,
    as in the paper's horizontal scenario)."""

    def __init__(self, filt: SetpointFilter):
        self.filter = filt
        self.target = np.zeros(4)
        self.state = filt.start(np.zeros(4))
        self.profiles: dict[int, tuple[ProfileRequest, float]] = {}

    @property
    def profile(self) -> ProfileRequest | None:
        """One running profile (for telemetry), or None."""
        return next(iter(self.profiles.values()))[0] if self.profiles else None

    def hold(self, eta) -> None:
        """Take the current pose as target and reset the filter there (on arming, on hold)."""
        self.target = np.array(eta, dtype=float)
        self.state = self.filter.start(self.target)
        self.profiles = {}

    def set_target(self, values) -> None:
        """``values``: 4 entries, None keeps the current target on that axis."""
        for i, v in enumerate(values):
            if v is not None:
                self.target[i] = float(v)

    def start_profile(self, req: ProfileRequest, t: float) -> None:
        """Start ``req`` on its axis (replacing one running there); "stop" ends it, keeping the
        offset it had reached; "step" moves the target (smoothed like a setpoint)."""
        self._fold(req.axis, t)
        if req.kind == "step":
            self.target[req.axis] += req.amplitude
        elif req.kind != "stop":
            self.profiles[req.axis] = (req, t)

    def _fold(self, axis: int, t: float) -> None:
        """Move a running profile's current offset into the target so stopping it is smooth."""
        if axis in self.profiles:
            off = self._terms(axis, t)[0]
            del self.profiles[axis]
            self.target[axis] += off
            eta_r = self.state.eta_r.copy()
            eta_r[axis] += off
            self.state = type(self.state)(eta_r, self.state.eta_r_dot.copy())

    def _terms(self, axis: int, t: float) -> tuple[float, float, float]:
        p, t0 = self.profiles[axis]
        tau = t - t0
        ended = p.duration > 0 and tau >= p.duration
        if p.duration > 0:
            tau = min(tau, p.duration)
        if p.kind == "ramp":
            return p.rate * tau, (0.0 if ended else p.rate), 0.0
        w = 2 * math.pi / p.period  # "sine": eq (35)'s A − A cos(2πτ/P)
        if ended:
            return p.amplitude * (1 - math.cos(w * tau)), 0.0, 0.0
        return (p.amplitude * (1 - math.cos(w * tau)), p.amplitude * w * math.sin(w * tau),
                p.amplitude * w * w * math.cos(w * tau))

    def step(self, t: float, dt: float):
        """Return η_r, η̇_r, η̈_r at ``t`` after advancing the filter by ``dt``."""
        self.state, a = self.filter.step(self.state, self.target, dt)
        eta_r, rate, acc = self.state.eta_r.copy(), self.state.eta_r_dot.copy(), a.copy()
        for axis in self.profiles:
            off, r, q = self._terms(axis, t)
            eta_r[axis] += off
            rate[axis] += r
            acc[axis] += q
        eta_r[3] = (eta_r[3] + math.pi) % (2 * math.pi) - math.pi
        return eta_r, rate, acc
