"""Simulation scenarios as YAML (``config/scenarios/*.yaml``): reference, disturbances, plant
errors, sensor imperfections, gains. Another reading of the paper is a new file, not new code.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from autopilot.config import read_yaml
from autopilot.control.gains import GainSet
from autopilot.control.reference import Constant, RaisedCosine, Ramp, Step
from autopilot.schema import build

SCENARIO_DIR = Path(__file__).resolve().parent.parent / "config" / "scenarios"
AXIS_NAMES = ("surge", "sway", "heave", "yaw")


@dataclass(frozen=True)
class ReferenceSpec:
    """``kind``: constant | step | ramp | cosine. step: ``value``; ramp: ``rate`` (per s);
    cosine (eqs 34/35): ``axis`` (0-3), ``amplitude`` A and ``period`` P in
    η_r = A − A cos(2πt/P). ``start`` is the initial value for all kinds."""

    kind: str = "constant"
    value: tuple = (0.0, 0.0, 0.0, 0.0)
    rate: tuple = (0.0, 0.0, 0.0, 0.0)
    start: tuple = (0.0, 0.0, 0.0, 0.0)
    axis: int = 2
    amplitude: float = 0.0
    period: float = 100.0

    def __post_init__(self):
        if self.kind not in ("constant", "step", "ramp", "cosine"):
            raise ValueError(f"kind must be constant, step, ramp or cosine, got {self.kind!r}")
        if not 0 <= self.axis <= 3:
            raise ValueError("axis must be 0..3 (surge, sway, heave, yaw)")
        if not self.period > 0:
            raise ValueError("period must be > 0 s")

    def make(self):
        if self.kind == "step":
            return Step(self.value, self.start)
        if self.kind == "ramp":
            return Ramp(self.rate, self.start)
        if self.kind == "cosine":
            return RaisedCosine(self.axis, self.amplitude, self.period, self.start)
        return Constant(self.start)


@dataclass(frozen=True)
class SinusoidSpec:
    """Wave-like disturbance a·sin(2π f t + φ) per axis (N, N·m); ``frequency`` Hz."""

    amplitude: tuple = (0.0, 0.0, 0.0, 0.0)
    frequency: float = 0.13
    phase: float = 0.0  # rad


@dataclass(frozen=True)
class DisturbanceSpec:
    """Section 5.1's disturbances, each switchable: ``sinusoid``; ``constant`` (N);
    ``random`` amplitude A of a uniform ±A force held for one sample (N)."""

    sinusoid: SinusoidSpec = field(default_factory=SinusoidSpec)
    constant: tuple = (0.0, 0.0, 0.0, 0.0)
    random: tuple = (0.0, 0.0, 0.0, 0.0)
    enabled: bool = True


@dataclass(frozen=True)
class NoiseSpec:
    """Gaussian measurement noise, 1σ: ``position`` (x, y; m), ``depth`` (m), ``heading`` (rad),
    ``velocity`` (u, v, w; m/s), ``yaw_rate`` (rad/s)."""

    position: float = 0.0
    depth: float = 0.0
    heading: float = 0.0
    velocity: float = 0.0
    yaw_rate: float = 0.0


@dataclass(frozen=True)
class SensorSpec:
    """``delay_samples``: measurements reach the controller this many samples late.
    ``reference_at_measurement_time``: compare a late measurement with η_r(t − d·T)."""

    delay_samples: int = 0
    noise: NoiseSpec = field(default_factory=NoiseSpec)
    reference_at_measurement_time: bool = False

    def __post_init__(self):
        if not 0 <= self.delay_samples <= 50:
            raise ValueError("delay_samples must be in [0, 50]")


@dataclass(frozen=True)
class PhaseSpec:
    """From time ``t`` (s) on, fly controller ``mode`` (pd, smc, ismc)."""

    t: float
    mode: str

    def __post_init__(self):
        if self.mode not in ("pd", "smc", "ismc"):
            raise ValueError(f"mode must be pd, smc or ismc, got {self.mode!r}")


@dataclass(frozen=True)
class Scenario:
    """One simulation setting. ``drag_factor``: plant drag = controller drag × factor per axis
    (the paper's ±20 %). ``buoyancy``: the plant's net buoyancy (N); None = the vehicle file's.
    ``gains``: None = the vehicle file's. ``steady_state``: [t0, t1] window for the rms figures.
    ``axes``: which axes the report shows. ``phases``: a mode schedule (tank experiment);
    empty = one run per controller."""

    name: str
    duration: float
    description: str = ""
    period: float = 0.1
    substeps: int = 10
    reference: ReferenceSpec = field(default_factory=ReferenceSpec)
    disturbance: DisturbanceSpec = field(default_factory=DisturbanceSpec)
    drag_factor: tuple = (1.0, 1.0, 1.0, 1.0)
    buoyancy: float | None = None
    sensors: SensorSpec = field(default_factory=SensorSpec)
    gains: GainSet | None = None
    steady_state: tuple = (0.0, 1e9)
    axes: tuple[str, ...] = AXIS_NAMES
    phases: tuple[PhaseSpec, ...] = ()
    seed: int = 1

    def __post_init__(self):
        if not self.duration > 0:
            raise ValueError("duration must be > 0 s")
        if not (0.001 <= self.period <= 1.0):
            raise ValueError("period must be in [0.001, 1] s")
        if not (1 <= self.substeps <= 1000) or self.period / self.substeps > 0.010 + 1e-12:
            raise ValueError("substeps must make the RK4 step ≤ 10 ms (period/substeps)")
        if len(self.drag_factor) != 4 or not all(x > 0 for x in self.drag_factor):
            raise ValueError("drag_factor must be 4 positive numbers")
        for a in self.axes:
            if a not in AXIS_NAMES:
                raise ValueError(f"axes: unknown axis {a!r}, known {AXIS_NAMES}")
        if len(self.steady_state) != 2 or not self.steady_state[0] < self.steady_state[1]:
            raise ValueError("steady_state must be [t0, t1] with t0 < t1")

    @property
    def n_samples(self) -> int:
        return int(round(self.duration / self.period))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load ``config/scenarios/NAME.yaml`` or a path to a YAML file."""
    p = Path(name_or_path)
    if not p.suffix:
        p = SCENARIO_DIR / f"{name_or_path}.yaml"
    return build(Scenario, read_yaml(p), file=str(p))


def available() -> list[str]:
    return sorted(q.stem for q in SCENARIO_DIR.glob("*.yaml"))
