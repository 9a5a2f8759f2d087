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
    def __init__(self, filt: SetpointFilter):
        self.filter = filt
        self.target = np.zeros(4)
        self.state = filt.start(np.zeros(4))
        self.profile: ProfileRequest | None = None
        self.profile_t0 = 0.0
        self.profile_offset = np.zeros(4)  # offset of a finished ramp, kept

    def hold(self, eta) -> None:
        """Take the current pose as target and reset the filter there (on arming, on hold)."""
        self.target = np.array(eta, dtype=float)
        self.state = self.filter.start(self.target)
        self.profile = None
        self.profile_offset = np.zeros(4)

    def set_target(self, values) -> None:
        """``values``: 4 entries, None keeps the current target on that axis."""
        for i, v in enumerate(values):
            if v is not None:
                self.target[i] = float(v)

    def start_profile(self, req: ProfileRequest, t: float) -> None:
        if req.kind == "stop":
            self._fold_profile(t)
            self.profile = None
            return
        self._fold_profile(t)
        if req.kind == "step":
            self.target[req.axis] += req.amplitude
            self.profile = None
            return
        self.profile, self.profile_t0 = req, t

    def _fold_profile(self, t: float) -> None:
        """Move a running profile's current offset into the target so stopping it is smooth."""
        if self.profile is not None:
            off, _, _ = self._profile_terms(t)
            self.target = self.target + off
            self.state = self.filter.start(self.state.eta_r + off)

    def _profile_terms(self, t: float):
        z = np.zeros(4)
        p = self.profile
        if p is None:
            return z, z.copy(), z.copy()
        tau = t - self.profile_t0
        if p.duration > 0:
            tau = min(tau, p.duration)
        off, rate, acc = z.copy(), z.copy(), z.copy()
        ended = p.duration > 0 and t - self.profile_t0 >= p.duration
        if p.kind == "ramp":
            off[p.axis] = p.rate * tau
            rate[p.axis] = 0.0 if ended else p.rate
        elif p.kind == "sine":
            w = 2 * math.pi / p.period
            off[p.axis] = p.amplitude * (1 - math.cos(w * tau))
            if not ended:
                rate[p.axis] = p.amplitude * w * math.sin(w * tau)
                acc[p.axis] = p.amplitude * w * w * math.cos(w * tau)
        return off, rate, acc

    def step(self, t: float, dt: float):
        """Return η_r, η̇_r, η̈_r at ``t`` after advancing the filter by ``dt``."""
        self.state, a = self.filter.step(self.state, self.target, dt)
        off, rate, acc = self._profile_terms(t)
        eta_r = self.state.eta_r + off
        eta_r[3] = (eta_r[3] + math.pi) % (2 * math.pi) - math.pi
        return eta_r, self.state.eta_r_dot + rate, a + acc
