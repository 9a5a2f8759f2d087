"""The one YAML reader: ``config/cyclops.yaml`` → typed, frozen objects, checked before use.

Only this module (and :mod:`autopilot.schema`) knows the file layout. Errors name the key and
the file (:class:`autopilot.errors.ConfigError`). The ``daemon`` section's types live in
:mod:`autopilot.settings`, below this module: the daemon imports the config, never the reverse.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path

import numpy as np

from autopilot.control.allocation import Allocator, cyclops_B
from autopilot.control.gains import GainSet
from autopilot.control.probe import NullProbe
from autopilot.control.reference import SetpointFilter
from autopilot.control.sampled import validate_sampled
from autopilot.errors import ConfigError
from autopilot.model.params import VehicleParams
from autopilot.schema import build
from autopilot.settings import Action, DaemonConfig


class DelayGuard(StrEnum):
    """What the daemon does when the gains in use fail the sampled-loop check at the measured
    delay: ``widen`` the sliding-mode laws' boundary layer Ω (:mod:`autopilot.daemon.delay`),
    or only ``warn``."""

    WIDEN = "widen"
    WARN = "warn"


@dataclass(frozen=True)
class Geometry:
    """Physical size, for documentation and the yaw-inertia argument (Table 2)."""

    mass: float = 219.8  # kg, in air
    length: float = 1.477  # m
    width: float = 0.868  # m
    height: float = 0.920  # m

    def __post_init__(self):
        for k in ("mass", "length", "width", "height"):
            if not getattr(self, k) > 0:
                raise ValueError(f"{k} must be > 0")


@dataclass(frozen=True)
class AllocationConfig:
    """Eqs (31)-(33). ``d_c`` m, ``theta_c_deg`` degrees, ``weights`` the diagonal of W,
    ``thrust_limit`` N per thruster; ``probe_N`` (N, 0 disables) and ``probe_hz`` (Hz) the
    null-space probe added while armed (:mod:`autopilot.control.probe`)."""

    d_c: float = 0.580
    theta_c_deg: float = 115.5
    weights: tuple = (1.0,) * 8
    thrust_limit: float = 50.0
    probe_N: float = 0.0
    probe_hz: float = 2.0

    def __post_init__(self):
        if len(self.weights) != 8 or not all(w > 0 for w in self.weights):
            raise ValueError("weights must be 8 positive numbers (diagonal of W)")
        if not (0 < self.thrust_limit <= 1000):
            raise ValueError(f"thrust_limit must be in (0, 1000] N, got {self.thrust_limit}")
        if not self.d_c > 0:
            raise ValueError("d_c must be > 0 m")
        if not (0 <= self.probe_N <= 0.5 * self.thrust_limit):
            raise ValueError(f"probe_N must be in [0, thrust_limit/2] N, got {self.probe_N}")
        if not (0 < self.probe_hz <= 20):
            raise ValueError(f"probe_hz must be in (0, 20] Hz, got {self.probe_hz}")

    def allocator(self) -> Allocator:
        B = cyclops_B(self.d_c, math.radians(self.theta_c_deg))
        return Allocator(B, np.diag(self.weights), self.thrust_limit)

    def probe(self, period: float) -> NullProbe:
        """The null-space probe on B of eq (33), every thruster active; ``period`` the control period (s)."""
        return NullProbe(cyclops_B(self.d_c, math.radians(self.theta_c_deg)), self.probe_N, self.probe_hz, period)


@dataclass(frozen=True)
class ControlConfig:
    """``period`` s; ``delay_samples`` the measurement delay the sampled-loop check assumes;
    ``rho_max`` the required spectral-radius margin; ``bumpless_tau`` s; ``predictor``: the law
    acts on the state predicted to the instant its force acts (:mod:`autopilot.estimation`), and
    the check is the predictor's loop; ``thruster_tau_s`` s, the thrusters' first-order spin-up
    time constant the check models (0: instantaneous thrust).

    The delay guard (:mod:`autopilot.daemon.delay`): ``delay_guard`` widen | warn; ``omega_max``
    the widest Ω per axis it may fly (m/s, m/s, m/s, rad/s); ``predictor_trust_s`` s, the delay
    the predictor is trusted to compensate (beyond it the guard counts the excess as
    uncompensated, :func:`autopilot.control.widen.guard_delay`); ``delay_beyond`` the failsafe
    action when no Ω up to ``omega_max`` passes (``warn``: fly the widest Ω and say so)."""

    period: float = 0.1
    delay_samples: int = 1
    rho_max: float = 0.98
    bumpless_tau: float = 1.0
    gains: GainSet = field(default_factory=GainSet)
    predictor: bool = False
    thruster_tau_s: float = 0.0
    delay_guard: DelayGuard = DelayGuard.WIDEN
    omega_max: tuple = (10.0, 10.0, 10.0, 2.0)
    predictor_trust_s: float = 0.3
    delay_beyond: Action = Action.WARN

    def __post_init__(self):
        if not (0.001 <= self.period <= 1.0):
            raise ValueError(f"period must be in [0.001, 1] s, got {self.period}")
        if not (0 <= self.delay_samples <= 10):
            raise ValueError(f"delay_samples must be in [0, 10], got {self.delay_samples}")
        if not (0 < self.rho_max <= 1.0):
            raise ValueError(f"rho_max must be in (0, 1], got {self.rho_max}")
        if not (0 <= self.bumpless_tau <= 30):
            raise ValueError(f"bumpless_tau must be in [0, 30] s, got {self.bumpless_tau}")
        if not (0 <= self.thruster_tau_s <= 2.0):
            raise ValueError(f"thruster_tau_s must be in [0, 2] s, got {self.thruster_tau_s}")
        try:
            object.__setattr__(self, "omega_max", tuple(float(w) for w in self.omega_max))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"omega_max must be 4 numbers, got {self.omega_max!r}") from exc
        if len(self.omega_max) != 4 or not all(math.isfinite(w) and w > 0 for w in self.omega_max):
            raise ValueError(f"omega_max must be 4 numbers > 0 (surge, sway, heave, yaw), got {self.omega_max}")
        for law in (self.gains.smc, self.gains.ismc):
            if any(w < o for w, o in zip(self.omega_max, law.omega, strict=True)):
                raise ValueError(f"omega_max {self.omega_max} is below {law.NAME}.omega {law.omega}")
        if not (0.0 <= self.predictor_trust_s <= 1.0):
            raise ValueError(f"predictor_trust_s must be in [0, 1] s, got {self.predictor_trust_s}")

    def validate_gains(self, gains: GainSet | None = None) -> dict:
        """Sampled-loop check of ``gains`` (default: the configured ones); raises GainError."""
        return validate_sampled(
            gains or self.gains,
            self.period,
            self.delay_samples,
            self.rho_max,
            predicted=self.predictor,
            tau_s=self.thruster_tau_s,
        )


@dataclass(frozen=True)
class ReferenceConfig:
    """Setpoint smoothing: ``omega`` rad/s per axis, ``max_rate`` m/s, m/s, m/s, rad/s."""

    omega: tuple = (0.5, 0.5, 0.5, 0.5)
    max_rate: tuple = (0.3, 0.3, 0.2, 0.3)

    def filter(self) -> SetpointFilter:
        return SetpointFilter(self.omega, self.max_rate)


@dataclass(frozen=True)
class VehicleConfig:
    """A vehicle file: the control core's sections plus ``daemon`` (drivers, safety, logs …)."""

    name: str = "cyclops"
    geometry: Geometry = field(default_factory=Geometry)
    model: VehicleParams = field(kw_only=True)  # required: the hydrodynamic parameters of Table 2
    allocation: AllocationConfig = field(default_factory=AllocationConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)
    daemon: DaemonConfig = field(default_factory=DaemonConfig)


def read_yaml(path: str | Path):
    """Parse a YAML file into plain data; errors become ConfigError naming the file."""
    import yaml  # only the config reader needs YAML; the pure core never imports it

    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(f"cannot read: {exc.strerror}", file=str(path)) from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"not valid YAML: {exc}", file=str(path)) from exc
    if not isinstance(data, dict):
        raise ConfigError("top level must be a mapping", file=str(path))
    return data


def load_vehicle(path: str | Path, *, check_sampled: bool = True, data: dict | None = None) -> VehicleConfig:
    """Load and validate the vehicle part of a config file.

    ``data`` may be given to validate a dict already read (the daemon's config embeds this part).
    The sampled-loop gain check runs unless ``check_sampled`` is False.
    """
    if data is None:
        data = read_yaml(path)
    cfg = build(VehicleConfig, data, file=str(path))
    try:
        cfg.allocation.allocator()
    except ValueError as exc:
        raise ConfigError(str(exc), key="allocation", file=str(path)) from exc
    if check_sampled:
        try:
            cfg.control.validate_gains()
        except ConfigError as exc:
            raise type(exc)(exc.reason, key=f"control.gains.{exc.key}", file=str(path)) from exc
    return cfg
