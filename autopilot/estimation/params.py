"""Noise and history settings of the state estimator (units on every field)."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class EstimatorParams:
    """Tuning of :class:`autopilot.estimation.ekf.StateEstimator`.

    Process noise (continuous, white): ``force_noise`` on each body force/torque the model
    does not know (N/√Hz, N·m/√Hz for yaw): waves, the random disturbance, thrust error;
    ``bias_walk`` the random walk of the slowly varying force bias b (N/√s; yaw N·m/√s):
    buoyancy error, currents, drag error; ``position_drift`` the random walk of the error of
    the DVL's dead-reckoned position report (m/√s; 0 = the report's error is white).

    Measurement noise (1σ): ``gyro_rate`` FOG rate (rad/s); ``heading`` absolute heading (rad);
    ``dvl_velocity`` DVL body velocity (m/s; a larger figure of merit from the DVL wins);
    ``dvl_position`` DVL position report (m; the white part, see ``StateEstimator.on_position``);
    ``position_timing`` 1σ of the report's time stamp (s; a host that reads it late stamps it
    late): adds the filter's rate times it, per axis; ``depth`` depth from pressure (m).

    ``gate`` χ² thresholds (probability 0.999) for 1, 2 and 3 dof of the normalised innovation
    squared; ``reacquire`` consecutive rejections of one sensor after which its measurement is
    taken anyway with the state's variance on those axes widened to the innovation (a real
    jump, not an outlier). ``horizon`` s of history kept for late and out-of-order
    measurements (older ones are refused and counted). ``max_future`` s: a sample stamped this much
    after the time asked for is a clock fault, refused and counted. ``max_step`` s, the longest
    single propagation step. Initial 1σ: ``sigma0_eta`` [x, y, z, ψ] (m, rad), ``sigma0_nu``
    [u, v, w, r] (m/s, rad/s), ``sigma0_bias`` [b_u, b_v, b_w, b_r] (N, N·m).
    """

    force_noise: tuple = (4.0, 4.0, 4.0, 1.0)
    bias_walk: tuple = (2.0, 2.0, 0.5, 0.2)
    position_drift: float = 0.002
    gyro_rate: float = 1e-3
    heading: float = math.radians(0.5)
    dvl_velocity: float = 0.01
    dvl_position: float = 0.05
    position_timing: float = 0.0
    depth: float = 0.005
    gate: tuple = (10.83, 13.82, 16.27)
    reacquire: int = 5
    horizon: float = 0.5
    max_step: float = 0.05
    max_future: float = 0.2
    gyro_batch: float = 0.05
    sigma0_eta: tuple = (1e-3, 1e-3, 10.0, 1e-3)
    sigma0_nu: tuple = (0.05, 0.05, 0.05, 0.01)
    sigma0_bias: tuple = (10.0, 10.0, 10.0, 2.0)

    def __post_init__(self):
        for name in ("force_noise", "bias_walk", "sigma0_eta", "sigma0_nu", "sigma0_bias"):
            v = getattr(self, name)
            if len(v) != 4 or not all(math.isfinite(x) and x >= 0 for x in v):
                raise ValueError(f"{name} must be 4 finite numbers >= 0, got {v!r}")
        if not (math.isfinite(self.position_timing) and 0.0 <= self.position_timing <= 1.0):
            raise ValueError(f"position_timing must be in [0, 1] s, got {self.position_timing!r}")
        if not (math.isfinite(self.position_drift) and self.position_drift >= 0):
            raise ValueError(f"position_drift must be >= 0 m/√s, got {self.position_drift!r}")
        for name in ("gyro_rate", "heading", "dvl_velocity", "dvl_position", "depth"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be > 0, got {v!r}")
        if len(self.gate) != 3 or not all(g > 0 for g in self.gate):
            raise ValueError("gate must be 3 positive χ² thresholds (1, 2, 3 dof)")
        if not self.reacquire >= 1:
            raise ValueError("reacquire must be >= 1")
        if not 0.05 <= self.horizon <= 10.0:
            raise ValueError("horizon must be in [0.05, 10] s")
        if not 1e-4 <= self.max_step <= 0.1:
            raise ValueError("max_step must be in [1e-4, 0.1] s")
        if not 0.0 < self.max_future <= 5.0:
            raise ValueError("max_future must be in (0, 5] s")
        if not 0.0 <= self.gyro_batch <= 0.5:
            raise ValueError("gyro_batch must be in [0, 0.5] s")
