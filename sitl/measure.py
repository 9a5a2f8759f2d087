"""What the controller sees in the simulation study: truth, late by d samples, plus noise.

Works on (4,) or (4, N) arrays. The full-stack SITL does not use this: there the sensors' real
wire formats go through the real drivers.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from sitl.scenario import SensorSpec


class MeasurementModel:
    def __init__(self, spec: SensorSpec, rng: np.random.Generator, shape=(4,)):
        self.spec = spec
        self.rng = rng
        self.shape = shape
        n = spec.noise
        sig_eta = np.array([n.position, n.position, n.depth, n.heading])
        sig_nu = np.array([n.velocity, n.velocity, n.velocity, n.yaw_rate])
        self.sig_eta = sig_eta.reshape((4,) + (1,) * (len(shape) - 1))
        self.sig_nu = sig_nu.reshape((4,) + (1,) * (len(shape) - 1))
        self.noisy = bool(np.any(sig_eta > 0) or np.any(sig_nu > 0))
        self.history: deque = deque(maxlen=spec.delay_samples + 1)

    def __call__(self, eta, nu):
        """Push the current truth; return the (eta, nu) the controller receives now."""
        self.history.append((eta, nu))
        eta_m, nu_m = self.history[0]  # the oldest kept sample: d samples ago (or the first)
        if self.noisy:
            eta_m = eta_m + self.sig_eta * self.rng.standard_normal(self.shape)
            nu_m = nu_m + self.sig_nu * self.rng.standard_normal(self.shape)
        return eta_m, nu_m
